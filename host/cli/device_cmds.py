"""Device commands: ports info ping status config calibrate state stop estop clear
telemetry flash.

Exit codes: 0 ok, 1 the device refused or failed, 2 bad input. Errors are raised as
``host.errors`` types; ``host.cli.main`` prints them as one line plus a hint.
"""

from __future__ import annotations

import argparse
import contextlib
import re
import statistics
import sys
import time
from typing import Any

from host.cli.common import (
    add_command,
    console,
    fmt,
    open_device,
    print_pairs,
    print_table,
)
from host.errors import EXIT_DEVICE, ManducaError, UsageError


def register(sub: Any) -> None:
    add_command(sub, "ports", "list serial ports; mark ST-Link boards and running emulators",
                "manduca ports", cmd_ports, device=False)
    add_command(sub, "info", "handshake and show the firmware, board and mechanisms",
                "manduca info --port /tmp/manduca-sim/ttySIM0", cmd_info)
    p = add_command(sub, "ping", "measure the round trip to the device",
                    "manduca ping -n 100", cmd_ping)
    p.add_argument("-n", "--count", type=int, default=10, help="number of PINGs (default 10)")
    add_command(sub, "status", "mode, state, faults, the firmware's link counters and I2C bus "
                "recoveries",
                "manduca status", cmd_status)
    _register_config(sub)
    add_command(sub, "calibrate", "relax the tendons and record each rest contact angle "
                "(lay the robot flat first; after a reset it first homes: finds each "
                "tendon's slack end by the contact angle)", "manduca calibrate", cmd_calibrate)
    p = add_command(sub, "state", "drive the robot to a state and wait for the transition",
                    "manduca state 10     (rear mechanism behaviour 1, front 0)", cmd_state)
    p.add_argument("target", metavar="STATE", help="one behaviour digit per mechanism, e.g. 10")
    p.add_argument("--timeout", type=float, default=None,
                   help="device seconds to wait (default: transition_timeout + 2 s)")
    add_command(sub, "stop", "end a gait at the next state, or a transition now, and hold",
                "manduca stop", cmd_stop)
    add_command(sub, "estop", "stop the motors at once and latch the estop fault",
                "manduca estop", cmd_estop)
    add_command(sub, "clear", "clear latched faults (a fault whose cause persists comes back)",
                "manduca clear", cmd_clear)
    p = add_command(sub, "telemetry", "stream telemetry as a live table or CSV",
                    "manduca telemetry --rate 200 --csv run.csv --duration 10", cmd_telemetry)
    p.add_argument("--rate", type=float, default=100.0,
                   help="samples per second, a whole number 1..1000 (default 100)")
    p.add_argument("--csv", metavar="FILE", default=None, help="write CSV to FILE (- = stdout)")
    p.add_argument("--duration", type=float, default=None,
                   help="device seconds to record (default: until Ctrl-C)")
    p = add_command(sub, "flash", "build the firmware if needed, flash and verify it, "
                    "reconnect and show the new INFO", "manduca flash --probe openocd", cmd_flash)
    p.add_argument("--probe", default="auto", choices=["auto", "openocd", "st-flash", "dfu"],
                   help="flashing tool (default: the first of openocd, st-flash installed)")
    p.add_argument("--no-build", action="store_true", help="flash the existing image as is")


def _register_config(sub: Any) -> None:
    p = sub.add_parser("config", help="read, write and save configuration parameters",
                       description="read, write and save configuration parameters",
                       epilog="Examples:\n  manduca config get\n  manduca config set "
                       "mech1.psi_star=12.5 watchdog_ms=1000\n  manduca config save",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    csub = p.add_subparsers(dest="config_cmd", metavar="ACTION", parser_class=type(p))
    g = add_command(csub, "get", "show parameters with units and ranges (all if none named)",
                    "manduca config get mech1.psi_star watchdog_ms", cmd_config_get)
    g.add_argument("names", nargs="*", metavar="[mechN.]NAME")
    s = add_command(csub, "set", "write parameters (RAM; `config save` keeps them)",
                    "manduca config set mech1.psi_star=12.5", cmd_config_set)
    s.add_argument("assignments", nargs="+", metavar="[mechN.]NAME=VALUE")
    add_command(csub, "save", "store the configuration in flash (or the emulator's file)",
                "manduca config save", cmd_config_save)
    p.set_defaults(func=lambda a: _config_usage(p))


def _config_usage(p: argparse.ArgumentParser) -> int:
    raise UsageError("`manduca config` needs an action: get, set or save",
                     "e.g. `manduca config get` or `manduca config set mech1.psi_star=12.5`")


# ---------------------------------------------------------------------- ports / info


def cmd_ports(args: argparse.Namespace) -> int:
    from host.ports import list_all

    found = list_all()
    if not found:
        print("no serial ports and no running emulator (start one with `manduca sim`)")
        return 0
    mark = {"st-link": "board?", "emulator": "emulator", "serial": ""}
    print_table(None, ["port", "kind", "VID:PID", "serial number", "description"],
                [(p.device, mark[p.kind], p.vid_pid, p.serial_number, p.description
                  + (f" ({p.also})" if p.also else "")) for p in found])
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    with open_device(args) as dev:
        i = dev.info
        print_pairs(None, [
            ("port", i.port), ("board", i.board), ("serial", i.serial),
            ("firmware", f"{i.fw_version} ({i.git_sha})"),
            ("protocol", f"version {i.proto_version}, schema 0x{i.schema_hash:08x}"),
            ("mechanisms", f"{i.mechanisms}: " + ", ".join(i.mech_types)),
            ("behaviours", i.behaviours), ("capabilities", i.capabilities),
            ("device time", f"{dev.device_time():.3f} s"),
            ("clock rate", f"{dev.link.clock.rate:.3f}x wall time")])
    return 0


def cmd_ping(args: argparse.Namespace) -> int:
    if not 1 <= args.count <= 1_000_000:
        raise UsageError(f"-n {args.count}: count must be 1..1000000", "e.g. manduca ping -n 100")
    with open_device(args) as dev:
        rtts = [dev.ping() for _ in range(args.count)]
        retries = dev.link.counters["retries"]
    ms = sorted(r * 1e3 for r in rtts)
    p99 = ms[min(len(ms) - 1, int(round(0.99 * (len(ms) - 1))))]
    print(f"{len(ms)} PINGs to {dev.info.port}: min {ms[0]:.3f} ms, median "
          f"{statistics.median(ms):.3f} ms, p99 {p99:.3f} ms, max {ms[-1]:.3f} ms"
          f" ({retries} retries)")
    return 0


def cmd_status(args: argparse.Namespace) -> int:
    with open_device(args) as dev:
        st = dev.status()
        print_pairs(None, [("mode", st.mode), ("state", st.state), ("target", st.target),
                           ("faults", st.faults), ("calibrated", st.calibrated),
                           ("device time", f"{st.device_time_s:.3f} s")]
                    + [(k, v) for k, v in st.counters.items()])
    from host.device import FAULT_HINTS

    for name in sorted(st.faults & FAULT_HINTS.keys()):
        print(f"{name}: {FAULT_HINTS[name]}")
    return 0


# ---------------------------------------------------------------------- config

_NAME_RE = re.compile(r"^(?:mech(\d+)\.)?([a-z_][a-z0-9_]*)$")


def parse_name(text: str) -> tuple[Any, int | None]:
    """``mech1.psi_star`` -> (param, 1); ``watchdog_ms`` -> (param, None). No I/O."""
    from host.device import Config

    m = _NAME_RE.match(text.strip())
    if not m:
        raise UsageError(f"'{text}' is not a parameter name",
                         "write NAME or mechN.NAME, e.g. mech1.psi_star")
    p = Config.param(m.group(2))
    mech = int(m.group(1)) if m.group(1) is not None else None
    if mech is not None and p.scope == "global":
        raise UsageError(f"{p.name} is a global parameter, not per mechanism",
                         f"write it without mechN., e.g. {p.name}={p.default:g}")
    if mech is not None and mech < 1:
        raise UsageError(f"mechanism {mech} does not exist", "mechanisms count from 1: mech1")
    return p, mech


def parse_assignment(text: str) -> tuple[Any, int | None, float]:
    from host.device import Config

    if "=" not in text:
        raise UsageError(f"'{text}' is not NAME=VALUE",
                         "e.g. manduca config set mech1.psi_star=12.5")
    name, value = text.split("=", 1)
    p, mech = parse_name(name)
    return p, mech, Config.check_value(p, value.strip())


def _config_rows(dev: Any, items: list[tuple[Any, int | None]]) -> list[tuple[Any, ...]]:
    rows = []
    for p, mech in items:
        value = dev.config.get(p.name, mech)
        values = value if isinstance(value, dict) else {mech or 0: value}
        for m, v in values.items():
            name = f"mech{m}.{p.name}" if m else p.name
            rows.append((name, _num(v), p.unit, f"{p.min:g}..{p.max:g}", _num(p.default), p.doc))
    return rows


def _num(v: float) -> str:
    return f"{v:g}" if v == v else "nan"


def cmd_config_get(args: argparse.Namespace) -> int:
    from host.device import CONFIG_NAMES, Config

    items = ([parse_name(n) for n in args.names] if args.names
             else [(Config.param(n), None) for n in CONFIG_NAMES])
    with open_device(args) as dev:
        for _p, mech in items:
            if mech is not None and mech > dev.info.mechanisms:
                raise UsageError(f"mechanism {mech} does not exist on this robot",
                                 f"it has mechanisms 1..{dev.info.mechanisms}")
        rows = _config_rows(dev, items)
    print_table(None, ["parameter", "value", "unit", "range", "default", "meaning"], rows)
    return 0


def cmd_config_set(args: argparse.Namespace) -> int:
    todo = [parse_assignment(a) for a in args.assignments]  # every check before any I/O
    with open_device(args) as dev:
        for p, mech, _v in todo:
            dev.config._mechs(p, mech)  # mechanism exists?
        for p, mech, v in todo:
            now = dev.config.set(p.name, v, mech)
            name = f"mech{mech}.{p.name}" if mech else p.name
            print(f"{name} = {now:g} {p.unit}")
    return 0


def cmd_config_save(args: argparse.Namespace) -> int:
    with open_device(args) as dev:
        dev.config.save()
    print("configuration saved")
    return 0


# ---------------------------------------------------------------------- motion


def cmd_calibrate(args: argparse.Namespace) -> int:
    with open_device(args) as dev:
        rest = dev.calibrate()
    if rest:
        print("calibrated: rest angle " + ", ".join(
            f"mech{i + 1} {a:.2f} deg" for i, a in enumerate(rest)))
    else:
        print("calibrated (the CALIBRATION_DONE event was lost; STATUS confirms it)")
    return 0


def cmd_state(args: argparse.Namespace) -> int:
    target = args.target.strip()
    if not target or not target.isdigit():
        raise UsageError(f"'{args.target}' is not a state",
                         "a state has one behaviour digit per mechanism, e.g. 10")
    if args.timeout is not None and not 0 < args.timeout < 1e6:
        raise UsageError(f"--timeout {args.timeout:g} must be a number of seconds > 0",
                         "e.g. --timeout 5, or leave it out: transition_timeout + 2 s")
    with open_device(args) as dev:
        dev.check_state(target)
        tr = dev.set_state(target, timeout_s=args.timeout)
    psi = ", ".join(f"{a:.1f}" for a in tr.psi_deg)
    dur = f" in {tr.duration_s:.3f} s" if tr.duration_s is not None else ""
    print(f"{tr.from_state or '?'} -> {tr.to_state}: {tr.result}{dur}"
          + (f", psi {psi} deg" if psi else "") + (" (event lost; from STATUS)"
                                                   if tr.event_lost else ""))
    return 0 if tr.ok else EXIT_DEVICE


def cmd_stop(args: argparse.Namespace) -> int:
    with open_device(args) as dev:
        dev.stop()
    print("stopped")
    return 0


def cmd_estop(args: argparse.Namespace) -> int:
    with open_device(args) as dev:
        dev.estop()
    print("emergency stop: motors off, estop latched (`manduca clear` releases it)")
    return 0


def cmd_clear(args: argparse.Namespace) -> int:
    with open_device(args) as dev:
        dev.clear_fault()
        faults = dev.status().faults
    print("faults cleared" if not faults else "still active: " + fmt(faults))
    return 0 if not faults else EXIT_DEVICE


# ---------------------------------------------------------------------- telemetry


def cmd_telemetry(args: argparse.Namespace) -> int:
    if not 1 <= args.rate <= 1000 or args.rate != int(args.rate):
        raise UsageError(f"--rate {args.rate:g}: telemetry rate must be a whole number "
                         "1..1000 Hz", "e.g. --rate 200")
    if args.duration is not None and not 0 < args.duration < 1e9:
        raise UsageError(f"--duration {args.duration:g} must be a number of seconds > 0",
                         "e.g. --duration 10, or leave it out to stream until Ctrl-C")
    out = None
    if args.csv and args.csv != "-":
        try:
            out = open(args.csv, "w", newline="", encoding="utf-8")  # noqa: SIM115
        except OSError as e:
            raise UsageError(f"cannot write {args.csv}: {e.strerror}", "check the path") from None
    try:
        with open_device(args) as dev:
            stream = dev.telemetry(args.rate, args.duration)
            try:
                if args.csv:
                    _telemetry_csv(dev, stream, out or sys.stdout)
                else:
                    _telemetry_live(dev, stream)
            except KeyboardInterrupt:
                pass
            finally:
                stream.close()
            total = stream.received
            lost = stream.lost + stream.overflow
    finally:
        if out is not None:
            out.close()
    sys.stderr.write(f"telemetry: {total} samples, {lost} lost\n")
    return 0


def _telemetry_csv(dev: Any, stream: Any, out: Any) -> None:
    from host.device import TelemetryCsv

    w = TelemetryCsv(out, dev.info.mechanisms)
    for s in stream:
        w.write(s)


def _telemetry_live(dev: Any, stream: Any) -> None:
    from rich.live import Live
    from rich.table import Table

    def render(s: Any) -> Table:
        t = Table(title=f"telemetry t={s.t_s:.3f} s  state {s.state or '?'}  "
                  f"samples {stream.received}  lost {stream.lost + stream.overflow}",
                  title_justify="left")
        for c in ("mech", "psi deg", "behaviour", "target", "duty", "encoder", "mA"):
            t.add_column(c, justify="right")
        for i in range(len(s.psi_deg)):
            t.add_row(str(i + 1), f"{s.psi_deg[i]:.2f}", fmt(s.behaviour[i]), fmt(s.target[i]),
                      f"{s.duty[i]:+.3f}", str(s.encoder[i]), str(s.current_ma[i]))
        return t

    last = 0.0
    con = console()
    with Live(console=con, auto_refresh=False) as live:
        for s in stream:
            now = time.monotonic()
            if now - last >= 0.1:
                last = now
                live.update(render(s), refresh=True)
    con.print()


# ---------------------------------------------------------------------- flash


def cmd_flash(args: argparse.Namespace) -> int:
    from host import flashing

    res = flashing.flash(args.probe, build_first=not args.no_build)
    print(f"flashed and verified {res.image.name} with {res.probe}")
    if res.probe == "dfu":
        print("note: dfu writes a flat image over the configuration sector; the stored "
              "configuration is back to defaults (`manduca config set ...` and `config save`)")
    deadline = time.monotonic() + 10.0
    while True:
        try:
            with open_device(args) as dev:
                i = dev.info
                print(f"{i.board} {i.serial}: firmware {i.fw_version} ({i.git_sha}), "
                      f"protocol {i.proto_version}, schema 0x{i.schema_hash:08x}")
            return 0
        except ManducaError:
            if time.monotonic() > deadline:
                raise
            with contextlib.suppress(KeyboardInterrupt):
                time.sleep(0.5)
