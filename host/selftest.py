"""Bring-up checks of a freshly wired robot (``manduca selftest``), on the device API.

Lay the robot flat (or lift it) with both tendons slack, then:

1. **sensors**: both LIS3DH answer (STATUS has no ``sensor`` fault; if it has one,
   CALIBRATE's ``calibration_failed`` NACK names the mechanisms);
2. **per mechanism**, a JOG of ``jog_mm`` each way (JOG runs before CALIBRATE, with the
   firmware's runaway and stall checks armed):
   - the encoder counts go the commanded way. Backwards, the contact angle tells which
     wire is swapped: ψ rose while the counts fell -> the tendon wound, the encoder is
     reversed; ψ did not rise -> the motor unwound (into slack), its leads are swapped;
   - ψ rises as the tendon winds, by ``psi_per_mm`` (lo..hi degrees per mm): falling
     means a sensor mounted the other way round, flat on the wind but rising on the
     unwind means both encoder and motor are reversed, flat both ways a loose tendon;
3. **link watchdog**: with watchdog_ms at its minimum and the host's heartbeat paused,
   a jog of mechanism 1 must end with result ``watchdog`` before it gets there.

Every failed row carries its fix, e.g. ``manduca config set mech1.encoder_sign=-1``.
The checks know the fixes; the CLI (host/cli/selftest_cmds.py) only prints them.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

from host.device import COUNTS_PER_MM, Device, JogResult, NackError
from host.errors import DeviceError

WATCHDOG_TEST_MS = 50  # the schema's minimum: the jog below lasts longer


@dataclass
class Row:
    check: str
    ok: bool
    detail: str
    fix: str = ""


@dataclass
class Limits:
    jog_mm: float = 3.0
    psi_per_mm: tuple[float, float] = (1.0, 20.0)  # emulator: 4.5 deg/mm at its own end
    flat_deg: float = 0.5  # a change of psi below this is "did not respond"


def run(dev: Device, limits: Limits | None = None) -> list[Row]:
    """All checks, in order; a check that cannot run is a failed row that says why."""
    limits = limits or Limits()
    _clear(dev)
    rows = check_sensors(dev)
    sensors_ok = all(r.ok for r in rows)
    drives_ok = True
    for mech in range(1, dev.info.mechanisms + 1):
        if not sensors_ok:
            rows.append(Row(f"mech {mech}: drive", False, "not run: a sensor fault blocks motion",
                            "fix the sensor rows above and run `manduca selftest` again"))
            drives_ok = False
            continue
        mech_rows = check_mechanism(dev, mech, limits)
        drives_ok = drives_ok and all(r.ok for r in mech_rows)
        rows += mech_rows
    if drives_ok:
        rows.append(check_watchdog(dev, limits))
    else:
        rows.append(Row("link watchdog", False, "not run: a drive check failed (the runaway "
                        "fault would stop the motor first)", "fix the rows above, run again"))
    return rows


def _clear(dev: Device) -> None:
    with contextlib.suppress(NackError):
        dev.clear_fault()


# ---------------------------------------------------------------------- sensors

_ADDR = {1: "0x18 (SA0 low, rear)", 2: "0x19 (SA0 high, front)"}


def check_sensors(dev: Device) -> list[Row]:
    dev.wait_device(0.2)  # the driver probes both chips after boot
    failed: set[int] = set()
    if "sensor" in dev.status().faults:
        try:
            dev.calibrate()  # accepted: the sensor recovered, and the robot is calibrated
        except NackError as e:
            if e.name != "calibration_failed":
                raise
            failed = {m for m in range(1, dev.info.mechanisms + 1) if e.detail >> (m - 1) & 1}
    rows = []
    for m in range(1, dev.info.mechanisms + 1):
        addr = _ADDR.get(m, "?")
        if m in failed:
            rows.append(Row(f"mech {m}: accelerometer", False, f"the LIS3DH at {addr} does not "
                            "answer or reports nonsense",
                            f"check mech {m}'s LIS3DH: 3.3 V, GND, SDA/SCL to the I2C bus with "
                            f"pull-ups, SA0 for {addr}; then `manduca clear`"))
        else:
            rows.append(Row(f"mech {m}: accelerometer", True, f"LIS3DH at {addr} delivers"))
    return rows


# ---------------------------------------------------------------------- drives


def _jog(dev: Device, mech: int, mm: float) -> JogResult:
    j = dev.jog(mech, mm)
    if j.result != "ok":
        _clear(dev)  # runaway / stall latch; the next jog needs them cleared
    return j


def check_mechanism(dev: Device, mech: int, limits: Limits) -> list[Row]:
    wind = _jog(dev, mech, limits.jog_mm)
    unwind = _jog(dev, mech, -limits.jog_mm)
    return [_counts_row(mech, wind, unwind, limits), _psi_row(mech, wind, unwind, limits)]


def _set(mech: int, name: str, value: int) -> str:
    return f"`manduca config set mech{mech}.{name}={value}`"


def _rise(j: JogResult) -> float:
    return j.psi_end_deg - j.psi_start_deg


def _counts_row(mech: int, wind: JogResult, unwind: JogResult, limits: Limits) -> Row:
    name = f"mech {mech}: encoder counts"
    if wind.result == "stall":
        return Row(name, False, "the motor did not turn (stall fault)",
                   f"check mech {mech}'s motor leads, the bridge supply (VM) and that the "
                   "gearhead turns freely")
    if wind.moved_mm < 0:
        what = f"counts went {wind.moved_mm:+.2f} mm while winding ({wind.result})"
        if _rise(wind) > limits.flat_deg:
            return Row(name, False, f"encoder counts backwards: {what}, and psi rose "
                       f"{_rise(wind):+.1f} deg, so the tendon wound",
                       _set(mech, "encoder_sign", -1))
        return Row(name, False, f"motor turns backwards: {what}, and psi did not rise "
                   f"({_rise(wind):+.1f} deg), so the tendon unwound",
                   _set(mech, "motor_polarity", -1))
    if wind.result != "ok" or unwind.result != "ok" or unwind.moved_mm > 0:
        return Row(name, False, f"jogs ended {wind.result} ({wind.moved_mm:+.2f} mm) and "
                   f"{unwind.result} ({unwind.moved_mm:+.2f} mm)",
                   f"check mech {mech}'s encoder wiring (A, B, 3.3 V, GND), then `manduca clear`")
    return Row(name, True, f"{wind.moved_mm:+.2f} mm and {unwind.moved_mm:+.2f} mm as commanded")


def _psi_row(mech: int, wind: JogResult, unwind: JogResult, limits: Limits) -> Row:
    name = f"mech {mech}: contact angle"
    if wind.moved_mm <= 0 or wind.result != "ok":
        return Row(name, False, "not checked: the drive does not move as commanded",
                   "fix the encoder counts row first")
    up, down, flat = _rise(wind), _rise(unwind), limits.flat_deg
    lo, hi = limits.psi_per_mm
    if up < -flat:
        return Row(name, False, f"psi fell {up:+.1f} deg as the tendon wound: the sensor is "
                   "mounted the other way round",
                   f"flip its bending-plane axis: `manduca config get mech{mech}.sensor_axes`, "
                   f"then set it to that value XOR 1 (e.g. 0 -> 1)")
    if up <= flat and down > flat:
        return Row(name, False, f"psi did not rise winding ({up:+.1f} deg) but rose "
                   f"unwinding ({down:+.1f} deg): encoder and motor are both reversed",
                   f"{_set(mech, 'encoder_sign', -1)} and {_set(mech, 'motor_polarity', -1)}")
    if up <= flat:
        return Row(name, False, f"psi did not respond ({up:+.1f} deg over "
                   f"{wind.moved_mm:.2f} mm)",
                   f"check that mech {mech}'s tendon is attached and taut-able and that its "
                   f"sensor sits on capsule {mech} (mech 1 = rear, 0x18)")
    rate = up / wind.moved_mm
    if not lo <= rate <= hi:
        return Row(name, False, f"psi rose {rate:.2f} deg/mm, expected {lo:g}..{hi:g}",
                   "check the tendon routing and the sensor mounting, or give the robot's "
                   "figure with --psi-per-mm LO,HI")
    return Row(name, True, f"psi +{up:.1f} deg winding ({rate:.2f} deg/mm), "
               f"{down:+.1f} deg unwinding")


# ---------------------------------------------------------------------- watchdog


def _encoder_mm(dev: Device, mech: int) -> float:
    """Mechanism ``mech``'s encoder position now (one telemetry sample), mm."""
    with dev.telemetry(100.0) as stream:
        sample = next(stream)
    return sample.encoder[mech - 1] / COUNTS_PER_MM


def check_watchdog(dev: Device, limits: Limits, mech: int = 1) -> Row:
    name = "link watchdog"
    start_mm = _encoder_mm(dev, mech)
    old = dev.config.get("watchdog_ms")
    dev.config.set("watchdog_ms", WATCHDOG_TEST_MS)
    dev.link.pause_heartbeat(True)
    try:
        j = dev.jog(mech, limits.jog_mm)
    finally:
        dev.link.pause_heartbeat(False)
        dev.config.set("watchdog_ms", old)
    dev.wait_device(0.1)  # JOG_DONE came at the fault; the braked motor has stopped now
    travelled = _encoder_mm(dev, mech) - start_mm
    with contextlib.suppress(DeviceError):
        if abs(travelled) > 0.05:
            dev.jog(mech, -travelled)  # back to where it started
    if j.result == "watchdog" and travelled < limits.jog_mm - 0.1:
        return Row(name, True, f"stopped mech {mech} after {travelled:.2f} of "
                   f"{limits.jog_mm:g} mm with the host silent (watchdog_ms "
                   f"{WATCHDOG_TEST_MS})")
    return Row(name, False, f"with the host silent the jog ended {j.result} and the motor "
               f"went {travelled:.2f} of {limits.jog_mm:g} mm",
               "the firmware's link watchdog did not stop the motor: flash this checkout's "
               "firmware (`make flash`) and check `manduca config get watchdog_ms`")
