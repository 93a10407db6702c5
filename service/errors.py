"""One exception hierarchy for the station. The CLI turns these into exit code 2.

Messages say expected vs actual:
`InputError("wingspan must be a positive number of metres, got -3")`.
"""


class RunwayTrackerError(Exception):
    """Base of every error the station raises on purpose."""


class InputError(RunwayTrackerError):
    """Bad user input: an argument, a file or a request that cannot be used as given."""


class SourceError(RunwayTrackerError):
    """A frame source cannot be opened or has died."""


class ConfigError(InputError):
    """A configuration file or value is invalid; the message names the field."""
