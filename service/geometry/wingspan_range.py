"""Range and 3D position from the two wing tips (paper B section 2.2).

Undistort the tips, form the unit rays r1, r2 (paper B eqs. (5)-(7)), the subtended angle
theta = angle(r1, r2), and with the known wingspan b

    R = b / (2 tan(theta / 2))

which is the distance to the wing-tip midpoint when the wing is perpendicular to the line of
sight (paper B's assumption). The direction to the midpoint is the bisector of the two rays;
position = R * bisector, camera frame (x right, y down, z forward, metres).

Uncertainty: span_px ~ f b / R, so sigma_R = R^2 sigma_span / (f b); across the line of sight
the midpoint direction is uncertain by sigma_mid / f radians.
"""

from __future__ import annotations

import math

import numpy as np

from calibration.camera_file import CameraIntrinsics
from service.geometry.pinhole import FloatArray, pixel_rays, project_points
from service.tracking.output import CameraFix, WingspanMeasurement


def subtended_angle_rad(cam: CameraIntrinsics, tips_uv: FloatArray) -> float:
    """Angle between the rays through the two (distorted) tip pixels, radians."""
    r = pixel_rays(cam, tips_uv)
    cross = float(np.linalg.norm(np.cross(r[0], r[1])))
    return math.atan2(cross, float(r[0] @ r[1]))


def range_from_angle_m(wingspan_m: float, angle_rad: float) -> float:
    """R = b / (2 tan(theta / 2)), metres."""
    return wingspan_m / (2.0 * math.tan(angle_rad / 2.0))


def fix_from_measurement(
    cam: CameraIntrinsics, meas: WingspanMeasurement, wingspan_m: float, t_s: float
) -> CameraFix | None:
    """One frame's CameraFix from the measured tips; None for a degenerate (zero) angle."""
    r = pixel_rays(cam, meas.tips_uv)
    cross = float(np.linalg.norm(np.cross(r[0], r[1])))
    angle = math.atan2(cross, float(r[0] @ r[1]))
    if not angle > 0.0:
        return None
    range_m = range_from_angle_m(wingspan_m, angle)
    bis = r[0] + r[1]
    u = bis / np.linalg.norm(bis)
    pos = range_m * u
    f_px = math.sqrt(cam.fx * cam.fy)
    sigma_r = range_m**2 * meas.sigma_span_px / (f_px * wingspan_m)
    # Midpoint error: half the quadrature sum of two tips, each ~ sigma_span / sqrt(2).
    sigma_cross = range_m * (0.5 * meas.sigma_span_px) / f_px
    uu = np.outer(u, u)
    cov = sigma_r**2 * uu + sigma_cross**2 * (np.eye(3) - uu)
    return CameraFix(
        t_s=float(t_s),
        pos_cam_m=np.asarray(pos, dtype=np.float64),
        cov_cam_m2=np.asarray(cov, dtype=np.float64),
        range_m=float(range_m),
        sigma_range_m=float(sigma_r),
    )


def wing_tip_points_m(
    pos_cam_m: FloatArray, wingspan_m: float, bank_rad: float = 0.0
) -> FloatArray:
    """(2, 3) tip positions of a wing centred at pos_cam_m, perpendicular to the line of sight.

    With bank 0 the wing lies in the plane of the line of sight and the camera x axis; bank
    rotates it about the line of sight (positive = right tip down in the image).
    """
    u = np.asarray(pos_cam_m, dtype=np.float64)
    u = u / np.linalg.norm(u)
    e = np.array([1.0, 0.0, 0.0]) - u[0] * u
    e /= np.linalg.norm(e)
    n = np.cross(u, e)
    d = math.cos(bank_rad) * e + math.sin(bank_rad) * n
    half = 0.5 * wingspan_m * d
    return np.array([pos_cam_m - half, pos_cam_m + half], dtype=np.float64)


def project_wing_tips(
    cam: CameraIntrinsics, pos_cam_m: FloatArray, wingspan_m: float, bank_rad: float = 0.0
) -> FloatArray:
    """(2, 2) distorted pixel positions of the two tips (the inverse of fix_from_measurement)."""
    return project_points(cam, wing_tip_points_m(pos_cam_m, wingspan_m, bank_rad))
