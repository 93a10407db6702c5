"""Reprojection check of a camera file on new board views (views not used to calibrate).

Two tests. (1) For each view the board pose is solved with the intrinsics held fixed (IPPE
for the planar board, then Levenberg-Marquardt); residuals show distortion or principal-point
errors. (2) A pose-only fit hides a focal-length error in the board distance (a 4 % error in f
moves a 30 deg tilted board by 4 % and leaves ~0.1 px residuals), so the focal length is also
re-estimated from the new views alone (distortion, principal point and aspect ratio held from
the file) and compared with the file's, with its 1-sigma: the range the station reports
scales with f (paper B §2.2).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from calibration.camera_file import CameraIntrinsics
from calibration.detect import BoardView
from calibration.errors import CalibrationError

FloatArray = npt.NDArray[np.float64]

CHECK_MAX_RMS_PX = 1.0
MAX_FOCAL_DIFF = 0.003  # 0.3 % of f: a 0.3 % range error
FOCAL_SIGMAS = 3.0
# calibrateCamera flags that leave only one focal length (fx = fy * aspect) free.
FOCAL_ONLY_FLAGS = (
    cv2.CALIB_USE_INTRINSIC_GUESS
    | cv2.CALIB_FIX_PRINCIPAL_POINT
    | cv2.CALIB_FIX_ASPECT_RATIO
    | cv2.CALIB_FIX_TANGENT_DIST
    | cv2.CALIB_FIX_K1
    | cv2.CALIB_FIX_K2
    | cv2.CALIB_FIX_K3
    | cv2.CALIB_FIX_K4
    | cv2.CALIB_FIX_K5
    | cv2.CALIB_FIX_K6
)


@dataclass(frozen=True, slots=True)
class CheckedView:
    name: str
    n_corners: int
    rms_px: float
    max_px: float


@dataclass(frozen=True, slots=True)
class CheckResult:
    """focal_ratio: f from the new views / f in the file; focal_ratio_std its 1-sigma."""

    views: tuple[CheckedView, ...]
    rms_px: float
    focal_ratio: float
    focal_ratio_std: float
    passed: bool
    warnings: tuple[str, ...]


def refit_focal_ratio(camera: CameraIntrinsics, views: Sequence[BoardView]) -> tuple[float, float]:
    """(f_new / f_file, 1-sigma) from the views with everything else held from the file."""
    obj = [v.corners_board_m.astype(np.float32).reshape(-1, 1, 3) for v in views]
    img = [v.corners_uv.astype(np.float32).reshape(-1, 1, 2) for v in views]
    flags = FOCAL_ONLY_FLAGS | (cv2.CALIB_RATIONAL_MODEL if camera.dist_coeffs.size > 5 else 0)
    try:
        out = cv2.calibrateCameraExtended(
            obj,
            img,
            camera.image_size_wh,
            camera.camera_matrix.copy(),
            camera.dist_coeffs.copy(),
            flags=flags,
        )
    except cv2.error as exc:
        raise CalibrationError(f"could not re-estimate the focal length: {exc.err}") from exc
    k = np.asarray(out[1], dtype=np.float64)
    std = np.asarray(out[5], dtype=np.float64).reshape(-1)
    # With the aspect ratio fixed OpenCV reports the focal sigma under fy.
    return float(k[0, 0] / camera.fx), float(max(std[0], std[1]) / camera.fx)


def _check_one(camera: CameraIntrinsics, v: BoardView) -> tuple[CheckedView, FloatArray]:
    """Pose-only fit of one view: its table row and its (N,) squared residuals, px^2."""
    obj = v.corners_board_m.reshape(-1, 1, 3)
    img = v.corners_uv.reshape(-1, 1, 2)
    ok, rvec, tvec = cv2.solvePnP(
        obj, img, camera.camera_matrix, camera.dist_coeffs, flags=cv2.SOLVEPNP_IPPE
    )
    if not ok:
        raise CalibrationError(f"could not solve the board pose in {v.name}")
    rvec, tvec = cv2.solvePnPRefineLM(
        obj, img, camera.camera_matrix, camera.dist_coeffs, rvec, tvec
    )
    proj, _ = cv2.projectPoints(obj, rvec, tvec, camera.camera_matrix, camera.dist_coeffs)
    err = np.linalg.norm(v.corners_uv - np.asarray(proj).reshape(-1, 2), axis=1)
    row = CheckedView(v.name, len(err), float(np.sqrt(np.mean(err**2))), float(err.max()))
    return row, np.asarray(err**2, dtype=np.float64)


def check_views(
    camera: CameraIntrinsics, views: Sequence[BoardView], image_size_wh: tuple[int, int]
) -> CheckResult:
    """Per-view and overall reprojection RMS (px) of `views` through `camera`."""
    if tuple(image_size_wh) != tuple(camera.image_size_wh):
        raise CalibrationError(
            f"images are {image_size_wh[0]}x{image_size_wh[1]} but the camera file is for "
            f"{camera.image_size_wh[0]}x{camera.image_size_wh[1]}"
        )
    if not views:
        raise CalibrationError("no board found in any image: nothing to check")
    checked = [_check_one(camera, v) for v in views]
    sq = [c[1] for c in checked]
    rms = float(np.sqrt(np.mean(np.concatenate(sq))))
    ratio, ratio_std = refit_focal_ratio(camera, views)
    warnings: list[str] = []
    rms_ok = rms <= CHECK_MAX_RMS_PX
    if not rms_ok:
        warnings.append(
            f"reprojection RMS {rms:.2f} px > {CHECK_MAX_RMS_PX:g} px on new views: the camera "
            "file does not describe this camera (lens refocused or zoomed, other resolution or "
            "a poor calibration); recalibrate"
        )
    diff = ratio - 1.0
    focal_ok = abs(diff) <= max(MAX_FOCAL_DIFF, FOCAL_SIGMAS * ratio_std)
    if not focal_ok:
        warnings.append(
            f"the focal length from these views differs from the file's by {diff:+.2%} "
            f"(+/- {ratio_std:.2%}), more than {MAX_FOCAL_DIFF:.1%}: every range would be off "
            "by as much; the lens was refocused or zoomed, or the calibration is poor"
        )
    if ratio_std > MAX_FOCAL_DIFF:
        warnings.append(
            f"these views fix the focal length only to +/- {ratio_std:.2%}: add views with the "
            "board tilted 30-45 deg for a stronger check"
        )
    rows = tuple(c[0] for c in checked)
    return CheckResult(rows, rms, ratio, ratio_std, rms_ok and focal_ok, tuple(warnings))
