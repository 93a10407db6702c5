"""A surveyed scene for pose tests: landmarks seen by a known camera beside a runway.

Landmarks are placed by choosing where they appear (pixel) and how far away they are, so they
are in view by construction; the image is then rendered (a Gaussian spot per landmark, noise)
and each landmark is re-located from a rough click (rounded, off by up to 2 px) by an
intensity-weighted centroid, as a careful user with a zoomed view would pick it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from calibration.camera_file import CameraIntrinsics
from calibration.station import GeodeticPoint, enu_to_geodetic, rotation_enu_from_camera

FloatArray = npt.NDArray[np.float64]

SPOT_SIGMA_PX = 1.3
SPOT_PEAK = 180.0
SURVEY_SIGMA_M = 0.01


@dataclass(frozen=True)
class Scene:
    camera: CameraIntrinsics
    position: GeodeticPoint
    r_enu_cam: FloatArray  # (3, 3)
    names: list[str]
    lla: FloatArray  # (N, 3)
    true_uv: FloatArray  # (N, 2)
    picked_uv: FloatArray  # (N, 2)
    image: npt.NDArray[np.uint8]


def scene_camera() -> CameraIntrinsics:
    """Paper B's camera: 1280 x 720, 20 deg HFOV, a little barrel distortion."""
    return CameraIntrinsics.from_fov(1280, 720, 20.0, np.array([-0.08, 0.05, 0.0, 0.0, 0.0]))


# (u fraction, v fraction, range m): approach lights, masts, markers spread over the view.
LANDMARKS = (
    (0.08, 0.85, 65.0),
    (0.92, 0.80, 80.0),
    (0.30, 0.70, 140.0),
    (0.70, 0.72, 160.0),
    (0.50, 0.62, 260.0),
    (0.15, 0.40, 320.0),
    (0.85, 0.35, 400.0),
    (0.40, 0.52, 520.0),
    (0.62, 0.20, 610.0),
    (0.25, 0.12, 700.0),
    (0.95, 0.10, 850.0),
    (0.05, 0.95, 55.0),
    # Temporary markers (cones on poles) 40-50 m out, which fix the position along the axis.
    (0.10, 0.10, 40.0),
    (0.90, 0.15, 45.0),
    (0.15, 0.60, 42.0),
    (0.80, 0.90, 48.0),
)


def make_scene(seed: int = 11) -> Scene:
    cam = scene_camera()
    pos = GeodeticPoint(lat_deg=35.17312, lon_deg=128.94621, height_m=14.2)
    r = rotation_enu_from_camera(azimuth_deg=185.0, elevation_deg=1.5, roll_deg=0.4)
    w, h = cam.image_size_wh
    uv = np.array([[fu * (w - 1), fv * (h - 1)] for fu, fv, _ in LANDMARKS])
    und = cv2.undistortPoints(
        uv.reshape(-1, 1, 2),
        cam.camera_matrix,
        cam.dist_coeffs,
        criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-15),
    )
    rays = np.column_stack([np.asarray(und, dtype=np.float64).reshape(-1, 2), np.ones(len(uv))])
    rays = rays / np.linalg.norm(rays, axis=1, keepdims=True)
    pts_cam = rays * np.array([rng for _, _, rng in LANDMARKS])[:, None]
    enu = pts_cam @ r.T
    rng = np.random.default_rng(seed)
    # The survey is RTK GNSS: 1 cm (1 sigma) per axis on every landmark.
    lla = enu_to_geodetic(pos, enu + rng.normal(0.0, SURVEY_SIGMA_M, enu.shape))
    true_uv, _ = cv2.projectPoints(
        pts_cam.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), cam.camera_matrix, cam.dist_coeffs
    )
    true_uv = np.asarray(true_uv, dtype=np.float64).reshape(-1, 2)
    image = render_spots(cam.image_size_wh, true_uv, rng)
    clicks = np.rint(true_uv) + rng.integers(-2, 3, size=true_uv.shape)
    picked = np.array([refine_pick(image, c) for c in clicks])
    names = [f"mark{i:02d}" for i in range(len(LANDMARKS))]
    return Scene(cam, pos, r, names, lla, true_uv, picked, image)


def render_spots(
    size_wh: tuple[int, int], uv: FloatArray, rng: np.random.Generator
) -> npt.NDArray[np.uint8]:
    w, h = size_wh
    img = np.full((h, w), 30.0)
    ys, xs = np.mgrid[0:h, 0:w]
    for u, v in uv:
        x0, x1 = max(int(u) - 8, 0), min(int(u) + 9, w)
        y0, y1 = max(int(v) - 8, 0), min(int(v) + 9, h)
        dx, dy = xs[y0:y1, x0:x1] - u, ys[y0:y1, x0:x1] - v
        img[y0:y1, x0:x1] += SPOT_PEAK * np.exp(-(dx**2 + dy**2) / (2 * SPOT_SIGMA_PX**2))
    img += rng.normal(0.0, 2.0, img.shape)
    return np.asarray(np.clip(np.rint(img), 0, 255), dtype=np.uint8)


def refine_pick(image: npt.NDArray[np.uint8], click: FloatArray, half: int = 6) -> FloatArray:
    """Intensity-weighted centroid (background removed) around a click, iterated twice."""
    u, v = float(click[0]), float(click[1])
    for _ in range(3):
        x0, y0 = round(u) - half, round(v) - half
        win = image[y0 : y0 + 2 * half + 1, x0 : x0 + 2 * half + 1].astype(np.float64)
        wgt = np.clip(win - np.median(image) - 10.0, 0.0, None)
        ys, xs = np.mgrid[0 : win.shape[0], 0 : win.shape[1]]
        u = x0 + float((wgt * xs).sum() / wgt.sum())
        v = y0 + float((wgt * ys).sum() / wgt.sum())
    return np.array([u, v])


def rotation_error_deg(a: FloatArray, b: FloatArray) -> float:
    c = (np.trace(a.T @ b) - 1.0) / 2.0
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))
