"""The ``vids`` command line: a thin layer over the public API.

Each sub-command lives in :mod:`vids.commands` as a module with
``register(subparsers)``, which adds its parser and sets ``func`` to a callable
taking the parsed arguments and returning an exit status.

Exit status: 0 success; 2 user error (one line on stderr, no traceback), also
an operating-system error on a named file (permission denied, disk full);
1 internal error.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from vids import __version__
from vids.errors import VidsError

#: sub-command name -> module; an explicit registry, never a subclass scan
COMMANDS = {
    "simulate": "vids.commands.simulate",
    "attack": "vids.commands.attack",
    "ingest": "vids.commands.ingest",
    "ingest-can": "vids.commands.ingest_can",
    "train": "vids.commands.train",
    "detect": "vids.commands.detect",
    "evaluate": "vids.commands.evaluate",
    "reproduce": "vids.commands.reproduce",
    "monitor": "vids.commands.monitor",
    "fleet": "vids.commands.fleet",
    "report": "vids.commands.report",
}


class OneLineParser(argparse.ArgumentParser):
    """argparse that reports usage errors as one line and exit status 2."""

    def error(self, message: str):  # noqa: D401 - argparse API
        sys.stderr.write(f"{self.prog}: error: {message} (see --help)\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="vids",
        description="Detect cyber attacks on a vehicle from its own physics (learned-dynamics UKF + window CUSUM).",
    )
    parser.add_argument("--version", action="version", version=f"vids {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    for name, module in COMMANDS.items():
        # every command ships with vids: a missing module is a broken installation, never a command to hide
        importlib.import_module(module).register(sub, name)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except VidsError as exc:
        sys.stderr.write(f"vids {args.command}: error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("interrupted\n")
        return 130
    except BrokenPipeError:
        return 0
    except OSError as exc:  # a file the user named cannot be read or written (permissions, disk full, ...)
        if exc.filename is None:
            raise
        sys.stderr.write(f"vids {args.command}: error: {exc.filename}: {exc.strerror or exc}\n")
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
