"""ctypes binding of ``build/sim/libmanduca_sim.so`` (``hil_sim/csrc/sim_api.h``).

The structs below mirror ``sim_params_t`` and ``sim_truth_t`` field for field;
``SimLib.load`` checks their sizes against ``sim_params_size()`` and
``sim_truth_size()`` so a header change that is not mirrored here fails loudly.

The library holds one robot per process, so ``SimLib`` is a process-wide
singleton and only one user (an ``Emulator``, a sweep, a test) may hold it at a
time: ``claim()`` / ``release()``. Every call into the library must come from
the thread that holds it (the runner serialises them with its own lock).
"""

from __future__ import annotations

import ctypes as C
import os
import threading
from pathlib import Path

from host.errors import DeviceError, ManducaError

SIM_API_VERSION = 1
SIM_MECHS = 2
SIM_MAT_COUNT = 4
SIM_WIRE_CAP = 65536

SIM_OK, SIM_E_ARG, SIM_E_STATE, SIM_E_PARAM = 0, -1, -2, -3

MECH_VIRTUAL_GRIP, MECH_DIRECTIONAL_FRICTION = 0, 1
MATERIALS = ("soft", "hard", "roller_free", "roller_locked")  # enum sim_material
SURFACES = ("table", "carpet", "custom")  # enum sim_surface

INJ_ACCEL_NACK = 1
INJ_ACCEL_STUCK = 2
INJ_ACCEL_BIAS = 3
INJ_ACCEL_NOISE = 4
INJ_ENCODER_LOSS = 5
INJ_MOTOR_STALL = 6
INJ_BROWNOUT = 7
INJ_CLEAR = 8
INJ_I2C_STUCK = 9
INJ_ENCODER_REVERSED = 10
INJ_MOTOR_REVERSED = 11

# SIM_FAULT_* bits: per mechanism m, bit (i + 8 m); I2C bus stuck bit 30, brownout bit 31.
MECH_FAULT_NAMES = ("accel_nack", "accel_stuck", "accel_bias", "accel_noise",
                    "encoder_loss", "motor_stall", "encoder_reversed", "motor_reversed")
FAULT_I2C_STUCK = 1 << 30
FAULT_BROWNOUT = 1 << 31

_D2 = C.c_double * SIM_MECHS
_I2 = C.c_int * SIM_MECHS


class SimParams(C.Structure):
    """Mirror of ``sim_params_t``."""

    _fields_ = [
        # motor
        ("supply_v", C.c_double),
        ("motor_r_ohm", C.c_double),
        ("bridge_r_ohm", C.c_double),
        ("motor_kt_nm_a", C.c_double),
        ("motor_j_kgm2", C.c_double),
        ("motor_noload_a", C.c_double),
        ("motor_visc_nms", C.c_double),
        ("gear_ratio", C.c_double),
        ("gear_eff", C.c_double),
        ("pulley_r_mm", C.c_double),
        ("encoder_cpr", C.c_double),
        # tendon
        ("tendon_k_n_mm", C.c_double),
        ("tendon_offset_mm", C.c_double),
        ("channel_mu", C.c_double),
        # body and capsules
        ("body_len_mm", C.c_double),
        ("body_width_mm", C.c_double),
        ("attach_len_mm", C.c_double),
        ("d_mm", C.c_double),
        ("exit_edge_mm", C.c_double),
        ("body_ei_nmm2", C.c_double),
        ("body_relax_ms", C.c_double),
        ("capsule_len_mm", C.c_double),
        ("mass_body_kg", C.c_double),
        ("mass_capsule_kg", C.c_double),
        ("motor_offset_mm", C.c_double),
        # lateral normal-force gradient
        ("grad_d_zero_mm", C.c_double),
        ("grad_extreme", C.c_double),
        ("grad_tension_n", C.c_double),
        # friction mechanisms
        ("mech_type", _I2),
        ("psi_star_deg", _D2),
        ("preferred_dir", _I2),
        ("tendon_travel_mm", _D2),
        # surface
        ("surface", C.c_int),
        ("mu", C.c_double * SIM_MAT_COUNT),
        ("mu_lateral_df", C.c_double),
        ("mu_lat_ratio", _D2),
        ("mu_nap_ratio", C.c_double),
        ("nap_dir_deg", C.c_double),
        ("mu_var", C.c_double),
        ("mu_var_len_mm", C.c_double),
        # sensors
        ("accel_noise_g", C.c_double),
        ("accel_mount_err_deg", C.c_double),
        ("i2c_hz", C.c_double),
        # link and board
        ("baud", C.c_double),
        ("watchdog_ms", C.c_double),
        ("brownout_ms", C.c_double),
        ("apply_factory_defaults", C.c_int),
        # in-plane compliance
        ("body_ei_plan_nmm2", C.c_double),
        # trial-to-trial variation
        ("spread", C.c_double),
        ("mu_end_var", C.c_double),
        ("mu_seat_var", C.c_double),
        ("psi_star_jitter_deg", C.c_double),
        ("channel_mu_var", C.c_double),
        ("channel_mu_len_mm", C.c_double),
        ("backlash_deg", C.c_double),
    ]


class SimTruth(C.Structure):
    """Mirror of ``sim_truth_t``."""

    _fields_ = [
        ("t_s", C.c_double),
        ("device_t_s", C.c_double),
        ("x_mm", C.c_double),
        ("y_mm", C.c_double),
        ("theta_deg", C.c_double),
        ("end_x_mm", _D2),
        ("end_y_mm", _D2),
        ("chord_mm", C.c_double),
        ("psi_deg", _D2),
        ("pull_mm", _D2),
        ("tension_n", _D2),
        ("duty", _D2),
        ("current_a", _D2),
        ("motor_rad_s", _D2),
        ("encoder", C.c_int32 * SIM_MECHS),
        ("material", _I2),
        ("slipping", _I2),
        ("normal_n", _D2),
        ("cop_mm", _D2),
        ("faults", C.c_uint32),
        ("resets", C.c_uint32),
        ("reset_cause", C.c_uint32),
        ("ticks", C.c_uint64),
        ("uart_rx_overruns", C.c_uint32),
        ("uart_tx_dropped", C.c_uint32),
        ("i2c_transfers", C.c_uint32),
        ("led", C.c_int),
    ]


def default_library_path() -> Path:
    env = os.environ.get("MANDUCA_SIM_LIB")
    if env:
        return Path(env)
    return Path(__file__).resolve().parent.parent / "build" / "sim" / "libmanduca_sim.so"


def _declare(lib: C.CDLL) -> None:
    P = C.POINTER
    sigs = {
        "sim_default_params": (None, [P(SimParams)]),
        "sim_params_size": (C.c_size_t, []),
        "sim_truth_size": (C.c_size_t, []),
        "sim_init": (C.c_int, [P(SimParams), C.c_uint64]),
        "sim_run": (C.c_int64, [C.c_uint32]),
        "sim_time_us": (C.c_uint64, []),
        "sim_host_write": (C.c_size_t, [C.c_char_p, C.c_size_t]),
        "sim_host_read": (C.c_size_t, [C.c_void_p, C.c_size_t]),
        "sim_truth": (C.c_int, [P(SimTruth)]),
        "sim_inject": (C.c_int, [C.c_int, C.c_int, C.c_double]),
        "sim_set_surface": (C.c_int, [C.c_int, P(C.c_double), C.c_double]),
        "sim_set_supply": (C.c_int, [C.c_double]),
        "sim_set_config_path": (C.c_int, [C.c_char_p]),
        "sim_set_param": (C.c_int, [C.c_uint8, C.c_uint8, C.c_float]),
    }
    for name, (res, args) in sigs.items():
        fn = getattr(lib, name)
        fn.restype = res
        fn.argtypes = args


class SimLib:
    """The loaded library; one per process (see ``claim``)."""

    _instances: dict[Path, SimLib] = {}  # one per library file (each has its own state)
    _guard = threading.Lock()

    def __init__(self, lib: C.CDLL, path: Path) -> None:
        self._lib = lib
        self.path = path
        self._owner: str | None = None
        self._rx = C.create_string_buffer(SIM_WIRE_CAP)
        self._truth = SimTruth()

    # -------------------------------------------------------------- process singleton

    @classmethod
    def load(cls, path: str | os.PathLike[str] | None = None) -> SimLib:
        p = (Path(path) if path else default_library_path()).resolve()
        with cls._guard:
            if p in cls._instances:
                return cls._instances[p]
            if not p.exists():
                raise ManducaError(f"the emulator library {p} is not built",
                                   "run `make sim` (it builds build/sim/libmanduca_sim.so)")
            try:
                lib = C.CDLL(str(p))
                _declare(lib)
            except (OSError, AttributeError) as e:
                raise ManducaError(f"cannot load the emulator library {p}: {e}",
                                   "rebuild it with `make sim`") from e
            _check_sizes(lib, p)
            cls._instances[p] = cls(lib, p)
            return cls._instances[p]

    def claim(self, who: str) -> None:
        """Take the library for one user; a second user in this process is refused."""
        with self._guard:
            if self._owner is not None:
                raise ManducaError(
                    f"an emulator ({self._owner}) is already running in this process",
                    "close it first (use `with Emulator(...)`), or start another emulator "
                    "in another process with `manduca sim`")
            self._owner = who

    def release(self) -> None:
        with self._guard:
            self._owner = None

    @property
    def owner(self) -> str | None:
        return self._owner

    # -------------------------------------------------------------- calls

    def default_params(self) -> SimParams:
        p = SimParams()
        self._lib.sim_default_params(C.byref(p))
        return p

    def set_config_path(self, path: str | None) -> None:
        _check(self._lib.sim_set_config_path((path or "").encode()), "sim_set_config_path")

    def init(self, params: SimParams, seed: int) -> None:
        rc = self._lib.sim_init(C.byref(params), seed & 0xFFFFFFFFFFFFFFFF)
        if rc != SIM_OK:
            raise ManducaError(f"the emulator refused its parameters (sim_init returned {rc})",
                               "check the preset values against hil_sim/csrc/sim_api.h")

    def run(self, ticks: int) -> None:
        rc = self._lib.sim_run(ticks)
        if rc < 0:
            raise DeviceError(f"sim_run failed ({rc})", "the emulator was not initialised")

    def time_us(self) -> int:
        return int(self._lib.sim_time_us())

    def host_write(self, data: bytes) -> int:
        return int(self._lib.sim_host_write(data, len(data))) if data else 0

    def host_read(self) -> bytes:
        n = self._lib.sim_host_read(self._rx, SIM_WIRE_CAP)
        return self._rx.raw[:n] if n else b""

    def truth(self) -> SimTruth:
        """The truth struct (a fresh copy each call)."""
        _check(self._lib.sim_truth(C.byref(self._truth)), "sim_truth")
        out = SimTruth()
        C.memmove(C.byref(out), C.byref(self._truth), C.sizeof(SimTruth))
        return out

    def inject(self, kind: int, mech: int, value: float = 0.0) -> None:
        _check(self._lib.sim_inject(kind, mech, float(value)), "sim_inject")

    def set_surface(self, surface: int, mu: list[float], mu_lateral_df: float) -> None:
        arr = (C.c_double * SIM_MAT_COUNT)(*mu)
        _check(self._lib.sim_set_surface(surface, arr, float(mu_lateral_df)), "sim_set_surface")

    def set_supply(self, volts: float) -> None:
        _check(self._lib.sim_set_supply(float(volts)), "sim_set_supply")

    def set_param(self, param: int, mech: int, value: float) -> bool:
        """app_set_param pass-through; False if the firmware refused the value."""
        rc = self._lib.sim_set_param(param, mech, value)
        if rc == SIM_E_PARAM:
            return False
        _check(rc, "sim_set_param")
        return True


def _check(rc: int, what: str) -> None:
    if rc == SIM_E_ARG:
        raise ValueError(f"{what}: an argument is out of range")
    if rc == SIM_E_STATE:
        raise DeviceError(f"{what}: the emulator is not initialised", "call sim_init first")
    if rc < 0:
        raise DeviceError(f"{what} failed ({rc})")


def _check_sizes(lib: C.CDLL, path: Path) -> None:
    for name, struct in (("sim_params_size", SimParams), ("sim_truth_size", SimTruth)):
        c_size = int(getattr(lib, name)())
        if c_size != C.sizeof(struct):
            raise ManducaError(
                f"{path} and hil_sim/capi.py disagree on {struct.__name__} "
                f"({c_size} bytes in C, {C.sizeof(struct)} in Python)",
                "sim_api.h changed: mirror it in hil_sim/capi.py, then `make sim`")


def truth_bytes(t: SimTruth) -> bytes:
    """Every field of a truth struct as bytes (padding excluded), for bit-identical checks."""
    out = bytearray()
    for name, ctype in t._fields_:
        field = getattr(SimTruth, name)
        out += C.string_at(C.addressof(t) + field.offset, C.sizeof(ctype))
    return bytes(out)


def struct_to_dict(s: C.Structure) -> dict:
    out = {}
    for name, _ in s._fields_:
        v = getattr(s, name)
        out[name] = list(v) if isinstance(v, C.Array) else v
    return out
