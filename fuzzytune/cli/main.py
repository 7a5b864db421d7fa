"""Entry point of the ``fuzzytune`` command.

Sub-commands live in ``fuzzytune/cli/cmd_*.py`` modules, one concept each; every module
exposes ``register(subparsers)``, which adds its parsers and sets ``func`` (``args -> int``).
This module finds them, parses the command line and makes sure that **no exception of any
kind reaches the user as a traceback** (only with ``--debug``):

- a :class:`~fuzzytune.errors.FuzzytuneError` (bad input) is printed as its one line, exit 2;
- an ``OSError`` (disk full, permission denied on an output, ...) names the file, exit 2;
- ``MemoryError`` / ``RecursionError`` / anything else is one line naming the exception and
  suggesting ``--debug``, exit 3 (a defect in fuzzytune or its libraries: please report it);
- Ctrl-C (``KeyboardInterrupt``, also while the sub-commands' libraries are being imported)
  prints ``fuzzytune: interrupted`` and exits 130; a closed output pipe exits 0 quietly.

Conventions shared by every sub-command (``docs/cli.md``): ``--json`` prints one JSON
document on stdout and nothing else there (progress and diagnostics go to stderr); ``--out``
is a file for commands that write one file and a folder for commands that write several;
``-`` reads a rule file from stdin; an output never replaces an input, and an existing output
file is replaced only with ``--force``. ``--help`` shows every option's default.

This module imports nothing heavy at the top, so that an interrupt during start-up lands in
the handlers below.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3
EXIT_INTERRUPTED = 130

_DEBUG_HINT = "run with --debug for the traceback"


class HelpFormatter(argparse.HelpFormatter):
    """Help that shows each option's default (unless it is None/False or already stated)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        if (
            action.help is argparse.SUPPRESS
            or "default" in text.lower()
            or default is None
            or default is False
            or default is argparse.SUPPRESS
            or default == []
            or isinstance(action, argparse._VersionAction | argparse._HelpAction)
        ):
            return action.help
        if not action.option_strings and action.nargs not in ("?", "*"):
            return action.help
        return f"{text} (default: %(default)s)" if text else "(default: %(default)s)"


class ArgumentParser(argparse.ArgumentParser):
    """The parser class of every (sub-)command: defaults shown in ``--help``."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser with every discovered sub-command."""
    import importlib
    import pkgutil

    import fuzzytune.cli as cli_pkg
    from fuzzytune import __version__

    parser = ArgumentParser(
        prog="fuzzytune",
        description="Design, tune and deploy fuzzy controllers from recorded data.",
    )
    parser.add_argument("--version", action="version", version=f"fuzzytune {__version__}")
    parser.add_argument(
        "--debug", action="store_true", help="show tracebacks on errors (also after COMMAND)"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=ArgumentParser)
    for info in sorted(pkgutil.iter_modules(cli_pkg.__path__), key=lambda m: m.name):
        if info.name.startswith("cmd_"):
            module = importlib.import_module(f"fuzzytune.cli.{info.name}")
            module.register(sub)
    return parser


def _split_debug(argv: Sequence[str] | None) -> tuple[list[str], bool]:
    """Take ``--debug`` from anywhere before ``--`` (also after the sub-command)."""
    args = sys.argv[1:] if argv is None else list(argv)
    end = args.index("--") if "--" in args else len(args)
    head = [a for a in args[:end] if a != "--debug"]
    return head + args[end:], len(head) != end


def _error(message: str) -> None:
    # A SpecError may carry several problems, one line each: they are all printed.
    _quiet_stderr_line(f"fuzzytune: error: {message}")


def _os_message(err: OSError) -> str:
    where = err.filename if err.filename is not None else ""
    what = err.strerror or str(err) or type(err).__name__
    return f"{where}: {what}" if where else what


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the process exit code (never raises without --debug)."""
    argv, debug = _split_debug(argv)
    _tolerant_stdout()
    try:
        return _main(argv, debug)
    except SystemExit:
        raise
    except KeyboardInterrupt:
        if debug:
            raise
        _quiet_stderr_line("fuzzytune: interrupted")
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # The reader of our output went away (``fuzzytune eval ... | head``): stop quietly.
        _silence_stdout()
        return EXIT_OK
    except BaseException as err:
        if debug:
            raise
        from fuzzytune.errors import FuzzytuneError

        if isinstance(err, FuzzytuneError):
            _error(str(err))
            return EXIT_BAD_INPUT
        if isinstance(err, ImportError):
            from fuzzytune._extras import missing_extra

            # An optional extra is not installed: one line naming the extra to install.
            missing = missing_extra(err, needed_by=_command_name(argv))
            if missing is not None:
                _error(str(missing))
                return EXIT_BAD_INPUT
        if isinstance(err, OSError):
            _error(_os_message(err))
            return EXIT_BAD_INPUT
        if isinstance(err, MemoryError):
            _error(f"out of memory ({_DEBUG_HINT}); is an input far larger than expected?")
            return EXIT_INTERNAL
        if isinstance(err, RecursionError):
            _error(f"an input is nested too deeply to process ({_DEBUG_HINT})")
            return EXIT_INTERNAL
        first = (str(err).splitlines() or [""])[0]
        first = first if len(first) <= 300 else first[:297] + "..."
        _error(f"internal error: {type(err).__name__}: {first} ({_DEBUG_HINT})")
        return EXIT_INTERNAL


def _command_name(argv: Sequence[str]) -> str:
    """``fuzzytune COMMAND`` for messages (the first argument that is not an option)."""
    command = next((a for a in argv if not a.startswith("-")), "")
    return f"fuzzytune {command}".strip()


def _main(argv: Sequence[str], debug: bool) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.debug = debug
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_BAD_INPUT
    return int(args.func(args) or EXIT_OK)


def _tolerant_stdout() -> None:
    """File names that are not valid UTF-8 (surrogate escapes) print as ``\\udcff``, never raise."""
    reconfigure = getattr(sys.stdout, "reconfigure", None)
    if reconfigure is not None:
        try:
            reconfigure(errors="backslashreplace")
        except (ValueError, OSError):  # pragma: no cover - a detached or closed stream
            pass


def _quiet_stderr_line(text: str) -> None:
    try:
        print(text, file=sys.stderr)
    except (OSError, ValueError):
        pass


def _silence_stdout() -> None:
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def entry() -> None:  # pragma: no cover - exercised through ``python -m fuzzytune``
    """Console entry: ``sys.exit(main())`` with Ctrl-C before ``main`` runs exiting 130."""
    try:
        code = main()
    except KeyboardInterrupt:
        code = EXIT_INTERRUPTED
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    entry()
