"""Errors of the paper-C solver. All are InputError: the caller gave a geometry or a set of
measurements from which no trustworthy fix can be computed."""

from service.errors import InputError


class GeometryError(InputError):
    """The stations and measurements cannot give a unique, trustworthy fix."""


class InsufficientStationsError(GeometryError):
    """Fewer independent ranges than unknowns."""


class DegenerateGeometryError(GeometryError):
    """Rank-deficient or ambiguous geometry (collinear stations, aircraft on a baseline)."""


class NoConvergenceError(GeometryError):
    """The iterated least squares did not settle within the allowed iterations."""
