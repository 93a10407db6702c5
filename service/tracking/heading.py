"""Heading-error compensation of the wingspan range (paper B section 3.4, Table 3).

Paper B assumes the wing is perpendicular to the line of sight. When the aircraft's wing
makes an angle psi with the plane perpendicular to the line of sight (unit vector u), the
subtended angle shrinks to theta ~= b cos(psi) / R, so the measured range R_meas = b / theta
is too long by 1 / cos(psi):

    R = c R_meas,    c = sqrt(1 - (d . u)^2) = cos(psi)           (d: unit wing direction)

Where the wing points comes from the track: in straight flight without crab the wing is
horizontal and perpendicular to the velocity, d = normalise(v x up). Its uncertainty comes
from the velocity covariance (sigma_psi ~ sigma_v_cross / |v|) and, for a crab the track
cannot see (wind from the side turns the body, not the path), from an allowance
`crab_sigma_rad` around an assumed crab angle. The extra range variance is
(dR/dpsi sigma_psi)^2 = (R tan(psi) sigma_psi)^2 to first order, plus the second-order bias
variance (R sigma_psi^2 / 2)^2 near psi = 0, both added along the line of sight.

The image cue to a crab (fuselage off the tip midpoint, near wing longer and lower) is not
measured by the chain yet; `crab_rad` is the hook for it.

Pure functions, camera frame (x right, y down, z forward), SI units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from service.tracking.kalman import FloatArray
from service.tracking.output import CameraFix

# Camera frame "up" (y is down); a level camera's up axis.
UP_CAM = np.array([0.0, -1.0, 0.0])


@dataclass(frozen=True, slots=True)
class HeadingCorrection:
    """factor: c = cos(psi) applied to the range; yaw_rel_los_rad: psi (signed, + = right
    wing tip farther); sigma_factor: 1-sigma of c."""

    factor: float
    yaw_rel_los_rad: float
    sigma_factor: float


def _rotate_about(v: FloatArray, axis: FloatArray, angle_rad: float) -> FloatArray:
    """Rodrigues rotation of v (3,) about the unit axis (3,)."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.asarray(
        v * c + np.cross(axis, v) * s + axis * float(axis @ v) * (1.0 - c), dtype=np.float64
    )


def wing_direction_cam(
    vel_cam_mps: FloatArray, up_cam: FloatArray = UP_CAM, crab_rad: float = 0.0
) -> FloatArray | None:
    """(3,) unit wing direction (towards the right wing tip seen from behind) or None when the
    velocity is too small or vertical to define one."""
    v = np.asarray(vel_cam_mps, dtype=np.float64)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        return None
    d = np.cross(v, up_cam)
    n = float(np.linalg.norm(d))
    if not n > 1e-6 * max(float(np.linalg.norm(v)), 1e-9) or not n > 1e-3:
        return None
    d = d / n
    if crab_rad != 0.0:
        d = _rotate_about(d, up_cam / float(np.linalg.norm(up_cam)), crab_rad)
    return np.asarray(d, dtype=np.float64)


def heading_correction(
    pos_cam_m: FloatArray,
    vel_cam_mps: FloatArray,
    vel_cov_m2ps2: FloatArray,
    *,
    up_cam: FloatArray = UP_CAM,
    crab_rad: float = 0.0,
    crab_sigma_rad: float = 0.0,
    min_speed_mps: float = 5.0,
) -> HeadingCorrection | None:
    """The range factor c = cos(psi) (see the module docstring) or None if the track's
    velocity cannot tell where the wing points (too slow, non-finite)."""
    pos = np.asarray(pos_cam_m, dtype=np.float64)
    vel = np.asarray(vel_cam_mps, dtype=np.float64)
    cov = np.asarray(vel_cov_m2ps2, dtype=np.float64)
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel)) and np.all(np.isfinite(cov))):
        return None
    speed = float(np.linalg.norm(vel))
    r = float(np.linalg.norm(pos))
    if not (speed >= min_speed_mps and r > 0.0):
        return None
    d = wing_direction_cam(vel, up_cam, crab_rad)
    if d is None:
        return None
    u = pos / r
    s = float(np.clip(d @ u, -1.0, 1.0))
    psi = math.asin(s)
    factor = math.sqrt(max(1.0 - s * s, 0.0))
    # Direction of the velocity: its cross-velocity spread over the speed (radians).
    vhat = vel / speed
    cross_var = float(np.trace(cov) - vhat @ cov @ vhat)
    sigma_psi = math.sqrt(max(cross_var, 0.0) / 2.0) / speed
    sigma_psi = math.hypot(sigma_psi, crab_sigma_rad)
    sigma_factor = math.hypot(abs(math.sin(psi)) * sigma_psi, 0.5 * sigma_psi**2)
    return HeadingCorrection(factor, psi, sigma_factor)


def compensate_fix(fix: CameraFix, corr: HeadingCorrection) -> CameraFix:
    """The fix with its range multiplied by corr.factor and the factor's uncertainty added
    along the line of sight (covariance (3, 3) stays symmetric positive definite)."""
    c = corr.factor
    if not (math.isfinite(c) and c > 0.0):
        return fix
    r = fix.range_m * c
    u = fix.pos_cam_m / float(np.linalg.norm(fix.pos_cam_m))
    sigma_r = math.hypot(fix.sigma_range_m * c, fix.range_m * corr.sigma_factor)
    extra = sigma_r**2 - (fix.sigma_range_m * c) ** 2
    cov = fix.cov_cam_m2 * c * c + extra * np.outer(u, u)
    return CameraFix(
        t_s=fix.t_s,
        pos_cam_m=np.asarray(fix.pos_cam_m * c, dtype=np.float64),
        cov_cam_m2=np.asarray(0.5 * (cov + cov.T), dtype=np.float64),
        range_m=float(r),
        sigma_range_m=float(sigma_r),
    )
