"""Reprojection check of a camera file on new board views (views not used to calibrate).

For each view the board pose is solved with the intrinsics held fixed (IPPE for the planar
board, then Levenberg-Marquardt); the residuals show whether K and distortion still describe
the camera (a refocused or zoomed lens, a different sensor mode, or a bad calibration).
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


@dataclass(frozen=True, slots=True)
class CheckedView:
    name: str
    n_corners: int
    rms_px: float
    max_px: float


@dataclass(frozen=True, slots=True)
class CheckResult:
    views: tuple[CheckedView, ...]
    rms_px: float
    passed: bool
    warnings: tuple[str, ...]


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
    checked: list[CheckedView] = []
    sq: list[FloatArray] = []
    for v in views:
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
        sq.append(err**2)
        checked.append(
            CheckedView(v.name, len(err), float(np.sqrt(np.mean(err**2))), float(err.max()))
        )
    rms = float(np.sqrt(np.mean(np.concatenate(sq))))
    warnings: list[str] = []
    if rms > CHECK_MAX_RMS_PX:
        warnings.append(
            f"reprojection RMS {rms:.2f} px > {CHECK_MAX_RMS_PX:g} px on new views: the camera "
            "file does not describe this camera (lens refocused or zoomed, other resolution or "
            "a poor calibration); recalibrate"
        )
    return CheckResult(tuple(checked), rms, rms <= CHECK_MAX_RMS_PX, tuple(warnings))
