"""Running the CLI in-process, and the one check every bad input must pass: one
``error:`` line and one ``hint:`` line on stderr (``note:`` lines aside), no traceback."""

from __future__ import annotations

import pytest

from host.cli.main import main


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    """``manduca ARGV...``: (exit code, stdout, stderr)."""
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_error(err: str, *words: str) -> None:
    """stderr is one error line and one hint (notes aside) that together name ``words``."""
    assert "Traceback" not in err
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("note: ")]
    assert len(lines) == 2 and lines[0].startswith("error: "), err
    assert lines[1].startswith("hint: ") and all(w in err for w in words), err
