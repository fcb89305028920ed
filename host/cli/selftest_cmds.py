"""``manduca selftest``: the bring-up check of a freshly wired robot.

The checks and their fixes live in :mod:`host.selftest`; this module parses the
options, runs them on the device named by ``--port`` and prints one table.
Exit 0 only when every row passes, 1 when one fails, 2 for bad options.
"""

from __future__ import annotations

import argparse
from typing import Any

from host.cli.common import add_command, open_device, print_table
from host.errors import EXIT_DEVICE, UsageError

_DESCRIPTION = """\
Bring-up check for a freshly wired robot. Lay it flat (or lift it) with both tendons
slack. It finds both accelerometers, jogs each motor --jog-mm each way, checks that the
encoder counts go the commanded way and that the contact angle rises as the tendon winds
(by --psi-per-mm degrees per mm), and that the link watchdog stops a motor when the host
goes silent. It prints one pass/fail table; each failure says its fix, e.g.
`manduca config set mech1.encoder_sign=-1`. Exit 0 only when every check passes."""


def register(sub: Any) -> None:
    p = add_command(sub, "selftest", "bring-up check: sensors, motor and encoder directions, "
                    "contact angle, link watchdog", "manduca selftest --port /dev/ttyACM0",
                    cmd_selftest, description=_DESCRIPTION)
    p.add_argument("--jog-mm", type=float, default=3.0,
                   help="tendon each jog winds and unwinds, 0.5..10 mm (default 3)")
    p.add_argument("--psi-per-mm", default="1,20", metavar="LO,HI",
                   help="expected rise of the contact angle per mm of its own tendon, "
                        "degrees (default 1,20; the emulator's robot: ~4.5)")


def parse_psi_per_mm(text: str) -> tuple[float, float]:
    parts = text.split(",")
    try:
        lo, hi = (float(x) for x in parts)
    except ValueError:
        raise UsageError(f"--psi-per-mm {text!r}: give two numbers LO,HI",
                         "e.g. --psi-per-mm 1,20") from None
    if not 0 < lo < hi <= 90:
        raise UsageError(f"--psi-per-mm {text!r}: need 0 < LO < HI <= 90 degrees per mm",
                         "e.g. --psi-per-mm 1,20")
    return lo, hi


def cmd_selftest(args: argparse.Namespace) -> int:
    from host import selftest

    if not 0.5 <= args.jog_mm <= 10.0:
        raise UsageError(f"--jog-mm {args.jog_mm:g}: give 0.5..10 mm", "e.g. --jog-mm 3")
    limits = selftest.Limits(jog_mm=args.jog_mm, psi_per_mm=parse_psi_per_mm(args.psi_per_mm))
    with open_device(args) as dev:
        rows = selftest.run(dev, limits)
        where = f"{dev.info.board} {dev.info.serial} on {dev.info.port}"
    print_table(f"selftest of {where}", ["check", "result", "detail", "fix"],
                [(r.check, "pass" if r.ok else "FAIL", r.detail, r.fix or "") for r in rows])
    failed = sum(not r.ok for r in rows)
    print("all checks passed" if not failed else f"{failed} of {len(rows)} checks failed")
    return 0 if not failed else EXIT_DEVICE
