"""Entry point of the ``manduca`` console script.

Each command group lives in its own module under ``host.cli`` and exposes
``register(subparsers)``, which adds its subcommands and sets ``func`` on each.
``func(args)`` returns an exit code (or None for 0). Errors are ``ManducaError``:
one line, a hint, the exit code it carries, and never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from host import __version__
from host.errors import EXIT_DEVICE, EXIT_USAGE, ManducaError

# Command-group modules, in the order their commands appear in --help.
COMMAND_MODULES = [
    "host.cli.device_cmds",  # ports info ping status config calibrate state stop ... flash
    "host.cli.sim_cmds",  # sim, sim sweep
    "host.cli.learn_cmds",  # learn
    "host.cli.optimize_cmds",  # optimize
    "host.cli.synth_cmds",  # synth
    "host.cli.gait_cmds",  # gait
    "host.cli.navigate_cmds",  # navigate
    "host.cli.plot_cmds",  # plot
    "host.cli.demo_cmds",  # demo
    "host.cli.selftest_cmds",  # selftest
    "host.cli.camera_cmds",  # camera calibrate, camera view, track
]


class _Parser(argparse.ArgumentParser):
    """argparse that reports usage errors as one line plus a hint, exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"error: {message}\nhint: run `{self.prog} --help` for usage\n")
        raise SystemExit(EXIT_USAGE)

    def parse_args(self, args: Sequence[str] | None = None,  # type: ignore[override]
                   namespace: argparse.Namespace | None = None) -> argparse.Namespace:
        ns, extra = self.parse_known_args(args, namespace)
        if extra:  # the hint names the subcommand's own --help
            _command_parser(self, sys.argv[1:] if args is None else list(args)).error(
                f"unrecognized arguments: {' '.join(extra)}")
        return ns


def _command_parser(parser: argparse.ArgumentParser,
                    argv: Sequence[str]) -> argparse.ArgumentParser:
    """The deepest subcommand parser that argv names (``manduca synth random ...``)."""
    for tok in argv:
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if subs and tok in subs[0].choices:
            parser = subs[0].choices[tok]
        elif not tok.startswith("-"):
            break
    return parser


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="manduca",
        description="Drive, learn and optimise the manduca soft robot over USB serial "
        "(or its emulator).",
        epilog="Example: manduca demo    (learn, optimise and run gaits on the emulator)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"manduca {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
    except KeyboardInterrupt:  # Ctrl-C while the command modules import
        sys.stderr.write("interrupted\n")
        return 130
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_USAGE
    try:
        code = args.func(args)
    except ManducaError as e:
        _report(e.message, e.hint)
        return e.exit_code
    except KeyboardInterrupt:
        sys.stderr.write("interrupted\n")
        return 130
    except BrokenPipeError:
        return 0
    except OSError as e:  # a local file (usage) or the port (device)
        _report(f"{e.strerror or e} ({getattr(e, 'filename', '') or 'I/O'})",
                "check the path or port and your permissions")
        return EXIT_USAGE if isinstance(e, _PATH_ERRORS) and e.filename else EXIT_DEVICE
    return int(code or 0)


_PATH_ERRORS = (FileNotFoundError, FileExistsError, IsADirectoryError, NotADirectoryError,
                PermissionError)


def _report(message: str, hint: str | None) -> None:
    sys.stderr.write(f"error: {message}\n")
    if hint:
        sys.stderr.write(f"hint: {hint}\n")
    if os.environ.get("MANDUCA_DEBUG"):
        import traceback

        traceback.print_exc()


if __name__ == "__main__":
    raise SystemExit(main())
