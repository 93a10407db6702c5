"""Synthetic camera views of a circular mark on flat ground, for tests and benchmarks.

The mark's rim is sampled on the ground, moved into the camera frame with the attitude
(`service.mark.attitude`), projected with the camera's distortion
(`service.geometry.pinhole.project_points`) and filled at `supersample` x resolution, then
area-averaged down, which anti-aliases the edge like a real sensor's pixel footprint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from calibration.camera_file import CameraIntrinsics
from service.errors import InputError
from service.geometry.pinhole import project_points
from service.mark.attitude import Attitude, level_from_camera

FloatArray = npt.NDArray[np.float64]
ImageU8 = npt.NDArray[np.uint8]

RIM_SAMPLES = 1440
FILL_SHIFT_BITS = 4  # sub-pixel vertex precision of cv2.fillPoly


@dataclass(frozen=True, slots=True)
class MarkScene:
    """Where the mark is, seen from the aircraft.

    gr_m: true ground range from the point under the camera to the mark centre (m).
    bearing_rad: direction of the mark centre from the yaw reference (runway axis), + right.
    altitude_m: camera height above the mark's plane (m). diameter_m: mark diameter (m).
    """

    gr_m: float
    bearing_rad: float
    altitude_m: float
    diameter_m: float = 10.0

    @property
    def centre_level_m(self) -> FloatArray:
        """(3,) the mark centre in the level frame (forward, right, down)."""
        return np.array(
            [
                self.gr_m * math.cos(self.bearing_rad),
                self.gr_m * math.sin(self.bearing_rad),
                self.altitude_m,
            ]
        )

    @property
    def depression_rad(self) -> float:
        """True angle below the horizon of the line of sight to the mark centre."""
        return math.atan2(self.altitude_m, self.gr_m)

    @property
    def sr_m(self) -> float:
        return math.hypot(self.gr_m, self.altitude_m)


def rim_in_camera(scene: MarkScene, att: Attitude, n_points: int = RIM_SAMPLES) -> FloatArray:
    """(n, 3) points on the mark's rim in the camera frame (m)."""
    phi = np.linspace(0.0, 2.0 * math.pi, n_points, endpoint=False)
    r = scene.diameter_m / 2.0
    rim_level = scene.centre_level_m + np.column_stack(
        [r * np.cos(phi), r * np.sin(phi), np.zeros_like(phi)]
    )
    rot = level_from_camera(att)
    return np.asarray(rim_level @ rot, dtype=np.float64)  # rows: rot.T @ p


def project_rim(
    cam: CameraIntrinsics, scene: MarkScene, att: Attitude, n_points: int = RIM_SAMPLES
) -> FloatArray:
    """(n, 2) distorted pixel coordinates of the rim. InputError if the rim is behind the
    camera."""
    rim_cam = rim_in_camera(scene, att, n_points)
    if np.any(rim_cam[:, 2] <= 1e-6):
        raise InputError("the mark is not entirely in front of the camera for this attitude")
    return project_points(cam, rim_cam)


def centre_pixel(cam: CameraIntrinsics, scene: MarkScene, att: Attitude) -> FloatArray:
    """(2,) the projection of the mark's true centre (not the image ellipse's centre)."""
    c_cam = scene.centre_level_m @ level_from_camera(att)
    return project_points(cam, c_cam.reshape(1, 3)).reshape(2)


def _shrink_half_pixel(poly_uv: FloatArray) -> FloatArray:
    """Move each vertex of a closed (N, 2) polygon 0.5 px inwards along its normal.

    cv2.fillPoly fills every pixel whose centre is on or inside the outline, which grows a
    shape by about half a pixel all round; this offset cancels it (measured: the equivalent
    radius of a filled disc drops from r + 0.56 px to r + 0.06 px).
    """
    tangent = np.roll(poly_uv, -1, axis=0) - np.roll(poly_uv, 1, axis=0)
    normal = np.column_stack([tangent[:, 1], -tangent[:, 0]])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    x, y = poly_uv[:, 0], poly_uv[:, 1]
    signed_area = 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    # for a positive (counter-clockwise in u-v) polygon this normal points outwards
    outward = 1.0 if signed_area > 0 else -1.0
    return np.asarray(poly_uv - 0.5 * outward * normal, dtype=np.float64)


def render_mark(
    cam: CameraIntrinsics,
    scene: MarkScene,
    att: Attitude,
    *,
    background: float = 40.0,
    foreground: float = 210.0,
    noise_sigma: float = 0.0,
    supersample: int = 4,
    seed: int = 0,
) -> ImageU8:
    """(H, W) uint8 monochrome view of a luminous mark on darker ground.

    Pixel centres sit at integer (u, v) (OpenCV). Seeded Gaussian noise of noise_sigma grey
    levels is added after anti-aliasing.
    """
    w, h = cam.image_size_wh
    s = int(supersample)
    if s < 1:
        raise InputError(f"supersample must be >= 1, got {supersample}")
    uv = project_rim(cam, scene, att)
    # Hi-res pixel i covers low-res [(i)/s - 0.5, (i+1)/s - 0.5): centre at (u + 0.5) s - 0.5.
    uv_hi = (uv + 0.5) * s - 0.5
    limit = 4.0 * max(w, h) * s  # keep fillPoly's fixed-point vertices in range
    uv_hi = np.clip(_shrink_half_pixel(uv_hi), -limit, limit)
    poly = np.round(uv_hi * (1 << FILL_SHIFT_BITS)).astype(np.int32).reshape(1, -1, 2)
    hi = np.zeros((h * s, w * s), dtype=np.uint8)
    cv2.fillPoly(hi, [poly], (255,), lineType=cv2.LINE_8, shift=FILL_SHIFT_BITS)
    cover = cv2.resize(hi, (w, h), interpolation=cv2.INTER_AREA).astype(np.float64) / 255.0
    img = background + (foreground - background) * cover
    if noise_sigma > 0.0:
        img = img + np.random.default_rng(seed).normal(0.0, noise_sigma, img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)
