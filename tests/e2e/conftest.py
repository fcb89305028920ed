"""End-to-end helpers: a fast emulator and the learner as a subprocess."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
E2E_SPEED = float(os.environ.get("MANDUCA_E2E_SPEED", "40"))  # x real time


@pytest.fixture
def fast_emulator(request):
    """midline-s on the table, seed 1, fast (the tests wait in device time)."""
    if request.config.getoption("--port"):
        pytest.skip("needs the emulator's ground truth; running against a real board (--port)")
    from hil_sim import Emulator

    params = {"speed": E2E_SPEED, **(getattr(request, "param", None) or {})}
    with Emulator(**params) as emu:
        from host.cli.common import relax_link_watchdog
        from host.device import Device

        with Device.open(emu.serial_url) as dev:  # as the demo does at this speed
            relax_link_watchdog(dev, params["speed"])
        yield emu


def manduca(*args: str, **kw) -> subprocess.Popen:
    """Start the manduca CLI in a subprocess."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen([sys.executable, "-m", "host.cli.main", *args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, **kw)
