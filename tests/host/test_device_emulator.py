"""The device API against the emulator over a real pty (every call of BRIEF contract 7)."""

from __future__ import annotations

import io
import math
import time
from dataclasses import dataclass

import numpy as np
import pytest

import protocol
from host.device import Device, GaitDone, NackError, TelemetryCsv, Transition
from host.errors import UsageError

pytestmark = pytest.mark.e2e


@pytest.fixture
def dev(emulator):
    with Device.open(emulator.serial_url) as d:
        # At 20x the default 500 ms watchdog leaves the host 25 ms of wall time, and these
        # tests share two CPUs (and the GIL) with the in-process emulator; a scheduling
        # stall, or the pacer catching up after one, would end a gait with `watchdog`.
        # The watchdog itself is tested in test_reliability.py at its default.
        d.config.set("watchdog_ms", 2000)
        yield d


def test_info_matches_the_host_schema(dev: Device, emulator) -> None:
    i = dev.info
    assert i.proto_version == protocol.PROTO_VERSION and i.schema_hash == protocol.SCHEMA_HASH
    assert i.mechanisms == 2 and i.behaviours == 2
    assert i.mech_types == ["virtual_grip", "virtual_grip"]
    assert "emulated" in i.capabilities
    assert i.board and i.serial and i.fw_version.count(".") == 2


@dataclass
class Track:
    """The model against the emulator over a run of PINGs, with this run's own jitter."""

    rate: float  # device s per wall s: a least-squares line through the emulator's clock
    jitter: float  # device s: how far the model's own samples stray from a straight line
    pace: float  # device s: how far the emulator's clock strayed from a straight line in
    #              wall time over these PINGs (it stalls and rebases on a loaded machine)
    rtt: float  # device s: the longest PING round trip (a PONG stamp is inside it)
    span: float  # wall s the PINGs spread over
    errors: list[float]  # model - emulator after each PING, device s
    reach: list[float]  # after each PING: wall s from the model's newest sample to the
    #                     check, over the wall s its window spans (0: a full, fresh window)
    stalled: list[float]  # after each PING: device s the emulator's clock fell behind its
    #                       line through stalls since the model's newest sample
    read: list[float]  # device s: half of how long each read of the truth took (it is
    #                    dated at the middle; a loaded machine makes the read itself slow)

    @property
    def tol(self) -> float:
        """How far the model may be from the emulator: the model's line, fitted through
        samples that lie within `jitter` of a straight line, stays within `jitter` of that
        line, and so does the device's clock; and a PONG's stamp lies anywhere in its round
        trip while the host dates it at the middle, a bias of up to half a round trip that
        no scatter shows. On a busy machine the emulator's pace changes (it stalls and
        rebases, never bursts) and round trips grow: the tolerance grows with them; on a
        quiet one it is a few device ms. A stall during the PINGs bends the emulator's own
        clock away from any line in wall time, by `pace`, which no model can follow."""
        return 2 * max(self.jitter, self.pace) + self.rtt / 2

    def allowed(self, i: int) -> float:
        """`tol` for check i, plus what the model's slope can be off by when it extrapolates:
        its samples' stamps each lie within a round trip, so over a window of span S the
        slope is uncertain by up to rtt / S, and a check a time E after the newest sample
        by rtt E / S. Nothing for a model fed by the check's own PING; after a reset, with
        two samples close together and the PINGs that were not tight left out
        (host/link.py), it is most of the allowance. And a stall of the emulator since the
        newest sample (the pacer rebases: the device clock falls behind its line by the
        lag) moves the truth by the lag, which no model can know before its next sample;
        the truth itself is known to within half its read."""
        return self.tol + self.rtt * self.reach[i] + self.stalled[i] + self.read[i]

    def tracked(self, last: int = 3) -> bool:
        """The last checks within their allowance, each from a model with a measured
        slope (two samples spanning some time)."""
        n = len(self.errors)
        return all(self.reach[i] < math.inf and abs(self.errors[i]) <= self.allowed(i)
                   for i in range(n - last, n))

    def why(self) -> str:
        return "; ".join(f"error {e:+.4f} s, allowed {self.allowed(i):.4f} (reach {r:.2f}, "
                         f"stalled {st:.3f})" for i, (e, r, st) in
                         enumerate(zip(self.errors, self.reach, self.stalled, strict=True)))


def _line_jitter(hosts: list[float], devs: list[float]) -> tuple[float, float, float]:
    """(slope, intercept, largest residual) of a least-squares line."""
    slope, icpt = np.polyfit(hosts, devs, 1)
    res = np.abs(np.asarray(devs) - (slope * np.asarray(hosts) + icpt))
    return float(slope), float(icpt), float(res.max())


def _track(dev: Device, emulator, pings: int = 20) -> Track:
    walls, devs, rtts, errors, reach, stalled, read = [], [], [], [], [], [], []
    for _ in range(pings):
        rtts.append(dev.ping())
        w0 = time.monotonic()
        truth = emulator.truth()["device_t_s"]  # the device's own clock (restarts at a reset)
        w1 = time.monotonic()
        w = (w0 + w1) / 2
        read.append((w1 - w0) / 2 * emulator.speed)
        walls.append(w)
        devs.append(truth)
        errors.append(dev.link.clock.device_at(w) - truth)
        fed = list(dev.link.clock._samples)
        span = fed[-1].host_s - fed[0].host_s if len(fed) >= 2 else 0.0
        reach.append((w - fed[-1].host_s) / span if span > 0 else math.inf)
        stalled.append(emulator.stalled_device_s(fed[-1].host_s))
        emulator.wait_device(0.015 * emulator.speed)  # ~15 ms apart (the model keeps 10)
    slope, _, pace = _line_jitter(walls, devs)
    window = list(dev.link.clock._samples)
    _, _, jitter = _line_jitter([x.host_s for x in window], [x.device_s for x in window])
    return Track(slope, jitter, pace, max(rtts) * slope, walls[-1] - walls[0], errors, reach,
                 stalled, read)


def test_clock_model_tracks_the_emulator(dev: Device, emulator) -> None:
    """The model's rate and its device time against the emulator's own clock, within what
    this run's jitter allows (the emulator paces below its speed on a busy machine, and
    a stall moves its clock back from the wall's: both widen the jitter measured)."""
    tr = _track(dev, emulator)
    assert tr.rate > 0.5 * emulator.speed, tr  # it runs at its speed, give or take the load
    assert dev.link.clock.rate == pytest.approx(tr.rate, abs=2 * tr.tol / tr.span), tr
    assert tr.tracked(), tr.why()  # with the window full of PINGs
    t0 = emulator.truth()["device_t_s"]
    dev.wait_device(1.0)
    waited = emulator.truth()["device_t_s"] - t0
    # never early. How late is the host's wake-up latency (a loaded machine wakes a
    # sleeping thread tens of ms late, most of a device second at 20x), a speed figure and
    # not this test's; a wait that took host seconds for device seconds would take 20
    assert 1.0 <= waited <= 5.0, (waited, tr)


def test_ping_and_status(dev: Device) -> None:
    w0 = time.perf_counter()
    rtt = dev.ping()
    assert 0 < rtt <= time.perf_counter() - w0  # wall seconds of this one round trip
    st = dev.status()
    assert st.mode in ("idle", "fault")
    assert {"rx_frames", "rx_crc_errors", "rx_duplicates", "motion_commands"} <= set(st.counters)
    assert st.counters["rx_frames"] > 0
    assert math.isfinite(st.device_time_s)


def test_config_get_set_save_all(dev: Device) -> None:
    assert dev.config.set("psi_star", 12.5, mech=1) == pytest.approx(12.5)
    assert dev.config.get("psi_star", mech=1) == pytest.approx(12.5)
    both = dev.config.get("psi_star")
    assert isinstance(both, dict) and set(both) == {1, 2}
    assert dev.config.set("watchdog_ms", 800) == 800
    assert dev.link.heartbeat_period() == pytest.approx(0.16 / dev.link.clock.rate, rel=0.2)
    dev.config.save()
    everything = dev.config.all()
    assert set(everything) == set(protocol.SCHEMA.config)
    with pytest.raises(UsageError, match="out of range"):
        dev.config.set("duty_limit", 1.5)


def test_calibrate_then_set_state(dev: Device, emulator) -> None:
    rest = dev.calibrate()
    assert len(rest) in (0, 2)
    assert dev.status().calibrated
    tr = dev.set_state("10")
    assert isinstance(tr, Transition)
    assert tr.to_state == "10" and tr.ok, tr
    assert tr.duration_s is not None and tr.duration_s > 0
    assert len(tr.psi_deg) == 2
    st = dev.status()
    assert st.state == "10" and st.counters["motion_commands"] >= 1
    with pytest.raises(UsageError):
        dev.set_state("12")


def test_run_gait_yields_transitions_then_gait_done(dev: Device) -> None:
    dev.calibrate()
    events = list(dev.run_gait(["00", "11"], cycles=3, dwell_s=0.05))  # the paper's hop
    done = events[-1]
    assert isinstance(done, GaitDone) and done.ok and done.cycles_done == 3, done
    steps = [e for e in events if isinstance(e, Transition)]
    # step 0 reaches the first state, then each cycle runs 2 transitions back to it
    assert len(steps) == 1 + 2 * 3 == done.transitions
    assert [s.gait_step for s in steps] == list(range(7)) and all(s.ok for s in steps)
    assert [s.to_state for s in steps] == ["00", "11"] * 3 + ["00"]
    assert all(b.device_time_s > a.device_time_s for a, b in zip(steps, steps[1:], strict=False))


def test_breaking_out_of_a_gait_stops_it(dev: Device) -> None:
    dev.calibrate()
    for ev in dev.run_gait(["00", "11"], cycles=0):
        assert isinstance(ev, Transition)
        break
    dev.wait_device(1.0)
    assert dev.status().mode != "gait"


def test_stop_estop_clear(dev: Device) -> None:
    dev.calibrate()
    dev.stop()
    dev.estop()
    st = dev.status()
    assert "estop" in st.faults
    with pytest.raises(NackError) as e:
        dev.set_state("11")
    assert e.value.name == "fault_active" and "manduca clear" in e.value.hint
    dev.clear_fault()
    assert "estop" not in dev.status().faults
    assert dev.set_state("11").ok


def test_telemetry_stream_and_csv(dev: Device) -> None:
    out = io.StringIO()
    with dev.telemetry(200, duration_s=1.0) as stream:
        w = TelemetryCsv(out, dev.info.mechanisms)
        samples = []
        for s in stream:
            samples.append(s)
            w.write(s)
    assert 150 <= len(samples) + stream.lost <= 210
    ts = [s.t_s for s in samples]
    assert all(b > a for a, b in zip(ts, ts[1:], strict=False))
    assert len(samples[0].psi_deg) == 2
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("t_s,stream_seq,state,lost_before,psi_deg_1")
    assert len(lines) == len(samples) + 1
    assert dev.config.get("telemetry_rate") == 0  # switched off again


def test_reconnect_after_an_injected_disconnect(dev: Device, emulator) -> None:
    dev.ping()
    emulator.inject("disconnect", s=1.0)
    emulator.wait_device(0.2)
    dev.ping()  # waits for the port to come back, redoes the handshake, then answers
    c = dev.link.counters
    assert c["disconnects"] == 1 and c["reconnects"] >= 1
    gap = dev.link.gaps[-1]
    assert gap.device_s is not None and 0.8 <= gap.device_s <= 1.0 + 0.2 * emulator.speed
    assert dev.status().mode in ("idle", "fault")


def test_a_motion_command_sent_while_unplugged_runs_once_after_the_replug(dev: Device,
                                                                           emulator) -> None:
    dev.calibrate()
    before = dev.status().counters["motion_commands"]
    emulator.inject("disconnect", s=0.5)
    tr = dev.set_state("11")  # waits for the port, handshakes, then sends it
    assert tr.to_state == "11"
    assert dev.status().counters["motion_commands"] == before + 1
    assert dev.link.counters["reconnects"] >= 1


@pytest.mark.parametrize("emulator", [{"link": "tcp"}], indirect=True)
def test_socket_url_and_reconnect_over_tcp(emulator) -> None:
    url = emulator.tcp_url
    assert url.startswith("socket://127.0.0.1:")
    with Device.open(url) as dev:
        assert dev.info.board and dev.ping() > 0
        emulator.inject("disconnect", s=0.5)
        emulator.wait_device(0.1)
        dev.ping()
        assert dev.link.counters["reconnects"] >= 1 and dev.link.gaps
        assert dev.status().mode in ("idle", "fault")
        assert "link_watchdog" not in dev.status().faults


def test_telemetry_gaps_are_counted_exactly(dev: Device, emulator) -> None:
    emulator.inject("link_drop", p=0.005)
    with dev.telemetry(500, duration_s=2.0) as stream:
        seqs = [s.stream_seq for s in stream]
    emulator.inject("clear")
    span = (seqs[-1] - seqs[0]) % 65536 + 1
    assert stream.lost > 0, "0.5% byte drop should cost some samples"
    assert stream.received + stream.lost == span  # every missing sample is counted
    assert dev.link.counters["telemetry_lost"] >= stream.lost


def test_the_reader_survives_a_burst_of_garbage(dev: Device, emulator) -> None:
    with dev.telemetry(1000, duration_s=1.0) as stream:  # plenty of bytes to damage
        emulator.inject("link_corrupt", p=0.05, direction="d2h")
        n, t0, cleared = 0, None, False
        for s in stream:
            n += 1
            t0 = s.t_s if t0 is None else t0
            if not cleared and s.t_s - t0 > 0.3:
                emulator.inject("clear")
                cleared = True
    c = dev.link.counters
    assert c["crc_errors"] + c["cobs_errors"] + c["bad_length"] + c["unknown_msg"] > 5
    assert dev.link._reader is not None and dev.link._reader.is_alive()
    assert c["reader_errors"] == 0 and n > 400 and stream.lost > 0
    assert dev.ping() > 0 and dev.status().mode in ("idle", "fault")


def test_the_link_survives_a_device_reset(dev: Device, emulator) -> None:
    dev.ping()
    reset_wall = time.monotonic()
    emulator.inject("brownout")
    emulator.wait_device(0.2)
    st = dev.status()  # same port, the device rebooted: requests simply go on
    assert "brownout" in st.faults, st
    assert st.device_time_s < 5.0  # its clock restarted
    # the model keeps only PONGs with a round trip near the shortest seen (host/link.py):
    # PING until three of those since the reset fed it, then check it against the truth
    for _ in range(200):
        if sum(x.host_s > reset_wall for x in dev.link.clock._samples) >= 3:
            break
        dev.ping()
        emulator.wait_device(0.015 * emulator.speed)
    tr = _track(dev, emulator, pings=10)  # the model follows the restarted clock
    fed = list(dev.link.clock._samples)
    # on samples since the reset: none from before it (the device stamps would go back
    # inside the window), and the newest after it (the model kept being fed)
    assert len(fed) >= 2 and fed[-1].host_s > reset_wall, fed
    assert all(a.device_s < b.device_s for a, b in zip(fed, fed[1:], strict=False)), fed
    assert tr.tracked(), (tr.why(), fed)
