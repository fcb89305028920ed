"""I2C bus recovery through the real firmware and host (issue 28).

`i2c_stuck` holds SDA low on the accelerometers' shared bus. With ``clocks=N`` (1..9) the
device lets go after N SCL clocks, as a LIS3DH cut off mid-byte by a reset does: the port's
recovery frees the bus at the next start and nothing faults. Without it the device holds
SDA until `clear`: both sensors fault while every recovery fails, and once it lets go the
next recovery frees the bus, the sensors are found again and CLEAR_FAULT works, all without
a power cycle. STATUS.i2c_recoveries counts the recoveries; `manduca status` shows it.
Runs at 20x real time over the pty; every wait is in device time.
"""

from __future__ import annotations

import pytest

from hil_sim import Emulator
from tests.clihelp import run

from .framehost import ERRORS, MODES, RESULTS, FrameHost, fault_bit


def _sensor_faulted(host: FrameHost) -> bool:
    return bool(host.status()["faults"] & fault_bit("sensor"))


def test_a_healthy_bus_needs_no_recovery(emu: Emulator, host: FrameHost) -> None:
    emu.wait_device(0.2)
    assert host.status()["i2c_recoveries"] == 0
    assert not _sensor_faulted(host)


@pytest.mark.parametrize("clocks", [1, 3, 9])
def test_a_device_cut_off_mid_byte_is_clocked_free_and_the_gait_goes_on(
        emu: Emulator, host: FrameHost, clocks: int) -> None:
    host.ok("RUN_GAIT", {"states": [0, 3], "cycles": 0, "dwell_ms": 0})
    emu.wait_device(0.05)
    resets = emu.truth()["resets"]
    mark = len(host.frames)
    emu.inject("i2c_stuck", clocks=clocks)
    emu.wait_device(0.3)
    assert "i2c_stuck" not in emu.truth()["faults"]  # the recovery's clocks freed it
    st = host.status()
    assert st["i2c_recoveries"] == 1
    assert not st["faults"] & fault_bit("sensor")
    assert st["mode"] == MODES["gait"]  # the gait never stopped
    assert host.event("FAULT", 0.0, since=mark) is None
    assert emu.truth()["resets"] == resets


def test_a_held_bus_recovers_once_released_without_a_power_cycle(
        emu: Emulator, host: FrameHost) -> None:
    resets = emu.truth()["resets"]
    mark = len(host.frames)
    emu.inject("i2c_stuck")
    for mech in (1, 2):
        ev = host.event("FAULT", 1.0, since=mark, pred=lambda f, m=mech: (
            f.fields["faults"] & fault_bit("sensor") and f.fields["mech"] == m))
        assert ev is not None, f"no sensor FAULT for mech {mech}"
    emu.wait_device(0.3)  # the driver goes on probing; every recovery fails meanwhile
    assert "i2c_stuck" in emu.truth()["faults"]
    assert host.status()["i2c_recoveries"] == 0  # a failed recovery is not counted
    nack = host.request("SET_STATE", {"behaviour": [1, 0]})
    assert nack.name == "NACK" and nack.fields["code"] == ERRORS["fault_active"]

    mark = len(host.frames)
    emu.inject("clear")  # the device lets SDA go
    for addr in ("0x18", "0x19"):
        back = host.event("LOG", 2.0, since=mark,
                          pred=lambda f, a=addr: f"{a} ok again" in f.fields["text"])
        assert back is not None, f"LIS3DH {addr} not found again"
    assert host.status()["i2c_recoveries"] == 1
    host.ok("CLEAR_FAULT")
    assert not _sensor_faulted(host)
    assert host.set_state([1, 0]).fields["result"] == RESULTS["ok"]
    assert emu.truth()["resets"] == resets  # no power cycle, no MCU reset


def test_a_brownout_while_held_boots_and_recovers_after_release(
        emu: Emulator, host: FrameHost) -> None:
    emu.inject("i2c_stuck")
    emu.inject("brownout")
    emu.wait_device(0.5)
    assert host.hello().name == "INFO"
    emu.wait_device(0.2)
    assert _sensor_faulted(host) and host.status()["i2c_recoveries"] == 0
    emu.inject("clear")
    emu.wait_device(0.5)
    assert host.status()["i2c_recoveries"] == 1  # counted since the brownout's reset


def test_manduca_status_shows_the_recoveries(emu: Emulator, capsys: pytest.CaptureFixture[str]
                                             ) -> None:
    emu.inject("i2c_stuck", clocks=4)
    emu.wait_device(0.2)
    code, out, _ = run(capsys, "status", "--port", emu.serial_url)
    assert code == 0
    assert [ln.split() for ln in out.splitlines() if "i2c_recoveries" in ln] == [
        ["i2c_recoveries", "1"]]


@pytest.mark.parametrize("params, match", [
    ({"clocks": 0}, "1..9"), ({"clocks": 10}, "1..9"), ({"clocks": 2.5}, "whole number"),
    ({"clocks": "3"}, "not a number"), ({"mech": 1}, "takes no parameter"),
])
def test_bad_i2c_stuck_parameters_are_refused(emu: Emulator, params: dict, match: str) -> None:
    with pytest.raises(Exception, match=match):
        emu.inject("i2c_stuck", **params)
    assert emu.truth()["faults"] == []
