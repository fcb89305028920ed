"""Reliability against the emulator: a lossy link, a killed host, a vanished port."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import protocol
from host.device import Device, NackError
from host.link import Link

pytestmark = pytest.mark.e2e
ROOT = Path(__file__).resolve().parents[2]
STATES = ["10", "11", "01", "00"]


@pytest.mark.parametrize("emulator", [{"speed": 100.0}], indirect=True)
def test_lossy_link_every_request_completes_and_motion_runs_once(emulator) -> None:
    """1% byte drop + 1% corruption both ways: 1,000 PING/SET_STATE requests all complete,
    and STATUS.motion_commands counts each SET_STATE exactly once."""
    with Device.open(emulator.serial_url) as dev:
        dev.config.set("watchdog_ms", 5000)  # the link watchdog is tested elsewhere
        dev.calibrate()
        before = dev.status().counters
        emulator.inject("link_drop", p=0.01)
        emulator.inject("link_corrupt", p=0.01)
        accepted = requests = 0
        for i in range(1000):
            if i % 20 == 0:
                try:
                    dev.set_state(STATES[(i // 20) % 4])
                    accepted += 1
                except NackError as e:  # refused = not executed; must not be counted
                    assert e.name in ("busy", "fault_active"), e
                    if e.name == "fault_active":
                        dev.clear_fault()
            else:
                dev.ping()
            requests += 1
        after = dev.status().counters
        c = dev.link.counters
    assert requests == 1000 and c["failed_requests"] == 0
    assert accepted >= 45
    assert after["motion_commands"] - before["motion_commands"] == accepted
    assert c["retries"] > 0 and after["rx_duplicates"] > before["rx_duplicates"]
    assert c["crc_errors"] + c["cobs_errors"] > 0  # the damage did reach the host


_GAIT_SCRIPT = """
import sys
from host.device import Device, Transition
with Device.open(sys.argv[1]) as dev:
    dev.calibrate()
    print("calibrated", flush=True)
    while True:  # the hop gait, endless; started again if a transition ends it
        for ev in dev.run_gait(["00", "11"], cycles=0):
            if isinstance(ev, Transition):
                print("step", ev.to_state, ev.result, flush=True)
        dev.clear_fault()
"""


def _start_api_gait(emulator) -> subprocess.Popen[str]:
    """A host process running an endless hop gait through the device API."""
    proc = subprocess.Popen([sys.executable, "-c", _GAIT_SCRIPT, emulator.serial_url],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    steps = 0
    deadline = time.monotonic() + 60
    while steps < 3 and time.monotonic() < deadline:
        line = proc.stdout.readline()  # type: ignore[union-attr]
        if not line:
            break
        steps += line.startswith("step")
    assert steps >= 3, proc.stderr.read() if proc.stderr else ""  # type: ignore[union-attr]
    return proc


def _start_cli_gait(emulator) -> subprocess.Popen[str]:
    """`manduca gait 00,11 --cycles 1000` (the gait command), after a calibration."""
    with Device.open(emulator.serial_url) as dev:
        dev.calibrate()
    return subprocess.Popen([sys.executable, "-m", "host.cli.main", "gait", "00,11", "--cycles",
                             "1000", "--port", emulator.serial_url], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT)


@pytest.mark.parametrize("start", [_start_api_gait, _start_cli_gait], ids=["api", "manduca-gait"])
def test_killing_the_host_mid_gait_stops_the_motors(emulator, start) -> None:
    """SIGKILL the host process during a gait: within the link watchdog (device time,
    ground truth) the firmware stops both motors, and says the link watchdog did it."""
    watchdog_s = 0.5  # the firmware default
    proc = start(emulator)
    try:
        assert _motors_driven(emulator, wall_s=20.0), "the gait never drove a motor"
        assert proc.poll() is None, proc.communicate()
        os.kill(proc.pid, signal.SIGKILL)
        t_kill = emulator.device_time()
    finally:
        proc.kill()
        proc.wait()
    emulator.wait_device(max(0.0, t_kill + watchdog_s + 0.02 - emulator.device_time()))
    for _ in range(20):  # stopped, and stays stopped although the gait had no end yet
        assert all(d == 0 for d in emulator.truth()["duty"]), emulator.truth()["duty"]
        emulator.wait_device(0.05)
    # the firmware's link watchdog did it: the first frame after it says "link back"
    with Link(emulator.serial_url).open() as link:
        sub = link.subscribe(["LOG"])
        link.request("HELLO", {"host_version": protocol.PROTO_VERSION,
                               "host_schema_hash": protocol.SCHEMA_HASH})
        texts = []
        while (ev := sub.get(timeout=0.5)) is not None:
            texts.append(ev.fields["text"])
    assert "link back" in texts, texts
    with Device.open(emulator.serial_url) as dev:
        st = dev.status()
    assert st.mode != "gait", st


def _motors_driven(emulator, wall_s: float) -> bool:
    """True once ground truth shows a motor duty (polled every 10 ms of device time)."""
    deadline = time.monotonic() + wall_s
    while time.monotonic() < deadline:
        if any(abs(d) > 0 for d in emulator.truth()["duty"]):
            return True
        emulator.wait_device(0.01)
    return False
