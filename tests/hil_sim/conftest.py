"""Fixtures of the runner's tests.

``loopback_lib`` builds tests/hil_sim/loopback_sim.c, a stand-in for the library that
echoes every host byte after the wire delay: the runner's plumbing (pty, TCP, observer,
pacing, link faults, disconnect) is checked byte for byte with it. Tests of what the
firmware does use the real library (``make sim``), which ``real_lib`` insists on.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from tests.conftest import require_tool

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
REAL_LIB = ROOT / "build" / "sim" / "libmanduca_sim.so"


@pytest.fixture(scope="session")
def loopback_lib(tmp_path_factory: pytest.TempPathFactory) -> str:
    cc = require_tool("cc", "the runner's loopback tests (they build a stand-in library)")
    out = tmp_path_factory.mktemp("loopback") / "libloopback_sim.so"
    subprocess.run([cc, "-std=c11", "-Wall", "-Wextra", "-Werror", "-O2", "-fPIC", "-shared",
                    f"-I{ROOT / 'hil_sim' / 'csrc'}", str(HERE / "loopback_sim.c"), "-o", str(out)],
                   check=True)
    return str(out)


@pytest.fixture(scope="session")
def real_lib() -> str:
    if not REAL_LIB.exists():
        pytest.fail(f"{REAL_LIB} is not built: run `make sim` (make test does)")
    return str(REAL_LIB)


@pytest.fixture(autouse=True)
def sim_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Each test gets its own discovery directory, so it never sees other emulators."""
    d = tmp_path / "manduca-sim"
    monkeypatch.setenv("MANDUCA_SIM_DIR", str(d))
    return d


@pytest.fixture
def emu(real_lib: str):
    """The default emulated robot at 20x real time over its pty (fault and I2C tests)."""
    from hil_sim import Emulator

    with Emulator(speed=20) as e:
        yield e


@pytest.fixture
def host(emu):
    """A frame-level host on `emu`, handshake done."""
    from .framehost import FrameHost

    h = FrameHost(emu)
    h.ready(timeout_ms=1500)
    yield h
    h.close()
