"""The reward matrices file, ``manduca.rewards/1`` (DESIGN.md).

Row i, column j of each matrix is the reward of the transition
``states[i] -> states[j]``. ``std``, ``n``, ``duration_s``, ``units`` and ``meta``
are optional on input. Every problem with a file is one ``UsageError`` sentence
that names the key and, where it helps, the row and column.

The diagonal (a state to itself, standing still) is not a transition: DESIGN.md does
not constrain it, every solver leaves it out, and it is kept as written.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from host.errors import UsageError
from host.states import all_states

FORMAT = "manduca.rewards/1"
AXES = ("Tx", "Ty", "Ttheta")
DEFAULT_UNITS = {"x": "mm", "y": "mm", "theta": "deg"}
MAX_STATES = 4096  # K = P^M; the MILP solves any K, a K = 4096 file is 3 x 16.8 M entries
MAX_MECHANISMS = 12  # 2^12 = 4096: bounds P^M before it is computed


@dataclass
class Rewards:
    """Reward matrices of one robot on one surface."""

    mechanisms: int
    behaviours: int
    states: list[str]
    T: dict[str, np.ndarray]  # "Tx", "Ty", "Ttheta" -> K x K mean reward
    std: dict[str, np.ndarray] | None = None  # same keys, K x K standard deviation
    n: np.ndarray | None = None  # K x K trial counts
    duration_s: np.ndarray | None = None  # K x K mean transition time, device seconds
    units: dict[str, str] = field(default_factory=lambda: dict(DEFAULT_UNITS))
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def K(self) -> int:  # noqa: N802 - the paper's name
        return len(self.states)

    def matrix(self, axis: str) -> np.ndarray:
        """Mean reward matrix for axis "x", "y" or "theta" (or "Tx" ...)."""
        return self.T[axis if axis.startswith("T") else "T" + axis]

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "format": FORMAT,
            "mechanisms": self.mechanisms,
            "behaviours": self.behaviours,
            "states": list(self.states),
        }
        for a in AXES:
            d[a] = _listify(self.T[a])
        if self.std is not None:
            d["std"] = {a: _listify(self.std[a]) for a in AXES}
        if self.n is not None:
            d["n"] = self.n.astype(int).tolist()
        if self.duration_s is not None:
            d["duration_s"] = _listify(self.duration_s)
        d["units"] = dict(self.units)
        d["meta"] = dict(self.meta)
        return d


def _listify(a: np.ndarray) -> list[list[float]]:
    return [[float(v) for v in row] for row in a]


def from_dict(d: Any, source: str = "rewards") -> Rewards:
    """Validate a parsed JSON object and build Rewards; UsageError on any problem."""
    if not isinstance(d, dict):
        raise _bad(source, "the top level is not a JSON object")
    if d.get("format") != FORMAT:
        raise _bad(source, f"format is {_show(d.get('format'))}, expected {FORMAT!r}")
    m = _positive_int(d, "mechanisms", source)
    p = _positive_int(d, "behaviours", source)
    if p < 2 or p > 10:
        raise _bad(source, f"behaviours is {_show(p)}; it must be 2..10")
    if m > MAX_MECHANISMS:
        raise _bad(source, f"mechanisms is {_show(m)}; this tool supports 1..{MAX_MECHANISMS} "
                   f"(K = P^M up to {MAX_STATES} states)")
    if p**m > MAX_STATES:
        raise _bad(source, f"{p}^{m} = {p**m} states is more than this tool supports "
                   f"({MAX_STATES})")
    expected = all_states(m, p)
    states = d.get("states", expected)
    if not isinstance(states, list) or [str(s) for s in states] != expected:
        raise _bad(source, f"states must be {expected[:6]}{'...' if len(expected) > 6 else ''} "
                   f"for {m} mechanisms with {p} behaviours, in index order")
    k = len(expected)
    T = {a: _matrix(d.get(a), a, k, source) for a in AXES}
    std = None
    if d.get("std") is not None:
        s = d["std"]
        if not isinstance(s, dict):
            raise _bad(source, "std must be an object with Tx, Ty and Ttheta")
        std = {a: _matrix(s.get(a), f"std.{a}", k, source, nonneg=True) for a in AXES}
    n = None
    if d.get("n") is not None:
        n = _matrix(d["n"], "n", k, source, nonneg=True)
        if not np.all(n == np.round(n)):
            raise _bad(source, "n must hold whole numbers of trials")
        n = n.astype(int)
    dur = None
    if d.get("duration_s") is not None:
        dur = _matrix(d["duration_s"], "duration_s", k, source, nonneg=True)
    units = d.get("units") or dict(DEFAULT_UNITS)
    meta = d.get("meta") or {}
    if not isinstance(units, dict) or not isinstance(meta, dict):
        raise _bad(source, "units and meta must be JSON objects")
    for axis, unit in units.items():
        if axis not in DEFAULT_UNITS or not isinstance(unit, str):
            raise _bad(source, f"units.{axis} is {_show(unit)}; units maps x, y and theta to "
                       "unit names, e.g. \"mm\" and \"deg\"")
    return Rewards(m, p, expected, T, std, n, dur, dict(units), dict(meta))


def _positive_int(d: dict, key: str, source: str) -> int:
    v = d.get(key)
    if not isinstance(v, int) or isinstance(v, bool) or v < 1:
        raise _bad(source, f"{key} must be a positive whole number, got {_show(v)}")
    return v


def _matrix(v: Any, name: str, k: int, source: str, nonneg: bool = False) -> np.ndarray:
    if v is None:
        raise _bad(source, f"{name} is missing")
    if not isinstance(v, list) or len(v) != k:
        raise _bad(source, f"{name} must be a {k}x{k} matrix (a list of {k} rows)")
    out = np.zeros((k, k))
    for i, row in enumerate(v):
        if not isinstance(row, list) or len(row) != k:
            raise _bad(source, f"{name} row {i} must have {k} numbers")
        for j, x in enumerate(row):
            if isinstance(x, bool) or not isinstance(x, int | float):
                raise _bad(source, f"{name}[{i}][{j}] is {_show(x)}, not a number")
            if not _finite(x):
                raise _bad(source, f"{name}[{i}][{j}] is {_show(x)}, not a finite number")
            if nonneg and x < 0:
                raise _bad(source, f"{name}[{i}][{j}] is {x}; it cannot be negative")
            out[i, j] = x
    return out


def _finite(x: int | float) -> bool:
    try:
        return math.isfinite(x)
    except OverflowError:  # a JSON integer beyond the float range
        return False


def _show(v: Any, width: int = 40) -> str:
    """``repr(v)`` cut to ``width`` characters, so one bad value keeps the error one line."""
    r = repr(v)
    return r if len(r) <= width else f"{r[:width - 3]}... ({len(r)} characters)"


def _bad(source: str, what: str) -> UsageError:
    return UsageError(f"{source}: {what}",
                      "see the manduca.rewards/1 format in DESIGN.md or `manduca optimize --help`")


def load(path: str | os.PathLike[str]) -> Rewards:
    """Read and validate a rewards file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UsageError(f"{p}: no such file",
                         "give the rewards.json that `manduca learn` wrote") from None
    except OSError as e:
        raise UsageError(f"{p}: cannot read it ({e.strerror})", "check the path") from None
    except UnicodeDecodeError as e:
        raise UsageError(f"{p}: not a UTF-8 JSON rewards file (byte {e.start} is not UTF-8)",
                         "give the rewards.json that `manduca learn` or `manduca synth` wrote"
                         ) from None
    try:
        d = json.loads(text, parse_constant=_reject_constant)
    except ValueError as e:  # JSONDecodeError, NaN/Infinity, an integer over 4300 digits
        raise UsageError(f"{p}: not valid JSON ({e})", "check the file, or re-run `manduca learn`"
                         ) from None
    except RecursionError:
        raise UsageError(f"{p}: not valid JSON (nested too deeply)",
                         "check the file, or re-run `manduca learn`") from None
    return from_dict(d, str(p))


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number")


def save(rewards: Rewards, path: str | os.PathLike[str]) -> None:
    """Write a rewards file atomically (temp file in the same folder, then rename)."""
    write_json_atomic(path, rewards.to_dict())


def read_json(path: str | os.PathLike[str], hint: str) -> Any:
    """A JSON file's value. An unreadable, non-UTF-8 or malformed file (nested too deeply
    included) is one UsageError naming the file, with ``hint``."""
    p = Path(path)
    try:
        return json.loads(p.read_text(encoding="utf-8"))
    except OSError as e:
        raise UsageError(f"{p}: cannot read it ({e.strerror or e})", hint) from None
    except UnicodeDecodeError:
        raise UsageError(f"{p}: cannot read it (not UTF-8 JSON)", hint) from None
    except (ValueError, RecursionError) as e:  # JSONDecodeError, nested too deeply
        raise UsageError(f"{p}: cannot read it ({e})", hint) from None


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _umask()


def write_json_atomic(path: str | os.PathLike[str], obj: Any) -> None:
    """Write JSON so that a reader sees the old file or the new one, never half of one."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", dir=p.parent)
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)  # as open() would make it (mkstemp makes 0600)
        with os.fdopen(fd, "w") as f:
            json.dump(obj, f, indent=1)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
