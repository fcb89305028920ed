"""A short libFuzzer run (5 s) of the C frame and message decoders under ASan + UBSan."""

from __future__ import annotations

from pathlib import Path

import pytest

from protocol.fuzz import run as fuzz_run
from tests.buildlock import make_in_root
from tests.conftest import missing_tool, require_tool

ROOT = Path(__file__).resolve().parents[2]
FUZZER = ROOT / "build" / "protocol" / "fuzz_frame"


@pytest.mark.timeout(180)
def test_short_fuzz_run_finds_no_crash(tmp_path: Path) -> None:
    require_tool("clang", "libFuzzer on the C frame decoder")
    res = make_in_root("-s", str(FUZZER), capture_output=True, text=True)
    if res.returncode != 0 and "libclang_rt" in res.stderr:
        missing_tool("clang has no libFuzzer/ASan runtime, so the fuzz run is not tested",
                     "libclang-rt-dev")
    assert res.returncode == 0, res.stderr
    execs, crashes, _, note = fuzz_run.run(FUZZER, 5, tmp_path)
    assert crashes == 0, f"libFuzzer found a crash: {note}"
    assert execs > 10_000, f"only {execs} executions in 5 s: {note}"


def test_stats_parser() -> None:
    text = "#2\tINITED\n#1024\tpulse\nstat::number_of_executed_units: 123456\n"
    assert fuzz_run.parse_stats(text) == (123456, 0)
    assert fuzz_run.parse_stats("==12==ERROR: AddressSanitizer: heap-buffer-overflow")[1] == 1
