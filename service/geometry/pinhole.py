"""Pinhole camera with OpenCV distortion: project camera-frame points, back-project pixels.

Camera frame: x right, y down, z forward (metres). Pixel coordinates (u, v): u right, v down,
origin at the centre of the top-left pixel (OpenCV's convention).
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from calibration.camera_file import CameraIntrinsics

FloatArray = npt.NDArray[np.float64]


def project_points(cam: CameraIntrinsics, pos_cam_m: FloatArray) -> FloatArray:
    """(N, 3) camera-frame points with z > 0 -> (N, 2) distorted pixel coordinates."""
    pts = np.asarray(pos_cam_m, dtype=np.float64).reshape(-1, 1, 3)
    uv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), cam.camera_matrix, cam.dist_coeffs)
    return np.asarray(uv, dtype=np.float64).reshape(-1, 2)


def undistort_to_normalized(cam: CameraIntrinsics, uv_px: FloatArray) -> FloatArray:
    """(N, 2) distorted pixels -> (N, 2) ideal normalised coordinates (x/z, y/z)."""
    pts = np.asarray(uv_px, dtype=np.float64).reshape(-1, 1, 2)
    if not np.any(cam.dist_coeffs):
        k = cam.camera_matrix
        out = (pts.reshape(-1, 2) - [k[0, 2], k[1, 2]]) / [k[0, 0], k[1, 1]]
        return np.asarray(out, dtype=np.float64)
    und = cv2.undistortPoints(
        pts,
        cam.camera_matrix,
        cam.dist_coeffs,
        criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12),
    )
    return np.asarray(und, dtype=np.float64).reshape(-1, 2)


def pixel_rays(cam: CameraIntrinsics, uv_px: FloatArray) -> FloatArray:
    """(N, 2) pixels -> (N, 3) unit rays in the camera frame.

    Paper B eq. (5)-(7): v = (u, v, f) / sqrt(u^2 + v^2 + f^2) with (u, v) relative to the
    principal point; here after undistortion, in normalised units (f = 1).
    """
    xy = undistort_to_normalized(cam, uv_px)
    rays = np.column_stack([xy, np.ones(len(xy))])
    return np.asarray(rays / np.linalg.norm(rays, axis=1, keepdims=True), dtype=np.float64)
