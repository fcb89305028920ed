"""Device clock model: what time is it on the device, and how fast does its clock run?

Device time is the truth (DESIGN.md, "Time"). An emulator may run 20x faster than
real time, a board runs at 1x with a few ppm of drift. The host learns the mapping

    device_s = offset + rate * (host_s - host_ref)

from timestamped answers: PONG.device_us and INFO.device_us (the sample's host time
is the midpoint of the request and its answer) and TELEMETRY.t_us (a u32 that wraps
every 71.6 min; it is unwrapped against the model's prediction). ``rate`` is a least
squares slope over a window of recent samples; until two samples span enough time it
is assumed to be 1.0. A sample whose stamp goes back, or lies below half the model's
prediction, is a device reset: the window starts again. Host timeouts about device
behaviour are written in device seconds and converted with
:meth:`DeviceClock.host_seconds`.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass

U32 = 1 << 32
_WINDOW = 64  # samples kept for the fit
_MIN_SPAN_S = 0.005  # host seconds two samples must span before the rate is trusted
_MIN_GAP_S = 0.01  # host seconds between samples kept (decimates 1 kHz telemetry)
_MAX_RATE = 10_000.0
_MIN_RATE = 1e-3


def unwrap(raw: int, predicted: float, modulus: int) -> int:
    """The non-negative integer congruent to ``raw`` mod ``modulus`` closest to ``predicted``."""
    base = max(0, round((predicted - raw) / modulus))
    return raw + base * modulus


@dataclass(frozen=True)
class ClockSample:
    host_s: float  # time.monotonic() of the sample
    device_s: float  # device clock at that instant


def _line(s: list[ClockSample]) -> tuple[float, float, float] | None:
    """Least squares: (slope, mean device, mean host), None if degenerate."""
    n = len(s)
    mh = sum(x.host_s for x in s) / n
    md = sum(x.device_s for x in s) / n
    sxx = sum((x.host_s - mh) ** 2 for x in s)
    if sxx <= 0:
        return None
    sxy = sum((x.host_s - mh) * (x.device_s - md) for x in s)
    return sxy / sxx, md, mh


class DeviceClock:
    """Thread-safe linear model of the device clock against ``time.monotonic()``."""

    def __init__(self, window: int = _WINDOW) -> None:
        self._lock = threading.Lock()
        self._samples: deque[ClockSample] = deque(maxlen=window)
        self._offset = 0.0  # device seconds at host_ref
        self._ref = time.monotonic()
        self._rate = 1.0
        self._rate_known = False

    # ------------------------------------------------------------------ feeding

    def observe(self, host_s: float, device_s: float) -> None:
        """Add one (host time, device time) pair and refit."""
        with self._lock:
            if self._samples and (device_s < self._samples[-1].device_s - 0.001 or (
                    self._rate_known and device_s < 0.5 * self._predict(host_s))):
                # device stamps only grow: going back is a reset, and so is a clock at less
                # than half of where it should be (a reset soon after boot, whose new clock
                # has passed the last stamp before the first answer since; a stall cannot
                # halve a clock, and a false alarm only restarts the fit)
                self._samples.clear()
                self._rate_known = False
            if len(self._samples) >= 2 and host_s - self._samples[-1].host_s < _MIN_GAP_S:
                return  # keep the window long in time: one sample per _MIN_GAP_S
            self._samples.append(ClockSample(host_s, device_s))
            self._fit()

    def observe_u32_us(self, host_s: float, t_us: int) -> float:
        """Unwrap a u32 microsecond stamp (TELEMETRY.t_us), observe it, return device s."""
        device_s = self.unwrap_us(t_us, host_s)
        self.observe(host_s, device_s)
        return device_s

    def unwrap_us(self, t_us: int, host_s: float | None = None) -> float:
        """Device seconds of a u32 microsecond stamp, without observing it."""
        predicted = self.device_at(host_s if host_s is not None else time.monotonic()) * 1e6
        return unwrap(t_us, predicted, U32) / 1e6

    def unwrap_ms(self, t_ms: int, host_s: float | None = None) -> float:
        """Device seconds of a u32 millisecond stamp (STATUS/TRANSITION_DONE.t_ms)."""
        predicted = self.device_at(host_s if host_s is not None else time.monotonic()) * 1e3
        return unwrap(t_ms, predicted, U32) / 1e3

    def reset(self) -> None:
        """Forget everything (a new device, or the device was reset)."""
        with self._lock:
            self._samples.clear()
            self._rate_known = False
            self._rate = 1.0

    def _fit(self) -> None:
        s = list(self._samples)
        self._ref = s[-1].host_s
        if len(s) >= 2 and s[-1].host_s - s[0].host_s >= _MIN_SPAN_S:
            kept = s
            fit = _line(s)
            if fit is not None and len(s) >= 5:  # drop outliers (a late wake-up), refit
                res = [abs(x.device_s - (fit[1] + fit[0] * (x.host_s - fit[2]))) for x in s]
                cut = max(3.0 * sorted(res)[len(res) // 2], 1e-6)
                kept = [x for x, r in zip(s, res, strict=True) if r <= cut]
                refit = _line(kept) if len(kept) >= 2 else None
                if refit is not None and kept[-1].host_s - kept[0].host_s >= _MIN_SPAN_S:
                    fit = refit
                else:
                    kept = s
            if fit is not None:
                rate, md, mh = fit
                self._rate = min(max(rate, _MIN_RATE), _MAX_RATE)
                self._rate_known = True
                # the rate comes from the whole window; the offset follows the newest
                # samples (median residual), so a change of pace is tracked at once
                newest = sorted(x.device_s - (md + self._rate * (x.host_s - mh))
                                for x in kept[-4:])
                self._offset = md + self._rate * (self._ref - mh) + newest[len(newest) // 2]
                return
        self._offset = s[-1].device_s + self._rate * (self._ref - s[-1].host_s)

    # ------------------------------------------------------------------ reading

    @property
    def rate(self) -> float:
        """Device seconds per host second (1.0 until measured)."""
        return self._rate

    @property
    def rate_known(self) -> bool:
        return self._rate_known

    @property
    def synced(self) -> bool:
        """At least one sample seen."""
        return bool(self._samples)

    @property
    def samples(self) -> int:
        return len(self._samples)

    def device_at(self, host_s: float) -> float:
        """Device seconds at a host monotonic time."""
        with self._lock:
            return self._predict(host_s)

    def _predict(self, host_s: float) -> float:
        return self._offset + self._rate * (host_s - self._ref)

    def now(self) -> float:
        """Device seconds now, extrapolated from the model."""
        return self.device_at(time.monotonic())

    def host_seconds(self, device_s: float) -> float:
        """Host seconds that ``device_s`` device seconds take, at the measured rate."""
        return device_s / self._rate

    def wait_device(self, seconds: float, stop: threading.Event | None = None,
                    poll_s: float = 0.05) -> None:
        """Sleep until the device clock advanced by ``seconds`` (re-reading the rate as it
        is refined). Returns early if ``stop`` is set."""
        target = self.now() + seconds
        while True:
            left = target - self.now()
            if left <= 0:
                return
            dt = min(self.host_seconds(left), poll_s)
            if stop is not None:
                if stop.wait(dt):
                    return
            else:
                time.sleep(dt)
