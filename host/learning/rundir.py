"""The run directory ``runs/<name>/``.

- ``trials.jsonl``: one JSON object per trial, append-only; each line is written,
  flushed and fsync'ed before the next motion, so a crash or a pulled cable loses
  at most the trial in flight. A torn last line (the process was killed in the
  middle of a write) is dropped when the file is read and cut off before the next
  append, so the file stays valid JSON lines.
- ``rewards.json``: the current estimates as ``manduca.rewards/1``, atomic rewrite.
- ``meta.json``: firmware INFO, config, robot, pose source, weights, schedule,
  versions; atomic rewrite.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

from host.errors import UsageError
from host.rewards import Rewards, read_json, save, write_json_atomic

TRIALS = "trials.jsonl"
META = "meta.json"
REWARDS = "rewards.json"
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,80}$")


class RunDir:
    """One learning run on disk."""

    def __init__(self, path: str | os.PathLike[str]):
        self.path = Path(path)

    @classmethod
    def create(cls, name: str, root: str | os.PathLike[str] = "runs") -> RunDir:
        """A new, empty run directory; refuses to overwrite an existing run."""
        if not _NAME.match(name):
            raise UsageError(f"--name {name!r} is not a usable folder name",
                             "use letters, digits, '.', '_' and '-', e.g. --name table-1")
        run = cls(Path(root) / name)
        if (run.path / TRIALS).exists() or (run.path / META).exists():
            raise UsageError(f"{run.path} already holds a run",
                             f"continue it with `manduca learn --resume {run.path}` "
                             "or pick another --name")
        run.path.mkdir(parents=True, exist_ok=True)
        (run.path / TRIALS).touch()
        return run

    @classmethod
    def open(cls, path: str | os.PathLike[str]) -> RunDir:
        """An existing run directory (for --resume, plot, report)."""
        run = cls(path)
        if not (run.path / META).is_file():
            raise UsageError(f"{run.path} is not a learning run (no {META})",
                             "give the folder that `manduca learn` created, e.g. runs/NAME")
        return run

    # ------------------------------------------------------------ meta / rewards
    def write_meta(self, meta: dict[str, Any]) -> None:
        write_json_atomic(self.path / META, meta)

    def read_meta(self) -> dict[str, Any]:
        """meta.json as a dict; a damaged one (unreadable, not UTF-8 JSON, not an object)
        is one UsageError."""
        f, hint = self.path / META, "the run's meta.json is damaged; start a new run"
        meta = read_json(f, hint)
        if not isinstance(meta, dict):
            raise UsageError(f"{f}: not a JSON object", hint)
        return meta

    def write_rewards(self, rewards: Rewards) -> None:
        save(rewards, self.path / REWARDS)

    @property
    def rewards_path(self) -> Path:
        return self.path / REWARDS

    # ------------------------------------------------------------ trials
    def read_trials(self) -> list[dict[str, Any]]:
        """Every complete trial record, in order; a torn last line is ignored."""
        p = self.path / TRIALS
        if not p.exists():
            return []
        out = []
        lines = p.read_bytes().split(b"\n")
        for k, line in enumerate(lines):
            if not line.strip():
                continue
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                if k == len(lines) - 1:  # torn final write, no newline yet
                    break
                raise UsageError(f"{p}: line {k + 1} is not valid JSON",
                                 "the trial log was edited or damaged; fix or remove that "
                                 "line, then --resume") from None
        return out

    def _repair_tail(self) -> None:
        """Cut a torn last line (no trailing newline) before appending."""
        p = self.path / TRIALS
        if not p.exists() or p.stat().st_size == 0:
            return
        with open(p, "rb") as f:
            f.seek(-1, os.SEEK_END)
            if f.read(1) == b"\n":
                return
        data = p.read_bytes()
        with open(p, "r+b") as f:
            f.truncate(data.rfind(b"\n") + 1)
            f.flush()
            os.fsync(f.fileno())

    def append_trial(self, trial: dict[str, Any]) -> None:
        """Append one record durably (write, flush, fsync)."""
        self._repair_tail()
        line = json.dumps(trial, separators=(",", ":"), allow_nan=False) + "\n"
        with open(self.path / TRIALS, "a", encoding="utf-8") as f:
            f.write(line)
            f.flush()
            os.fsync(f.fileno())
