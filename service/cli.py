"""`runway-tracker`: the console entry point. Each subcommand lives in its own module."""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from calibration.errors import CalibrationError
from service.errors import RunwayTrackerError

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2

# Subcommand name -> module with `register(subparsers: argparse._SubParsersAction) -> None`.
# Only the chosen command's module is imported, so `runway-tracker track` does not pay for
# FastAPI, matplotlib or pymavlink; `--help` imports them all to list them.
COMMANDS: dict[str, str] = {
    "serve": "service.commands.serve",
    "replay": "service.commands.replay",
    "calibrate": "calibration.cli",
    "simulate": "service.commands.simulate",
    "evaluate": "service.commands.evaluate",
    "track": "service.commands.track",
    "dme-sim": "service.commands.dme_sim",
    "mark-range": "service.commands.mark_range",
}
COMMAND_MODULES: tuple[str, ...] = tuple(dict.fromkeys(COMMANDS.values()))


def _modules_for(argv: Sequence[str]) -> tuple[str, ...]:
    """The modules to import: the chosen command's alone, or all (help, unknown command)."""
    chosen = next((a for a in argv if not a.startswith("-")), None)
    if chosen is not None and chosen in COMMANDS:
        return (COMMANDS[chosen],)
    return COMMAND_MODULES


class _Parser(argparse.ArgumentParser):
    """argparse exits 2 on usage errors already; keep its one-line message."""


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    parser = _Parser(
        prog="runway-tracker",
        description="Monocular runway-side tracking of an approaching aircraft by its wingspan.",
    )
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    modules = COMMAND_MODULES if argv is None else _modules_for(argv)
    for name in modules:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.WARNING - 10 * min(args.verbose, 2),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    try:
        code: int = args.func(args)
    except (RunwayTrackerError, CalibrationError) as exc:
        print(f"runway-tracker {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return code


if __name__ == "__main__":
    sys.exit(main())
