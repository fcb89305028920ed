"""Bad paths of `make flash` (firmware/ports/stm32f411/flash.sh) and of the size budget
(what a good `make flash` erases and writes: test_flash_keeps_config.py).

flash.sh is run directly with fake `openocd` / `st-flash` programs on PATH, so no
probe or tool is needed; the budget check re-runs `make firmware` with a budget
below the image's size and expects it to fail with one clear line.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

from tests.buildlock import make_in_root
from tests.conftest import require_tool

ROOT = Path(__file__).resolve().parents[2]
FLASH_SH = ROOT / "firmware" / "ports" / "stm32f411" / "flash.sh"


def _fake_tool(bindir: Path, name: str, output: str, code: int) -> Path:
    log = bindir / f"{name}.args"
    said = bindir / f"{name}.says"
    said.write_text(output + "\n")
    tool = bindir / name
    tool.write_text(f"#!/bin/sh\necho \"$@\" > {log}\ncat {said}\nexit {code}\n")
    tool.chmod(0o755)
    return log


TWO_SEGMENTS = ("0x08000000 manduca-nucleo-f411re.s0.bin\n"
                "0x08008000 manduca-nucleo-f411re.app.bin\n")


def _flash(tmp_path: Path, probe: str, path: str,
           segments: str | None = TWO_SEGMENTS) -> subprocess.CompletedProcess[str]:
    """flash.sh on empty image files; `segments` is the list's text (None: no list)."""
    image = tmp_path / "manduca-nucleo-f411re"
    for ext in (".elf", ".hex", ".s0.bin", ".app.bin"):
        image.with_suffix(ext).write_bytes(b"")
    if segments is not None:
        image.with_suffix(".segments").write_text(segments)
    env = {**os.environ, "PATH": path}
    return subprocess.run(["/bin/bash", str(FLASH_SH), probe, str(image), "board/st_nucleo_f4.cfg"],
                          capture_output=True, text=True, env=env, timeout=30)


def _one_line(text: str) -> str:
    lines = [line for line in text.splitlines() if line.strip()]
    assert len(lines) == 1, lines
    return lines[0]


@pytest.mark.parametrize("probe, tool", [("openocd", "openocd"), ("st-flash", "st-flash")])
def test_missing_tool_is_one_line_and_nonzero(tmp_path: Path, probe: str, tool: str) -> None:
    bindir = tmp_path / "bin"
    bindir.mkdir()
    for needed in ("dirname", "grep"):
        (bindir / needed).symlink_to(subprocess.run(["which", needed], capture_output=True,
                                                    text=True, check=True).stdout.strip())
    r = _flash(tmp_path, probe, str(bindir))
    assert r.returncode == 1
    line = _one_line(r.stderr)
    assert f"{tool} is not installed" in line and "PROBE=" in line


@pytest.mark.parametrize("probe, message", [
    ("openocd", "Error: open failed"),
    ("st-flash", "Couldn't find any ST-Link devices"),
    ("st-flash", "Found 0 stlink programmers"),
])
def test_no_probe_is_one_line_and_nonzero(tmp_path: Path, probe: str, message: str) -> None:
    bindir = tmp_path / "bin"
    bindir.mkdir()
    _fake_tool(bindir, probe, message, 1)
    r = _flash(tmp_path, probe, f"{bindir}:{os.environ['PATH']}")
    assert r.returncode == 1
    assert "no ST-Link probe found" in _one_line(r.stderr)


def test_openocd_programs_verifies_and_resets(tmp_path: Path) -> None:
    bindir = tmp_path / "bin"
    bindir.mkdir()
    log = _fake_tool(bindir, "openocd", "** Verified OK **", 0)
    r = _flash(tmp_path, "openocd", f"{bindir}:{os.environ['PATH']}")
    assert r.returncode == 0, r.stderr
    args = log.read_text()
    assert "s0.bin 0x08000000 verify" in args and "app.bin 0x08008000 verify reset exit" in args
    # what it erases and writes on the real image: tests/qemu/test_flash_keeps_config.py


@pytest.mark.parametrize("segments, message", [
    (None, "no "), ("", "lists no segment"), ("0x08000000 missing.bin\n", "is missing"),
])
def test_a_missing_or_bad_segment_list_is_one_line(tmp_path: Path, segments: str | None,
                                                   message: str) -> None:
    bindir = tmp_path / "bin"
    bindir.mkdir()
    _fake_tool(bindir, "st-flash", "Flash written and verified! jolly good!", 0)
    r = _flash(tmp_path, "st-flash", f"{bindir}:{os.environ['PATH']}", segments=segments)
    assert r.returncode == 1
    line = _one_line(r.stderr)
    assert message in line and "make firmware" in line


def test_unknown_probe_is_refused(tmp_path: Path) -> None:
    r = _flash(tmp_path, "jlink", os.environ["PATH"])
    assert r.returncode == 1
    assert "unknown PROBE=jlink" in _one_line(r.stderr)


def test_budget_check_fails_an_image_over_budget() -> None:
    require_tool("arm-none-eabi-gcc", "the firmware size budget check")
    r = make_in_root("-s", "firmware", "FW_FLASH_MAX=1024", capture_output=True, text=True,
                     timeout=300)
    assert r.returncode != 0
    assert "over budget" in r.stdout + r.stderr
    ok = make_in_root("-s", "firmware", capture_output=True, text=True, timeout=300)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert "of 32768" in ok.stdout and "of 8192" in ok.stdout
