"""Real-time pacing: N x real time, or free-running at speed 0.

The pacer maps device time to a wall-clock deadline. When the loop falls behind
(a stall: the machine was busy, a debugger paused it) by more than its slack it
moves the mapping forward instead of running fast to catch up: pacing never
bursts. The slack is at most 50 ms of wall time and at most
``MAX_CATCHUP_DEVICE_S`` of device time, so a catch-up never squeezes more device
time into a moment than a fifth of the firmware's default link watchdog (500 ms):
a host that kept its heartbeat up in wall time is never starved in device time.
Simulated time only moves when the loop steps it; the pacer only says how long
to sleep.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable

WALL_QUANTUM_S = 0.002  # a paced loop wakes about every 2 ms of wall time
FREE_CHUNK_TICKS = 10  # free-running: 10 ms of device time between I/O polls
MAX_CHUNK_TICKS = 20
MAX_SLACK_WALL_S = 0.05
MAX_CATCHUP_DEVICE_S = 0.1


def chunk_ticks(speed: float) -> int:
    """Device ticks (1 ms each) the loop steps between two looks at the links."""
    if speed <= 0:
        return FREE_CHUNK_TICKS
    return max(1, min(MAX_CHUNK_TICKS, int(round(speed * WALL_QUANTUM_S * 1000))))


class Pacer:
    """Says how long to sleep so that device time runs ``speed`` times wall time."""

    def __init__(self, speed: float, *, slack_s: float | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if speed < 0:
            raise ValueError(f"speed {speed} is negative")
        self.speed = float(speed)
        self._fixed_slack = slack_s
        self.slack_s = self._slack()
        self._clock = clock
        self._wall0 = clock()
        self._dev0 = 0.0
        self.stalls = 0  # times the mapping was moved forward after falling behind
        # the latest stalls: (wall time, device seconds the clock fell behind its line)
        self.stall_log: deque[tuple[float, float]] = deque(maxlen=256)

    def rebase(self, device_s: float) -> None:
        """From now on, ``device_s`` corresponds to the present wall time."""
        self._wall0 = self._clock()
        self._dev0 = device_s

    def set_speed(self, speed: float, device_s: float) -> None:
        if speed < 0:
            raise ValueError(f"speed {speed} is negative")
        self.speed = float(speed)
        self.slack_s = self._slack()
        self.rebase(device_s)

    def _slack(self) -> float:
        if self._fixed_slack is not None:
            return self._fixed_slack
        if self.speed <= 0:
            return MAX_SLACK_WALL_S
        return min(MAX_SLACK_WALL_S, MAX_CATCHUP_DEVICE_S / self.speed)

    def deadline(self, device_s: float) -> float:
        """Wall time at which device time ``device_s`` is due."""
        return self._wall0 + (device_s - self._dev0) / self.speed

    def sleep_for(self, device_s: float) -> float:
        """Seconds to sleep before stepping past ``device_s``; 0 when free-running.

        Falling behind by more than the slack rebases the mapping (no catch-up burst)."""
        if self.speed <= 0:
            return 0.0
        wait = self.deadline(device_s) - self._clock()
        if wait < -self.slack_s:
            self.stalls += 1
            self.stall_log.append((self._clock(), -wait * self.speed))
            self.rebase(device_s)
            return 0.0
        return max(0.0, wait)
