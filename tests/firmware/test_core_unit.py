"""The firmware core's C unit tests (tests/firmware/*.c), run from pytest.

The C runner is also a `make test-c` target (fw-unit-tests); here it runs once
plainly, once built with AddressSanitizer + UBSan, and once under valgrind
(skipped loudly when valgrind is missing), and its sources are checked to
reach every NACK code of the schema.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from tests.buildlock import make_in_root
from tests.conftest import require_tool

ROOT = Path(__file__).resolve().parents[2]
TESTS = Path(__file__).resolve().parent
BUILD = ROOT / "build" / "firmware-tests"
SUMMARY = re.compile(r"^(\d+) passed, (\d+) failed$", re.MULTILINE)


def _make_vars() -> tuple[list[str], list[str]]:
    out = subprocess.run(
        ["make", "-s", "--no-print-directory", "-f", "Makefile", "-f", "-", "print-fw"],
        input="print-fw:\n\t@echo $(FW_CORE_SRCS)\n\t@echo $(FW_INCLUDES)\n",
        cwd=ROOT, capture_output=True, text=True, check=True,
    ).stdout.splitlines()
    return out[0].split(), out[1].split()


def _build(name: str, extra: list[str]) -> Path:
    cc = shutil.which(os.environ.get("HOST_CC", "cc")) or require_tool("cc", "the firmware core")
    srcs, incs = _make_vars()
    tests = sorted(str(p) for p in TESTS.glob("*.c"))
    out = BUILD / name
    out.parent.mkdir(parents=True, exist_ok=True)
    cmd = [cc, "-std=c11", "-Wall", "-Wextra", "-Werror", "-O1", "-g", *extra,
           '-DMANDUCA_GIT_SHA="unittest"', *incs, f"-I{TESTS}", *srcs, *tests,
           "-lm", "-o", str(out)]
    subprocess.run(cmd, cwd=ROOT, check=True)
    return out


def _run(cmd: list[str], env: dict[str, str] | None = None) -> str:
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300,
                          env={**os.environ, **(env or {})})
    m = SUMMARY.search(proc.stdout)
    assert m, f"no summary line:\n{proc.stdout}\n{proc.stderr}"
    failed_lines = [ln for ln in proc.stdout.splitlines() if "FAIL" in ln]
    assert int(m.group(2)) == 0, "\n".join(failed_lines)
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert int(m.group(1)) >= 50
    return proc.stdout


def test_unit_tests_via_make() -> None:
    proc = make_in_root("fw-unit-tests", capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    m = SUMMARY.search(proc.stdout)
    assert m and m.group(2) == "0"


def test_unit_tests_under_sanitizers() -> None:
    exe = _build("fw_unit_tests_asan", ["-fsanitize=address,undefined", "-fno-sanitize-recover=all",
                                        "-fno-omit-frame-pointer"])
    _run([str(exe)], env={"ASAN_OPTIONS": "detect_leaks=1", "UBSAN_OPTIONS": "print_stacktrace=1"})


def test_unit_tests_under_valgrind() -> None:
    valgrind = require_tool("valgrind", "the core under valgrind memcheck")
    exe = _build("fw_unit_tests_vg", [])
    _run([valgrind, "-q", "--error-exitcode=3", "--track-origins=yes", str(exe)])


def test_every_nack_code_is_reached_by_a_test() -> None:
    header = (ROOT / "firmware/core/generated/manduca_proto.h").read_text()
    codes = re.findall(r"^#define (ERR_[A-Z_]+) \d+", header, re.MULTILINE)
    assert len(codes) >= 12
    sources = "".join(p.read_text() for p in TESTS.glob("test_*.c"))
    missing = [c for c in codes if not re.search(rf"th_is_nack\([^;]*\b{c}\b", sources)]
    assert not missing, f"no unit test expects these NACK codes: {missing}"


@pytest.mark.parametrize("name", ["hal_template.c"])
def test_template_port_compiles(name: str) -> None:
    cc = shutil.which(os.environ.get("HOST_CC", "cc")) or "cc"
    _, incs = _make_vars()
    out = BUILD / "hal_template_check.o"
    out.parent.mkdir(parents=True, exist_ok=True)
    subprocess.run([cc, "-std=c11", "-Wall", "-Wextra", "-Werror", *incs, "-c",
                    str(ROOT / "firmware/ports/template" / name), "-o", str(out)], check=True)


def _c_number(text: str, pattern: str) -> float:
    m = re.search(pattern, text, re.MULTILINE)
    assert m, f"{pattern!r} not found"
    return float(m.group(1))


def test_counts_per_mm_matches_the_emulator_drive() -> None:
    """motor.h's MOTOR_COUNTS_PER_MM is what the emulator's encoder, gearhead and
    pulley give (counts per motor turn x ratio / pulley circumference)."""
    import math

    motor_h = (ROOT / "firmware/core/motor.h").read_text()
    plant_c = (ROOT / "hil_sim/csrc/plant.c").read_text()
    per_mm = _c_number(motor_h, r"^#define MOTOR_COUNTS_PER_MM\s+(\d+)")
    ratio = _c_number(plant_c, r"p->gear_ratio = ([\d.]+);")
    cpr = _c_number(plant_c, r"p->encoder_cpr = ([\d.]+);")
    radius = _c_number(plant_c, r"p->pulley_r_mm = ([\d.]+);")
    assert per_mm == pytest.approx(cpr * ratio / (2 * math.pi * radius), rel=0.005)
    # and the comment names the drive it was computed for
    assert "256:1" in motor_h and "64:1" not in motor_h
