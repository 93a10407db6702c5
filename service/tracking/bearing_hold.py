"""Bearing-only fixes: the track held on a far aircraft's fuselage when its wing is not
measurable (paper B section 2.2, issue 4's track management).

Far away (beyond ~1.1 km on the simulator's approach) the span is measured in a minority of
frames; without a fix the track coasts, is lost within a second, and the background then
absorbs the nearly stationary aircraft. The fuselage still shows (service.vision.far_blob):
its direction is measured well, its range not at all. A bearing-only fix carries exactly
that: the ray through the fuselage at the track's own predicted range, with a range 1-sigma
of BEARING_RANGE_SIGMA_FRAC times the range. In the approach filter's measurement
coordinates (two bearings and the inverse range) that is sigma_rho = 3 / R against
rho = 1 / R: the update moves the bearings and leaves the range to the process model.

Such a fix is never evidence of the range: the chain's validity tests (range consistency,
evidence of motion; service.pipeline) skip it (`is_bearing_fix`), and the range sigma it
leaves grows with the coast, so the protection level keeps a bearing-held track invalid
until span fixes bring the range back.

Through the chain the fix travels as a WingspanMeasurement with bearing_only set (its span
sigma BEARING_SPAN_SIGMA_RATIO times its span, tips placed on the predicted span about the
blob's centre); the chain's output carries the bearing-only CameraFix, not that
measurement, so no consumer takes the predicted span for a measured one.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from calibration.camera_file import CameraIntrinsics
from service.geometry.pinhole import pixel_rays, project_points
from service.tracking.output import CameraFix, WingspanMeasurement

FloatArray = npt.NDArray[np.float64]

BEARING_RANGE_SIGMA_FRAC = 3.0
BEARING_SPAN_SIGMA_RATIO = 3.0
# Quality of a bearing-only measurement (above the chain's min_quality of 0.05).
BEARING_QUALITY = 0.1


def bearing_measurement(centre_uv: FloatArray, span_px: float) -> WingspanMeasurement | None:
    """A bearing-only measurement at centre_uv (2,): level tips span_px (the predicted span)
    apart about it and the marker span sigma. None for an unusable input."""
    c = np.asarray(centre_uv, dtype=np.float64)
    if not (c.shape == (2,) and np.all(np.isfinite(c)) and math.isfinite(span_px)):
        return None
    if not span_px > 0:
        return None
    half = np.array([0.5 * span_px, 0.0])
    tips = np.array([c - half, c + half])
    return WingspanMeasurement(tips, float(span_px), BEARING_SPAN_SIGMA_RATIO * span_px,
                               BEARING_QUALITY, bearing_only=True)  # fmt: skip


def is_bearing_measurement(meas: WingspanMeasurement | None) -> bool:
    """Whether meas is a bearing-only measurement."""
    return meas is not None and meas.bearing_only


def bearing_fix(
    cam: CameraIntrinsics,
    centre_uv: FloatArray,
    range_m: float,
    sigma_px: float,
    t_s: float,
) -> CameraFix | None:
    """The fix along the (undistorted) ray through centre_uv (2,) at range_m, with a
    bearing 1-sigma of sigma_px (pixels) across the line of sight and
    BEARING_RANGE_SIGMA_FRAC * range_m along it. None for an unusable input."""
    c = np.asarray(centre_uv, dtype=np.float64)
    if not (c.shape == (2,) and np.all(np.isfinite(c))):
        return None
    if not (math.isfinite(range_m) and range_m > 0 and math.isfinite(sigma_px) and sigma_px > 0):
        return None
    u = pixel_rays(cam, c.reshape(1, 2))[0]
    if not (np.all(np.isfinite(u)) and u[2] > 0):
        return None
    sigma_r = BEARING_RANGE_SIGMA_FRAC * range_m
    sigma_cross = range_m * sigma_px / math.sqrt(cam.fx * cam.fy)
    uu = np.outer(u, u)
    cov = sigma_r**2 * uu + sigma_cross**2 * (np.eye(3) - uu)
    return CameraFix(
        t_s=float(t_s),
        pos_cam_m=np.asarray(range_m * u, dtype=np.float64),
        cov_cam_m2=np.asarray(cov, dtype=np.float64),
        range_m=float(range_m),
        sigma_range_m=float(sigma_r),
        bearing_only=True,
    )


def is_bearing_fix(fix: CameraFix | None) -> bool:
    """Whether fix carries no range information (a bearing-only fix)."""
    return fix is not None and fix.bearing_only


def bearing_nis(
    cam: CameraIntrinsics,
    pred_pos_cam_m: FloatArray,
    pred_cov_cam_m2: FloatArray,
    centre_uv: FloatArray,
    sigma_px: float,
) -> float:
    """Squared Mahalanobis distance (2 dof) of the image point centre_uv (2,) from the
    predicted position (3,) with covariance (3, 3), carried into the image by the pinhole
    Jacobian, plus sigma_px^2 of the measurement; inf when unusable.

    The chain gives a bearing-only fix only inside this gate: the approach filter restarts
    a track on a fix it rejects, and a track started on a fix without range would be
    nothing but its bearing."""
    p = np.asarray(pred_pos_cam_m, dtype=np.float64)
    c = np.asarray(centre_uv, dtype=np.float64)
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(c)) and p[2] > 1.0):
        return math.inf
    x, y, z = (float(v) for v in p)
    jac = np.array([[cam.fx / z, 0.0, -cam.fx * x / z**2], [0.0, cam.fy / z, -cam.fy * y / z**2]])
    s = jac @ np.asarray(pred_cov_cam_m2, dtype=np.float64) @ jac.T + sigma_px**2 * np.eye(2)
    uv = project_points(cam, p.reshape(1, 3))[0]
    e = c - uv
    try:
        nis = float(e @ np.linalg.solve(s, e))
    except np.linalg.LinAlgError:
        return math.inf
    return nis if math.isfinite(nis) else math.inf
