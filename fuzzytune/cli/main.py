"""Entry point of the ``fuzzytune`` command.

Sub-commands live in ``fuzzytune/cli/cmd_*.py`` modules, one concept each; every module
exposes ``register(subparsers)``, which adds its parsers and sets ``func`` (``args -> int``).
This module finds them, parses the command line and turns every
:class:`~fuzzytune.errors.FuzzytuneError` into one line on stderr and exit code 2 (a
traceback only with ``--debug``).
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Sequence

from fuzzytune import __version__
from fuzzytune._extras import missing_extra
from fuzzytune.errors import FuzzytuneError

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser with every discovered sub-command."""
    parser = argparse.ArgumentParser(
        prog="fuzzytune",
        description="Design, tune and deploy fuzzy controllers from recorded data.",
    )
    parser.add_argument("--version", action="version", version=f"fuzzytune {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    import fuzzytune.cli as cli_pkg

    for info in sorted(pkgutil.iter_modules(cli_pkg.__path__), key=lambda m: m.name):
        if info.name.startswith("cmd_"):
            module = importlib.import_module(f"fuzzytune.cli.{info.name}")
            module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the process exit code."""
    try:
        parser = build_parser()
    except ImportError as err:  # an optional extra is not installed: one line, not a trace
        missing = missing_extra(err, needed_by="the fuzzytune command line")
        if missing is None:
            raise
        print(f"fuzzytune: error: {missing}", file=sys.stderr)
        return EXIT_BAD_INPUT
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_BAD_INPUT
    try:
        return int(args.func(args) or EXIT_OK)
    except FuzzytuneError as err:
        if args.debug:
            raise
        print(f"fuzzytune: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ImportError as err:
        missing = missing_extra(err, needed_by=f"fuzzytune {args.command}")
        if missing is None or args.debug:
            raise
        print(f"fuzzytune: error: {missing}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("fuzzytune: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # The reader of our output went away (``fuzzytune eval ... | head``): stop quietly.
        _silence_stdout()
        return EXIT_OK


def _silence_stdout() -> None:
    import os

    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
