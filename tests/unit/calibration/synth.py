"""Synthetic calibration images: a printed board seen through a known distorted camera.

Every output pixel is supersampled (SS x SS sample points). Each sample's pixel position is
mapped to its undistorted ray by inverting OpenCV's plumb_bob distortion exactly (fixed-point
iteration checked to 1e-9 px), the ray is intersected with the board plane, and the board
texture is read there. The samples are averaged (anti-aliasing), then the image is blurred
and noise is added. Nothing here uses the code under test.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from calibration.board import BoardSpec, board_corners_m, render_board

FloatArray = npt.NDArray[np.float64]
UInt8Array = npt.NDArray[np.uint8]

TEXTURE_PX_PER_MM = 8.0
TEXTURE_MARGIN_MM = 15.0


@dataclass(frozen=True)
class TrueCamera:
    k: FloatArray  # (3, 3)
    dist: FloatArray  # (5,) k1, k2, p1, p2, k3
    size_wh: tuple[int, int]


def true_camera() -> TrueCamera:
    """640 x 480, ~42.6 deg HFOV, non-square pixels, barrel distortion and decentring."""
    k = np.array([[820.0, 0.0, 322.5], [0.0, 818.4, 236.8], [0.0, 0.0, 1.0]])
    return TrueCamera(k, np.array([-0.21, 0.12, 6e-4, -4e-4, 0.0]), (640, 480))


def distort_normalized(cam: TrueCamera, xy: FloatArray) -> FloatArray:
    """(N, 2) ideal normalised -> (N, 2) distorted normalised (OpenCV plumb_bob)."""
    k1, k2, p1, p2, k3 = cam.dist
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2**3
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.column_stack([xd, yd])


def undistort_pixels(cam: TrueCamera, uv: FloatArray) -> FloatArray:
    """(N, 2) distorted pixels -> (N, 2) ideal normalised coordinates, exact to 1e-9 px."""
    k = cam.k
    xd = np.column_stack([(uv[:, 0] - k[0, 2]) / k[0, 0], (uv[:, 1] - k[1, 2]) / k[1, 1]])
    # OpenCV's iterative undistortion is only the starting guess (speed); the fixed-point
    # refinement below and the residual check make the inverse exact.
    guess = cv2.undistortPoints(
        uv.reshape(-1, 1, 2),
        k,
        cam.dist,
        criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 1e-12),
    )
    xy = np.asarray(guess, dtype=np.float64).reshape(-1, 2)
    for _ in range(200):
        err = distort_normalized(cam, xy) - xd
        xy -= err
        if np.abs(err).max() * k[0, 0] < 1e-10:
            break
    resid_px = np.abs(distort_normalized(cam, xy) - xd).max() * k[0, 0]
    assert resid_px < 1e-9, f"distortion inverse did not converge: {resid_px} px"
    return xy


def project(cam: TrueCamera, pts_cam: FloatArray) -> FloatArray:
    """(N, 3) camera-frame points -> (N, 2) distorted pixels (own implementation)."""
    xy = pts_cam[:, :2] / pts_cam[:, 2:3]
    d = distort_normalized(cam, xy)
    return np.column_stack(
        [cam.k[0, 0] * d[:, 0] + cam.k[0, 2], cam.k[1, 1] * d[:, 1] + cam.k[1, 2]]
    )


def rot_xyz(ax_deg: float, ay_deg: float, az_deg: float) -> FloatArray:
    ax, ay, az = (math.radians(a) for a in (ax_deg, ay_deg, az_deg))
    rx = np.array([[1, 0, 0], [0, math.cos(ax), -math.sin(ax)], [0, math.sin(ax), math.cos(ax)]])
    ry = np.array([[math.cos(ay), 0, math.sin(ay)], [0, 1, 0], [-math.sin(ay), 0, math.cos(ay)]])
    rz = np.array([[math.cos(az), -math.sin(az), 0], [math.sin(az), math.cos(az), 0], [0, 0, 1]])
    return np.asarray(rz @ ry @ rx, dtype=np.float64)


@dataclass(frozen=True)
class BoardPose:
    """Board-to-camera pose: X_cam = R X_board + t (metres)."""

    r: FloatArray
    t: FloatArray


def board_pose(
    cam: TrueCamera,
    spec: BoardSpec,
    tilt_x_deg: float,
    tilt_y_deg: float,
    roll_deg: float,
    centre_uv_frac: tuple[float, float],
    distance_m: float,
) -> BoardPose:
    """Board centre on the ray through the given image fraction, at distance_m, tilted."""
    corners = board_corners_m(spec)
    centre_b = (corners.min(axis=0) + corners.max(axis=0)) / 2.0
    w, h = cam.size_wh
    uv = np.array([[centre_uv_frac[0] * w, centre_uv_frac[1] * h]])
    ray = np.append(undistort_pixels(cam, uv)[0], 1.0)
    centre_c = ray / np.linalg.norm(ray) * distance_m
    r = rot_xyz(tilt_x_deg, tilt_y_deg, roll_deg)  # identity: board x right, y down
    return BoardPose(r, centre_c - r @ centre_b)


def corners_uv(cam: TrueCamera, spec: BoardSpec, pose: BoardPose) -> FloatArray:
    pts = board_corners_m(spec) @ pose.r.T + pose.t
    return project(cam, pts)


_RAY_CACHE: dict[bytes, FloatArray] = {}


def _ray_grid(cam: TrueCamera, ss: int) -> FloatArray:
    """(2, H*ss * W*ss) normalised x, y of every sample's ray; cached, it is the slow part."""
    key = cam.k.tobytes() + cam.dist.tobytes() + np.array([*cam.size_wh, ss]).tobytes()
    if key not in _RAY_CACHE:
        w, h = cam.size_wh
        offs = (np.arange(ss) + 0.5) / ss - 0.5
        us = (np.arange(w)[:, None] + offs[None, :]).ravel()
        vs = (np.arange(h)[:, None] + offs[None, :]).ravel()
        gu, gv = np.meshgrid(us, vs)  # (h*ss, w*ss)
        xy = undistort_pixels(cam, np.column_stack([gu.ravel(), gv.ravel()]))
        _RAY_CACHE[key] = np.ascontiguousarray(xy.T)  # (2, M): x, y of rays (x, y, 1)
    return _RAY_CACHE[key]


class Renderer:
    """Renders views of one board through one camera; the ray grid is computed once."""

    def __init__(self, cam: TrueCamera, spec: BoardSpec, ss: int = 3) -> None:
        self.cam, self.spec, self.ss = cam, spec, ss
        self._rays = _ray_grid(cam, ss)  # (2, h*ss*w*ss)
        self._shape = (cam.size_wh[1] * ss, cam.size_wh[0] * ss)
        tex = render_board(spec, TEXTURE_PX_PER_MM, TEXTURE_MARGIN_MM).astype(np.float32)
        self._texture = 35.0 + tex * (205.0 / 255.0)  # print contrast, not pure black/white
        first = TEXTURE_MARGIN_MM + (spec.square_mm if spec.kind == "checkerboard" else 0.0)
        self._origin_mm = first  # texture position (mm) of the board frame origin

    def render(
        self, pose: BoardPose, rng: np.random.Generator, blur_sigma_px: float = 0.7
    ) -> UInt8Array:
        # Homography board (X, Y, 1) -> ray; its inverse takes each ray to the board plane.
        hmat = np.column_stack([pose.r[:, 0], pose.r[:, 1], pose.t])
        hinv = np.linalg.inv(hmat)
        x, y = self._rays[0], self._rays[1]
        # Written out instead of a (M, 3) @ (3, 3) product, which is ~10x slower here.
        b0 = hinv[0, 0] * x + hinv[0, 1] * y + hinv[0, 2]
        b1 = hinv[1, 0] * x + hinv[1, 1] * y + hinv[1, 2]
        b2 = hinv[2, 0] * x + hinv[2, 1] * y + hinv[2, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            x_mm = b0 / b2 * 1000.0
            y_mm = b1 / b2 * 1000.0
        behind = b2 <= 0
        map_x = (x_mm + self._origin_mm) * TEXTURE_PX_PER_MM - 0.5
        map_y = (y_mm + self._origin_mm) * TEXTURE_PX_PER_MM - 0.5
        map_x[behind] = -1e6
        mx = map_x.reshape(self._shape).astype(np.float32)
        my = map_y.reshape(self._shape).astype(np.float32)
        fine = cv2.remap(
            self._texture,
            mx,
            my,
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=(120.0,),
        )
        h, w = self.cam.size_wh[1], self.cam.size_wh[0]
        img = fine.reshape(h, self.ss, w, self.ss).mean(axis=(1, 3))
        img = cv2.GaussianBlur(img, (0, 0), blur_sigma_px)
        img = img + rng.normal(0.0, 2.0, img.shape)
        return np.asarray(np.clip(np.rint(img), 0, 255), dtype=np.uint8)


# Twelve views: tilts of 20-40 degrees about both axes, the board placed over the whole image.
VIEW_TABLE: tuple[tuple[float, float, float, tuple[float, float]], ...] = (
    (0.0, 0.0, 0.0, (0.5, 0.5)),
    (35.0, 0.0, 5.0, (0.5, 0.5)),
    (-35.0, 0.0, -5.0, (0.5, 0.5)),
    (0.0, 35.0, 10.0, (0.5, 0.5)),
    (0.0, -35.0, -10.0, (0.5, 0.5)),
    (25.0, 25.0, 15.0, (0.3, 0.3)),
    (-25.0, 25.0, -15.0, (0.7, 0.3)),
    (25.0, -25.0, 20.0, (0.3, 0.7)),
    (-25.0, -25.0, -20.0, (0.7, 0.7)),
    (20.0, -30.0, 30.0, (0.5, 0.4)),
    (-30.0, 20.0, -25.0, (0.3, 0.5)),
    (30.0, 20.0, 25.0, (0.7, 0.5)),
)


def view_poses(
    cam: TrueCamera, spec: BoardSpec, fill: float, spread: float = 1.0, whole: bool = True
) -> list[BoardPose]:
    """Poses from VIEW_TABLE at a distance where the board spans ~fill of the image width.

    spread scales the placements away from the centre; whole=True moves a board back until
    all its corners are at least 8 px inside the image (a checkerboard must be seen whole).
    """
    w_m = spec.size_mm[0] / 1000.0
    hfov_half = math.atan(cam.size_wh[0] / (2 * cam.k[0, 0]))
    distance = w_m / (2 * math.tan(hfov_half) * fill)
    poses = []
    for tx, ty, rz, (fu, fv) in VIEW_TABLE:
        c = (0.5 + spread * (fu - 0.5), 0.5 + spread * (fv - 0.5))
        d = distance
        pose = board_pose(cam, spec, tx, ty, rz, c, d)
        while whole and not _inside(corners_uv(cam, spec, pose), cam.size_wh, 8.0):
            d *= 1.05
            pose = board_pose(cam, spec, tx, ty, rz, c, d)
        poses.append(pose)
    return poses


def _inside(uv: FloatArray, size_wh: tuple[int, int], margin: float) -> bool:
    w, h = size_wh
    return bool(
        np.all(uv[:, 0] > margin)
        and np.all(uv[:, 0] < w - 1 - margin)
        and np.all(uv[:, 1] > margin)
        and np.all(uv[:, 1] < h - 1 - margin)
    )
