"""`make` in the repository, one at a time across pytest-xdist workers.

``make test`` runs pytest with one worker per core (``-n``). Tests that call ``make``
build into the shared ``build/`` tree; two workers making the same target at once
could read a half-written library. ``make_in_root`` holds an exclusive lock on
``build/.pytest-make.lock`` for the call (up to date targets: a few ms).
"""

from __future__ import annotations

import fcntl
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / "build" / ".pytest-make.lock"


def make_in_root(*args: str, **kw) -> subprocess.CompletedProcess:
    """``subprocess.run(["make", "-C", ROOT, *args], **kw)`` under the build lock."""
    LOCK.parent.mkdir(parents=True, exist_ok=True)
    with open(LOCK, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        return subprocess.run(["make", "--no-print-directory", "-C", str(ROOT), *args], **kw)
