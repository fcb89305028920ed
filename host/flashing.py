"""Flash the Nucleo-F411RE: build the image if needed, write it, verify, reconnect.

Probes: ``openocd`` (ST-Link, ``program FILE ADDR verify`` per segment, then reset),
``st-flash`` (stlink-tools, ``write FILE ADDR`` per segment, each verified), ``dfu``
(``dfu-util`` through the STM32 system bootloader, BOOT0 high). ``auto`` takes the first
tool that is installed. openocd and st-flash write the segments ``make firmware`` lists in
``<image>.segments`` (sector 0, and the rest from sector 2), each as a .bin at its own
address, so neither erases sector 1, the stored configuration (as ``make flash`` does,
firmware/ports/stm32f411/flash.sh). Every failure is one ``DeviceError``/``UsageError``
line with a hint.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

from host.errors import DeviceError, UsageError

ROOT = Path(__file__).resolve().parent.parent
IMAGE_STEM = ROOT / "build" / "firmware" / "manduca-nucleo-f411re"
FLASH_ADDR = "0x08000000"
PROBES = ("openocd", "st-flash", "dfu")
_TOOL = {"openocd": "openocd", "st-flash": "st-flash", "dfu": "dfu-util"}
_INSTALL = {"openocd": "apt-get install openocd", "st-flash": "apt-get install stlink-tools",
            "dfu": "apt-get install dfu-util"}
_TIMEOUT_S = 120


@dataclass
class FlashResult:
    probe: str
    image: Path
    output: str


def image_paths() -> tuple[Path, Path]:
    """The ELF (what was built) and the segment list (what openocd and st-flash write).
    A single .hex or .elf is not safe: st-flash writes a hex as one image from its lowest to
    its highest address, 0xFF-filling sector 1, and OpenOCD before 0.11 pads and erases the
    gap between two sections of a bank; a flat .bin covers sector 1 too."""
    return IMAGE_STEM.with_suffix(".elf"), IMAGE_STEM.with_suffix(".segments")


def segments(manifest: Path) -> list[tuple[int, Path]]:
    """``<image>.segments``: one ``ADDRESS FILE`` line per flash segment (a .bin beside it)."""
    out = []
    for line in manifest.read_text().splitlines():
        parts = line.split()
        if not parts:
            continue
        try:
            if len(parts) != 2:
                raise ValueError(line)
            out.append((int(parts[0], 16), manifest.parent / parts[1]))
        except ValueError:
            raise DeviceError(f"{manifest}: bad segment line {line!r}",
                              "run `make firmware` to write it again") from None
    if not out:
        raise DeviceError(f"{manifest} lists no segment", "run `make firmware` to write it again")
    missing = [str(f) for _, f in out if not f.exists()]
    if missing:
        raise UsageError(f"no firmware image at {', '.join(missing)}", "run `make firmware` first")
    return out


def build(make: str = "make") -> None:
    """``make firmware`` in the checkout (make decides whether anything is stale)."""
    if not (ROOT / "Makefile").exists():
        if all(p.exists() for p in image_paths()):
            return
        raise UsageError("no firmware image and no checkout to build it in",
                         "run `manduca flash` from a manduca source checkout")
    if shutil.which(make) is None:
        raise UsageError("`make` is not installed, so the firmware cannot be built",
                         "apt-get install make, or build elsewhere and pass --no-build")
    proc = subprocess.run([make, "-C", str(ROOT), "--no-print-directory", "firmware"],
                          capture_output=True, text=True, timeout=600)
    if proc.returncode != 0:
        last = _last_line(proc.stderr or proc.stdout) or f"exit code {proc.returncode}"
        raise DeviceError(f"`make firmware` failed: {last}",
                          "run `make firmware` to see the whole build log")
    missing = [str(p) for p in image_paths() if not p.exists()]
    if missing:
        raise DeviceError(f"`make firmware` did not produce {', '.join(missing)}",
                          "check firmware/rules.mk (the cross-build part)")


def choose_probe(probe: str) -> str:
    if probe != "auto":
        if probe not in PROBES:
            raise UsageError(f"unknown probe '{probe}'", f"use one of: auto, {', '.join(PROBES)}")
        if shutil.which(_TOOL[probe]) is None:
            raise DeviceError(f"`{_TOOL[probe]}` is not installed, so --probe {probe} cannot "
                              "flash", f"install it ({_INSTALL[probe]}) or pick another --probe")
        return probe
    for p in ("openocd", "st-flash"):
        if shutil.which(_TOOL[p]):
            return p
    raise DeviceError("no flashing tool found (neither openocd nor st-flash is installed)",
                      "install one: `apt-get install openocd` or `apt-get install stlink-tools`; "
                      "or use --probe dfu with dfu-util and BOOT0 high")


def commands(probe: str, segs: list[tuple[int, Path]], flat_bin: Path) -> list[list[str]]:
    """The tool invocations that write the image, in order (the last one resets)."""
    if probe == "openocd":
        cmd = ["openocd", "-f", "interface/stlink.cfg", "-f", "target/stm32f4x.cfg"]
        for i, (addr, f) in enumerate(segs):
            cmd += ["-c", f"program {f} {addr:#010x} verify"
                    + (" reset exit" if i == len(segs) - 1 else "")]
        return [cmd]
    if probe == "st-flash":
        return [["st-flash", *(["--reset"] if i == len(segs) - 1 else []), "write", str(f),
                 f"{addr:#010x}"] for i, (addr, f) in enumerate(segs)]
    # dfu-util writes a flat image from FLASH_ADDR, across the configuration sector:
    # the device then starts with defaults (config_defaulted); the flash command says so.
    return [["dfu-util", "-a", "0", "-s", f"{FLASH_ADDR}:leave", "-D", str(flat_bin)]]


def flash(probe: str = "auto", build_first: bool = True) -> FlashResult:
    """Build (if asked), write and verify the image; return what the tool said."""
    probe = choose_probe(probe)
    if build_first:
        build()
    elf, manifest = image_paths()
    flat_bin = IMAGE_STEM.with_suffix(".bin")
    for p in (elf, manifest) if probe != "dfu" else (elf, flat_bin):
        if not p.exists():
            raise UsageError(f"no firmware image at {p}", "run `make firmware` first")
    segs = segments(manifest) if probe != "dfu" else []
    out = "".join(_run(probe, cmd) for cmd in commands(probe, segs, flat_bin))
    return FlashResult(probe, elf if probe != "dfu" else flat_bin, out)


def _run(probe: str, cmd: list[str]) -> str:
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=_TIMEOUT_S,
                              env=dict(os.environ, LC_ALL="C"))
    except subprocess.TimeoutExpired:
        raise DeviceError(f"{cmd[0]} did not finish within {_TIMEOUT_S} s",
                          "unplug and replug the board's USB, then retry") from None
    out = (proc.stdout or "") + (proc.stderr or "")
    if proc.returncode != 0 or _failed(probe, out):
        raise DeviceError(f"{cmd[0]} could not flash the board: {_reason(probe, out)}",
                          _probe_hint(probe))
    return out


def _failed(probe: str, out: str) -> bool:
    low = out.lower()
    if probe == "openocd":
        return "verified ok" not in low and "verify ok" not in low
    if probe == "st-flash":
        return "verification failed" in low or "error" in low and "flash written" not in low
    return "error" in low and "done" not in low


def _reason(probe: str, out: str) -> str:
    low = out.lower()
    if probe == "openocd" and ("open failed" in low or "no device found" in low):
        return "no ST-Link probe found"
    if probe == "st-flash" and ("couldn't find" in low or "no stlink" in low
                                or "not found" in low):
        return "no ST-Link probe found"
    if probe == "dfu" and "no dfu capable usb device" in low:
        return "no board in DFU mode found"
    return _last_line(out) or "unknown error"


def _probe_hint(probe: str) -> str:
    if probe == "dfu":
        return "set BOOT0 high, reset the board, and check `dfu-util -l`"
    return "plug the Nucleo's ST-Link USB in (check `lsusb` for 0483:374b) and retry"


def _last_line(text: str) -> str:
    lines = [ln.strip() for ln in (text or "").splitlines() if ln.strip()]
    errs = [ln for ln in lines if "error" in ln.lower()]
    return (errs[-1] if errs else lines[-1] if lines else "")[:200]
