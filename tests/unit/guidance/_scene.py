"""A station and a straight 3-degree approach, built in code for the guidance tests."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from calibration.station import (
    CameraPose,
    GeodeticPoint,
    Runway,
    Station,
    rotation_enu_from_camera,
    runway_to_camera,
)
from service.tracking.output import TrackOutput, TrackStatus

FloatArray = npt.NDArray[np.float64]


def make_station(geoid_m: float = 48.5) -> Station:
    thr = GeodeticPoint(lat_deg=47.4, lon_deg=8.55, height_m=450.0)
    # Camera 30 m left of the centreline, 20 m beyond the threshold, looking back up the
    # approach (runway heading 090: the aircraft comes from the west).
    cam = GeodeticPoint(lat_deg=47.40027, lon_deg=8.55026, height_m=452.0)
    return Station(
        camera_pose=CameraPose(
            position=cam,
            rotation_enu_from_camera=rotation_enu_from_camera(270.0, 3.0, 0.0).tolist(),
        ),
        runway=Runway(threshold=thr, heading_deg=90.0, glide_path_deg=3.0),
        geoid_separation_m=geoid_m,
    )


def on_glide_path(station: Station, distance_m: float, offset_right_m: float = 0.0) -> FloatArray:
    """(3,) runway-frame point on the glide path, distance_m before the threshold."""
    rw = station.runway
    z = rw.threshold_crossing_height_m + distance_m * np.tan(np.radians(rw.glide_path_deg))
    return np.array([-distance_m, -offset_right_m, z])


def track_at(
    station: Station,
    pos_rwy_m: FloatArray,
    vel_rwy_mps: FloatArray,
    t_s: float,
    seq: int = 0,
    cov_cam_m2: FloatArray | None = None,
    valid: bool = True,
) -> TrackOutput:
    p = runway_to_camera(station, pos_rwy_m)
    v = runway_to_camera(station, pos_rwy_m + vel_rwy_mps) - p
    return TrackOutput(
        seq=seq,
        t_s=t_s,
        valid=valid,
        status=TrackStatus.CONFIRMED if valid else TrackStatus.COASTING,
        pos_cam_m=p,
        vel_cam_mps=v,
        cov_cam_m2=np.diag([0.5, 0.5, 25.0]) if cov_cam_m2 is None else cov_cam_m2,
        protection_level_m=12.0,
    )
