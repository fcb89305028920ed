"""ctypes binding of ``build/host/libmanduca_ils.so`` (``host/gaits/csrc/ils.h``): the
incumbent heuristic's local search and kicks in C (``make host-native``; ``make test``,
``make demo`` and ``make bench`` build it).

The numpy search in ``host.gaits.heuristic`` is the reference: the C code scans the same
moves in the same order and scores them the same way, so from the same circuit both
local searches end at the same local optimum (``tests/gaits/test_native.py``). Its
kicks draw from its own generator, so the iterated search's answers differ from the
reference's, not its kind. At K = 16 the reference spends its time in numpy's per-call
overhead, which the C code does not have (``make bench`` prints both).

Without the library (not built, or ``MANDUCA_NO_NATIVE=1``) the reference runs.
"""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path

import numpy as np

from host.gaits import clib

LIB_PATH = Path(__file__).resolve().parents[2] / "build" / "host" / "libmanduca_ils.so"
MAX_K = 128  # ILS_MAX_K
MAX_STARTS = 128  # ILS_MAX_STARTS
MAX_AXES = 4  # ILS_MAX_AXES: x, y, theta and --per-second's cycle time
VERSION = 2  # ILS_VERSION: a library of another version is not used
STATS = ("moves", "searches", "kicks", "pool_full")
ERRORS = {-1: "k outside [2, 128]", -2: "a start is not a circuit",
          -3: "a count or the number of axes out of range"}

_i32p, _f64p, _i64p = clib.I32P, clib.F64P, clib.I64P


@functools.lru_cache(maxsize=1)
def library() -> ctypes.CDLL | None:
    """The loaded library, or None (not built, another version, or switched off)."""
    lib = clib.load(LIB_PATH, "ils_version", VERSION)
    if lib is None:
        return None
    lib.ils_local_search.restype = ctypes.c_int
    lib.ils_local_search.argtypes = [ctypes.c_int, ctypes.c_int, _f64p, _f64p, _f64p, _i32p,
                                     ctypes.c_int, ctypes.c_int, ctypes.c_double]
    lib.ils_run.restype = ctypes.c_int
    lib.ils_run.argtypes = [ctypes.c_int, ctypes.c_int, _f64p, _f64p, _f64p, _i32p, _i32p,
                            ctypes.c_int,
                            ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_uint64,
                            ctypes.c_double, _i32p, _i32p, ctypes.c_int, _f64p, _i64p]
    return lib


def available(k: int, axes: int = 3) -> bool:
    return 2 <= k <= MAX_K and 1 <= axes <= MAX_AXES and library() is not None


def _lib() -> ctypes.CDLL:
    lib = library()
    if lib is None:
        raise RuntimeError(f"{LIB_PATH} is not loaded: run `make host-native` "
                           "(or unset MANDUCA_NO_NATIVE)")
    return lib


def _args(T: np.ndarray, a, b):  # noqa: N803
    T = np.ascontiguousarray(T, dtype=np.float64)
    a = np.ascontiguousarray(a, dtype=np.float64)
    b = np.ascontiguousarray(b, dtype=np.float64)
    if T.ndim != 3 or T.shape[1] != T.shape[2] or not a.shape == b.shape == (T.shape[0],):
        raise ValueError(f"native local search: T {T.shape} with weights {a.shape}, {b.shape}")
    return T, a, b


def _check(rc: int) -> int:
    if rc < 0:
        raise ValueError(f"native local search: {ERRORS.get(rc, rc)}")
    return rc


def local_search(T: np.ndarray, a, b, c, max_moves: int,  # noqa: N803
                 budget_s: float | None = None) -> np.ndarray:
    """Best-improvement local search from circuit c (at most max_moves moves, none
    after budget_s seconds). T: (axes, K, K), axes <= MAX_AXES."""
    lib = _lib()
    T, a, b = _args(T, a, b)
    k = T.shape[1]
    buf = np.zeros(k + 1, dtype=np.int32)
    buf[: len(c)] = c
    n = _check(lib.ils_local_search(k, T.shape[0], T, a, b, buf, len(c), max_moves,
                                    -1.0 if budget_s is None else max(budget_s, 0.0)))
    return buf[:n].astype(int)


def iterated_search(T: np.ndarray, a, b, starts: list[np.ndarray], restarts: int,  # noqa: N803
                    rounds: int, max_moves: int, seed: int, budget_s: float | None,
                    pool_cap: int = 512) -> tuple[list[tuple[int, ...]], float, dict]:
    """``ils_run``: the circuits of the best cost found (canonical, distinct, at most
    pool_cap), that cost, and the run's counters. budget_s None: no time limit."""
    lib = _lib()
    T, a, b = _args(T, a, b)
    k = T.shape[1]
    starts = starts[:MAX_STARTS]
    flat = np.concatenate([np.asarray(s, dtype=np.int32) for s in starts]) if starts else \
        np.zeros(1, dtype=np.int32)
    lens = np.array([len(s) for s in starts] or [0], dtype=np.int32)
    pool = np.zeros(pool_cap * k, dtype=np.int32)
    plen = np.zeros(pool_cap, dtype=np.int32)
    best = np.zeros(1)
    stats = np.zeros(len(STATS), dtype=np.int64)
    n = _check(lib.ils_run(k, T.shape[0], T, a, b, np.ascontiguousarray(flat), lens, len(starts),
                           restarts, rounds, max_moves, seed & (2**64 - 1),
                           -1.0 if budget_s is None else max(budget_s, 0.0),
                           pool, plen, pool_cap, best, stats))
    rows = [tuple(int(s) for s in pool[q * k: q * k + plen[q]]) for q in range(n)]
    return rows, float(best[0]), dict(zip(STATS, stats.tolist(), strict=True))
