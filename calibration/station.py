"""The station file: where the camera stands, where it points, and the runway it watches.

Frames (all right-handed, metres):
- camera: x right, y down, z forward (optical axis), origin at the camera centre.
- ENU: local East-North-Up tangent plane with its origin at the camera centre.
- runway: origin at the threshold centre on the ground; x along the runway in the landing
  direction, y to the left, z up. An aircraft on approach has x < 0; it is right of the
  centreline when y < 0.
- geodetic: WGS84 latitude/longitude in degrees, height above the ellipsoid in metres;
  MSL altitude = ellipsoid height - geoid_separation_m.

Conversions use pymap3d (no hand-written ellipsoid code).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import numpy as np
import numpy.typing as npt
import pymap3d
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from calibration.errors import StationFileError

FloatArray = npt.NDArray[np.float64]


class GeodeticPoint(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    lat_deg: Annotated[float, Field(ge=-90, le=90, description="WGS84 latitude, degrees")]
    lon_deg: Annotated[float, Field(ge=-180, le=180, description="WGS84 longitude, degrees")]
    height_m: Annotated[
        float, Field(ge=-500, le=10000, description="height above the WGS84 ellipsoid, m")
    ]


class CameraPose(BaseModel):
    """Surveyed camera position and orientation (rotation taking camera vectors to ENU)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    position: GeodeticPoint
    rotation_enu_from_camera: Annotated[
        list[list[float]],
        Field(description="3x3 rotation matrix, columns = camera x, y, z axes in ENU"),
    ]

    @field_validator("rotation_enu_from_camera")
    @classmethod
    def _check_rotation(cls, v: list[list[float]]) -> list[list[float]]:
        r = np.asarray(v, dtype=np.float64)
        if r.shape != (3, 3) or not np.all(np.isfinite(r)):
            raise ValueError(f"must be a finite 3x3 matrix, got shape {r.shape}")
        if not np.allclose(r.T @ r, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
            raise ValueError("must be a proper rotation (orthonormal, det +1)")
        return v

    @property
    def r_enu_cam(self) -> FloatArray:
        return np.asarray(self.rotation_enu_from_camera, dtype=np.float64)


class Runway(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    threshold: GeodeticPoint
    heading_deg: Annotated[
        float, Field(ge=0, lt=360, description="true heading of the landing direction, degrees")
    ]
    glide_path_deg: Annotated[float, Field(gt=0, le=10, description="glide-path angle")] = 3.0
    threshold_crossing_height_m: Annotated[
        float, Field(ge=0, le=50, description="glide path height over the threshold, m")
    ] = 15.0
    length_m: Annotated[float, Field(gt=0, le=6000, description="runway length, m")] = 800.0
    width_m: Annotated[float, Field(gt=0, le=100, description="runway width, m")] = 20.0


class Station(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    name: Annotated[str, Field(max_length=100, description="station name")] = "station"
    camera_pose: CameraPose
    runway: Runway
    geoid_separation_m: Annotated[
        float, Field(ge=-120, le=120, description="geoid height N: MSL = ellipsoid - N, m")
    ] = 0.0


def rotation_enu_from_camera(
    azimuth_deg: float, elevation_deg: float, roll_deg: float
) -> FloatArray:
    """Rotation whose columns are the camera's x (right), y (down), z (forward) axes in ENU.

    azimuth_deg: bearing of the optical axis, clockwise from true north.
    elevation_deg: optical axis above the horizon. roll_deg: rotation about the optical axis,
    positive turning the image's right side down.
    """
    az, el, rl = (math.radians(a) for a in (azimuth_deg, elevation_deg, roll_deg))
    fwd = np.array([math.sin(az) * math.cos(el), math.cos(az) * math.cos(el), math.sin(el)])
    right0 = np.array([math.cos(az), -math.sin(az), 0.0])
    down0 = np.cross(fwd, right0)
    right = math.cos(rl) * right0 + math.sin(rl) * down0
    down = np.cross(fwd, right)
    return np.column_stack([right, down, fwd])


def camera_angles_deg(r_enu_cam: FloatArray) -> tuple[float, float, float]:
    """Inverse of rotation_enu_from_camera: (azimuth_deg, elevation_deg, roll_deg)."""
    fwd = r_enu_cam[:, 2]
    az = math.degrees(math.atan2(fwd[0], fwd[1])) % 360.0
    el = math.degrees(math.asin(max(-1.0, min(1.0, fwd[2]))))
    r0 = rotation_enu_from_camera(az, el, 0.0)
    right = r_enu_cam[:, 0]
    roll = math.degrees(math.atan2(float(right @ r0[:, 1]), float(right @ r0[:, 0])))
    return az, el, roll


def camera_to_enu(pose: CameraPose, pos_cam_m: FloatArray) -> FloatArray:
    """(..., 3) camera-frame points -> (..., 3) ENU points about the camera centre."""
    return np.asarray(pos_cam_m, dtype=np.float64) @ pose.r_enu_cam.T


def enu_to_camera(pose: CameraPose, pos_enu_m: FloatArray) -> FloatArray:
    return np.asarray(pos_enu_m, dtype=np.float64) @ pose.r_enu_cam


def camera_up(pose: CameraPose) -> tuple[float, float, float]:
    """The local vertical (ENU up) as a unit vector in the camera frame of the surveyed
    pose: a level camera's is (0, -1, 0); one pitched up by p has a forward part sin p."""
    up = enu_to_camera(pose, np.array([0.0, 0.0, 1.0]))
    return float(up[0]), float(up[1]), float(up[2])


def enu_to_geodetic(origin: GeodeticPoint, pos_enu_m: FloatArray) -> FloatArray:
    """(..., 3) ENU -> (..., 3) [lat_deg, lon_deg, height_m] (pymap3d.enu2geodetic)."""
    e = np.asarray(pos_enu_m, dtype=np.float64)
    lat, lon, h = pymap3d.enu2geodetic(
        e[..., 0], e[..., 1], e[..., 2], origin.lat_deg, origin.lon_deg, origin.height_m
    )
    return np.stack([np.asarray(lat), np.asarray(lon), np.asarray(h)], axis=-1)


def geodetic_to_enu(origin: GeodeticPoint, lla: FloatArray) -> FloatArray:
    """(..., 3) [lat_deg, lon_deg, height_m] -> (..., 3) ENU about origin (pymap3d)."""
    g = np.asarray(lla, dtype=np.float64)
    e, n, u = pymap3d.geodetic2enu(
        g[..., 0], g[..., 1], g[..., 2], origin.lat_deg, origin.lon_deg, origin.height_m
    )
    return np.stack([np.asarray(e), np.asarray(n), np.asarray(u)], axis=-1)


def camera_to_geodetic(station: Station, pos_cam_m: FloatArray) -> FloatArray:
    return enu_to_geodetic(
        station.camera_pose.position, camera_to_enu(station.camera_pose, pos_cam_m)
    )


def geodetic_to_camera(station: Station, lla: FloatArray) -> FloatArray:
    return enu_to_camera(station.camera_pose, geodetic_to_enu(station.camera_pose.position, lla))


def _runway_axes_enu(runway: Runway) -> FloatArray:
    """Rows: runway x (landing direction), y (left), z (up) in ENU."""
    hd = math.radians(runway.heading_deg)
    x = np.array([math.sin(hd), math.cos(hd), 0.0])
    z = np.array([0.0, 0.0, 1.0])
    return np.stack([x, np.cross(z, x), z])


def camera_to_runway(station: Station, pos_cam_m: FloatArray) -> FloatArray:
    """(..., 3) camera-frame points -> (..., 3) runway-frame points (x along, y left, z up)."""
    lla = camera_to_geodetic(station, pos_cam_m)
    enu_thr = geodetic_to_enu(station.runway.threshold, lla)
    return enu_thr @ _runway_axes_enu(station.runway).T


def runway_to_camera(station: Station, pos_rwy_m: FloatArray) -> FloatArray:
    enu_thr = np.asarray(pos_rwy_m, dtype=np.float64) @ _runway_axes_enu(station.runway)
    lla = enu_to_geodetic(station.runway.threshold, enu_thr)
    return geodetic_to_camera(station, lla)


def load_station(path: str | Path) -> Station:
    p = Path(path)
    if not p.is_file():
        raise StationFileError(f"station file not found: {p}")
    try:
        doc = yaml.safe_load(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise StationFileError(f"station file {p} is not readable YAML: {exc}") from exc
    try:
        return Station.model_validate(doc)
    except ValidationError as exc:
        first = exc.errors()[0]
        field = ".".join(str(x) for x in first["loc"])
        raise StationFileError(f"station file {p}: field '{field}': {first['msg']}") from exc


def save_station(path: str | Path, station: Station) -> None:
    Path(path).write_text(
        yaml.safe_dump(station.model_dump(mode="json"), sort_keys=False), encoding="utf-8"
    )
