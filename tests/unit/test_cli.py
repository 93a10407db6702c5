"""The console entry point: help, and user errors become exit code 2."""

import subprocess
import sys


def test_help_lists_commands() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "service", "--help"], capture_output=True, text=True, check=True
    )
    assert "runway-tracker" in out.stdout


def test_unknown_command_exits_2() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "service", "no-such-command"], capture_output=True, text=True
    )
    assert out.returncode == 2
