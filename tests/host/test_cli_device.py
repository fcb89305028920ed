"""Every device command of the CLI against the emulator, and the bad inputs."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest

from host.cli.main import main
from tests.clihelp import assert_one_error, run
from tests.host.fakedev import FakeDevice

ROOT = Path(__file__).resolve().parents[2]



def run_subprocess(*argv: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, MANDUCA_PORT="")
    env.pop("MANDUCA_DEBUG", None)
    return subprocess.run([sys.executable, "-m", "host.cli.main", *argv], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT, env=env)



# ---------------------------------------------------------------------- every command


@pytest.mark.e2e
def test_every_device_command(emulator, capsys: pytest.CaptureFixture[str],
                              tmp_path: Path) -> None:
    port = ["--port", emulator.serial_url]
    code, out, _ = run(capsys, "ports")
    assert code == 0 and emulator.serial_url in out and "emulator" in out

    code, out, _ = run(capsys, "info", *port)
    assert code == 0 and "virtual_grip" in out and "schema 0x" in out

    code, out, _ = run(capsys, "ping", "-n", "20", *port)
    assert code == 0 and out.startswith("20 PINGs") and "median" in out and "p99" in out

    code, out, err = run(capsys, "ping", "-n", "1", "--trace", *port)
    assert code == 0 and "-> HELLO" in err and "<- INFO" in err and "<- PONG" in err

    code, out, _ = run(capsys, "status", *port)
    assert code == 0 and "mode" in out and "motion_commands" in out

    code, out, _ = run(capsys, "config", "set", "mech1.psi_star=12.5", "watchdog_ms=900", *port)
    assert code == 0 and "mech1.psi_star = 12.5 deg" in out and "watchdog_ms = 900 ms" in out
    code, out, _ = run(capsys, "config", "get", *port)
    assert code == 0 and "mech2.psi_star" in out and "-45..60" in out and "telemetry_rate" in out
    code, out, _ = run(capsys, "config", "get", "mech1.psi_star", *port)
    assert code == 0 and "12.5" in out
    code, out, _ = run(capsys, "config", "save", *port)
    assert code == 0 and "saved" in out

    code, out, _ = run(capsys, "calibrate", *port)
    assert code == 0 and "calibrated" in out
    code, out, _ = run(capsys, "state", "10", *port)
    assert code == 0 and "-> 10: ok" in out
    for cmd in ("stop", "estop"):
        code, out, _ = run(capsys, cmd, *port)
        assert code == 0
    code, out, err = run(capsys, "state", "01", *port)
    assert code == 1
    assert_one_error(err, "fault", "manduca clear")
    code, out, _ = run(capsys, "clear", *port)
    assert code == 0 and "cleared" in out

    f = tmp_path / "t.csv"
    code, out, err = run(capsys, "telemetry", "--rate", "200", "--csv", str(f), "--duration",
                         "0.5", *port)
    assert code == 0 and "samples" in err
    rows = list(csv.reader(f.open()))
    assert rows[0][:3] == ["t_s", "stream_seq", "state"] and 80 <= len(rows) - 1 <= 105
    code, out, err = run(capsys, "telemetry", "--rate", "100", "--duration", "0.3", *port)
    assert code == 0 and "telemetry" in out


def test_help_has_an_example_for_every_command(capsys: pytest.CaptureFixture[str]) -> None:
    cmds = ["ports", "info", "ping", "status", "config", "calibrate", "state", "stop", "estop",
            "clear", "telemetry", "flash"]
    for cmd in cmds + ["config get", "config set", "config save"]:
        with pytest.raises(SystemExit) as e:
            main([*cmd.split(), "--help"])
        assert e.value.code == 0
        out = capsys.readouterr().out
        assert "Example" in out, cmd
        if cmd not in ("ports", "config"):
            assert "--port" in out, cmd


# ---------------------------------------------------------------------- bad input


def test_nonexistent_port() -> None:
    r = run_subprocess("info", "--port", "/dev/ttyNOPE-manduca")
    assert r.returncode == 2
    assert_one_error(r.stderr, "cannot open port /dev/ttyNOPE-manduca", "manduca ports")


def test_port_with_no_manduca_device_behind_it() -> None:
    with FakeDevice(answer=False) as fd:  # a pty where nothing answers
        r = run_subprocess("ping", "--port", fd.path)
    assert r.returncode == 1
    assert_one_error(r.stderr, "no manduca device answered", "make flash")


def test_port_auto_with_nothing_running(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setenv("MANDUCA_SIM_DIR", str(tmp_path))
    monkeypatch.setenv("MANDUCA_PORT", "")
    monkeypatch.setattr("host.ports.list_ports.comports", lambda: [])
    code, _, err = run(capsys, "status", "--port", "auto")
    assert code == 2
    assert_one_error(err, "--port auto found no board", "manduca sim")


@pytest.mark.e2e
def test_bad_state_string(emulator, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "state", "12", "--port", emulator.serial_url)
    assert code == 2
    assert_one_error(err, "'12' is not a state", "e.g.")
    code, _, err = run(capsys, "state", "1x", "--port", emulator.serial_url)
    assert code == 2
    assert_one_error(err, "'1x' is not a state")
    code, _, err = run(capsys, "state", "100", "--port", emulator.serial_url)
    assert code == 2
    assert_one_error(err, "'100' is not a state")


def test_out_of_range_config_value_is_refused_before_opening_the_port(
        capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "config", "set", "mech1.psi_star=99", "--port", "/dev/ttyNOPE")
    assert code == 2
    assert_one_error(err, "psi_star = 99 is out of range -45..60 deg")
    code, _, err = run(capsys, "config", "set", "watchdog_ms=abc", "--port", "/dev/ttyNOPE")
    assert code == 2
    assert_one_error(err, "watchdog_ms must be a number")


def test_unknown_config_field(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "config", "get", "mech1.psi_stra", "--port", "/dev/ttyNOPE")
    assert code == 2
    assert_one_error(err, "no configuration parameter 'psi_stra'", "psi_star")
    code, _, err = run(capsys, "config", "set", "bogus=1", "--port", "/dev/ttyNOPE")
    assert code == 2
    assert_one_error(err, "no configuration parameter 'bogus'")
    code, _, err = run(capsys, "config", "set", "mech1.watchdog_ms=1", "--port", "/dev/ttyNOPE")
    assert code == 2
    assert_one_error(err, "watchdog_ms is a global parameter")


@pytest.mark.e2e
def test_mechanism_that_does_not_exist(emulator, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "config", "set", "mech3.psi_star=5", "--port",
                       emulator.serial_url)
    assert code == 2
    assert_one_error(err, "mechanism 3 does not exist")


def test_bad_telemetry_rate_and_ping_count(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "telemetry", "--rate", "5000", "--port", "/dev/ttyNOPE")
    assert code == 2
    assert_one_error(err, "1..1000 Hz")
    code, _, err = run(capsys, "telemetry", "--rate", "2.5", "--port", "/dev/ttyNOPE")
    assert code == 2
    assert_one_error(err, "must be a whole number")
    code, _, err = run(capsys, "ping", "-n", "0", "--port", "/dev/ttyNOPE")
    assert code == 2
    assert_one_error(err, "count must be")


def test_flash_without_a_tool_gives_one_line(monkeypatch: pytest.MonkeyPatch,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setenv("PATH", "/nonexistent")
    code, _, err = run(capsys, "flash", "--no-build")
    assert code == 1
    assert_one_error(err, "no flashing tool found", "openocd")
    code, _, err = run(capsys, "flash", "--probe", "st-flash", "--no-build")
    assert code == 1
    assert_one_error(err, "`st-flash` is not installed")
