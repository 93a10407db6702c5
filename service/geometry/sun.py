"""The sun's direction at the station: ENU from azimuth / elevation, azimuth / elevation from
the site and a UTC time, and the camera frame through the surveyed camera pose.

Why: the span model of paper B's heading correction (section 3.4, service.tracking.heading)
reads the near wing tip short when the sun lights that tip's side face; the chain
(service.pipeline.ChainConfig.sun_cam) needs the unit vector towards the sun in the camera
frame (x right, y down, z forward) to know when.

The solar position comes from the `astral` library (NOAA's solar calculator equations,
apparent elevation with standard atmospheric refraction): a maintained, tested algorithm
instead of an ephemeris of our own (it is within 0.01 deg of the NREL SPA's published
example, tests/unit/geometry/test_sun.py). The sun moves
about 0.25 deg per minute, so a caller refreshing once a minute is well inside what the
span model needs.

Frames: ENU is East-North-Up about the camera (calibration.station); azimuth is degrees
clockwise from true north, elevation degrees above the horizon. The camera pose's
rotation_enu_from_camera takes camera vectors to ENU (calibration.station.enu_to_camera is
its inverse, reused here). Below the horizon (elevation <= 0) no face is sunlit: None.

Pure: time is a parameter (an aware datetime), the clock is never read.
"""

from __future__ import annotations

import datetime as dt
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from astral import Observer
from astral.sun import azimuth as astral_azimuth
from astral.sun import elevation as astral_elevation

from calibration.station import CameraPose, GeodeticPoint, enu_to_camera

FloatArray = npt.NDArray[np.float64]
Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class SunDirection:
    """Where the sun is: azimuth_deg (clockwise from true north), elevation_deg (above the
    horizon, apparent) and sun_cam, the unit vector towards it in the camera frame (None
    below the horizon: no sunlit face)."""

    azimuth_deg: float
    elevation_deg: float
    sun_cam: Vec3 | None


def sun_enu(azimuth_deg: float, elevation_deg: float) -> FloatArray:
    """(3,) unit vector towards the sun in ENU: (sin az cos el, cos az cos el, sin el)."""
    _check_angles(azimuth_deg, elevation_deg)
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    return np.array([math.sin(az) * math.cos(el), math.cos(az) * math.cos(el), math.sin(el)])


def solar_az_el_deg(site: GeodeticPoint, when_utc: dt.datetime) -> tuple[float, float]:
    """(azimuth_deg in [0, 360), apparent elevation_deg) of the sun seen from `site` at
    `when_utc` (a timezone-aware datetime; any offset, converted to UTC) by astral."""
    if when_utc.tzinfo is None or when_utc.utcoffset() is None:
        raise ValueError(f"when_utc must be timezone-aware, got naive {when_utc.isoformat()}")
    t = when_utc.astimezone(dt.UTC)
    obs = Observer(latitude=site.lat_deg, longitude=site.lon_deg, elevation=site.height_m)
    az = float(astral_azimuth(obs, t)) % 360.0
    el = float(astral_elevation(obs, t, with_refraction=True))
    return az, el


def sun_in_camera(pose: CameraPose, azimuth_deg: float, elevation_deg: float) -> Vec3 | None:
    """The unit vector towards the sun in the camera frame of `pose` (the surveyed camera
    pose: r_enu_cam^T sun_enu), None when the sun is on or below the horizon."""
    s = sun_enu(azimuth_deg, elevation_deg)
    if not elevation_deg > 0.0:
        return None
    c = enu_to_camera(pose, s)  # (3,)
    return float(c[0]), float(c[1]), float(c[2])


def sun_direction(pose: CameraPose, azimuth_deg: float, elevation_deg: float) -> SunDirection:
    """SunDirection from a given azimuth / elevation (a simulator's lighting, an operator's
    value) through the camera pose."""
    return SunDirection(
        azimuth_deg=azimuth_deg % 360.0,
        elevation_deg=elevation_deg,
        sun_cam=sun_in_camera(pose, azimuth_deg, elevation_deg),
    )


def sun_at(pose: CameraPose, when_utc: dt.datetime) -> SunDirection:
    """SunDirection at the camera's surveyed position and `when_utc` (solar_az_el_deg)."""
    az, el = solar_az_el_deg(pose.position, when_utc)
    return sun_direction(pose, az, el)


def _check_angles(azimuth_deg: float, elevation_deg: float) -> None:
    if not (math.isfinite(azimuth_deg) and math.isfinite(elevation_deg)):
        raise ValueError(f"sun angles must be finite, got az {azimuth_deg}, el {elevation_deg}")
    if not -90.0 <= elevation_deg <= 90.0:
        raise ValueError(f"sun elevation must be in [-90, 90] deg, got {elevation_deg}")
