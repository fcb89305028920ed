"""The runner's plumbing against the loopback library (every host byte echoed).

pty and TCP round trips, the symlink, discovery files, link faults byte for byte,
disconnect/reconnect, the observer protocol, pacing without catch-up bursts, and the
one-emulator-per-process rule.
"""

from __future__ import annotations

import json
import os
import socket
import time

import pytest
import serial

from hil_sim import Emulator, ObserverClient, discover
from hil_sim.pacing import Pacer
from host.errors import ManducaError, UsageError


@pytest.fixture
def loop(loopback_lib: str):
    with Emulator(speed=0, library=loopback_lib) as emu:
        yield emu


def _echo(port: serial.Serial, data: bytes, timeout: float = 2.0) -> bytes:
    port.write(data)
    got = b""
    deadline = time.monotonic() + timeout
    while len(got) < len(data) and time.monotonic() < deadline:
        got += port.read(len(data) - len(got))
    return got


def test_pty_round_trip_symlink_and_discovery(loop: Emulator, sim_dir) -> None:
    assert loop.serial_url.startswith("/dev/pts/")
    assert loop.symlink == str(sim_dir / "ttySIM0")
    assert os.path.realpath(loop.symlink) == loop.serial_url
    for url in (loop.serial_url, loop.symlink):
        with serial.serial_for_url(url, timeout=0.5) as port:
            assert _echo(port, b"\x00\x01manduca\xff") == b"\x00\x01manduca\xff"
    [inst] = discover()
    assert inst.pid == os.getpid() and inst["serial"] == loop.serial_url
    assert tuple(inst.observer) == loop.observer and inst.preset == "midline-s"
    with open(sim_dir / f"{os.getpid()}.json") as f:
        assert json.load(f)["symlink"] == loop.symlink


def test_close_removes_symlink_and_discovery(loopback_lib: str, sim_dir) -> None:
    emu = Emulator(speed=0, library=loopback_lib)
    link = emu.symlink
    emu.close()
    emu.close()  # idempotent
    assert not os.path.lexists(link) and discover() == []
    with pytest.raises(ManducaError, match="closed"):
        emu.truth()


def test_tcp_link_is_localhost_only(loopback_lib: str) -> None:
    with Emulator(speed=0, link="tcp", tcp_port=0, library=loopback_lib) as emu:
        assert emu.serial_url.startswith("socket://127.0.0.1:") and emu.symlink is None
        with serial.serial_for_url(emu.serial_url, timeout=0.5) as port:
            assert _echo(port, b"over tcp") == b"over tcp"
        # both servers are bound to the loopback address only, never 0.0.0.0
        assert emu._bottom.tcp is not None and emu._bottom.observer is not None
        assert emu._bottom.tcp._server.getsockname()[0] == "127.0.0.1"  # type: ignore[union-attr]
        assert emu.observer[0] == "127.0.0.1"


def test_pty_and_tcp_together(loopback_lib: str) -> None:
    with Emulator(speed=0, tcp_port=0, library=loopback_lib) as emu:
        assert emu.tcp_url and emu.serial_url.startswith("/dev/pts/")
        with serial.serial_for_url(emu.tcp_url, timeout=0.5) as port:
            assert _echo(port, b"both") == b"both"


def test_one_emulator_per_process(loop: Emulator, loopback_lib: str) -> None:
    with pytest.raises(ManducaError, match="already running in this process"):
        Emulator(speed=0, library=loopback_lib)
    assert loop.truth()["t_s"] >= 0  # the first one is untouched


def test_bad_arguments(loopback_lib: str) -> None:
    for kwargs, match in [({"preset": "x-shape"}, "unknown robot preset"),
                          ({"surface": "ice"}, "unknown surface preset"),
                          ({"preset": "table"}, "surface preset, not a robot"),
                          ({"link": "usb"}, "unknown link"), ({"speed": -1}, "negative"),
                          ({"voltage": 99}, "out of range"), ({"tcp_port": 70000}, "port")]:
        with pytest.raises(UsageError, match=match):
            Emulator(library=loopback_lib, **kwargs)


def test_link_drop_and_corrupt_are_seeded(loop: Emulator) -> None:
    data = bytes(range(256)) * 4
    with serial.serial_for_url(loop.serial_url, timeout=0.3) as port:
        loop.inject("link_drop", p=1.0, direction="h2d")
        assert _echo(port, b"lost", timeout=0.5) == b""
        loop.inject("link_drop", p=0.25)
        got = _echo(port, data, timeout=1.0)
        assert 0.3 * len(data) < len(got) < 0.8 * len(data)  # dropped both ways: ~44 % lost
        loop.inject("clear")
        loop.inject("link_corrupt", p=1.0, direction="d2h")
        got = _echo(port, data)
        assert len(got) == len(data)
        assert all(bin(a ^ b).count("1") == 1 for a, b in zip(got, data, strict=True))
        loop.inject("clear")
        assert _echo(port, b"clean") == b"clean"
        link = loop.truth()["link"]
        assert link["h2d_dropped"] > 4 and link["d2h_corrupted"] == len(data)


def test_link_delay_is_device_time(loopback_lib: str) -> None:
    with Emulator(speed=5, library=loopback_lib) as emu, \
            serial.serial_for_url(emu.serial_url, timeout=0.05) as port:
        emu.inject("link_delay", ms=200, direction="h2d")
        t0 = emu.device_time()
        port.write(b"late")
        got = b""
        while len(got) < 4:
            got += port.read(4)
        assert got == b"late"
        assert emu.device_time() - t0 >= 0.2
        assert "link_delay:h2d" in emu.truth()["faults"]


def test_disconnect_and_reconnect(loopback_lib: str) -> None:
    with Emulator(speed=5, library=loopback_lib) as emu:
        old = emu.serial_url
        port = serial.serial_for_url(old, timeout=0.2)
        # the runner held: device time stands still while the unplugged port is checked,
        # so the 0.5 device s (0.1 s of wall time at 5x) cannot end before the checks do
        with emu._runner.lock:
            t0 = emu.device_time()
            emu.inject("disconnect", s=0.5)
            assert not os.path.lexists(emu.symlink)
            assert "disconnect" in emu.truth()["faults"]
            assert discover()[0].connected is False
            with pytest.raises(serial.SerialException):
                for _ in range(10):
                    port.write(b"x")
                    port.read(1)
            port.close()
            assert emu.device_time() == t0
        emu.wait_device(0.6)
        assert os.path.realpath(emu.symlink) == emu.serial_url  # a new pty (number may repeat)
        assert discover()[0].serial == emu.serial_url and discover()[0].connected
        with serial.serial_for_url(emu.symlink, timeout=0.5) as port2:
            assert _echo(port2, b"back") == b"back"
        with pytest.raises(ManducaError, match="takes s"):
            emu.inject("disconnect")


def test_observer_protocol(loop: Emulator) -> None:
    with ObserverClient(f"{loop.observer[0]}:{loop.observer[1]}") as obs:
        info = obs.info()
        assert info["pid"] == os.getpid() and info["serial"] == loop.serial_url
        t = obs.truth()
        for key in ("t_s", "x_mm", "y_mm", "theta_deg", "rear", "front", "psi_deg", "pull_mm",
                    "duty", "faults"):
            assert key in t
        assert set(t["rear"]) == {"x_mm", "y_mm"}
        t0 = obs.device_time()
        t1 = obs.wait_device(0.25)
        assert t1 - t0 >= 0.25 and obs.device_time() >= t1
        samples = list(obs.stream(200, count=20))
        dts = [b["t_s"] - a["t_s"] for a, b in zip(samples[1:], samples[2:], strict=False)]
        assert dts == pytest.approx([0.005] * 18, abs=1e-9)  # 200 Hz of device time
        assert obs.inject("accel_noise", mech=2, g=0.05) == ["accel_noise:2"]
        with pytest.raises(ManducaError, match="mech = 1"):
            obs.inject("accel_nack", mech=3)
        with pytest.raises(ManducaError, match="unknown fault"):
            obs.inject("gremlins")
        with pytest.raises(ManducaError, match="unknown op"):
            obs.request("dance")
        obs.inject("clear")
        assert obs.truth()["faults"] == []
        obs.set_speed(3.0)
        assert obs.info()["speed"] == 3.0 == loop.speed
        with pytest.raises(ManducaError, match="speed must be"):
            obs.set_speed(-1)
    # a raw client: bad JSON gets an error line, the connection stays usable
    with socket.create_connection(loop.observer, timeout=2) as s:
        f = s.makefile("rwb")
        f.write(b"not json\n{\"op\": \"time\", \"id\": 7}\n")
        f.flush()
        bad, good = json.loads(f.readline()), json.loads(f.readline())
        assert bad["ok"] is False and "JSON" in bad["error"] and bad["hint"]
        assert good["ok"] and good["id"] == 7 and good["t_s"] > 0


def test_speed_one_tracks_wall_time(loopback_lib: str) -> None:
    with Emulator(speed=1, library=loopback_lib) as emu:
        for _ in range(5):  # a loaded machine may stall the loop; those runs do not count
            stalls = emu._runner.pacer.stalls
            d0, w0 = emu.device_time(), time.monotonic()
            time.sleep(0.5)
            rate = (emu.device_time() - d0) / (time.monotonic() - w0)
            assert rate < 1.05, rate  # never ahead of the wall clock
            if emu._runner.pacer.stalls == stalls:
                assert rate > 0.9, rate
                return
        pytest.fail("the loop stalled in every attempt")


def test_free_running_is_fast(loopback_lib: str) -> None:
    with Emulator(speed=0, library=loopback_lib) as emu:
        d0, w0 = emu.device_time(), time.monotonic()
        time.sleep(0.3)
        assert (emu.device_time() - d0) / (time.monotonic() - w0) > 20


def test_no_catch_up_burst_after_a_stall(loopback_lib: str) -> None:
    with Emulator(speed=2, library=loopback_lib) as emu:
        emu.wait_device(0.1)
        with emu._runner.lock:  # the loop stalls: nothing steps for 0.4 s of wall time
            d_stall = emu.device_time()
            time.sleep(0.4)
            assert emu.device_time() == d_stall  # simulated time only moves when stepped
        w0 = time.monotonic()
        time.sleep(0.2)
        ran = emu.device_time() - d_stall
        assert ran < 2 * (time.monotonic() - w0) + 0.05, ran  # no burst of the lost 0.8 s
        assert emu._runner.pacer.stalls >= 1


def test_pacer_rebases_instead_of_bursting() -> None:
    now = [0.0]
    p = Pacer(10.0, slack_s=0.05, clock=lambda: now[0])
    assert p.sleep_for(0.5) == pytest.approx(0.05)
    now[0] = 1.0  # one wall second lost
    assert p.sleep_for(0.5) == 0.0 and p.stalls == 1
    assert p.sleep_for(0.6) == pytest.approx(0.01)  # paced from the stall on
    assert Pacer(0).sleep_for(1e9) == 0.0
    with pytest.raises(ValueError):
        Pacer(-1)


def test_tcp_disconnect_refuses_then_listens_again(loopback_lib: str) -> None:
    with Emulator(speed=5, link="tcp", tcp_port=0, library=loopback_lib) as emu:
        url = emu.serial_url
        port_no = int(url.rsplit(":", 1)[1])
        emu.inject("disconnect", s=60)
        assert emu._bottom.tcp is not None and not emu._bottom.tcp.connected
        # Nothing listens now. (This sandbox's network stack sometimes reports a connect to
        # a closed port as established, so check that nothing answers rather than ECONNREFUSED.)
        try:
            with socket.create_connection(("127.0.0.1", port_no), timeout=0.5) as s:
                s.settimeout(0.3)
                s.sendall(b"anyone?")
                answer = s.recv(16)  # EOF, a reset or a timeout: nobody echoes
        except OSError:
            answer = b""
        assert answer == b""
        emu.inject("clear")  # ends the disconnect early
        assert emu.serial_url == url  # the same port again
        with serial.serial_for_url(url, timeout=0.5) as port:
            assert _echo(port, b"tcp back") == b"tcp back"


def test_only_bottom_touches_ptys_and_sockets() -> None:
    from pathlib import Path

    import hil_sim

    pkg = Path(hil_sim.__file__).parent
    for path in sorted(pkg.glob("*.py")):
        text = path.read_text()
        uses = [w for w in ("import pty", "import socket", "import termios", "import tty",
                            "openpty", "import select") if w in text]
        if path.name == "bottom.py":
            assert uses
        else:
            assert not uses, (path.name, uses)


def test_stale_symlink_and_discovery_file_are_taken_over(loopback_lib: str, sim_dir) -> None:
    sim_dir.mkdir(parents=True, exist_ok=True)
    (sim_dir / "ttySIM0").symlink_to("/dev/pts/999999")  # left by a crashed emulator
    dead = {"pid": 2**22 + 12345, "serial": "/dev/pts/999999", "serial_url": "/dev/pts/999999",
            "symlink": str(sim_dir / "ttySIM0"), "observer": ["127.0.0.1", 1]}
    (sim_dir / f"{dead['pid']}.json").write_text(json.dumps(dead))
    with Emulator(speed=0, library=loopback_lib) as emu:
        assert emu.symlink == str(sim_dir / "ttySIM0")
        assert os.path.realpath(emu.symlink) == emu.serial_url
        assert [i.pid for i in discover()] == [os.getpid()]
    assert not (sim_dir / f"{dead['pid']}.json").exists()


def test_voltage_and_overrides_reach_the_library(loopback_lib: str) -> None:
    with Emulator(speed=0, voltage=14, overrides={"d_mm": 37.0}, library=loopback_lib) as emu:
        assert emu._core.params.supply_v == 14.0 and emu._core.params.d_mm == 37.0
        assert emu.truth()["chord_mm"] == 37.0  # the loopback library reports d_mm there
    with pytest.raises(UsageError, match="not a field"):
        Emulator(overrides={"dmm": 3}, library=loopback_lib)


def test_pacer_catch_up_is_bounded_in_device_time():
    """After a short stall the loop may run ahead to catch up, but never by more than
    MAX_CATCHUP_DEVICE_S of device time (a fifth of the default link watchdog)."""
    from hil_sim.pacing import MAX_CATCHUP_DEVICE_S, MAX_SLACK_WALL_S

    now = [0.0]
    for speed in (1.0, 20.0, 100.0):
        p = Pacer(speed, clock=lambda: now[0])
        assert p.slack_s * speed <= MAX_CATCHUP_DEVICE_S + 1e-12
        assert p.slack_s <= MAX_SLACK_WALL_S
        now[0] += p.slack_s * 0.5  # a stall inside the slack: caught up, no rebase
        assert p.sleep_for(0.0) == 0.0 and p.stalls == 0
        now[0] += p.slack_s * 2  # past the slack: rebased, no burst
        assert p.sleep_for(0.0) == 0.0 and p.stalls == 1
        assert p.sleep_for(0.5) == pytest.approx(0.5 / speed, rel=1e-9)  # paced from now on
