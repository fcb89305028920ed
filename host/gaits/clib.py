"""Loading the host's C libraries (``make host-native``) through ctypes: the array
types their functions take, and a loader that refuses a library of another version."""

from __future__ import annotations

import ctypes
import os
from pathlib import Path

import numpy as np

I32P = np.ctypeslib.ndpointer(np.int32, flags="C_CONTIGUOUS")
F64P = np.ctypeslib.ndpointer(np.float64, flags="C_CONTIGUOUS")
U8P = np.ctypeslib.ndpointer(np.uint8, flags="C_CONTIGUOUS")
I64P = np.ctypeslib.ndpointer(np.int64, flags="C_CONTIGUOUS")


def load(path: Path, version_symbol: str, version: int) -> ctypes.CDLL | None:
    """The library at ``path``, or None: not built, ``version_symbol()`` is not
    ``version``, or MANDUCA_NO_NATIVE is set (the pure-Python paths then run)."""
    if os.environ.get("MANDUCA_NO_NATIVE"):
        return None
    try:
        lib = ctypes.CDLL(str(path))
    except OSError:
        return None
    fn = getattr(lib, version_symbol)
    fn.restype = ctypes.c_int
    return lib if fn() == version else None
