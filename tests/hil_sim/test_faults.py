"""Every fault injection, and what the real firmware does about it.

For each: the motors stop (truth duty 0), the fault is reported (FAULT event and/or
STATUS.faults, or a failed TRANSITION_DONE result), and nothing hangs (every wait is
bounded in device time). Runs at 20x real time over the pty.
"""

from __future__ import annotations

import os

import pytest
import serial

from hil_sim import Emulator, ObserverClient

from .framehost import ERRORS, MODES, RESULTS, FrameHost, fault_bit


def _motors_stopped(emu: Emulator, device_s: float = 0.3) -> bool:
    emu.wait_device(device_s)
    return emu.truth()["duty"] == [0.0, 0.0]


def _moving(emu: Emulator, device_s: float = 0.5) -> bool:
    """A motor is driven (truth duty not 0) within `device_s` of device time, checked every
    5 ms: the premise of "the fault stopped the motors"."""
    for _ in range(int(device_s / 0.005)):
        if any(emu.truth()["duty"]):
            return True
        emu.wait_device(0.005)
    return False


def _start_gait(emu: Emulator, host: FrameHost) -> None:
    """An endless hop gait (00 <-> 11), once a motor is seen driven."""
    host.ok("RUN_GAIT", {"states": [0, 3], "cycles": 0, "dwell_ms": 0})
    assert _moving(emu), "the gait never drove a motor"


def _never_moved(emu: Emulator, encoder: list[int], device_s: float = 0.3) -> bool:
    """No motor was driven for `device_s` and the encoders did not move since `encoder`."""
    if _moving(emu, device_s):
        return False
    return emu.truth()["encoder"] == encoder


def _fault_event(host: FrameHost, bit: str, device_s: float, since: int = 0):
    return host.event("FAULT", device_s, since=since,
                      pred=lambda f: f.fields["faults"] & fault_bit(bit))


def test_accel_nack_is_a_sensor_fault(emu: Emulator, host: FrameHost) -> None:
    mark = len(host.frames)
    _start_gait(emu, host)
    emu.inject("accel_nack", mech=1)
    assert "accel_nack:1" in emu.truth()["faults"]
    ev = _fault_event(host, "sensor", 1.0, since=mark)
    assert ev is not None and ev.fields["mech"] == 1
    assert host.status()["faults"] & fault_bit("sensor")
    nack = host.request("SET_STATE", {"behaviour": [1, 0]})
    assert nack.name == "NACK" and nack.fields["code"] == ERRORS["fault_active"]
    assert _motors_stopped(emu)
    emu.inject("clear")
    mark = len(host.frames)
    back = host.event("LOG", 2.0, since=mark, pred=lambda f: "ok again" in f.fields["text"])
    assert back is not None  # the driver re-probes the chip and finds it again
    host.ok("CLEAR_FAULT")
    assert not host.status()["faults"] & fault_bit("sensor")


def test_accel_stuck_ends_the_transition_without_success(emu: Emulator, host: FrameHost
                                                         ) -> None:
    """Stuck during a transition: no new data for 50 ms ends it as a sensor fault. The
    transition is started first: stuck before it (50 ms of device time is 2.5 ms of wall
    time at 20x), the fault can come before SET_STATE does (the next test)."""
    mark = len(host.frames)
    host.ok("SET_STATE", {"behaviour": [1, 0]})
    emu.inject("accel_stuck", mech=1)
    done = host.event("TRANSITION_DONE", 5.0, since=mark)
    assert done is not None, "the transition never ended"
    assert done.fields["result"] == RESULTS["sensor_fault"]
    assert _motors_stopped(emu)


def test_accel_stuck_before_a_transition_refuses_it(emu: Emulator, host: FrameHost) -> None:
    mark = len(host.frames)
    encoder = emu.truth()["encoder"]
    emu.inject("accel_stuck", mech=1)
    ev = _fault_event(host, "sensor", 1.0, since=mark)
    assert ev is not None and ev.fields["mech"] == 1
    nack = host.request("SET_STATE", {"behaviour": [1, 0]})
    assert nack.name == "NACK" and nack.fields["code"] == ERRORS["fault_active"]
    assert nack.fields["detail"] & fault_bit("sensor")
    assert _never_moved(emu, encoder)  # the refused transition never drove a motor


def test_accel_bias_makes_samples_implausible(emu: Emulator, host: FrameHost) -> None:
    mark = len(host.frames)
    _start_gait(emu, host)
    emu.inject("accel_bias", mech=2, g=1.5)
    assert _fault_event(host, "sensor", 2.0, since=mark) is not None
    assert _motors_stopped(emu)


@pytest.mark.parametrize("g", [1.0, 0.5])
def test_accel_noise_is_caught(emu: Emulator, host: FrameHost, g: float) -> None:
    """Noise of 1 g rms leaves ~18 % of samples plausible, 0.5 g ~43 %: runs of 25
    implausible samples in a row are rare (at 0.5 g, next to none in 2 s), the leaky
    count (estimator.h) climbs and faults within a few hundred samples, wherever in the
    noise the injection falls."""
    mark = len(host.frames)
    _start_gait(emu, host)
    emu.inject("accel_noise", mech=2, g=g)
    assert _fault_event(host, "sensor", 2.0, since=mark) is not None
    assert _motors_stopped(emu)


def test_encoder_loss_is_a_stall(real_lib: str) -> None:
    # directional friction ends each stroke by encoder travel, so lost counts matter there
    with Emulator(preset="df-symmetric", speed=20) as emu:
        host = FrameHost(emu)
        host.ready(timeout_ms=1500)
        _encoder_loss(emu, host)
        host.close()


def _encoder_loss(emu: Emulator, host: FrameHost) -> None:
    emu.inject("encoder_loss", mech=1, fraction=1.0)
    done = host.set_state([1, 0], device_s=5.0)
    assert done.fields["result"] in (RESULTS["stall"], RESULTS["timeout"])
    assert _motors_stopped(emu)
    assert host.status()["faults"] & (fault_bit("stall") | fault_bit("transition_timeout"))


def test_motor_stall(emu: Emulator, host: FrameHost) -> None:
    emu.inject("motor_stall", mech=2)
    done = host.set_state([0, 1], device_s=5.0)
    assert done.fields["result"] == RESULTS["stall"]
    assert host.status()["faults"] & fault_bit("stall")
    assert _motors_stopped(emu)


def test_i2c_bus_stuck_mid_gait_is_a_sensor_fault_of_both(emu: Emulator, host: FrameHost
                                                         ) -> None:
    # both LIS3DH share the bus: SDA held low times every transfer out in the port; the
    # driver counts them, both sensors fault, the gait ends and the motors stop, and the
    # core keeps answering (no transfer blocks the tick)
    _start_gait(emu, host)
    mark = len(host.frames)
    before = emu.truth()["i2c_transfers"]
    emu.inject("i2c_stuck")
    assert "i2c_stuck" in emu.truth()["faults"]
    done = host.event("GAIT_DONE", 1.0, since=mark)
    assert done is not None and done.fields["result"] == RESULTS["sensor_fault"]
    for mech in (1, 2):
        ev = host.event("FAULT", 1.0, since=mark, pred=lambda f, m=mech: (
            f.fields["faults"] & fault_bit("sensor") and f.fields["mech"] == m))
        assert ev is not None, f"no sensor FAULT for mech {mech}"
    log = host.event("LOG", 1.0, since=mark, pred=lambda f: "I2C timeout" in f.fields["text"])
    assert log is not None
    assert _motors_stopped(emu)
    assert host.request("PING", {"token": 7}).name == "PONG"
    nack = host.request("SET_STATE", {"behaviour": [1, 0]})
    assert nack.name == "NACK" and nack.fields["code"] == ERRORS["fault_active"]
    assert emu.truth()["i2c_transfers"] > before  # the driver goes on probing, bounded
    host.request("CLEAR_FAULT")  # the bus is still stuck: the fault comes back
    emu.wait_device(0.3)
    assert host.status()["faults"] & fault_bit("sensor")
    emu.inject("clear")
    assert "i2c_stuck" not in emu.truth()["faults"]
    mark = len(host.frames)
    for addr in ("0x18", "0x19"):
        back = host.event("LOG", 2.0, since=mark,
                          pred=lambda f, a=addr: f"{a} ok again" in f.fields["text"])
        assert back is not None, f"LIS3DH {addr} not found again"
    host.ok("CLEAR_FAULT")
    assert not host.status()["faults"] & fault_bit("sensor")
    assert host.set_state([1, 0]).fields["result"] == RESULTS["ok"]


def test_i2c_bus_stuck_survives_a_brownout(emu: Emulator, host: FrameHost) -> None:
    emu.inject("i2c_stuck")
    emu.inject("brownout")
    emu.wait_device(0.5)  # the MCU boots again; the bus is still held
    assert host.hello().name == "INFO"
    emu.wait_device(0.2)
    assert host.status()["faults"] & fault_bit("sensor")
    assert "i2c_stuck" in emu.truth()["faults"]


def test_surface_change_mid_run(emu: Emulator, host: FrameHost) -> None:
    assert host.set_state([1, 1]).fields["result"] == RESULTS["ok"]
    emu.inject("surface", name="carpet")
    assert emu.truth()["surface"] == "carpet"
    assert host.set_state([0, 0]).fields["result"] == RESULTS["ok"]
    with pytest.raises(Exception, match="unknown surface"):
        emu.inject("surface", name="ice")


def test_brownout_resets_the_firmware(emu: Emulator, host: FrameHost) -> None:
    before = emu.truth()["resets"]
    mark = len(host.frames)
    host.ok("SET_STATE", {"behaviour": [1, 1]})
    assert _moving(emu), "the transition never drove a motor"
    emu.inject("brownout")
    assert "brownout" in emu.truth()["faults"]  # held in reset
    boot = host.event("LOG", 1.0, since=mark, pred=lambda f: "reset" in f.fields["text"])
    assert boot is not None
    t = emu.truth()
    assert t["resets"] == before + 1 and "brownout" not in t["faults"]
    info = host.hello()
    assert info.fields["device_us"] < 1_000_000  # the device clock restarted
    st = host.status()
    assert st["faults"] & fault_bit("brownout") and st["calibrated"] == 0
    assert _motors_stopped(emu)


def test_link_drop_starves_the_watchdog_and_clear_restores(emu: Emulator) -> None:
    host = FrameHost(emu)
    host.ready(watchdog_ms=300)
    mark = len(host.frames)
    _start_gait(emu, host)
    emu.inject("link_drop", p=1.0, direction="h2d")
    assert host.request("PING", {"token": 1}, device_s=0.2) is None  # nothing gets through
    ev = _fault_event(host, "link_watchdog", 1.0, since=mark)
    assert ev is not None
    assert _motors_stopped(emu)
    emu.inject("clear")
    assert host.request("PING", {"token": 2}).name == "PONG"
    host.close()


def test_link_corruption_is_counted_by_the_firmware(emu: Emulator, host: FrameHost) -> None:
    before = host.status()
    emu.inject("link_corrupt", p=1.0, direction="h2d")
    for i in range(5):
        assert host.request("PING", {"token": i}, device_s=0.1) is None
    emu.inject("clear")
    host.port.write(b"\x00")  # resynchronise the firmware's decoder (the delimiters were hit)
    after = host.status()
    damaged = sum(after[k] - before[k] for k in ("rx_crc_errors", "rx_cobs_errors",
                                                 "rx_oversize", "rx_unknown", "rx_bad_length"))
    assert damaged >= 1 and emu.truth()["link"]["h2d_corrupted"] > 0


def test_link_delay_slows_the_round_trip(emu: Emulator, host: FrameHost) -> None:
    t0 = emu.device_time()
    host.ok("PING", {"token": 1})
    fast = emu.device_time() - t0
    emu.inject("link_delay", ms=150)
    t0 = emu.device_time()
    host.ok("PING", {"token": 2}, device_s=2.0)
    assert emu.device_time() - t0 >= 0.3 > fast


def test_disconnect_mid_gait_stops_the_motors_and_the_port_comes_back(emu: Emulator) -> None:
    host = FrameHost(emu, url=emu.symlink)
    host.ready(watchdog_ms=300)
    _start_gait(emu, host)
    with ObserverClient(emu.observer) as obs:
        obs.inject("disconnect", s=1.0)
        assert not os.path.lexists(emu.symlink) and "disconnect" in obs.truth()["faults"]
        with pytest.raises(serial.SerialException):
            for _ in range(20):
                host.port.write(b"\x00")
                host.port.read(1)
        host.close()
        obs.wait_device(0.6)
        assert obs.truth()["duty"] == [0.0, 0.0]  # the link watchdog stopped the motors
        obs.wait_device(0.6)
    again = FrameHost(emu, url=emu.symlink)
    assert again.hello().name == "INFO"
    st = again.status()
    assert st["mode"] != MODES["gait"] and st["target"] == 0xFF  # the gait was ended
    again.close()


def test_bad_injections_are_refused(emu: Emulator) -> None:
    for kind, params, match in [("accel_bias", {"mech": 1}, "needs the parameter 'g'"),
                                ("encoder_loss", {"mech": 1, "fraction": 2}, "0..1"),
                                ("motor_stall", {"mech": 0}, "mech = 1"),
                                ("link_drop", {"p": 1.5}, "probability"),
                                ("link_delay", {"ms": 10, "direction": "up"}, "direction"),
                                ("brownout", {"mech": 1}, "takes no parameter"),
                                ("i2c_stuck", {"mech": 1}, "takes no parameter"),
                                ("supply", {"volts": 99}, "out of range"),
                                ("quantum", {}, "unknown fault")]:
        with pytest.raises(Exception, match=match):
            emu.inject(kind, **params)
    assert emu.truth()["faults"] == []  # nothing half-done
