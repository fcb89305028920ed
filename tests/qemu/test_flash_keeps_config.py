"""`make flash` and `manduca flash` never erase the stored configuration (issue 28).

Each probe is run with a stand-in tool that records its arguments; tests.qemu.flash_model
turns them into what the real tool would erase and write (sectors from RM0383's map), on
the real image from `make firmware`. Checked: the flash after writing holds every loadable
byte of the ELF, sector 1 (BOARD_CONFIG_ADDR) is neither erased nor written and still holds
the configuration that was there, and the board is reset once, at the end.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from host import flashing
from tests.buildlock import make_in_root
from tests.conftest import require_tool
from tests.qemu import flash_model as fm

ROOT = Path(__file__).resolve().parents[2]
FLASH_SH = ROOT / "firmware" / "ports" / "stm32f411" / "flash.sh"
BOARD_H = ROOT / "firmware" / "ports" / "stm32f411" / "board.h"
BUILT = ROOT / "build" / "firmware" / "manduca-nucleo-f411re"
SAYS = {"openocd": "** Programming Finished **\n** Verified OK **",
        "st-flash": "Flash written and verified! jolly good!"}


def _board(name: str) -> int:
    pattern = rf"#define {name}\s+\(?([0-9xXa-fA-F]+)u?(?:\s*\*\s*(\d+)u)?"
    m = re.search(pattern, BOARD_H.read_text())
    assert m, name
    return int(m.group(1), 0) * (int(m.group(2)) if m.group(2) else 1)


CONFIG_ADDR = _board("BOARD_CONFIG_ADDR")
CONFIG_SIZE = _board("BOARD_CONFIG_SIZE")
CONFIG_SECTOR = _board("BOARD_CONFIG_SECTOR")


@pytest.fixture(scope="module")
def image(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of what `make firmware` writes (so a stand-in tool reads stable files)."""
    require_tool("arm-none-eabi-gcc", "what `make flash` writes")
    r = make_in_root("-s", "firmware", capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    out = tmp_path_factory.mktemp("fw")
    for f in BUILT.parent.glob(BUILT.name + ".*"):
        shutil.copy(f, out / f.name)
    return out / BUILT.name


def _recording_tool(bindir: Path, name: str) -> Path:
    log = bindir / f"{name}.calls"
    tool = bindir / name
    tool.write_text(f"#!/bin/sh\nfor a in \"$@\"; do printf '%s\\037' \"$a\"; done >> {log}\n"
                    f"printf '\\n' >> {log}\nprintf '%s\\n' '{SAYS[name]}'\n")
    tool.chmod(0o755)
    return log


def _calls(log: Path) -> list[list[str]]:
    return [line.split("\x1f")[:-1] for line in log.read_text().splitlines()]


def _check_flash(probe: str, calls: list[list[str]], elf: Path) -> None:
    writes = fm.writes_of(probe, calls)
    assert CONFIG_SECTOR not in fm.erased(writes), fm.erased(writes)
    assert all(w.end <= CONFIG_ADDR or w.start >= CONFIG_ADDR + CONFIG_SIZE for w in writes)
    stored = {a: 0xA5 for a in range(CONFIG_ADDR, CONFIG_ADDR + CONFIG_SIZE)}
    after = fm.flash_after(writes, stored)
    wrong = [a for a, b in fm.image_bytes(elf).items() if after.get(a) != b]
    assert not wrong, f"{len(wrong)} image bytes not written, first at {wrong[0]:#x}"
    assert all(after[a] == 0xA5 for a in stored)  # the configuration survived
    resets = [c for c in calls if "--reset" in c or any("reset" in a.split() for a in c)]
    assert resets == calls[-1:]  # one reset, after the last segment


def test_the_sector_map_puts_the_configuration_in_sector_1() -> None:
    assert fm.SECTORS[CONFIG_SECTOR] == (CONFIG_ADDR, CONFIG_SIZE) == (0x0800_4000, 16 * 1024)
    assert sum(size for _, size in fm.SECTORS) == 512 * 1024


@given(st.integers(0x0800_0000, 0x0807_FFFF), st.integers(1, 0x2_0000))
def test_sectors_touched_are_those_holding_a_byte_of_the_range(start: int, n: int) -> None:
    end = min(start + n, 0x0808_0000)
    got = fm.sectors_touched(start, end)
    first = next(i for i, (b, s) in enumerate(fm.SECTORS) if b <= start < b + s)
    last = next(i for i, (b, s) in enumerate(fm.SECTORS) if b <= end - 1 < b + s)
    assert got == set(range(first, last + 1))


@pytest.mark.parametrize("probe", ["openocd", "st-flash"])
def test_make_flash_writes_the_image_and_keeps_the_configuration(
        image: Path, tmp_path: Path, probe: str) -> None:
    bindir = tmp_path / "bin"
    bindir.mkdir()
    log = _recording_tool(bindir, probe)
    r = subprocess.run(["/bin/bash", str(FLASH_SH), probe, str(image), "board/st_nucleo_f4.cfg"],
                       capture_output=True, text=True, timeout=30,
                       env={**os.environ, "PATH": f"{bindir}:{os.environ['PATH']}"})
    assert r.returncode == 0, r.stderr
    assert "configuration sector is kept" in r.stdout
    _check_flash(probe, _calls(log), image.with_suffix(".elf"))


@pytest.mark.parametrize("probe", ["openocd", "st-flash"])
def test_manduca_flash_writes_the_image_and_keeps_the_configuration(
        image: Path, tmp_path: Path, probe: str, monkeypatch: pytest.MonkeyPatch) -> None:
    bindir = tmp_path / "bin"
    bindir.mkdir()
    log = _recording_tool(bindir, probe)
    monkeypatch.setenv("PATH", f"{bindir}:{os.environ['PATH']}")
    monkeypatch.setattr(flashing, "IMAGE_STEM", image)
    res = flashing.flash(probe, build_first=False)
    assert res.probe == probe
    _check_flash(probe, _calls(log), image.with_suffix(".elf"))


@pytest.mark.parametrize("probe, call", [
    ("st-flash", ["--reset", "--format", "ihex", "write", "{stem}.hex"]),
    ("openocd", ["-f", "board/st_nucleo_f4.cfg", "-c", "program {stem}.elf verify reset exit"]),
])
def test_one_image_with_a_gap_erases_the_configuration(image: Path, probe: str,
                                                      call: list[str]) -> None:
    """What `make flash` did before: the check above fails on it."""
    argv = [a.format(stem=image) for a in call]
    writes = fm.writes_of(probe, [argv])
    assert CONFIG_SECTOR in fm.erased(writes)
    with pytest.raises(AssertionError):
        _check_flash(probe, [argv], image.with_suffix(".elf"))
