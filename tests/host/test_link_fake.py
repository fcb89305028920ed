"""Link and device API against a small fake device on a pty (protocol-level test double).

The fake covers what the emulator cannot: an INFO from another schema, a device
that never answers, replies lost after execution, garbage between frames.
"""

from __future__ import annotations

import io
import os
import random
import threading
import time

import numpy as np
import pytest

import protocol
from host.device import Device, NackError, VersionMismatchError
from host.errors import DeviceError, UsageError
from host.link import Event, Link
from tests.host.fakedev import FakeDevice


def test_retry_uses_the_same_seq_and_executes_once() -> None:
    with FakeDevice(speed=20, lose_replies=0) as fd, Device.open(fd.path) as dev:
        # SET_STATE runs, but its first two replies are lost (only its: the link's
        # background clock PINGs must not take one of them)
        fd.lose_of = "SET_STATE"
        fd.lose_replies = 2
        tr = dev.set_state("10")
        assert tr.ok and tr.to_state == "10"
        assert fd.motion_commands == 1
        # two lost replies make two retries at least; a loaded machine can delay the
        # third reply past the timeout and make one more (seen in CI-like runs, as are
        # background PINGs retried late, hence the duplicates counted per request):
        # every try is the same seq, and only the first one runs
        seqs = [s for n, s in fd.seqs if n == "SET_STATE"]
        dups = fd.duplicate_names.count("SET_STATE")
        assert dups >= 2 and len(seqs) == dups + 1
        assert len(set(seqs)) == 1
        assert dev.link.counters["retries"] >= dups


def test_a_transition_wait_goes_by_the_device_clock_when_the_model_lags() -> None:
    # the device clock jumps 10 s ahead of the host's model (an emulator's pace can
    # change: the demo measured its model 5 s behind), then a transition takes 1 s:
    # the 3 s wait is 3 s on the device's clock, not 3 s past the model's lagging now
    with FakeDevice(speed=1.0) as fd, Device.open(fd.path) as dev:
        fd.transition_s = 1.0
        fd.jump(10.0)
        t0 = time.monotonic()
        tr = dev.set_state("10", timeout_s=3.0)
        assert tr.ok and tr.to_state == "10"
        assert time.monotonic() - t0 >= 0.9  # it waited for the transition's event


def test_a_transition_that_outlasts_its_wait_is_reported() -> None:
    with FakeDevice(speed=1.0) as fd, Device.open(fd.path) as dev:
        fd.transition_s = 5.0
        with pytest.raises(DeviceError, match="still transition after 1.0 s"):
            dev.set_state("10", timeout_s=1.0)


def test_a_silent_port_gives_one_clear_error_quickly() -> None:
    with FakeDevice(answer=False) as fd:
        t0 = time.monotonic()
        with pytest.raises(DeviceError) as e:
            Device.open(fd.path)
        assert time.monotonic() - t0 < 5.0
    assert "no manduca device answered" in str(e.value)
    assert "make flash" in e.value.hint and "manduca sim" in e.value.hint


@pytest.mark.parametrize("override, words", [
    ({"schema_hash": 0xDEADBEEF}, ["0xdeadbeef", f"0x{protocol.SCHEMA_HASH:08x}"]),
    ({"proto_version": 7}, ["version 7", f"version {protocol.PROTO_VERSION}"]),
])
def test_handshake_refuses_another_schema(override: dict, words: list[str]) -> None:
    with FakeDevice(info=override) as fd, pytest.raises(VersionMismatchError) as e:
        Device.open(fd.path)
    for w in words:
        assert w in str(e.value)
    assert "make flash" in e.value.hint


def test_handshake_names_a_schema_whose_info_does_not_decode() -> None:
    with FakeDevice(raw_info=bytes(range(40))) as fd, pytest.raises(VersionMismatchError) as e:
        Device.open(fd.path)
    assert "frames do not decode" in str(e.value)
    assert f"0x{protocol.SCHEMA_HASH:08x}" in str(e.value)
    assert "make flash" in e.value.hint


def test_nonexistent_port_is_a_usage_error() -> None:
    with pytest.raises(UsageError) as e:
        Device.open("/dev/does-not-exist-manduca")
    assert "cannot open port /dev/does-not-exist-manduca" in str(e.value)
    assert "manduca ports" in e.value.hint


def test_reader_survives_garbage_on_the_line() -> None:
    with FakeDevice(speed=20, garbage_every=1) as fd, Device.open(fd.path) as dev:
        rng = random.Random(3)
        for _ in range(20):
            os.write(fd.master, bytes(rng.randrange(256) for _ in range(500)))
            dev.ping()
        for _ in range(50):
            dev.ping()
        c = dev.link.counters
        assert c["failed_requests"] == 0
        assert c["crc_errors"] + c["cobs_errors"] + c["oversize"] + c["unknown_msg"] > 0
        assert dev.link._reader is not None and dev.link._reader.is_alive()


def test_nack_carries_code_name_and_hint() -> None:
    with FakeDevice(speed=20) as fd, Device.open(fd.path) as dev, \
            pytest.raises(NackError) as e:  # the host's range check is skipped on purpose
        dev._call("SET_CONFIG", {"param": 2, "mech": 1, "value": 99.0})
    err = e.value
    assert err.code == 3 and err.name == "out_of_range"
    assert "outside its valid range" in str(err) and "field value" in str(err)
    assert "manduca config get" in err.hint
    assert err.exit_code == 1


def test_config_range_and_names_are_checked_before_sending() -> None:
    with FakeDevice(speed=20) as fd, Device.open(fd.path) as dev:
        n = len(fd.received)
        with pytest.raises(UsageError, match="out of range -45..60 deg"):
            dev.config.set("psi_star", 61)
        with pytest.raises(UsageError, match="no configuration parameter 'nope'"):
            dev.config.get("nope")
        with pytest.raises(UsageError, match="whole number"):
            dev.config.set("mech_type", 0.5)
        with pytest.raises(UsageError, match=r"telemetry_rate must be a whole number \(Hz\)"):
            dev.config.set("telemetry_rate", 0.5)
        with pytest.raises(UsageError, match=r"watchdog_ms must be a whole number \(ms\)"):
            dev.config.set("watchdog_ms", 50.7)
        with pytest.raises(UsageError, match="mechanism 3 does not exist"):
            dev.config.set("psi_star", 5, mech=3)
        assert [x for x in fd.received[n:] if x != "HEARTBEAT" and x != "PING"] == []
        assert dev.config.set("psi_star", 12.5, mech=1) == 12.5
        assert dev.config.get("psi_star") == {1: 12.5, 2: 10.0}


def test_trace_prints_every_frame_in_hex_and_decoded() -> None:
    out = io.StringIO()
    with FakeDevice(speed=20) as fd, Device.open(fd.path, trace=True, trace_file=out) as dev:
        dev.ping()
    text = out.getvalue()
    assert "-> HELLO" in text and "<- INFO" in text and "-> PING" in text and "<- PONG" in text
    line = next(ln for ln in text.splitlines() if "<- PONG" in ln)
    assert "dev" in line and "token" in line and line.rstrip().endswith("00")


def _jitter(dev: Device, fd: FakeDevice) -> tuple[float, float]:
    """This run's jitter: (err, rate_tol). err is the largest error of the clock model's
    samples against the fake's own clock, device s (the host stamps a PONG at the middle of
    its round trip); rate_tol what err allows the least-squares slope through them
    (err x sum |h - mean| / sum (h - mean)^2), doubled for the model's outlier cut."""
    s = list(dev.link.clock._samples)
    err = max(abs(x.device_s - fd.device_s_at(x.host_s)) for x in s)
    h = np.array([x.host_s for x in s])
    d = h - h.mean()
    return err, 2 * err * float(np.abs(d).sum() / (d ** 2).sum())


@pytest.mark.parametrize("speed", [1.0, 20.0])
def test_heartbeat_follows_device_time(speed: float) -> None:
    """Once the clock has a window of samples (the heartbeat thread's clock PINGs, every
    0.5 s), the rate is the fake's within this run's jitter, the heartbeat period is a
    fifth of the 0.5 s watchdog in device time at that rate, and the heartbeats keep the
    watchdog fed without coming faster than the period (counted in the fake's time)."""
    with FakeDevice(speed=speed) as fd, Device.open(fd.path) as dev:
        dev.wait_device(0.6 * speed)
        rate = dev.link.clock.rate
        err, rate_tol = _jitter(dev, fd)
        assert rate == pytest.approx(speed, abs=rate_tol), (rate, err)
        assert dev.link.heartbeat_period() == pytest.approx(0.1 / rate, rel=1e-9)
        mark = len(fd.received_us)
        dev.wait_device(1.0 * speed)
        frames = fd.received_us[mark:]
    beats = [t / 1e6 for name, t in frames if name == "HEARTBEAT"]
    gaps = np.diff([t / 1e6 for _, t in frames])
    assert len(beats) >= 2
    # never faster than the period: a heartbeat goes once `period` of host time passed
    # since the last frame sent (0.1 x speed / rate device s); each arrives up to err (the
    # jitter of a PONG's half round trip) early or late, and the median spacing is robust
    # to the odd late stamp of a busy machine
    spacing = 0.1 * speed / rate - 2 * err
    assert float(np.median(np.diff(beats))) >= spacing, (np.diff(beats), spacing)
    if speed == 1.0:  # the watchdog (0.5 device s) always fed; at 20x it is 25 ms of wall
        assert gaps.max() < 0.5, gaps.max()


def test_event_queue_overflow_is_counted_not_silent() -> None:
    link = Link("loop://")
    sub = link.subscribe(["LOG"], maxsize=2)
    for i in range(5):
        sub.put(Event("LOG", {"text": str(i)}, i, 0.0))
    assert sub.overflow == 3 and link.counters["event_overflow"] == 3
    assert [e.fields["text"] for e in sub.drain()] == ["3", "4"]


def test_loop_url_opens_and_unanswered_requests_fail_clearly() -> None:
    with Link("loop://", timeout=0.02, retries=2, budget=0.0).open() as link:
        with pytest.raises(DeviceError, match="no answer to PING .* after 3 tries"):
            link.request("PING", {"token": 1})
        assert link.counters["unexpected_frames"] == 3  # loop:// echoes our own requests


def test_requests_from_many_threads_are_serialised() -> None:
    with FakeDevice(speed=20) as fd, Device.open(fd.path) as dev:
        errors: list[BaseException] = []

        def work() -> None:
            try:
                for _ in range(30):
                    dev.ping()
            except BaseException as e:  # pragma: no cover - reported below
                errors.append(e)

        threads = [threading.Thread(target=work) for _ in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        c = dev.link.counters
        assert not errors and c["failed_requests"] == 0
        assert c["stale_responses"] <= c["retries"]  # a late answer to a retried try


def test_reconnect_through_the_symlink_and_report_the_gap(tmp_path) -> None:
    link = str(tmp_path / "ttyFAKE")
    with FakeDevice(speed=20, symlink=link) as fd, Device.open(link) as dev:
        dev.ping()
        fd.unplug(0.3)
        time.sleep(0.05)
        assert dev.ping() > 0  # waits for the port, redoes HELLO, then answers
        c = dev.link.counters
        assert c["disconnects"] == 1 and c["reconnects"] == 1
        gap = dev.link.gaps[0]
        assert 0.25 <= gap.host_s < 2.0
        assert gap.device_s is not None and gap.device_s > 4.0  # 0.3 s at 20x
        assert len({s for n, s in fd.seqs if n == "HELLO"}) == 2  # retries share a seq
        assert dev.set_state("01").ok


def test_a_reflashed_device_after_a_replug_is_refused(tmp_path) -> None:
    link = str(tmp_path / "ttyFAKE")
    with FakeDevice(speed=20, symlink=link) as fd, Device.open(link) as dev:
        fd.info_overrides = {"schema_hash": 0x12345678}  # other firmware after the replug
        fd.unplug(0.1)
        time.sleep(0.02)
        with pytest.raises(VersionMismatchError, match="0x12345678"):
            dev.ping()
        with pytest.raises(VersionMismatchError):  # and it stays refused
            dev.status()


def test_gait_and_telemetry_arguments_are_checked_before_sending() -> None:
    with FakeDevice(speed=20) as fd, Device.open(fd.path) as dev:
        n = len(fd.received)
        with pytest.raises(UsageError, match="1..16 states"):
            dev.run_gait(["10", "01"] * 9, cycles=1)
        with pytest.raises(UsageError, match="cycles must be 0..65535"):
            dev.run_gait(["10", "01"], cycles=-1)
        with pytest.raises(UsageError, match="dwell must be 0..10 s"):
            dev.run_gait(["10", "01"], cycles=1, dwell_s=11)
        with pytest.raises(UsageError, match="not a state"):
            dev.run_gait(["10", "2"], cycles=1)
        with pytest.raises(UsageError, match="out of range 1..1000 Hz"):
            dev.telemetry(0)
        sent = [x for x in fd.received[n:] if x not in ("HEARTBEAT", "PING")]
        assert sent == []


class _WriteFails:
    """A port that reads nothing and fails every write (unplugged mid-write)."""

    in_waiting = 0

    def read(self, n: int) -> bytes:
        time.sleep(0.005)
        return b""

    def write(self, data: bytes) -> int:
        import serial

        raise serial.SerialException("device reports readiness to write but returned no data")

    def close(self) -> None:
        pass


def test_a_failed_write_drops_the_port_without_deadlocking() -> None:
    """Regression: _write held the write lock while _lost took it again (a Lock, not
    re-entrant), so a write that failed before the reader noticed the unplug hung the
    caller, the reader and the heartbeat for good."""
    from host.link import _Disconnected

    with Link("loop://", timeout=0.02, retries=0, budget=0.0).open() as link:
        link.reconnect_enabled = False
        broken = _WriteFails()
        with link._wlock:
            link._ser = broken
        out: list[BaseException | None] = []

        def write() -> None:
            try:
                link._write(b"\x00")
                out.append(None)
            except BaseException as e:  # noqa: BLE001 - the test inspects it
                out.append(e)

        t = threading.Thread(target=write, daemon=True)
        t.start()
        t.join(5.0)
        assert not t.is_alive(), "the failed write deadlocked"
        assert out and isinstance(out[0], _Disconnected)
        assert link.counters["disconnects"] == 1
        assert link._ser is None
