"""The command line's own behaviour."""

from __future__ import annotations

import subprocess
import sys

from fuzzytune.cli.main import main


def test_no_command_prints_help(capsys):
    """Without a command the help is printed and the exit code is non-zero."""
    assert main([]) == 2
    assert "usage: fuzzytune" in capsys.readouterr().out


def test_console_script_runs():
    """``python -m fuzzytune --version`` works from a subprocess."""
    out = subprocess.run(
        [sys.executable, "-m", "fuzzytune", "--version"], capture_output=True, text=True, check=True
    )
    assert out.stdout.startswith("fuzzytune ")
