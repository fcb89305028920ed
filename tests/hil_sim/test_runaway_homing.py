"""Runaway, homing after a reset and a stall at low duty, through the real firmware.

Lockstep (hil_sim.lockstep): the library steps 1 ms at a time and every bound is in
device time. The ground truth is read every tick, so "never passes travel + margin"
is checked on every millisecond of the run.
"""

from __future__ import annotations

from typing import Any

import pytest

from hil_sim import SimCore, presets
from hil_sim.lockstep import LockstepHost

from .framehost import ERRORS, FAULT_BITS, RESULTS

TRAVEL_MM = 8.0  # the emulated robot's factory tendon_travel
MARGIN_MM = 1.0  # firmware MOTOR_RUNAWAY_MARGIN (200 counts)
COUNTS_PER_MM = 200


def _calibrated(core: SimCore) -> LockstepHost:
    host = LockstepHost(core)
    host.run(0.3)
    host.hello()
    host.calibrate()
    return host


def _pull_at_zero(core: SimCore, host: LockstepHost) -> list[float]:
    """The truth's tendon pull where the firmware's position is 0: pull now less the
    position the firmware reports (TELEMETRY.encoder, counts since its zero). Read at
    rest, so the frame's few ms on the wire do not matter."""
    host.expect("SET_CONFIG", {"param": 32, "mech": 0, "value": 100.0})
    frame = host.wait_event("TELEMETRY", 0.1)
    pull = core.truth()["pull_mm"]
    host.expect("SET_CONFIG", {"param": 32, "mech": 0, "value": 0.0})
    return [p - m["encoder"] / COUNTS_PER_MM for p, m in zip(pull, frame.fields["mech"],
                                                               strict=True)]


def _run_watching(core: SimCore, host: LockstepHost, seconds: float, name: str
                  ) -> tuple[Any, list[float]]:
    """Step ``seconds`` 1 ms at a time; the first ``name`` frame and the most tendon pull
    per mechanism the truth showed meanwhile."""
    found = None
    most = [-1e9, -1e9]
    for _ in range(round(seconds * 1000)):
        f = host.run(0.001, lambda fr: fr.name == name)
        found = found or f  # keeps stepping after it was found
        pull = core.truth()["pull_mm"]
        most = [max(a, b) for a, b in zip(most, pull, strict=True)]
    return found, most


@pytest.mark.parametrize("kind", ["encoder_reversed", "motor_reversed"])
@pytest.mark.parametrize("mech", [1, 2])
def test_reversed_wiring_is_a_runaway_within_100_ms(real_lib: str, kind: str, mech: int) -> None:
    with SimCore(presets.resolve("midline-s", "table"), 5, library=real_lib) as core:
        host = _calibrated(core)
        core.inject(kind, mech=mech)
        assert f"{kind}:{mech}" in core.truth()["faults"]
        behaviour = [1 if m == mech else 0 for m in (1, 2)]
        t0_ms = round(core.now_s() * 1000)
        host.send("SET_STATE", {"behaviour": behaviour})
        fault, most = _run_watching(core, host, 2.0, "FAULT")
        assert fault is not None and fault.fields["raised"] & (1 << FAULT_BITS["runaway"])
        assert fault.fields["mech"] == mech
        # FAULT.t_ms is the device clock, which restarted with the library at t=0
        assert fault.fields["t_ms"] - t0_ms <= 100
        done = [f for f in host.received if f.name == "TRANSITION_DONE"]
        assert done and done[-1].fields["result"] == RESULTS["runaway"]
        assert core.truth()["duty"] == [0.0, 0.0]
        assert max(most) < TRAVEL_MM + MARGIN_MM
        # latched: motion is refused until CLEAR_FAULT
        nack = host.request("SET_STATE", {"behaviour": behaviour})
        assert nack.name == "NACK" and nack.fields["code"] == ERRORS["fault_active"]


def test_the_config_fixes_the_reversed_encoder(real_lib: str) -> None:
    """encoder_sign = -1 undoes encoder_reversed: after a new CALIBRATE (the sign change
    drops the zero) the stroke runs to the travel end, no fault."""
    with SimCore(presets.resolve("midline-s", "table"), 6, library=real_lib) as core:
        host = _calibrated(core)
        core.inject("encoder_reversed", mech=1)
        host.expect("SET_CONFIG", {"param": 11, "mech": 1, "value": -1.0})
        nack = host.request("SET_STATE", {"behaviour": [1, 0]})
        assert nack.name == "NACK" and nack.fields["code"] == ERRORS["not_calibrated"]
        host.calibrate()
        host.send("SET_STATE", {"behaviour": [1, 0]})
        done, most = _run_watching(core, host, 3.0, "TRANSITION_DONE")
        assert done is not None and done.fields["result"] == RESULTS["ok"]
        assert TRAVEL_MM - 0.3 < most[0] < TRAVEL_MM + 0.3
        assert not [f for f in host.received if f.name == "FAULT" and f.fields["raised"]
                    & (1 << FAULT_BITS["runaway"])]


@pytest.mark.parametrize(("robot", "behaviour"), [
    ("midline-s", [1, 0]), ("midline-s", [1, 1]), ("midline-s", [0, 1]),
    # directional friction, the front one preferring relaxation: behaviour 0 winds it
    ("df-nonsymmetric", [1, 0]), ("df-nonsymmetric", [1, 1]), ("df-nonsymmetric", [0, 0]),
])
def test_brownout_mid_stroke_then_calibrate_homes_to_slack(real_lib: str, robot: str,
                                                          behaviour: list[int]) -> None:
    with SimCore(presets.resolve(robot, "table"), 7, library=real_lib) as core:
        host = _calibrated(core)
        host.send("SET_STATE", {"behaviour": behaviour})
        host.run(0.15)  # mid-stroke
        wound = core.truth()["pull_mm"]
        assert max(wound) > 2.0
        core.inject("brownout")
        host.run(0.3)
        host.hello()
        host.expect("CALIBRATE")
        done = host.wait_event("CALIBRATION_DONE", 10.0)
        assert done.fields["result"] == RESULTS["ok"]
        at_zero = _pull_at_zero(core, host)
        assert max(abs(p) for p in at_zero) <= 0.2, (at_zero, wound)
        # and a stroke from there reaches the travel end, not beyond
        host.send("SET_STATE", {"behaviour": [1, 0]})
        td, most = _run_watching(core, host, 3.0, "TRANSITION_DONE")
        assert td is not None and td.fields["result"] == RESULTS["ok"]
        assert abs(most[0] - TRAVEL_MM) < 0.3


def test_calibrate_right_after_boot_homes_from_slack(real_lib: str) -> None:
    """The emulator starts slack: homing finds the same zero, within 0.2 mm."""
    with SimCore(presets.resolve("midline-s", "table"), 8, library=real_lib) as core:
        host = LockstepHost(core)
        host.run(0.3)
        host.hello()
        t0 = core.now_s()
        host.calibrate()
        assert core.now_s() - t0 < 3.0  # device seconds (it was ~0.6 s before homing)
        assert max(abs(p) for p in _pull_at_zero(core, host)) <= 0.2


def test_stall_at_low_duty_faults_within_stall_ms(real_lib: str) -> None:
    """A jog of 0.15 mm runs at the position law's lowest duty (15 %); a jammed gearhead
    there is a stall after stall_ms (250 ms), not a motor sitting at 15 % forever."""
    with SimCore(presets.resolve("midline-s", "table"), 9, library=real_lib) as core:
        host = _calibrated(core)
        core.inject("motor_stall", mech=2)
        t0_ms = round(core.now_s() * 1000)
        host.expect("JOG", {"mech": 2, "delta_um": 150})
        duties: list[float] = []
        fault = None
        for _ in range(600):
            f = host.run(0.001, lambda fr: fr.name == "FAULT")
            fault = fault or f
            duties.append(abs(core.truth()["duty"][1]))
        assert fault is not None and fault.fields["raised"] & (1 << FAULT_BITS["stall"])
        assert fault.fields["mech"] == 2
        assert 250 <= fault.fields["t_ms"] - t0_ms <= 300
        assert 0.1 < max(duties) <= 0.2  # it was driven at low duty only
        assert duties[-1] == 0.0
        jog = [f for f in host.received if f.name == "JOG_DONE"]
        assert jog and jog[-1].fields["result"] == RESULTS["stall"]
