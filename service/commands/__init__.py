"""One module per `runway-tracker` subcommand. Each exposes `register(subparsers)`.

A command's `run(args) -> int` returns the exit code; user errors are raised as
`service.errors.RunwayTrackerError` or `calibration.errors.CalibrationError` and become
exit code 2 with a one-line message (see service.cli).
"""
