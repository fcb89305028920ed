"""`manduca sim` and `sim sweep` refuse bad input in one line, exit 2, and never lose a file."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from hil_sim import Emulator
from hil_sim.bottom import PtyLink
from hil_sim.sweep import parse_gait, parse_spec
from host.errors import UsageError
from tests.clihelp import assert_one_error, run

from .framehost import FrameHost

RUN = ("--duration", "0.5", "--speed", "0")




# ------------------------------------------------------------------ --symlink


@pytest.mark.parametrize("kind", ["file", "folder"])
def test_symlink_never_replaces_a_file(real_lib: str, tmp_path: Path, kind: str,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    target = tmp_path / "k4.json"
    if kind == "file":
        target.write_text('{"keep": 1}')
    else:
        target.mkdir()
    code, _, err = run(capsys, "sim", "--symlink", str(target), *RUN)
    assert code == 2
    assert_one_error(err, str(target), "not a symlink")
    assert not target.is_symlink()
    assert target.is_dir() if kind == "folder" else target.read_text() == '{"keep": 1}'
    assert not list(tmp_path.glob("k4.json.*"))  # no temp link left behind


@pytest.mark.parametrize("where", ["under-a-file", "proc"])
def test_symlink_that_cannot_be_created_names_the_path(
        real_lib: str, tmp_path: Path, where: str, capsys: pytest.CaptureFixture[str]) -> None:
    if where == "proc":
        if not os.path.isdir("/proc"):
            pytest.skip("no /proc")
        link = "/proc/x"
    else:
        (tmp_path / "file").write_text("x")
        link = str(tmp_path / "file" / "ttySIM0")
    code, _, err = run(capsys, "sim", "--symlink", link, *RUN)
    assert code == 2
    assert_one_error(err, "cannot create the pty symlink", link)
    assert "TCP port" not in err


def test_a_stale_symlink_is_replaced_and_only_our_own_removed(tmp_path: Path) -> None:
    link = tmp_path / "ttySIM0"
    link.symlink_to("/dev/pts/999999")  # left behind by an emulator that died
    pty = PtyLink(str(link))
    assert os.readlink(link) == pty.path
    pty.close()
    assert not os.path.lexists(link)
    pty = PtyLink(str(link))
    link.unlink()
    link.write_text("the user's now")  # the path changed hands while we ran
    pty.close()
    assert link.read_text() == "the user's now"


# ------------------------------------------------------------------ --config


@pytest.mark.parametrize("make, words", [
    (lambda p: p.mkdir() or p, "is a folder"),
    (lambda p: p / "missing" / "config.bin", "does not exist"),
])
def test_config_folder_or_missing_folder_is_refused(tmp_path: Path, make, words: str,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    path = make(tmp_path / "cfg")
    code, _, err = run(capsys, "sim", "--config", str(path), *RUN)
    assert code == 2
    assert_one_error(err, "config", words)
    with pytest.raises(UsageError, match=words):
        Emulator(config_path=str(path))


def test_config_that_is_not_a_saved_config_warns_once(real_lib: str, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "k4.json"
    cfg.write_text('{"not": "a config"}')
    code, _, err = run(capsys, "sim", "--config", str(cfg), *RUN)
    assert code == 0, err
    notes = [ln for ln in err.splitlines() if ln.startswith("note: ")]
    assert len(notes) == 1 and str(cfg) in notes[0] and "defaults" in notes[0], err
    assert "error" not in err and cfg.read_text() == '{"not": "a config"}'


def test_config_check_agrees_with_the_firmware(real_lib: str, tmp_path: Path) -> None:
    from hil_sim.emulator import check_config_path

    cfg = tmp_path / "robot.cfg"
    assert check_config_path(str(cfg)) is None  # not there yet: SAVE_CONFIG creates it
    with Emulator(speed=20, config_path=str(cfg)) as emu:
        host = FrameHost(emu)
        host.hello()
        host.set_config("psi_star", 12.5, 1)
        host.ok("SAVE_CONFIG")
        host.close()
    assert check_config_path(str(cfg)) is None
    blob = bytearray(cfg.read_bytes())
    blob[20] ^= 0xFF
    cfg.write_bytes(bytes(blob))
    assert "CRC" in (check_config_path(str(cfg)) or "")
    with Emulator(speed=20, config_path=str(cfg)) as emu:  # the firmware defaults it too
        host = FrameHost(emu)
        host.hello()
        assert host.get_config("psi_star", 1) == pytest.approx(10.0)
        host.close()


# ------------------------------------------------------------------ sweep


@pytest.mark.timeout(10)
@pytest.mark.parametrize("spec, words", [
    ("d=0:inf:1", "not finite"),
    ("d=nan:4:1", "not finite"),
    ("d=0:4:inf", "not finite"),
    ("d=1:1e9:1e-9", "more than 200 values"),
    ("d=-1e308:1e308:1", "more than 200 values"),
    ("d=0:60:0.1", "more than 200 values"),
    ("d=0:60:0.3", "more than 200 values"),
])
def test_sweep_range_is_counted_before_it_is_built(spec: str, words: str,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "sim", "sweep", spec)
    assert code == 2
    assert_one_error(err, words)


def test_sweep_range_still_includes_stop() -> None:
    assert parse_spec("d=0:60:0.5")[1][-1] == 60.0
    assert len(parse_spec("d=0:59.7:0.3")[1]) == 200


@pytest.mark.parametrize("gait", ["00,00", "00,11,00", "10,11,01,10"])
def test_sweep_refuses_a_gait_that_is_not_a_circuit(gait: str,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "sim", "sweep", "d=4", "--gait", gait, "--cycles", "1")
    assert code == 2
    assert_one_error(err, "not a circuit")


def test_sweep_takes_circuits() -> None:
    assert parse_gait("00,11") == [0, 3]
    assert parse_gait("10,11,01") == [2, 3, 1]
