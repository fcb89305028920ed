"""`manduca sim`: the two printed lines, Ctrl-C, presets, the sweep, and bad input."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from hil_sim import ObserverClient, discover

from .conftest import ROOT

SERIAL_LINE = re.compile(r"^manduca-sim: serial (/dev/pts/\d+) \(link (\S+)\)$")
OBSERVER_LINE = re.compile(r"^manduca-sim: observer 127\.0\.0\.1:(\d+)$")


def _manduca(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "host.cli.main", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout, env=os.environ.copy())


def _start(*args: str) -> tuple[subprocess.Popen[str], str, str, int]:
    # -X faulthandler: _stop() can make a process that does not stop dump every thread
    proc = subprocess.Popen([sys.executable, "-X", "faulthandler", "-m", "host.cli.main", "sim",
                             *args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=os.environ.copy())
    assert proc.stdout is not None
    first, second = proc.stdout.readline().rstrip("\n"), proc.stdout.readline().rstrip("\n")
    m1, m2 = SERIAL_LINE.match(first), OBSERVER_LINE.match(second)
    if not (m1 and m2):
        proc.kill()
        raise AssertionError(f"unexpected output: {first!r} {second!r} {proc.stderr.read()!r}")
    return proc, m1.group(1), m1.group(2), int(m2.group(1))


def _stop(proc: subprocess.Popen[str], sig: int = signal.SIGINT) -> tuple[str, str]:
    """Send ``sig`` and collect the output. A process still running 60 s later (a hang,
    not slowness: it stops in well under a second) is made to dump its threads' stacks
    (SIGABRT under -X faulthandler) into the failure message."""
    proc.send_signal(sig)
    try:
        return proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGABRT)
        out, err = proc.communicate(timeout=30)
        raise AssertionError(f"`manduca sim` did not stop on signal {sig}:\n{err}") from None


def _hello(url: str) -> dict:
    from .framehost import FrameHost

    class _Clock:  # FrameHost reads device time from an Emulator; here the observer has it
        def __init__(self, obs: ObserverClient) -> None:
            self.obs = obs

        def device_time(self) -> float:
            return self.obs.device_time()

        def truth(self) -> dict:
            return self.obs.truth()

    obs = ObserverClient(discover()[0].observer)
    host = FrameHost(_Clock(obs), url=url)  # type: ignore[arg-type]
    try:
        return host.hello().fields
    finally:
        host.close()
        obs.close()


def test_run_prints_two_lines_serves_and_stops_on_ctrl_c(real_lib: str, sim_dir: Path) -> None:
    proc, pts, link, obs_port = _start("--preset", "i-shape", "--speed", "5", "--seed", "7")
    try:
        assert link == str(sim_dir / "ttySIM0") and os.path.realpath(link) == pts
        [inst] = discover()
        assert inst.pid == proc.pid and inst.observer == ("127.0.0.1", obs_port)
        assert inst.preset == "i-shape" and inst.seed == 7 and inst.speed == 5.0
        assert _hello(link)["board"] == "hil-sim"
        with ObserverClient(("127.0.0.1", obs_port)) as obs:
            assert obs.info()["preset"] == "i-shape"
            assert obs.inject("motor_stall", mech=2) == ["motor_stall:2"]
            assert obs.truth()["faults"] == ["motor_stall:2"]
            t0 = obs.device_time()
            assert obs.wait_device(0.2) >= t0 + 0.2 - 1e-6  # device clock is whole us
    finally:
        out, err = _stop(proc)
    assert proc.returncode == 0, err
    assert "Traceback" not in err and "stopped" in err
    assert not os.path.lexists(link) and discover() == []


def test_sigterm_also_shuts_down_cleanly(real_lib: str) -> None:
    proc, _, link, _ = _start("--speed", "2")
    _stop(proc, signal.SIGTERM)
    assert proc.returncode == 0 and not os.path.lexists(link)


def test_two_emulators_get_two_symlinks_and_tcp(real_lib: str, sim_dir: Path) -> None:
    a, _, link_a, _ = _start("--speed", "1")
    b, _, link_b, _ = _start("--speed", "1", "--tcp", "0")
    try:
        assert {link_a, link_b} == {str(sim_dir / "ttySIM0"), str(sim_dir / "ttySIM1")}
        assert len(discover()) == 2
        tcp = next(i for i in discover() if i.pid == b.pid).tcp_port
        assert tcp and tcp > 0
    finally:
        for p in (a, b):
            _stop(p)
    assert a.returncode == b.returncode == 0


def test_duration_ends_by_itself(real_lib: str) -> None:
    r = _manduca("sim", "--speed", "0", "--duration", "2")
    assert r.returncode == 0, r.stderr
    assert SERIAL_LINE.match(r.stdout.splitlines()[0])


def test_presets_lists_every_robot_and_surface() -> None:
    r = _manduca("sim", "presets")
    assert r.returncode == 0
    for name in ("i-shape", "midline-s", "simple-s", "df-symmetric", "df-nonsymmetric",
                 "table", "carpet"):
        assert re.search(rf"^  {re.escape(name)}\s", r.stdout, re.M), name
    rows = json.loads(_manduca("sim", "presets", "--json").stdout)
    d = {r["name"]: r.get("d_mm") for r in rows if r["kind"] == "robot"}
    assert d == {"i-shape": 56.0, "midline-s": 30.0, "simple-s": 4.0, "df-symmetric": 56.0,
                 "df-nonsymmetric": 56.0}


def test_sweep_is_the_design_tool(real_lib: str, tmp_path: Path) -> None:
    png = tmp_path / "hop.png"
    r = _manduca("sim", "sweep", "d=4,30,56", "--gait", "00,11", "--cycles", "3", "--json",
                 "--plot", str(png))
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)
    assert [row["d_mm"] for row in rows] == [4.0, 30.0, 56.0]
    assert all(row["result"] == "ok" and row["cycles_done"] == 3 for row in rows)
    rot = {row["d_mm"]: row["rotation_deg_per_cycle"] for row in rows}
    # the paper's findings: simple-S and I-shape turn opposite ways, midline-S turns least
    assert rot[4.0] * rot[56.0] < 0
    assert abs(rot[30.0]) < min(abs(rot[4.0]), abs(rot[56.0]))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = _manduca("sim", "sweep", "d=4:12:4", "--cycles", "1")
    assert table.returncode == 0
    assert [ln.split()[0] for ln in table.stdout.splitlines()[2:5]] == ["4.0", "8.0", "12.0"]


@pytest.mark.parametrize("args, words", [
    (["sim", "--preset", "o-shape"], "unknown robot preset"),
    (["sim", "--surface", "ice"], "unknown surface preset"),
    (["sim", "--preset", "carpet"], "not a robot"),
    (["sim", "--voltage", "100"], "out of range"),
    (["sim", "--voltage", "nan"], "not a number"),
    (["sim", "--speed", "-2"], "--speed"),
    (["sim", "--speed", "fast"], "invalid float"),
    (["sim", "--tcp", "99999"], "not a TCP port"),
    (["sim", "--duration", "0"], "--duration"),
    (["sim", "sweep", "d=4:56"], "not numbers"),
    (["sim", "sweep", "d=56:4:4"], "backwards"),
    (["sim", "sweep", "d=4:56:0"], "backwards"),
    (["sim", "sweep", "x=1:2:1"], "cannot sweep"),
    (["sim", "sweep", "d"], "not NAME=RANGE"),
    (["sim", "sweep", "d=70"], "60 mm wide body"),
    (["sim", "sweep", "d=4", "--gait", "00"], "one state"),
    (["sim", "sweep", "d=4", "--gait", "00,12"], "not a state"),
    (["sim", "sweep", "d=4", "--cycles", "0"], "out of range"),
    (["sim", "sweep", "d=4", "--plot", "out.pdf"], "PNG"),
    (["sim", "frobnicate"], "invalid choice"),
])
def test_bad_input_is_one_line_and_a_hint(args: list[str], words: str,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    from host.cli.main import main

    try:
        code = main(args)
    except SystemExit as e:  # argparse's own errors
        code = e.code
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 2 and lines[0].startswith("error: ") and lines[1].startswith("hint: ")
    assert words in lines[0], lines
    assert "Traceback" not in err


def test_bad_input_from_the_shell_exits_2() -> None:
    r = _manduca("sim", "--preset", "o-shape")
    assert r.returncode == 2 and r.stderr.startswith("error: unknown robot preset")


def test_help_has_examples() -> None:
    for args in (["sim", "--help"], ["sim", "sweep", "--help"]):
        r = _manduca(*args)
        assert r.returncode == 0 and "examples:" in r.stdout
