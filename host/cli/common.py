"""Shared CLI pieces: the port options, opening a device, and output helpers.

Every command that talks to a device takes ``--port`` (default ``auto``, or
``$MANDUCA_PORT``), ``--baud`` and ``--trace``. Output goes through rich tables
where a table reads better; errors are raised as ``host.errors`` types and printed
by ``host.cli.main`` as one line plus a hint.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from host.link import DEFAULT_BAUD

_LOG_CONFIGURED = False


def add_command(sub: Any, name: str, help_text: str, example: str,
                func: Callable[[argparse.Namespace], int | None], *,
                device: bool = True, description: str | None = None) -> argparse.ArgumentParser:
    """Add a subcommand with ``--help`` ending in an example; device options if ``device``."""
    p = sub.add_parser(name, help=help_text, description=description or help_text,
                       epilog=f"Example:\n  {example}",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    if device:
        add_port_options(p)
    p.set_defaults(func=func)
    return p


def add_port_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("device")
    g.add_argument("--port", default=os.environ.get("MANDUCA_PORT") or "auto",
                   help="serial port, pty, socket://HOST:PORT or `auto` (a single ST-Link "
                        "VCP or a running emulator; default, or $MANDUCA_PORT)")
    g.add_argument("--baud", type=int, default=DEFAULT_BAUD,
                   help=f"baud rate of a real serial port (default {DEFAULT_BAUD})")
    g.add_argument("--trace", action="store_true",
                   help="print every frame in hex and decoded, with timestamps, to stderr")


def add_set_options(p: argparse.ArgumentParser) -> None:
    """``--set NAME=VALUE`` (repeatable) and ``--spread S``: emulator parameters over the
    preset, checked against hil_sim/params.py (``manduca sim params`` lists them)."""
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", dest="sets",
                   help="override one emulator parameter of the preset, checked against its "
                   "range (repeatable; `manduca sim params` lists them), e.g. --set mu_soft=0.6")
    p.add_argument("--spread", type=float, default=None, metavar="S",
                   help="scale every trial-to-trial variation mechanism of the emulator "
                   "(0 = deterministic plant, 1 = default, up to 5)")


def check_output_file(path: str | os.PathLike[str], flag: str) -> Path:
    """A file a command will write, checked before any work: not a folder, and in a
    folder that exists (none is created behind the user's back)."""
    from host.errors import UsageError

    p = Path(path)
    if p.is_dir():
        raise UsageError(f"{flag} {p} is a folder", f"give a file name, e.g. {flag} out.json")
    if not p.parent.is_dir():
        raise UsageError(f"{flag} {p}: the folder {p.parent} does not exist",
                         "create it first, or write somewhere else")
    return p


def check_output_dir(path: str | os.PathLike[str], flag: str) -> Path:
    """A folder a command will write into (created if missing): not a file."""
    from host.errors import UsageError

    p = Path(path)
    if p.exists() and not p.is_dir():
        raise UsageError(f"{flag} {p} is a file, not a folder", f"e.g. {flag} runs")
    return p


def check_seed(seed: int) -> None:
    from host.errors import UsageError

    if not 0 <= seed < 2**63:
        raise UsageError(f"--seed {seed} is out of range", "use 0 .. 2^63-1")


def open_device(args: argparse.Namespace, **kwargs: Any) -> Any:
    """Open the device named by ``--port`` with the handshake done."""
    from host.device import Device
    from host.errors import UsageError

    if not str(args.port).strip():
        raise UsageError("--port is empty", "give a port, e.g. --port /dev/ttyACM0, or "
                         "leave it out (auto)")
    if not 50 <= args.baud <= 12_000_000:
        raise UsageError(f"--baud {args.baud} is not a baud rate",
                         f"e.g. --baud {DEFAULT_BAUD} (the default)")
    setup_logging()
    return Device.open(args.port, trace=args.trace, baud=args.baud, **kwargs)


class _NoteHandler(logging.Handler):
    def emit(self, record: logging.LogRecord) -> None:
        sys.stderr.write(f"note: {record.getMessage()}\n")


def setup_logging() -> None:
    """Link warnings (reconnects) become ``note:`` lines on stderr."""
    global _LOG_CONFIGURED
    if _LOG_CONFIGURED:
        return
    _LOG_CONFIGURED = True
    logger = logging.getLogger("manduca.link")
    logger.addHandler(_NoteHandler(level=logging.WARNING))
    logger.setLevel(logging.WARNING)
    logger.propagate = False


def console() -> Any:
    from rich.console import Console

    # piped: no terminal width to fit, and a table must not cut the names one types
    return Console(highlight=False, soft_wrap=True,
                   width=None if sys.stdout.isatty() else 1000)


def print_table(title: str | None, columns: Sequence[str], rows: Iterable[Sequence[Any]],
                justify: Sequence[str] | None = None) -> None:
    from rich.table import Table

    table = Table(title=title, title_justify="left", box=None)  # plain columns: easy to grep
    for i, c in enumerate(columns):
        table.add_column(c, justify=(justify[i] if justify else "left"))  # type: ignore[arg-type]
    for r in rows:
        table.add_row(*[fmt(v) for v in r])
    console().print(table)


def print_pairs(title: str | None, pairs: Iterable[tuple[str, Any]]) -> None:
    """A two-column key/value table."""
    print_table(title, ["", ""], pairs)


def fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, set | frozenset):
        return ", ".join(sorted(v)) or "none"
    if isinstance(v, list | tuple):
        return ", ".join(fmt(x) for x in v)
    return str(v)


# A Python heartbeat thread on a busy 2-core machine was seen to miss by up to ~25 ms of
# wall time, and by more than 50 ms with a CPU hog on both cores (`make test-stress`: a
# learn at 40x faulted the link watchdog); give it half a second.
HEARTBEAT_WALL_WINDOW_S = 0.5


def relax_link_watchdog(dev: Any, speed: float) -> None:
    """Widen the link watchdog only when the emulator runs so fast that its window, in wall
    time, is shorter than a Python heartbeat can be relied on (the default 500 ms of device
    time is 50 ms of wall time at 10x). Then it gets 0.5 s of wall time (RAM only, not saved;
    at most the firmware's 60 s); at real time the firmware's default stands. speed 0
    (free-running) is taken as 1000x."""
    import math

    import protocol

    rate = speed if speed > 0 else 1000.0
    default_ms = float(protocol.config_param("watchdog_ms").default)
    if default_ms / 1000.0 / rate >= HEARTBEAT_WALL_WINDOW_S:
        return
    dev.config.set("watchdog_ms", min(60000, math.ceil(HEARTBEAT_WALL_WINDOW_S * rate * 1000)))


def pace_link_watchdog(dev: Any, pose: Any) -> None:
    """``relax_link_watchdog`` for a pose source that knows the emulator's speed (``--pose
    sim``: the speed it was started at); nothing for a real robot's. For ``navigate``,
    whose replans run for seconds to minutes with only the heartbeat thread talking to the
    device; a gait or a learning run keeps the firmware's window (the learner takes a
    link-watchdog blip as benign), so a killed host still stops the motors within it."""
    speed = getattr(pose, "emulator_speed", None)
    if speed is not None:
        relax_link_watchdog(dev, float(speed))
