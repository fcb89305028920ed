"""Correctness checks and goals inside the bench modules.

``check(ok, what)`` records a failed check (a wrong answer, two exact methods that
disagree): `make bench` prints them after the tables and exits 1. ``goal(ok, text)``
marks a missed speed goal MISSED in its row; a miss is not an error (the machine is
shared and noisy).
"""

from __future__ import annotations

FAILED: list[str] = []


def check(ok: bool, what: str) -> str:
    """Record `what` as a failed check unless `ok`; the words for the row."""
    if ok:
        return ""
    FAILED.append(what)
    return f" CHECK FAILED: {what}"


def goal(ok: bool, text: str) -> str:
    """`text` (the goal), with MISSED after it when it was not met."""
    return text if ok else f"{text} MISSED"
