"""The console entry point: help, and user errors become exit code 2."""

import subprocess
import sys

from service.cli import COMMANDS, build_parser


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


def test_every_command_is_registered_under_its_name() -> None:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert set(sub.choices) == set(COMMANDS)  # type: ignore[arg-type]


def test_only_the_chosen_command_module_is_imported() -> None:
    code = (
        "import sys; from service.cli import build_parser; build_parser(['track', '--help-x']); "
        "print('service.commands.serve' in sys.modules, 'service.commands.track' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True"]
