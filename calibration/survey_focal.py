"""Long-lens fallback: the focal length from surveyed landmarks far away (all in focus).

A board close enough to fill a 20 deg image is out of focus for a lens focused at infinity
(docs/calibration.md). Surveyed landmarks 40-1000 m away are sharp, and their spread in depth
gives the perspective that fixes f: with the pose from solve_camera_pose's inliers as the
start, cv2.calibrateCameraExtended solves f together with the pose from that one view, holding
the principal point, the aspect ratio and the distortion from the camera file. Paper B §2.2:
range = wingspan x f / span_px, so f is what matters most.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from calibration.camera_file import CameraIntrinsics
from calibration.check import FOCAL_ONLY_FLAGS
from calibration.errors import CalibrationError
from calibration.pose import SurveyPoint, solve_camera_pose
from calibration.station import GeodeticPoint, geodetic_to_enu

MIN_FOCAL_POINTS = 6


@dataclass(frozen=True, slots=True)
class FocalRefit:
    """camera: the file's camera with the new fx, fy; ratio = f_new / f_file, with 1-sigma."""

    camera: CameraIntrinsics
    ratio: float
    ratio_std: float
    rms_px: float
    n_points: int


def refine_focal_from_survey(
    cam: CameraIntrinsics, points: list[SurveyPoint], ransac_px: float = 4.0
) -> FocalRefit:
    """Solve f (px) from >= MIN_FOCAL_POINTS surveyed landmarks seen in one image.

    A wrong f pushes edge landmarks past the RANSAC threshold, so f is first solved from all
    seen landmarks, then the pose's RANSAC inliers under that f select the final set.
    """
    seen = [p for p in points if p.uv_px is not None]
    _require(len(seen))
    first = _solve_focal(cam, seen)
    pose = solve_camera_pose(first.camera, points, ransac_px=ransac_px)
    used = {r.name for r in pose.residuals if r.inlier}
    inliers = [p for p in seen if p.name in used]
    _require(len(inliers))
    return _solve_focal(cam, inliers)


def _require(n: int) -> None:
    if n < MIN_FOCAL_POINTS:
        raise CalibrationError(
            f"--refine-focal needs >= {MIN_FOCAL_POINTS} consistent landmarks, got {n}: "
            f"add {MIN_FOCAL_POINTS - n} more, near and far, over the whole image"
        )


def _solve_focal(cam: CameraIntrinsics, seen: list[SurveyPoint]) -> FocalRefit:
    lla = np.array([p.lla for p in seen], dtype=np.float64)
    ref = GeodeticPoint(lat_deg=lla[0, 0], lon_deg=lla[0, 1], height_m=lla[0, 2])
    obj = geodetic_to_enu(ref, lla).astype(np.float32).reshape(-1, 1, 3)
    img = np.array([p.uv_px for p in seen], dtype=np.float32).reshape(-1, 1, 2)
    flags = FOCAL_ONLY_FLAGS | (cv2.CALIB_RATIONAL_MODEL if cam.dist_coeffs.size > 5 else 0)
    try:
        out = cv2.calibrateCameraExtended(
            [obj],
            [img],
            cam.image_size_wh,
            cam.camera_matrix.copy(),
            cam.dist_coeffs.copy(),
            flags=flags,
        )
    except cv2.error as exc:
        msg = f"could not solve the focal length from the survey: {exc.err}"
        raise CalibrationError(msg) from exc
    k = np.asarray(out[1], dtype=np.float64)
    std = np.asarray(out[5], dtype=np.float64).reshape(-1)
    ratio = float(k[0, 0] / cam.fx)
    if not 0.5 < ratio < 2.0:
        raise CalibrationError(
            f"the survey gives a focal length {ratio:.2f}x the camera file's: check the pixel "
            "picks and the camera file's image size"
        )
    new = CameraIntrinsics(k, cam.dist_coeffs.copy(), cam.image_size_wh)
    return FocalRefit(new, ratio, float(max(std[0], std[1]) / cam.fx), float(out[0]), len(seen))
