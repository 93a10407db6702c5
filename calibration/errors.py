"""The calibration package's exceptions. Messages say what was expected and what was found."""


class CalibrationError(ValueError):
    """A calibration input or result is unusable, e.g. `need >= 10 board views, got 4`."""


class CameraFileError(CalibrationError):
    """A camera file is missing, unreadable or malformed; the message names the field."""


class StationFileError(CalibrationError):
    """A station (surveyed pose + runway) file is missing, unreadable or malformed."""
