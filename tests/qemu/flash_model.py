"""What a flashing tool erases and writes on the STM32F411RE, read from its command line.

The flash tests run `make flash` (flash.sh) and `manduca flash` with stand-in tools that
record their arguments; this module turns those arguments into the address ranges the
real tool would write and the sectors it would erase, so a test checks the flash, not
the spelling of a command:

- st-flash (stlink-tools) ``write FILE ADDR`` writes the .bin at ADDR; ``--format ihex
  write FILE`` reads the whole hex into one buffer from its lowest to its highest address,
  0xFF between records, and writes that. It erases every sector the buffer touches.
- OpenOCD ``program FILE [ADDR] ...`` is ``flash write_image erase``: a .bin at ADDR; an
  .elf or .hex as one run from its lowest to its highest loaded address (OpenOCD before
  0.11 pads the gaps between the sections of a bank; later versions only skip gaps that
  hold a whole sector, so the padded run is the case to be safe against). It erases every
  sector of the run.

Sector map: RM0383 table 4 (sectors 0-3 16 KiB, 4 64 KiB, 5-7 128 KiB from 0x08000000).
"""

from __future__ import annotations

import shlex
import struct
from dataclasses import dataclass
from pathlib import Path

FLASH_BASE = 0x0800_0000
SECTOR_SIZES = (16, 16, 16, 16, 64, 128, 128, 128)  # KiB, RM0383 table 4
SECTORS: tuple[tuple[int, int], ...] = tuple(
    (FLASH_BASE + 1024 * sum(SECTOR_SIZES[:i]), 1024 * s) for i, s in enumerate(SECTOR_SIZES))


@dataclass(frozen=True)
class Write:
    start: int
    data: bytes

    @property
    def end(self) -> int:
        return self.start + len(self.data)


def sectors_touched(start: int, end: int) -> set[int]:
    """Sector numbers that [start, end) overlaps (what an erase before the write clears)."""
    return {i for i, (base, size) in enumerate(SECTORS) if start < base + size and base < end}


def erased(writes: list[Write]) -> set[int]:
    out: set[int] = set()
    for w in writes:
        out |= sectors_touched(w.start, w.end)
    return out


def image_bytes(elf: Path) -> dict[int, int]:
    """address -> byte of every loadable byte of an ELF32 image (PT_LOAD at p_paddr)."""
    raw = elf.read_bytes()
    phoff, = struct.unpack_from("<I", raw, 0x1C)
    phentsize, phnum = struct.unpack_from("<HH", raw, 0x2A)
    out: dict[int, int] = {}
    for i in range(phnum):
        p_type, off, _vaddr, paddr, filesz = struct.unpack_from("<5I", raw, phoff + i * phentsize)
        if p_type == 1:
            out.update((paddr + k, b) for k, b in enumerate(raw[off:off + filesz]))
    return out


def _hex_bytes(path: Path) -> dict[int, int]:
    out: dict[int, int] = {}
    upper = 0
    for line in path.read_text().split():
        rec = bytes.fromhex(line[1:])
        n, addr, kind = rec[0], int.from_bytes(rec[1:3], "big"), rec[3]
        if kind == 0:
            out.update((upper + addr + k, b) for k, b in enumerate(rec[4:4 + n]))
        elif kind == 4:
            upper = int.from_bytes(rec[4:6], "big") << 16
    return out


def _one_run(content: dict[int, int]) -> Write:
    lo, hi = min(content), max(content) + 1
    return Write(lo, bytes(content.get(a, 0xFF) for a in range(lo, hi)))


def st_flash_writes(argv: list[str]) -> list[Write]:
    args = list(argv)
    fmt = "binary"
    if "--format" in args:
        fmt = args[args.index("--format") + 1]
    i = args.index("write")
    path = Path(args[i + 1])
    if fmt == "ihex":
        return [_one_run(_hex_bytes(path))]
    return [Write(int(args[i + 2], 0), path.read_bytes())]


def openocd_writes(argv: list[str]) -> list[Write]:
    writes = []
    for i, a in enumerate(argv):
        if a != "-c":
            continue
        words = shlex.split(argv[i + 1])
        if not words or words[0] != "program":
            continue
        path = Path(words[1])
        if path.suffix == ".bin":
            writes.append(Write(int(words[2], 0), path.read_bytes()))
        elif path.suffix == ".hex":
            writes.append(_one_run(_hex_bytes(path)))
        else:
            writes.append(_one_run(image_bytes(path)))
    return writes


def writes_of(tool: str, invocations: list[list[str]]) -> list[Write]:
    parse = {"st-flash": st_flash_writes, "openocd": openocd_writes}[tool]
    return [w for argv in invocations for w in parse(argv)]


def flash_after(writes: list[Write], before: dict[int, int] | None = None) -> dict[int, int]:
    """Flash content after the writes (erased sectors read 0xFF), from `before`."""
    mem = dict(before or {})
    for s in erased(writes):
        base, size = SECTORS[s]
        mem.update((a, 0xFF) for a in range(base, base + size))
    for w in writes:
        mem.update((w.start + k, b) for k, b in enumerate(w.data))
    return mem
