"""Fusing range+bearing fixes from several ground cameras with unsynchronised timestamps.

Paper C's point carries over from DME to the station's cameras: each camera (a "station" at
a surveyed position) measures at its own instants, so measurements must be brought to one
epoch before they are combined, or the fused position lags by |V| dt. Two ways are offered:

- `fuse_at_epoch`: the paper's batch projection (eqs. 5-7) generalised to full position
  measurements: each camera's range/azimuth/elevation gives a position p_i at t_i, which is
  moved to the epoch with the aircraft velocity, p_i + V (t_j - t_i); the projected
  positions are combined by weighted least squares (eq. 10 with H = I, R = each
  measurement's covariance).
- `track_cameras`: the recursive EKF of service.dme.ekf, updated with each camera's
  measurement at its own timestamp (no projection needed).

Frame: one local East-North-Up site frame, metres (for example the ENU frame of
calibration.station about a reference camera). Azimuth is clockwise from North
(atan2(E, N)), elevation above the horizontal, radians.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial

import numpy as np
import numpy.typing as npt

from service.dme import ekf
from service.dme.errors import InsufficientStationsError
from service.errors import InputError
from service.tracking.output import CameraFix

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class CameraObservation:
    """One camera's measurement of the aircraft at t_s.

    camera_enu_m: (3,) surveyed camera position. range_m, azimuth_rad, elevation_rad: the
    aircraft as seen from the camera. sigma_*: 1-sigma errors (range m, angles rad).
    """

    t_s: float
    camera_enu_m: FloatArray
    range_m: float
    azimuth_rad: float
    elevation_rad: float
    sigma_range_m: float
    sigma_angle_rad: float

    def __post_init__(self) -> None:
        vals = (self.t_s, self.range_m, self.azimuth_rad, self.elevation_rad)
        if not all(math.isfinite(v) for v in vals):
            raise InputError(f"camera observation values must be finite, got {vals}")
        if self.range_m <= 0:
            raise InputError(f"camera range must be > 0 m, got {self.range_m}")
        if not (self.sigma_range_m > 0 and self.sigma_angle_rad > 0):
            raise InputError(
                "camera sigmas must be > 0, got "
                f"range {self.sigma_range_m} m, angle {self.sigma_angle_rad} rad"
            )

    def line_of_sight(self) -> FloatArray:
        """(3,) unit vector camera -> aircraft in ENU."""
        ce = math.cos(self.elevation_rad)
        return np.array(
            [
                ce * math.sin(self.azimuth_rad),
                ce * math.cos(self.azimuth_rad),
                math.sin(self.elevation_rad),
            ]
        )

    def position_enu_m(self) -> FloatArray:
        """(3,) measured aircraft position."""
        return np.asarray(self.camera_enu_m, np.float64) + self.range_m * self.line_of_sight()

    def covariance_enu_m2(self) -> FloatArray:
        """(3, 3) position covariance: sigma_range along the LOS, range x sigma_angle across."""
        u = self.line_of_sight()
        across = np.eye(3) - np.outer(u, u)
        return np.asarray(
            self.sigma_range_m**2 * np.outer(u, u)
            + (self.range_m * self.sigma_angle_rad) ** 2 * across
        )


def range_az_el(camera_enu_m: FloatArray, target_enu_m: FloatArray) -> tuple[float, float, float]:
    """Range (m), azimuth and elevation (rad) of the target seen from the camera (ENU)."""
    d = np.asarray(target_enu_m, np.float64) - np.asarray(camera_enu_m, np.float64)
    horiz = math.hypot(d[0], d[1])
    return float(np.linalg.norm(d)), math.atan2(d[0], d[1]), math.atan2(d[2], horiz)


def observation_from_camera_fix(
    fix: CameraFix,
    camera_enu_m: FloatArray,
    r_enu_from_cam: FloatArray,
    sigma_angle_rad: float,
) -> CameraObservation:
    """Turn the chain's CameraFix (camera frame) into a CameraObservation in site ENU.

    r_enu_from_cam: (3, 3) rotation, columns the camera axes in ENU (calibration.station).
    """
    los_enu = np.asarray(r_enu_from_cam, np.float64) @ np.asarray(fix.pos_cam_m, np.float64)
    if not np.all(np.isfinite(los_enu)) or float(np.linalg.norm(los_enu)) == 0.0:
        raise InputError(f"camera fix position must be finite and non-zero, got {fix.pos_cam_m}")
    _, az, el = range_az_el(np.zeros(3), los_enu)
    return CameraObservation(
        t_s=fix.t_s,
        camera_enu_m=np.asarray(camera_enu_m, np.float64),
        range_m=fix.range_m,
        azimuth_rad=az,
        elevation_rad=el,
        sigma_range_m=fix.sigma_range_m,
        sigma_angle_rad=sigma_angle_rad,
    )


@dataclass(frozen=True, slots=True)
class FusedFix:
    """Fused position at t_s: pos_enu_m (3,), cov_enu_m2 (3, 3), from n_used observations."""

    t_s: float
    pos_enu_m: FloatArray
    cov_enu_m2: FloatArray
    n_used: int


def fuse_at_epoch(
    observations: Sequence[CameraObservation],
    t_epoch_s: float,
    velocity_enu_m_s: FloatArray | None,
) -> FusedFix:
    """Batch fusion at t_epoch_s (paper C eqs. 5-7 and 10 for position measurements).

    velocity_enu_m_s: (3,) aircraft velocity; None fuses without time alignment (the
    paper's method 1, biased by |V| dt).
    """
    if not observations:
        raise InsufficientStationsError("need at least one camera observation to fuse, got 0")
    info = np.zeros((3, 3))
    vec = np.zeros(3)
    for o in observations:
        p = o.position_enu_m()
        if velocity_enu_m_s is not None:
            p = p + np.asarray(velocity_enu_m_s) * (t_epoch_s - o.t_s)
        w = np.linalg.inv(o.covariance_enu_m2())
        info += w
        vec += w @ p
    cov = np.asarray(np.linalg.inv(info), dtype=np.float64)
    return FusedFix(t_epoch_s, cov @ vec, cov, len(observations))


def update_camera(state: ekf.EkfState, obs: CameraObservation) -> ekf.EkfState:
    """EKF update (state in the site ENU frame) with range, azimuth and elevation."""
    d = state.pos_m - np.asarray(obs.camera_enu_m, np.float64)
    r = float(np.linalg.norm(d))
    rh2 = float(d[0] ** 2 + d[1] ** 2)
    rh = math.sqrt(rh2)
    if r == 0.0 or rh == 0.0:
        raise InputError("aircraft estimate coincides with or is straight above the camera")
    rng_, az, el = range_az_el(obs.camera_enu_m, state.pos_m)
    h = np.zeros((3, 6))
    h[0, :3] = d / r
    h[1, :3] = [d[1] / rh2, -d[0] / rh2, 0.0]
    h[2, :3] = [-d[2] * d[0] / (r * r * rh), -d[2] * d[1] / (r * r * rh), rh / (r * r)]
    d_az = (obs.azimuth_rad - az + math.pi) % (2.0 * math.pi) - math.pi
    innov = np.array([obs.range_m - rng_, d_az, obs.elevation_rad - el])
    rcov = np.diag([obs.sigma_range_m**2, obs.sigma_angle_rad**2, obs.sigma_angle_rad**2])
    return ekf.update(state, innov, h, rcov)


def track_cameras(
    observations: Sequence[CameraObservation],
    t_out_s: FloatArray,
    q_m2_s3: float,
    initial: ekf.EkfState | None = None,
) -> tuple[FloatArray, FloatArray]:
    """EKF over observations from any number of cameras, each at its own timestamp.

    Starts from `initial`, or from the first observation's position (velocity unknown,
    sigma 100 m/s). Returns (m, 3) positions and (m, 3, 3) covariances at t_out_s (m,).
    """
    obs = sorted(observations, key=lambda o: o.t_s)
    if not obs:
        raise InsufficientStationsError("need at least one camera observation to track, got 0")
    if initial is None:
        first = obs[0]
        sig = math.sqrt(float(np.trace(first.covariance_enu_m2())))
        initial = ekf.initial_state(first.t_s, first.position_enu_m(), np.zeros(3), sig, 100.0)
        obs = obs[1:]
    updates = [ekf.TimedUpdate(o.t_s, partial(update_camera, obs=o)) for o in obs]
    return ekf.run_filter(initial, updates, t_out_s, q_m2_s3)


def step_camera(
    state: ekf.EkfState | None,
    obs: CameraObservation,
    q_m2_s3: float,
    max_late_s: float = 1.0,
) -> ekf.EkfState:
    """One live fusion step, `state = step_camera(state, obs, q)`, for cameras whose frames
    arrive unsynchronised and with different latencies.

    - No state yet: start at the observation (velocity unknown, sigma 100 m/s).
    - obs.t_s >= state.t_s: predict to obs.t_s, then the range/azimuth/elevation update.
    - A late frame (obs.t_s < state.t_s, at most max_late_s old): paper C's projection
      (eqs. 5-7) applied to the measurement: its position p_i is moved to the state's time
      with the filter's velocity, p_i + V (t - t_i), its covariance inflated by
      dt^2 P_vv, and it updates the state as a position measurement (the correlation
      between V and the state is neglected, a documented approximation).
    Raises InputError for a frame older than max_late_s.
    """
    if state is None:
        sig = math.sqrt(float(np.trace(obs.covariance_enu_m2())))
        return ekf.initial_state(obs.t_s, obs.position_enu_m(), np.zeros(3), sig, 100.0)
    if obs.t_s >= state.t_s:
        return update_camera(ekf.predict(state, obs.t_s, q_m2_s3), obs)
    dt = state.t_s - obs.t_s
    if dt > max_late_s:
        raise InputError(
            f"camera frame is {dt:.3f} s older than the fused state; at most {max_late_s} s "
            "late frames are projected, older ones must be dropped"
        )
    projected = obs.position_enu_m() + state.vel_m_s * dt
    r = obs.covariance_enu_m2() + dt**2 * state.p_cov[3:, 3:]
    h = np.hstack([np.eye(3), np.zeros((3, 3))])
    return ekf.update(state, projected - state.pos_m, h, r)


def estimate_at(state: ekf.EkfState, t_s: float, q_m2_s3: float) -> tuple[FloatArray, FloatArray]:
    """(3,) position and (3, 3) covariance of the fused state predicted to t_s (>= state)."""
    out = ekf.predict(state, max(t_s, state.t_s), q_m2_s3)
    return out.pos_m, out.p_cov[:3, :3]
