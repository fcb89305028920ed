"""Port listing and `--port auto`, and `manduca flash` with stand-in probe tools."""

from __future__ import annotations

import os
import stat
from pathlib import Path
from types import SimpleNamespace

import pytest

from host import flashing, ports
from host.cli.main import main
from host.errors import DeviceError, UsageError
from tests.host.fakedev import FakeDevice


def _usb(device: str, vid: int | None, pid: int | None, serial: str | None = None,
         desc: str = "") -> SimpleNamespace:
    return SimpleNamespace(device=device, vid=vid, pid=pid, serial_number=serial,
                           description=desc, hwid="")


@pytest.fixture
def no_emulators(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    d = tmp_path / "sims"
    d.mkdir()
    monkeypatch.setenv("MANDUCA_SIM_DIR", str(d))
    monkeypatch.delenv("MANDUCA_PORT", raising=False)
    return d


def test_st_link_vcps_are_marked_and_auto_picks_the_single_one(
        no_emulators: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    found = [_usb("/dev/ttyACM0", 0x0483, 0x374B, "066DFF555", "STM32 STLink"),
             _usb("/dev/ttyUSB0", 0x0403, 0x6001, "FT1", "FT232R")]
    monkeypatch.setattr(ports.list_ports, "comports", lambda: found)
    listed = ports.usb_ports()
    assert [p.kind for p in listed] == ["st-link", "serial"]
    assert listed[0].vid_pid == "0483:374B" and "Nucleo" in listed[0].description
    assert ports.resolve("auto") == "/dev/ttyACM0"
    assert ports.find_by_usb_serial("066DFF555") == ["/dev/ttyACM0"]
    found.append(_usb("/dev/ttyACM1", 0x0483, 0x374E, "0002"))
    with pytest.raises(UsageError, match="found 2 ST-Link boards") as e:
        ports.resolve("auto")
    assert "--port" in e.value.hint


def test_auto_finds_a_running_emulator(no_emulators: Path,
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    from hil_sim import discovery

    monkeypatch.setattr(ports.list_ports, "comports", lambda: [])
    with pytest.raises(UsageError, match="no board .* and no running emulator"):
        ports.resolve("auto")
    link = no_emulators / "ttySIM0"
    with FakeDevice(symlink=str(link)) as fd:
        discovery.write_discovery(discovery.SimInstance(
            pid=os.getpid(), serial=fd.path, serial_url=str(link), symlink=str(link),
            observer=("127.0.0.1", 1), preset="midline-s", surface="table", speed=20.0))
        assert ports.resolve("auto") == str(link)
        emu = ports.emulator_ports()[0]
        assert emu.kind == "emulator" and emu.also == fd.path and "midline-s" in emu.description
        assert ports.emulator_symlink_of(fd.path) == str(link)
        discovery.write_discovery(discovery.SimInstance(
            pid=1, serial=fd.path, serial_url=str(link), symlink=str(link),
            observer=("127.0.0.1", 2)))
        with pytest.raises(UsageError, match="found 2 running emulators"):
            ports.resolve("auto")
    assert ports.resolve("/dev/ttyX") == "/dev/ttyX"  # an explicit port is taken as is


def _tool(bindir: Path, name: str, script: str) -> None:
    p = bindir / name
    p.write_text("#!/bin/sh\n" + script + "\n")
    p.chmod(p.stat().st_mode | stat.S_IEXEC)


@pytest.fixture
def image(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    stem = tmp_path / "fw" / "manduca-nucleo-f411re"
    stem.parent.mkdir()
    for ext in (".elf", ".hex", ".bin", ".s0.bin", ".app.bin"):  # what `make firmware` writes
        stem.with_suffix(ext).write_bytes(b"\x00" * 16)
    stem.with_suffix(".segments").write_text(f"0x08000000 {stem.name}.s0.bin\n"
                                             f"0x08008000 {stem.name}.app.bin\n")
    monkeypatch.setattr(flashing, "IMAGE_STEM", stem)
    return stem


def test_flash_with_openocd_verifies_reconnects_and_prints_info(
        image: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    bindir = tmp_path / "bin"
    bindir.mkdir()
    _tool(bindir, "openocd", 'echo "** Programming Finished **"; echo "** Verified OK **"')
    monkeypatch.setenv("PATH", f"{bindir}:{os.environ['PATH']}")
    with FakeDevice(speed=20) as fd:
        code = main(["flash", "--probe", "openocd", "--no-build", "--port", fd.path])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "flashed and verified manduca-nucleo-f411re.elf with openocd" in out
    assert "firmware 0.1.0 (fake)" in out and "schema 0x" in out
    segs = flashing.segments(image.with_suffix(".segments"))
    [cmd] = flashing.commands("openocd", segs, image.with_suffix(".bin"))
    assert cmd[-1].endswith("app.bin 0x08008000 verify reset exit")
    assert cmd[-3].endswith("s0.bin 0x08000000 verify")


def test_flash_without_a_probe_is_one_line(image: Path, tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    bindir = tmp_path / "bin"
    bindir.mkdir()
    _tool(bindir, "openocd", 'echo "Error: open failed" >&2; exit 1')
    _tool(bindir, "st-flash", 'echo "Couldn\'t find any ST-Link devices" >&2; exit 255')
    monkeypatch.setenv("PATH", f"{bindir}:{os.environ['PATH']}")
    for probe in ("openocd", "st-flash", "auto"):
        with pytest.raises(DeviceError, match="could not flash the board: no ST-Link probe") as e:
            flashing.flash(probe, build_first=False)
        assert "lsusb" in e.value.hint
    with pytest.raises(UsageError, match="unknown probe"):
        flashing.flash("jtagulator", build_first=False)


def test_flash_needs_an_image(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bindir = tmp_path / "bin"
    bindir.mkdir()
    _tool(bindir, "st-flash", "exit 0")
    monkeypatch.setenv("PATH", str(bindir))
    monkeypatch.setattr(flashing, "IMAGE_STEM", tmp_path / "none" / "x")
    with pytest.raises(UsageError, match="no firmware image") as e:
        flashing.flash("st-flash", build_first=False)
    assert "make firmware" in e.value.hint


def test_a_replugged_board_is_found_by_its_usb_serial_number(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from host.link import Link

    found = [_usb("/dev/ttyACM0", 0x0483, 0x374B, "066DFF555")]
    monkeypatch.setattr(ports.list_ports, "comports", lambda: found)
    assert ports.usb_serial_of("/dev/ttyACM0") == "066DFF555"
    link = Link("/dev/ttyACM0", usb_serial="066DFF555")
    found[:] = [_usb("/dev/ttyACM1", 0x0483, 0x374B, "066DFF555")]  # back under a new name
    assert link.reconnect_candidates()[0] == "/dev/ttyACM1"


def test_a_failing_build_is_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bindir = tmp_path / "bin"
    bindir.mkdir()
    _tool(bindir, "make", 'echo "cc: error: no such file: startup.c" >&2; exit 2')
    monkeypatch.setenv("PATH", f"{bindir}:{os.environ['PATH']}")
    with pytest.raises(DeviceError, match="`make firmware` failed: cc: error: no such") as e:
        flashing.build()
    assert "make firmware" in e.value.hint


def test_st_flash_writes_each_segment_at_its_address(image: Path) -> None:
    """Sector 0 and the rest as two .bin writes, the reset on the last (what they erase and
    write on the real image: tests/qemu/test_flash_keeps_config.py)."""
    segs = flashing.segments(flashing.image_paths()[1])
    cmds = flashing.commands("st-flash", segs, image.with_suffix(".bin"))
    assert [c[-2:] for c in cmds] == [[str(segs[0][1]), "0x08000000"],
                                      [str(segs[1][1]), "0x08008000"]]
    assert ["--reset" in c for c in cmds] == [False, True]
    [dfu] = flashing.commands("dfu", [], image.with_suffix(".bin"))
    assert dfu[-1].endswith(".bin")  # dfu needs a flat image


@pytest.mark.parametrize("text, match", [
    ("", "lists no segment"), ("0x08000000\n", "bad segment line"),
    ("zz manduca-nucleo-f411re.s0.bin\n", "bad segment line"),
    ("0x08000000 gone.bin\n", "no firmware image"),
])
def test_a_bad_segment_list_is_one_line(image: Path, tmp_path: Path, text: str, match: str,
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    bindir = tmp_path / "bin"
    bindir.mkdir()
    _tool(bindir, "st-flash", "exit 0")
    monkeypatch.setenv("PATH", f"{bindir}:{os.environ['PATH']}")
    image.with_suffix(".segments").write_text(text)
    with pytest.raises((DeviceError, UsageError), match=match) as e:
        flashing.flash("st-flash", build_first=False)
    assert "make firmware" in e.value.hint
