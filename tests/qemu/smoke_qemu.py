"""QEMU smoke test of the real ARM image (`make qemu-smoke`; not collected by plain pytest).

The image is the STM32F411 port built with -DMANDUCA_QEMU: protocol, dispatch and
safety code are the board's. QEMU models no I2C, so both LIS3DH must be reported
missing and motion refused. Everything goes through the project's own host link
(host.device.Device over host.link).
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

import protocol
from host.device import Device, NackError
from tests.buildlock import make_in_root
from tests.conftest import require_tool
from tests.qemu.qemu_board import QemuBoard

ROOT = Path(__file__).resolve().parents[2]
ELF = Path(os.environ.get("MANDUCA_QEMU_ELF", ROOT / "build/firmware/manduca-qemu.elf"))
BOTH_MECHANISMS = 0b11
SENSOR_BIT = 1 << protocol.SCHEMA.enums["fault_bit"].values["sensor"]


@pytest.fixture(scope="module")
def board() -> Iterator[QemuBoard]:
    require_tool("qemu-system-arm", "the QEMU boot of the ARM image")
    if not ELF.is_file():
        require_tool("arm-none-eabi-gcc", "the QEMU image build")
        make_in_root("-s", str(ELF), check=True)
    with QemuBoard(ELF) as b:
        yield b
        assert b.alive(), f"QEMU exited during the test (firmware fault?): {b.output()[-400:]}"


@pytest.fixture(scope="module")
def dev(board: QemuBoard) -> Iterator[Device]:
    with Device.open(board.pty, timeout=1.0, reconnect=False) as d:
        yield d


def test_hello_info_matches_the_host_schema(dev: Device) -> None:
    assert dev.info.proto_version == protocol.PROTO_VERSION
    assert dev.info.schema_hash == protocol.SCHEMA_HASH
    assert dev.info.board == "qemu-netduinoplus2"
    assert dev.info.mechanisms == 2 and dev.info.behaviours == 2
    assert len(dev.info.serial) == 24


def _built_from() -> str:
    """The commit `make` built the image from (its stamp next to the image)."""
    stamps = sorted(ELF.parent.glob("git-sha-*"))
    assert len(stamps) == 1, f"expected one build stamp next to {ELF}, found {stamps}"
    return stamps[0].name.removeprefix("git-sha-")


def test_info_carries_the_commit_it_was_built_from(dev: Device) -> None:
    expected = os.environ.get("MANDUCA_QEMU_SHA") or _built_from()
    assert len(expected) == 12
    assert dev.info.git_sha == expected


def test_ping_round_trip_and_device_clock_advances(dev: Device) -> None:
    rtts = [dev.ping() for _ in range(5)]
    assert all(0.0 < rtt < 1.0 for rtt in rtts)
    # QEMU's `-icount shift=auto` clock tracks wall time only on average (it runs
    # ahead, then nearly stops to let wall time catch up), so the device clock is
    # only required to move forward, and not absurdly fast.
    t0, w0 = dev.status().device_time_s, time.monotonic()
    time.sleep(0.5)
    t1, w1 = dev.status().device_time_s, time.monotonic()
    assert t1 > t0
    assert (t1 - t0) / (w1 - w0) < 20.0


def test_both_accelerometers_reported_missing(dev: Device) -> None:
    assert "sensor" in dev.status().faults
    with pytest.raises(NackError) as err:
        dev.calibrate(timeout_s=5.0)
    assert err.value.name == "calibration_failed"
    assert err.value.detail == BOTH_MECHANISMS   # one bit per missing LIS3DH


def test_set_state_refused_with_fault_active(dev: Device) -> None:
    before = dev.status().counters["motion_commands"]
    with pytest.raises(NackError) as err:
        dev.set_state("10")
    assert err.value.name == "fault_active"
    assert err.value.detail & SENSOR_BIT
    assert dev.status().counters["motion_commands"] == before


def test_clear_fault_raises_the_sensor_fault_again(dev: Device) -> None:
    with dev.link.subscribe(["FAULT"]) as sub:
        dev.clear_fault()
        ev = sub.get(timeout=2.0)
    assert ev is not None, "no FAULT event after CLEAR_FAULT although both sensors are missing"
    assert ev.fields["raised"] & SENSOR_BIT
    assert "sensor" in dev.status().faults


def test_out_of_range_config_is_nacked_and_nothing_changes(dev: Device) -> None:
    psi_star = protocol.config_param("psi_star")
    before = dev.config.get("psi_star", mech=1)
    reply = dev.link.request("SET_CONFIG", {"param": psi_star.id, "mech": 1,
                                            "value": psi_star.max + 50.0})
    assert reply.name == "NACK"
    assert protocol.error_info(reply.fields["code"])[0] == "out_of_range"
    assert dev.config.get("psi_star", mech=1) == before


def test_save_config_on_rom_flash_fails_with_flash_error(dev: Device) -> None:
    # QEMU's flash is ROM: the port's program + read-back verification must catch it.
    with pytest.raises(NackError) as err:
        dev.config.save()
    assert err.value.name == "flash_error"
    dev.ping()   # the device is still answering after the failed store
