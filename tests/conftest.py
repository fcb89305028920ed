"""Shared pytest options and fixtures.

``--port`` runs the end-to-end tests against a real board (e.g. /dev/ttyACM0)
instead of the emulator; tests that need the emulator's ground truth or fault
injection are skipped then, with the reason. A real board is one device, so
``--port`` refuses pytest-xdist workers (``-n 0``). Missing tools skip loudly, or fail
with the package to install when MANDUCA_REQUIRE_TOOLS=1 (CI, .ci/run).
"""

from __future__ import annotations

import os
import shutil
import signal
from typing import NoReturn

import pytest
from hypothesis import settings

# no per-example deadline: speed is for `make bench`, and pytest-xdist's workers share the
# cores, so a cheap example can still stall past hypothesis's default 200 ms
settings.register_profile("manduca", deadline=None)
settings.load_profile("manduca")

# Tests press Ctrl-C on CLI subprocesses (SIGINT) and expect what a user gets. A shell that
# starts `make test` in the background without job control (`make test &` in a script, as
# tests/tools/stress.sh and CI wrappers may) hands it SIGINT ignored; every child inherits
# that through exec, and Python then never raises KeyboardInterrupt, so the signal would
# be lost. exec resets a handler (not an ignore) to the default: take the default here.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--port", default=None,
                     help="serial port of a real board; default: start the emulator")
    parser.addoption("--sim-speed", type=float, default=20.0,
                     help="emulator speed factor for end-to-end tests (default 20)")


def pytest_configure(config: pytest.Config) -> None:
    jobs = getattr(config.option, "numprocesses", None)  # pytest-xdist's -n
    if config.getoption("--port") and jobs not in (None, 0):
        raise pytest.UsageError(f"--port drives one real board, so it cannot be shared by "
                                f"-n {jobs} workers: run it in one process (-n 0)")


@pytest.fixture(scope="session")
def board_port(request: pytest.FixtureRequest) -> str | None:
    return request.config.getoption("--port")


@pytest.fixture
def emulator(request: pytest.FixtureRequest):
    """A fresh emulator (midline-s on the table, seed 1) for one test."""
    if request.config.getoption("--port"):
        pytest.skip("needs the emulator's ground truth; running against a real board (--port)")
    from hil_sim import Emulator

    params = getattr(request, "param", {}) or {}
    params.setdefault("speed", request.config.getoption("--sim-speed"))
    with Emulator(**params) as emu:
        yield emu


# The Debian packages that bring each tool (the Makefile's SYS_PACKAGES installs them).
TOOL_PACKAGES = {
    "arm-none-eabi-gcc": "gcc-arm-none-eabi libnewlib-arm-none-eabi",
    "arm-none-eabi-size": "binutils-arm-none-eabi",
    "qemu-system-arm": "qemu-system-arm",
    "clang": "clang",
    "valgrind": "valgrind",
    "cc": "gcc",
    "make": "make",
}


def tools_required() -> bool:
    """MANDUCA_REQUIRE_TOOLS=1 (set by .ci/run): a missing tool fails instead of skipping."""
    return os.environ.get("MANDUCA_REQUIRE_TOOLS", "0") not in ("", "0")


def missing_tool(what: str, package: str) -> NoReturn:
    """Fail (MANDUCA_REQUIRE_TOOLS) or skip loudly: `what` is untested without `package`."""
    if tools_required():
        pytest.fail(f"{what} (MANDUCA_REQUIRE_TOOLS is set, so this is a failure); "
                    f"hint: apt-get install {package}", pytrace=False)
    pytest.skip(f"SKIPPED LOUDLY: {what} (make test installs it with apt-get when run "
                f"as root: apt-get install {package})")


def require_tool(name: str, why: str) -> str:
    """Path of a command-line tool, or a loud skip naming it, its package and what it is for
    (a failure under MANDUCA_REQUIRE_TOOLS=1)."""
    path = shutil.which(name)
    if path is None:
        missing_tool(f"`{name}` is not installed, so {why} is not tested",
                     TOOL_PACKAGES.get(name, name))
    return path


def pytest_report_header(config: pytest.Config) -> list[str]:
    lines = []
    for tool, what in [("arm-none-eabi-gcc", "firmware cross-build"),
                       ("qemu-system-arm", "QEMU smoke test"),
                       ("clang", "libFuzzer"), ("valgrind", "callgrind figures")]:
        if shutil.which(tool) is None:
            lines.append(f"!!! NOTICE: {tool} missing: {what} tests will be SKIPPED")
    return lines
