"""The fake device and pose source the learning CLI tests run against."""

import pytest

import host.cli.gait_cmds as gait_cmds
import host.cli.learn_cmds as learn_cmds
from host.pose import register
from tests.learning.fakes import FakeDevice, FakePose


@pytest.fixture
def fake_seed() -> int:
    """The fake device's noise seed; a test module overrides it for other draws."""
    return 1


@pytest.fixture
def fake(monkeypatch, fake_seed):
    dev = FakeDevice(noise=0.3, seed=fake_seed)
    monkeypatch.setattr(learn_cmds, "open_device", lambda args: dev)
    monkeypatch.setattr(gait_cmds, "open_device", lambda args: dev)
    register("fake", lambda arg, **_: FakePose(dev), "fake")
    return dev
