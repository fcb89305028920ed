"""One emulated robot, stepped synchronously: the library, link faults, ground truth.

``SimCore`` is the lockstep interface. Nothing here sleeps or touches a file
descriptor: ``write()`` queues host bytes, ``step(n)`` runs n ticks of 1 ms,
``read()`` returns what the device sent. The same seed and the same bytes written
between the same steps give a bit-identical ground-truth trace. The threaded
runner (``hil_sim.runner``) and the sweep drive it; tests may drive it directly.
"""

from __future__ import annotations

import math
from typing import Any

from host.errors import UsageError

from . import capi, presets
from .capi import SimLib, SimParams, SimTruth
from .linkfaults import LinkFaults

MAX_BACKLOG = 1 << 20  # host bytes waiting for room on the wire; beyond this they are lost

# inject kind -> (library kind, parameter name of the value or None)
_MECH_FAULTS: dict[str, tuple[int, str | None]] = {
    "accel_nack": (capi.INJ_ACCEL_NACK, None),
    "accel_stuck": (capi.INJ_ACCEL_STUCK, None),
    "accel_bias": (capi.INJ_ACCEL_BIAS, "g"),
    "accel_noise": (capi.INJ_ACCEL_NOISE, "g"),
    "encoder_loss": (capi.INJ_ENCODER_LOSS, "fraction"),
    "motor_stall": (capi.INJ_MOTOR_STALL, None),
    "encoder_reversed": (capi.INJ_ENCODER_REVERSED, None),
    "motor_reversed": (capi.INJ_MOTOR_REVERSED, None),
}
_LINK_FAULTS = {"link_drop": "p", "link_corrupt": "p", "link_delay": "ms"}
INJECT_KINDS = (*_LINK_FAULTS, "disconnect", *_MECH_FAULTS, "i2c_stuck", "surface", "supply",
                "brownout", "clear")


def _bad(msg: str, hint: str) -> UsageError:
    return UsageError(msg, hint)


def _number(params: dict[str, Any], name: str, kind: str) -> float:
    if name not in params:
        raise _bad(f"fault '{kind}' needs the parameter '{name}'", f"e.g. inject('{kind}', "
                   f"{'mech=1, ' if kind in _MECH_FAULTS else ''}{name}=...)")
    v = params[name]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise _bad(f"fault '{kind}': {name} = {v!r} is not a number", "give a finite number")
    return float(v)


def _mech(params: dict[str, Any], kind: str) -> int:
    m = params.get("mech")
    if isinstance(m, bool) or not isinstance(m, int) or not 1 <= m <= capi.SIM_MECHS:
        raise _bad(f"fault '{kind}' needs mech = 1 (rear) or 2 (front), got {m!r}",
                   f"e.g. inject('{kind}', mech=1)")
    return m - 1


def _only(params: dict[str, Any], allowed: set[str], kind: str) -> None:
    extra = set(params) - allowed
    if extra:
        raise _bad(f"fault '{kind}' takes no parameter {', '.join(sorted(extra))}",
                   f"it takes: {', '.join(sorted(allowed)) or 'nothing'}")


class SimCore:
    """The library initialised with one preset and seed; steps only when told to."""

    def __init__(self, resolved: presets.Resolved, seed: int = 1, *,
                 config_path: str | None = None, owner: str = "SimCore",
                 library: str | None = None) -> None:
        self.resolved = resolved
        self.seed = int(seed)
        self.config_path = config_path
        self.lib = SimLib.load(library)
        self.lib.claim(owner)
        try:
            self.params = self._build_params()
            self.lib.set_config_path(config_path)
            self.lib.init(self.params, self.seed)
        except BaseException:
            self.lib.release()
            raise
        self.surface = resolved.surface
        self.link = LinkFaults(self.seed)
        self._backlog = b""
        self.backlog_lost = 0
        self._closed = False

    def _build_params(self) -> SimParams:
        params = presets.apply(self.resolved.params, self.lib.default_params())
        # The factory config (mech_type, psi_star, preferred_dir, tendon_travel, from these
        # params) is applied by the library through app_set_param after every app_init,
        # unless the firmware loaded a saved config (sim_api.c checks that at each boot).
        params.apply_factory_defaults = 1
        return params

    # -------------------------------------------------------------- time and stepping

    def now_us(self) -> int:
        return self.lib.time_us()

    def now_s(self) -> float:
        return self.lib.time_us() / 1e6

    def step(self, ticks: int = 1) -> None:
        """Deliver due host bytes to the wire, then run ``ticks`` ms."""
        self._deliver()
        if ticks > 0:
            self.lib.run(ticks)

    def write(self, data: bytes) -> None:
        """Host -> device bytes, through the link faults; they reach the wire at once
        (or after the injected delay), then the device UART at the baud rate."""
        if data:
            self.link.push("h2d", data, self.now_us())
            self._deliver()

    def read(self) -> bytes:
        """Device -> host bytes that have left the device (and any injected delay)."""
        now = self.now_us()
        data = self.lib.host_read()
        if data:
            self.link.push("d2h", data, now)
        return self.link.pop("d2h", now)

    def _deliver(self) -> None:
        data = self._backlog + self.link.pop("h2d", self.now_us())
        if not data:
            return
        n = self.lib.host_write(data)
        rest = data[n:]
        if len(rest) > MAX_BACKLOG:
            self.backlog_lost += len(rest) - MAX_BACKLOG
            rest = rest[:MAX_BACKLOG]
        self._backlog = rest

    # -------------------------------------------------------------- truth

    def truth_struct(self) -> SimTruth:
        return self.lib.truth()

    def truth(self, extra_faults: list[str] | None = None) -> dict[str, Any]:
        return truth_dict(self.lib.truth(), self.surface,
                          self.link.active() + list(extra_faults or []),
                          self.link.counters())

    # -------------------------------------------------------------- faults

    def inject(self, kind: str, **params: Any) -> None:
        """Apply one fault (BRIEF contract 6 names). ``disconnect`` is the runner's."""
        if kind in _LINK_FAULTS:
            self._inject_link(kind, params)
        elif kind in _MECH_FAULTS:
            lib_kind, value_name = _MECH_FAULTS[kind]
            _only(params, {"mech"} | ({value_name} if value_name else set()), kind)
            mech = _mech(params, kind)
            value = _number(params, value_name, kind) if value_name else 0.0
            self._check_value(kind, value)
            self.lib.inject(lib_kind, mech, value)
        elif kind == "surface":
            _only(params, {"name"}, kind)
            self._inject_surface(params.get("name"))
        elif kind == "supply":
            _only(params, {"volts"}, kind)
            volts = presets.check_voltage(_number(params, "volts", kind))
            self.lib.set_supply(volts)
        elif kind == "brownout":
            _only(params, set(), kind)
            self.lib.inject(capi.INJ_BROWNOUT, 0, 0.0)
        elif kind == "i2c_stuck":  # the bus both accelerometers share
            _only(params, {"clocks"}, kind)
            self.lib.inject(capi.INJ_I2C_STUCK, 0, self._release_clocks(params))
        elif kind == "clear":
            _only(params, {"mech"}, kind)
            mech = _mech(params, kind) if "mech" in params else -1
            self.lib.inject(capi.INJ_CLEAR, mech, 0.0)
            if mech < 0:
                self.link.clear()
        elif kind == "disconnect":
            raise _bad("fault 'disconnect' needs a running emulator with a pty or TCP link",
                       "use Emulator.inject('disconnect', s=...) or the observer channel")
        else:
            raise _bad(f"unknown fault '{kind}'", f"choose one of: {', '.join(INJECT_KINDS)}")

    @staticmethod
    def _check_value(kind: str, value: float) -> None:
        if kind == "encoder_loss" and not 0.0 <= value <= 1.0:
            raise _bad(f"encoder_loss fraction {value:g} is not in 0..1", "e.g. fraction=0.5")
        if kind in ("accel_bias", "accel_noise") and abs(value) > 16.0:
            raise _bad(f"{kind} of {value:g} g is beyond the LIS3DH's range", "use |g| <= 16")
        if kind == "accel_noise" and value < 0:
            raise _bad("accel_noise must not be negative", "give an rms value in g, e.g. g=0.05")

    @staticmethod
    def _release_clocks(params: dict[str, Any]) -> float:
        """i2c_stuck's ``clocks``: SCL clocks (1..9) after which the device lets SDA go
        (the port's recovery frees the bus); absent = held until ``clear``."""
        if "clocks" not in params:
            return 0.0
        n = _number(params, "clocks", "i2c_stuck")
        if n != int(n) or not 1 <= n <= 9:
            raise _bad(f"i2c_stuck clocks = {n:g} is not a whole number in 1..9",
                       "a device cut off mid-byte lets go within 9 clocks, e.g. clocks=3; "
                       "leave it out for a device that holds SDA until `clear`")
        return n

    def _inject_link(self, kind: str, params: dict[str, Any]) -> None:
        name = _LINK_FAULTS[kind]
        _only(params, {name, "direction"}, kind)
        value = _number(params, name, kind)
        direction = params.get("direction", "both")
        setter = {"link_drop": self.link.set_drop, "link_corrupt": self.link.set_corrupt,
                  "link_delay": self.link.set_delay}[kind]
        try:
            setter(value, direction)
        except ValueError as e:
            raise _bad(f"fault '{kind}': {e}", "p is 0..1, ms is 0..60000, "
                       "direction is h2d, d2h or both") from e

    def _inject_surface(self, name: Any) -> None:
        if not isinstance(name, str):
            raise _bad("fault 'surface' needs name = a surface preset",
                       f"choose one of: {', '.join(presets.names('surface'))}")
        sp = presets.load(name, "surface").params
        mu = sp.get("mu", list(self.params.mu))
        mu_lat = sp.get("mu_lateral_df", self.params.mu_lateral_df)
        self.lib.set_surface(int(sp.get("surface", 2)), [float(m) for m in mu], float(mu_lat))
        self.surface = name

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self.lib.release()

    def __enter__(self) -> SimCore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def fault_names(bits: int) -> list[str]:
    """SIM_FAULT_* bits as names, ``"<fault>:<mech 1..M>"``, ``"i2c_stuck"`` or
    ``"brownout"``."""
    out = []
    for m in range(capi.SIM_MECHS):
        for i, name in enumerate(capi.MECH_FAULT_NAMES):
            if bits & (1 << (i + 8 * m)):
                out.append(f"{name}:{m + 1}")
    if bits & capi.FAULT_I2C_STUCK:
        out.append("i2c_stuck")
    if bits & capi.FAULT_BROWNOUT:
        out.append("brownout")
    return out


def truth_dict(t: SimTruth, surface: str, link_faults: list[str],
               link_counters: dict[str, int]) -> dict[str, Any]:
    """The ground truth as BRIEF contract 6 names it (plus everything else the plant knows)."""
    m = range(capi.SIM_MECHS)

    def two(arr: Any) -> list[float]:
        return [float(arr[i]) for i in m]

    return {
        "t_s": t.t_s, "device_t_s": t.device_t_s,
        "x_mm": t.x_mm, "y_mm": t.y_mm, "theta_deg": t.theta_deg,
        "rear": {"x_mm": t.end_x_mm[0], "y_mm": t.end_y_mm[0]},
        "front": {"x_mm": t.end_x_mm[1], "y_mm": t.end_y_mm[1]},
        "chord_mm": t.chord_mm,
        "psi_deg": two(t.psi_deg), "pull_mm": two(t.pull_mm), "tension_n": two(t.tension_n),
        "duty": two(t.duty), "current_a": two(t.current_a), "motor_rad_s": two(t.motor_rad_s),
        "encoder": [int(t.encoder[i]) for i in m],
        "material": [capi.MATERIALS[t.material[i]] if 0 <= t.material[i] < 4 else "?"
                     for i in m],
        "slipping": [bool(t.slipping[i]) for i in m],
        "normal_n": two(t.normal_n), "cop_mm": two(t.cop_mm),
        "faults": fault_names(t.faults) + link_faults,
        "resets": t.resets, "reset_cause": t.reset_cause, "ticks": t.ticks,
        "uart_rx_overruns": t.uart_rx_overruns, "uart_tx_dropped": t.uart_tx_dropped,
        "i2c_transfers": t.i2c_transfers, "led": bool(t.led),
        "surface": surface, "link": link_counters,
    }
