"""The device clock model: u32 unwrap, rate and offset fit, device-time waits."""

from __future__ import annotations

import pytest

from host.clock import U32, DeviceClock, unwrap


def test_unwrap_picks_the_nearest_wrap() -> None:
    assert unwrap(5, 5.0, U32) == 5
    assert unwrap(10, U32 + 3.0, U32) == U32 + 10  # just after a wrap
    assert unwrap(U32 - 10, U32 + 3.0, U32) == U32 - 10  # just before it
    assert unwrap(U32 - 10, 2 * U32 + 5.0, U32) == 2 * U32 - 10


@pytest.mark.parametrize("rate", [1.0, 20.0, 0.5])
def test_rate_and_offset_from_samples(rate: float) -> None:
    c = DeviceClock()
    for i in range(30):
        host = 100.0 + i * 0.02
        c.observe(host, 7.0 + rate * (host - 100.0))
    assert c.rate_known
    assert c.rate == pytest.approx(rate, rel=1e-6)
    assert c.device_at(101.0) == pytest.approx(7.0 + rate, rel=1e-6)
    assert c.host_seconds(rate) == pytest.approx(1.0)


def test_rate_unknown_with_one_sample_assumes_one() -> None:
    c = DeviceClock()
    c.observe(5.0, 1.0)
    assert not c.rate_known and c.rate == 1.0
    assert c.device_at(6.0) == pytest.approx(2.0)


def test_telemetry_stamps_unwrap_across_the_u32_wrap() -> None:
    c = DeviceClock()
    start_us = U32 - 50_000  # 50 ms before the wrap, 71.6 min into the run
    for i in range(20):
        host = 10.0 + i * 0.011
        t_us = int(start_us + (host - 10.0) * 1e6) % U32
        got = c.observe_u32_us(host, t_us)
        assert got == pytest.approx((start_us + (host - 10.0) * 1e6) / 1e6, abs=1e-6)


def test_device_reset_restarts_the_fit() -> None:
    c = DeviceClock()
    for i in range(5):
        c.observe(i * 0.02, 100.0 + i * 0.02)
    c.observe(0.2, 0.001)  # the device clock went back: it was reset
    assert c.samples == 1 and not c.rate_known


def test_a_reset_soon_after_boot_is_seen_though_the_stamps_still_grow() -> None:
    c = DeviceClock()
    for i in range(5):
        c.observe(i * 0.02, 0.1 + 20.0 * i * 0.02)  # 20x, the last stamp at 1.7 s
    # rebooted at host 0.21; the first answer since, at 0.3, stamps 1.8 s: past the last
    # stamp, but the model expected 6.1
    c.observe(0.3, 1.8)
    assert c.samples == 1 and not c.rate_known
    c.observe(0.32, 2.2)
    assert c.rate == pytest.approx(20.0)
    assert c.device_at(0.35) == pytest.approx(2.8)


def test_a_stall_is_not_a_reset() -> None:
    c = DeviceClock()
    for i in range(5):
        c.observe(i * 0.02, 10.0 + 20.0 * i * 0.02)
    c.observe(0.2, 12.0)  # the emulator fell 2 s behind its line: slower, not restarted
    assert c.samples == 6 and c.rate_known


class _FakeTime:
    """time.monotonic / time.sleep on a clock of its own: sleeping moves it, nothing else."""

    def __init__(self, now: float) -> None:
        self.now = now
        self.sleeps: list[float] = []

    def monotonic(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        assert len(self.sleeps) < 100, "wait_device does not converge"
        self.now += seconds


def test_wait_device_uses_the_measured_rate(monkeypatch: pytest.MonkeyPatch) -> None:
    fake = _FakeTime(0.0)  # near 0 a float resolves the last femtoseconds of the wait
    monkeypatch.setattr("host.clock.time", fake)
    c = DeviceClock()
    for i in range(3):  # a device running 50x faster than host time
        h = fake.now - 0.04 + i * 0.02
        c.observe(h, 50.0 * h)
    assert c.rate == pytest.approx(50.0)
    start = fake.now
    c.wait_device(2.0)  # 2 device seconds = 40 ms of host time at 50x
    assert fake.now - start == pytest.approx(0.04, abs=1e-9)
    assert all(s <= 0.05 for s in fake.sleeps)  # in steps of at most poll_s, re-reading
    assert c.now() >= 2.0  # never early


class _AheadClock:
    """A clock model that runs ahead of the device (as when an emulator stalls)."""

    def __init__(self, dev_times: list[float], ahead: float) -> None:
        self.dev_times, self.ahead = dev_times, ahead

    def now(self) -> float:
        return self.dev_times[0] + self.ahead

    def wait_device(self, seconds: float) -> None:
        self.dev_times[0] += seconds / 2  # the device only does half of what was waited


def _device_on(clock: _AheadClock, stuck: bool = False):
    from types import SimpleNamespace

    from host.device import Device

    dev = Device.__new__(Device)
    dev.link = SimpleNamespace(clock=clock)
    if stuck:
        clock.wait_device = lambda seconds: None  # type: ignore[method-assign]
    def ping() -> float:  # a PONG: the round trip itself takes 1 ms of device time
        if not stuck:
            clock.dev_times[0] += 0.001
        return clock.dev_times[0]

    dev._device_now = ping  # type: ignore[method-assign]
    return dev


def test_wait_device_never_returns_early_when_the_model_runs_ahead() -> None:
    """Regression: with the model 0.5 s ahead of a device that lags, wait_device gave up
    after 10 PINGs and returned 0.2 s early (seen in CI on a busy machine)."""
    t = [5.0]
    _device_on(_AheadClock(t, ahead=0.5)).wait_device(1.0)
    assert t[0] >= 6.0


def test_wait_device_on_a_stuck_device_clock_says_so() -> None:
    from host.errors import DeviceError

    t = [5.0]
    with pytest.raises(DeviceError, match="did not reach"):
        _device_on(_AheadClock(t, ahead=0.5), stuck=True).wait_device(1.0)
