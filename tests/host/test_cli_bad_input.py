"""Bad input found by an audit of every command: each gets one line, a hint and exit
code 2 before anything is opened or written, and never a traceback or a hang."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from host.cli import common
from host.cli import main as cli_main
from host.cli.main import main
from tests.clihelp import assert_one_error, run


@pytest.mark.parametrize("argv, words", [
    (["state", "10", "--timeout", "nan"], ["--timeout nan", "seconds > 0"]),
    (["state", "10", "--timeout", "-1"], ["--timeout -1"]),
    (["state", "10", "--timeout", "inf"], ["--timeout inf"]),
    (["telemetry", "--duration", "nan"], ["--duration nan"]),
    (["telemetry", "--duration", "inf"], ["--duration inf"]),
    (["telemetry", "--rate", "2.5"], ["whole number"]),
    (["state", "10", "--baud", "0"], ["--baud 0 is not a baud rate"]),
    (["state", "10", "--port", ""], ["--port is empty"]),
    (["learn", "--rounds", "10000000"], ["--rounds 10000000", "1..1000"]),
    (["learn", "--name", ""], ["--name is empty"]),
    (["learn", "--weights="], ["--weights is empty"]),
    (["synth", "random", "--seed", "-1", "--out", "x.json"], ["--seed -1 is out of range"]),
    (["synth", "limbs", "--seed", "-1", "--out", "x.json"], ["--seed -1 is out of range"]),
    (["demo", "--seed", "-1"], ["--seed -1 is out of range"]),
])
def test_bad_values_are_refused_up_front(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                         monkeypatch: pytest.MonkeyPatch, argv: list[str],
                                         words: list[str]) -> None:
    monkeypatch.chdir(tmp_path)  # nothing may be written, and nothing is
    code, out, err = run(capsys, *argv, *(["--port", "/dev/ttyNOPE"] if argv[0] in (
        "telemetry",) else []))
    assert code == 2
    assert_one_error(err, *words)
    assert list(tmp_path.iterdir()) == []


def test_output_paths_are_checked_before_the_work(capsys: pytest.CaptureFixture[str],
                                                  tmp_path: Path) -> None:
    missing = tmp_path / "no" / "such" / "x.json"
    code, _, err = run(capsys, "synth", "random", "--out", str(missing))
    assert code == 2
    assert_one_error(err, "does not exist")
    assert not (tmp_path / "no").exists()  # no folder created behind the user's back
    code, _, err = run(capsys, "demo", "--json", str(tmp_path), "--quiet")
    assert code == 2  # refused at once, not after the whole demo
    assert_one_error(err, "is a folder")
    a_file = tmp_path / "f"
    a_file.write_text("")
    for argv in (["demo", "--runs-dir", str(a_file)], ["learn", "--runs-dir", str(a_file)]):
        code, _, err = run(capsys, *argv)
        assert code == 2
        assert_one_error(err, "is a file, not a folder")


def test_an_unwritable_output_names_the_file_not_a_temporary(
        capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "synth", "random", "--out", "/proc/manduca-x.json")
    assert code == 2
    assert_one_error(err, "cannot write /proc/manduca-x.json")
    assert ".manduca-x.json." not in err


def test_unrecognized_arguments_point_at_the_subcommands_help(
        capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        main(["config", "save", "extra"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "unrecognized arguments: extra" in err and "`manduca config save --help`" in err
    with pytest.raises(SystemExit):
        main(["synth", "random", "--out", "x.json", "--bogus"])
    assert "`manduca synth --help`" in capsys.readouterr().err  # KIND is an argument


def test_ctrl_c_while_the_commands_import(monkeypatch: pytest.MonkeyPatch,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    def interrupted() -> argparse.ArgumentParser:
        raise KeyboardInterrupt

    monkeypatch.setattr(cli_main, "build_parser", interrupted)
    assert main(["info"]) == 130
    err = capsys.readouterr().err
    assert err == "interrupted\n"


def test_a_local_path_error_is_a_usage_error(monkeypatch: pytest.MonkeyPatch,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    def exists(args: argparse.Namespace) -> int:
        raise FileExistsError(17, "File exists", "k4.json")

    parser = cli_main.build_parser()
    args = parser.parse_args(["ports"])
    monkeypatch.setattr(args, "func", exists)
    monkeypatch.setattr(cli_main, "build_parser", lambda: _Fixed(args))
    assert main(["ports"]) == 2
    assert_one_error(capsys.readouterr().err, "File exists (k4.json)")


class _Fixed:
    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args

    def parse_args(self, argv: list[str]) -> argparse.Namespace:
        return self.args


def test_piped_tables_keep_whole_names(capsys: pytest.CaptureFixture[str]) -> None:
    long = "mech1.transition_timeout_with_a_name_longer_than_any_terminal_" + "x" * 60
    common.print_table(None, ["parameter", "value", "doc"],
                       [(long, 3000.0, "a transition not done by then ends with timeout " * 3)])
    out = capsys.readouterr().out
    assert long in out and "…" not in out


def test_gait_checks_the_rewards_file_before_the_robot_moves(
        emulator, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    k32 = tmp_path / "k32.json"
    assert run(capsys, "synth", "random", "--mechanisms", "5", "--out", str(k32))[0] == 0
    capsys.readouterr()
    code, out, err = run(capsys, "gait", "00,01", "--rewards", str(k32), "--cycles", "300",
                         "--port", emulator.serial_url)
    assert code == 2
    assert_one_error(err, "5 mechanisms and 2 behaviours; this device has 2 and 2")
    from host.device import Device

    with Device.open(emulator.serial_url) as dev:
        assert dev.status().counters["motion_commands"] == 0  # refused before RUN_GAIT


def test_written_files_get_the_usual_mode(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    """Written through a temporary file (mkstemp: 0600), then given what open() gives."""
    import stat

    from host import rewards

    f = tmp_path / "k4.json"
    assert run(capsys, "synth", "random", "--out", str(f))[0] == 0
    assert stat.S_IMODE(f.stat().st_mode) == 0o666 & ~rewards._UMASK
