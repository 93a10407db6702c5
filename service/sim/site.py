"""The simulated site: camera intrinsics, the surveyed station file, and frame transforms.

The station (calibration.station.Station) is the single source of truth for geometry: the
renderer, the truth file and the GPS log all go through it, so the simulator and the tracker
share one camera model (service.geometry.pinhole) and one set of frame conversions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from calibration.camera_file import CameraIntrinsics
from calibration.station import (
    CameraPose,
    GeodeticPoint,
    Runway,
    Station,
    enu_to_geodetic,
    geodetic_to_enu,
    rotation_enu_from_camera,
    runway_to_camera,
)
from service.sim.scenario import Scenario, state_at

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class RigidTransform:
    """p_out = rot @ p_in + trans. rot: (3, 3); trans: (3,) metres."""

    rot: FloatArray
    trans: FloatArray

    def apply(self, pts_m: FloatArray) -> FloatArray:
        """(N, 3) -> (N, 3)."""
        return np.asarray(pts_m, dtype=np.float64) @ self.rot.T + self.trans


def build_camera(sc: Scenario) -> CameraIntrinsics:
    """Square pixels, centred principal point, f = W / (2 tan(HFOV / 2)), mild barrel."""
    return CameraIntrinsics.from_fov(
        sc.width_px, sc.height_px, sc.hfov_deg, np.asarray(sc.dist_coeffs, dtype=np.float64)
    )


def _runway(sc: Scenario) -> Runway:
    return Runway(
        threshold=GeodeticPoint(
            lat_deg=sc.station_lat_deg, lon_deg=sc.station_lon_deg, height_m=sc.threshold_height_m
        ),
        heading_deg=sc.runway_heading_deg % 360.0,
        glide_path_deg=sc.glide_path_deg,
        threshold_crossing_height_m=sc.threshold_crossing_height_m,
        length_m=sc.runway_length_m,
        width_m=sc.runway_width_m,
    )


def runway_axes_enu(heading_deg: float) -> FloatArray:
    """Rows: runway x (landing direction), y (left), z (up) in ENU."""
    hd = math.radians(heading_deg)
    x = np.array([math.sin(hd), math.cos(hd), 0.0])
    z = np.array([0.0, 0.0, 1.0])
    return np.stack([x, np.cross(z, x), z])


def build_station(sc: Scenario) -> Station:
    """Camera at sc.cam_rwy_m, aimed at the middle of the directions the path is seen in."""
    runway = _runway(sc)
    cam_enu_thr = np.asarray(sc.cam_rwy_m) @ runway_axes_enu(runway.heading_deg)
    cam_lla = enu_to_geodetic(runway.threshold, cam_enu_thr)
    cam_pos = GeodeticPoint(
        lat_deg=float(cam_lla[0]), lon_deg=float(cam_lla[1]), height_m=float(cam_lla[2])
    )
    # directions (ENU about the camera) to the path over the run
    ts = np.linspace(0.0, sc.duration_s, 64)
    pts_rwy = np.array([state_at(sc, float(t)).pos_rwy_m for t in ts])
    if sc.kind == "departure":  # aim at the climb-out, not at the pass beside the camera
        pts_rwy = pts_rwy[pts_rwy[:, 0] > sc.cam_rwy_m[0] + 150.0]
    lla = enu_to_geodetic(runway.threshold, pts_rwy @ runway_axes_enu(runway.heading_deg))
    d = geodetic_to_enu(cam_pos, lla)
    mean_dir = d[len(d) // 2] / np.linalg.norm(d[len(d) // 2])
    az0 = math.degrees(math.atan2(mean_dir[0], mean_dir[1]))
    az = (np.degrees(np.arctan2(d[:, 0], d[:, 1])) - az0 + 180.0) % 360.0 - 180.0
    el = np.degrees(np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1])))
    aim_az = (az0 + 0.5 * (az.min() + az.max())) % 360.0
    aim_el = 0.5 * (el.min() + el.max())
    rot = rotation_enu_from_camera(aim_az, aim_el, 0.0)
    pose = CameraPose(position=cam_pos, rotation_enu_from_camera=rot.tolist())
    return Station(
        name=f"sim-{sc.name}",
        camera_pose=pose,
        runway=runway,
        geoid_separation_m=sc.geoid_separation_m,
    )


def camera_from_runway(station: Station) -> RigidTransform:
    """The exact rigid transform runway frame -> camera frame (both are rigid frames of ECEF,
    so four points determine it)."""
    basis = np.vstack([np.zeros(3), np.eye(3) * 1000.0])
    cam = runway_to_camera(station, basis)
    rot = ((cam[1:] - cam[0]) / 1000.0).T
    u, _, vt = np.linalg.svd(rot)
    return RigidTransform(rot=u @ vt, trans=cam[0])
