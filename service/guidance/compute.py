"""From a track (camera frame) to guidance: geodetic position, NED velocity, accuracy, deviations.

Frames are the ones of calibration.station (camera, ENU at the camera, runway at the threshold,
WGS84). All conversions go through calibration.station (pymap3d); nothing here models the
ellipsoid. Pure: no I/O, no clock.

Deviation conventions (runway frame: x along the landing direction, y left, z up, origin on
the threshold centre):
- cross_track_m: signed distance from the extended centreline, positive RIGHT of it (-y).
- glide_path_deviation_m: height above the glide path at the aircraft's along-track position,
  positive above. The glide path passes threshold_crossing_height_m over the threshold and
  descends at glide_path_deg.
- glide_path_deviation_deg: elevation of the aircraft seen from the glide-path intercept point
  (where the path meets the ground beyond the threshold) minus glide_path_deg, positive above.
- distance_to_threshold_m: along-track distance to the threshold, positive before it (-x).
- height_above_threshold_m: height above the threshold's ground point (z).
- time_to_threshold_s: distance_to_threshold_m / along-track closing speed; None when not
  closing or past the threshold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from calibration.station import (
    GeodeticPoint,
    Station,
    camera_to_geodetic,
    camera_to_runway,
    geodetic_to_enu,
)
from service.tracking.output import TrackOutput, TrackStatus

FloatArray = npt.NDArray[np.float64]

# Finite-difference step used to carry the velocity into the aircraft's own NED frame and into
# the runway frame through the station conversions (exact for straight flight; the curvature
# of the Earth over 1 s of flight is below 1e-5 rad).
_VEL_STEP_S = 1.0

_ENU_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


@dataclass(frozen=True, slots=True)
class Guidance:
    """One frame's guidance, everything the uplink, API and recorder need.

    pos_cam_m: (3,) camera frame; pos_rwy_m: (3,) runway frame; vel_rwy_mps: (3,) runway frame.
    vel_ned_mps: (3,) north/east/down at the aircraft. cov_ned_m2: (3, 3) position covariance in
    NED (m^2). sigma_h_m: horizontal 1-sigma (DRMS, sqrt(var_n + var_e)); sigma_v_m: vertical
    1-sigma; sigma_range_m: 1-sigma along the camera's line of sight. sigma_speed_mps: 1-sigma of
    the horizontal velocity when the track provides a velocity covariance, else None;
    cov_vel_ned_m2ps2: (3, 3) that velocity covariance in NED ((m/s)^2), else None.
    valid: the track's own validity AND every number finite.
    """

    t_capture_s: float
    seq: int
    valid: bool
    status: TrackStatus
    pos_cam_m: FloatArray  # (3,)
    pos_rwy_m: FloatArray  # (3,)
    vel_rwy_mps: FloatArray  # (3,)
    lat_deg: float
    lon_deg: float
    alt_ellipsoid_m: float
    alt_msl_m: float
    vel_ned_mps: FloatArray  # (3,)
    cov_ned_m2: FloatArray  # (3, 3)
    sigma_h_m: float
    sigma_v_m: float
    sigma_range_m: float
    sigma_speed_mps: float | None
    protection_level_m: float | None
    cross_track_m: float
    glide_path_deviation_m: float
    glide_path_deviation_deg: float
    distance_to_threshold_m: float
    height_above_threshold_m: float
    groundspeed_mps: float
    course_deg: float
    time_to_threshold_s: float | None
    cov_vel_ned_m2ps2: FloatArray | None = None  # (3, 3)

    def numbers_finite(self) -> bool:
        """True when every position, velocity and accuracy number is finite."""
        arrays = (self.pos_cam_m, self.pos_rwy_m, self.vel_rwy_mps, self.vel_ned_mps)
        scalars = (
            self.t_capture_s,
            self.lat_deg,
            self.lon_deg,
            self.alt_ellipsoid_m,
            self.alt_msl_m,
            self.sigma_h_m,
            self.sigma_v_m,
            self.sigma_range_m,
            self.cross_track_m,
            self.glide_path_deviation_m,
            self.glide_path_deviation_deg,
            self.distance_to_threshold_m,
            self.height_above_threshold_m,
            self.groundspeed_mps,
        )
        return bool(
            all(np.all(np.isfinite(a)) for a in arrays)
            and np.all(np.isfinite(self.cov_ned_m2))
            and all(math.isfinite(s) for s in scalars)
            and (self.sigma_speed_mps is None or math.isfinite(self.sigma_speed_mps))
            and (
                self.cov_vel_ned_m2ps2 is None or bool(np.all(np.isfinite(self.cov_vel_ned_m2ps2)))
            )
            and (self.protection_level_m is None or math.isfinite(self.protection_level_m))
        )


def _vec3(a: FloatArray | None) -> FloatArray:
    if a is None:
        return np.full(3, np.nan)
    v = np.asarray(a, dtype=np.float64).reshape(-1)
    return v if v.shape == (3,) else np.full(3, np.nan)


def _mat3(a: FloatArray | None) -> FloatArray:
    if a is None:
        return np.full((3, 3), np.nan)
    m = np.asarray(a, dtype=np.float64)
    return m if m.shape == (3, 3) else np.full((3, 3), np.nan)


def _sqrt_nonneg(x: float) -> float:
    return math.sqrt(x) if x >= 0.0 else math.nan


def _ned_velocity(station: Station, pos_cam_m: FloatArray, vel_cam_mps: FloatArray) -> FloatArray:
    """(3,) NED velocity at the aircraft: difference of two geodetic points 1 s apart."""
    if not (np.all(np.isfinite(pos_cam_m)) and np.all(np.isfinite(vel_cam_mps))):
        return np.full(3, np.nan)
    lla = camera_to_geodetic(station, np.stack([pos_cam_m, pos_cam_m + vel_cam_mps * _VEL_STEP_S]))
    h0 = float(lla[0, 2])
    if not (-500.0 <= h0 <= 10000.0):
        return np.full(3, np.nan)
    here = GeodeticPoint(lat_deg=float(lla[0, 0]), lon_deg=float(lla[0, 1]), height_m=h0)
    enu = geodetic_to_enu(here, lla[1]) / _VEL_STEP_S
    return np.asarray(_ENU_TO_NED @ enu, dtype=np.float64)


def ned_offset_m(from_lla: FloatArray, to_lla: FloatArray) -> FloatArray:
    """(3,) NED vector between geodetic points [lat_deg, lon_deg, h_m], NED at from_lla."""
    origin = GeodeticPoint(
        lat_deg=float(from_lla[0]), lon_deg=float(from_lla[1]), height_m=float(from_lla[2])
    )
    return np.asarray(_ENU_TO_NED @ geodetic_to_enu(origin, to_lla), dtype=np.float64)


def guidance_from_track(out: TrackOutput, station: Station) -> Guidance | None:
    """Guidance for one TrackOutput, or None when there is no track position at all.

    Covariance: C_enu = R C_cam R^T with R = rotation_enu_from_camera (the ENU at the camera
    and at the aircraft differ by < 1 mrad within 6 km, far below the track's own errors).
    """
    if out.pos_cam_m is None:
        return None
    pos_cam = _vec3(out.pos_cam_m)
    vel_cam = _vec3(out.vel_cam_mps)
    cov_cam = _mat3(out.cov_cam_m2)
    rwy = station.runway

    with np.errstate(all="ignore"):  # non-finite input propagates as NaN and flips `valid`
        lla = camera_to_geodetic(station, pos_cam)
        pos_rwy = camera_to_runway(station, pos_cam)
        vel_rwy = (
            camera_to_runway(station, pos_cam + vel_cam * _VEL_STEP_S) - pos_rwy
        ) / _VEL_STEP_S
        vel_ned = _ned_velocity(station, pos_cam, vel_cam)

    r = station.camera_pose.r_enu_cam
    cov_ned = _ENU_TO_NED @ (r @ cov_cam @ r.T) @ _ENU_TO_NED.T
    sigma_h = _sqrt_nonneg(float(cov_ned[0, 0] + cov_ned[1, 1]))
    sigma_v = _sqrt_nonneg(float(cov_ned[2, 2]))
    rng = float(np.linalg.norm(pos_cam))
    los = pos_cam / rng if rng > 0.0 else np.full(3, np.nan)
    sigma_range = _sqrt_nonneg(float(los @ cov_cam @ los))

    sigma_speed: float | None = None
    cv_ned: FloatArray | None = None
    if out.cov_vel_cam_m2ps2 is not None:
        cv = _mat3(out.cov_vel_cam_m2ps2)
        cv_ned = _ENU_TO_NED @ (r @ cv @ r.T) @ _ENU_TO_NED.T
        sigma_speed = _sqrt_nonneg(float(cv_ned[0, 0] + cv_ned[1, 1]))

    x, y, z = (float(c) for c in pos_rwy)
    tan_gp = math.tan(math.radians(rwy.glide_path_deg))
    gp_height_m = rwy.threshold_crossing_height_m + (-x) * tan_gp
    gpip_x_m = rwy.threshold_crossing_height_m / tan_gp
    elev_deg = math.degrees(math.atan2(z, gpip_x_m - x)) if math.isfinite(x + z) else math.nan
    distance = -x
    closing = float(vel_rwy[0])
    ttt = distance / closing if (closing > 0.1 and distance > 0.0) else None
    gs = float(math.hypot(vel_ned[0], vel_ned[1]))
    course = math.degrees(math.atan2(vel_ned[1], vel_ned[0])) % 360.0 if gs > 0 else 0.0

    g = Guidance(
        t_capture_s=float(out.t_s),
        seq=int(out.seq),
        valid=bool(out.valid),
        status=out.status,
        pos_cam_m=pos_cam,
        pos_rwy_m=pos_rwy,
        vel_rwy_mps=vel_rwy,
        lat_deg=float(lla[0]),
        lon_deg=float(lla[1]),
        alt_ellipsoid_m=float(lla[2]),
        alt_msl_m=float(lla[2]) - station.geoid_separation_m,
        vel_ned_mps=vel_ned,
        cov_ned_m2=cov_ned,
        sigma_h_m=sigma_h,
        sigma_v_m=sigma_v,
        sigma_range_m=sigma_range,
        sigma_speed_mps=sigma_speed,
        protection_level_m=(
            None if out.protection_level_m is None else float(out.protection_level_m)
        ),
        cross_track_m=-y,
        glide_path_deviation_m=z - gp_height_m,
        glide_path_deviation_deg=elev_deg - rwy.glide_path_deg,
        distance_to_threshold_m=distance,
        height_above_threshold_m=z,
        groundspeed_mps=gs,
        course_deg=course,
        time_to_threshold_s=ttt,
        cov_vel_ned_m2ps2=cv_ned,
    )
    if g.valid and not g.numbers_finite():
        g = replace(g, valid=False)
    return g
