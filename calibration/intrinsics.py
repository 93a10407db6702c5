"""Intrinsic calibration from board views: cv2.calibrateCameraExtended plus the checks that
tell a user whether the result can be trusted (paper B §2.2 needs f and the FOV measured
beforehand; every range the station reports scales with f).

Views: BoardView objects from calibration.detect. Output: CameraIntrinsics plus the RMS, the
1-sigma uncertainty of fx, fy, cx, cy, a per-view table and the residual vectors.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
import numpy.typing as npt

from calibration.board import BoardSpec
from calibration.camera_file import CameraIntrinsics
from calibration.coverage import coverage_warnings, covered_cells, radial_reach, reach_warnings
from calibration.detect import BoardView
from calibration.errors import CalibrationError
from calibration.fov import FieldOfView, board_distance_for_fill_m, fov_from_focal

FloatArray = npt.NDArray[np.float64]
DistortionModel = Literal["plumb_bob", "radial2", "none", "rational"]

log = logging.getLogger(__name__)

MIN_VIEWS = 5  # fewer cannot separate focal length, principal point and distortion
RECOMMENDED_VIEWS = 10
MAX_RMS_PX = 1.0
MIN_TILT_DEG = 20.0  # board normal vs line of sight; frontal views do not fix f
MIN_TILTED_VIEWS = 3
MAX_REL_STD_FOCAL = 0.002  # 1-sigma fx/fx above 0.2 % -> warn
LONG_LENS_HFOV_DEG = 30.0
_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)

_MODEL_FLAGS: dict[str, int] = {
    "plumb_bob": 0,
    "radial2": cv2.CALIB_FIX_K3,
    "none": cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST,
    "rational": cv2.CALIB_RATIONAL_MODEL,
}


@dataclass(frozen=True, slots=True)
class ViewReport:
    """One view's fit: RMS of its corner residuals (px), board tilt (deg), distance (m)."""

    name: str
    n_corners: int
    rms_px: float
    max_px: float
    tilt_deg: float
    distance_m: float


@dataclass(frozen=True, slots=True)
class IntrinsicsResult:
    """The calibrated camera and everything needed to judge it.

    std_px: 1-sigma of (fx, fy, cx, cy) in pixels from calibrateCameraExtended.
    residuals_uv: per view (N_i, 2) float64, observed minus reprojected, pixels.
    """

    camera: CameraIntrinsics
    fov: FieldOfView
    rms_px: float
    std_px: tuple[float, float, float, float]
    views: tuple[ViewReport, ...]
    corners_uv: tuple[FloatArray, ...]
    residuals_uv: tuple[FloatArray, ...]
    coverage: float
    warnings: tuple[str, ...]


def require_views(n_found: int, n_images: int, spec: BoardSpec) -> None:
    """Raise CalibrationError when there are too few usable views, saying how many more."""
    whole = " with the whole board visible" if spec.kind == "checkerboard" else ""
    if n_found == 0:
        raise CalibrationError(
            f"no {spec.kind} board {spec} found in any of the {n_images} images: check the "
            "board SPEC (inner corners for a checkerboard, squares for ChArUco), the "
            "dictionary, focus and lighting"
        )
    if n_found < MIN_VIEWS:
        raise CalibrationError(
            f"need >= {MIN_VIEWS} board views, got {n_found} (board found in {n_found} of "
            f"{n_images} images): add {MIN_VIEWS - n_found} more views{whole}, tilted and "
            "spread over the image"
        )


def calibrate_intrinsics(
    views: Sequence[BoardView],
    image_size_wh: tuple[int, int],
    spec: BoardSpec,
    *,
    model: DistortionModel = "plumb_bob",
    fix_hfov_deg: float | None = None,
    fix_aspect: bool = False,
) -> IntrinsicsResult:
    """Solve K and distortion from >= MIN_VIEWS views (Zhang's method in OpenCV).

    fix_hfov_deg: the long-lens fallback; fx = fy = W / (2 tan(HFOV / 2)) is held fixed and
    only the principal point and distortion are solved.
    """
    require_views(len(views), len(views), spec)
    w, h = image_size_wh
    rms, camera, rvecs, tvecs, std_px = _solve(
        views, image_size_wh, model=model, fix_hfov_deg=fix_hfov_deg, fix_aspect=fix_aspect
    )
    reports, residuals = _per_view(views, camera, rvecs, tvecs)
    grid = covered_cells([v.corners_uv for v in views], (w, h))
    fov = fov_from_focal(w, h, camera.fx, camera.fy)
    warnings = _warnings(
        spec,
        fov=fov,
        rms=rms,
        std_px=std_px,
        reports=reports,
        focal_fixed=fix_hfov_deg is not None,
    )
    warnings += coverage_warnings(grid)
    warnings += reach_warnings(radial_reach([v.corners_uv for v in views], (w, h)))
    for text in warnings:
        log.info("warning: %s", text)
    return IntrinsicsResult(
        camera,
        fov,
        rms,
        std_px,
        tuple(reports),
        tuple(v.corners_uv for v in views),
        tuple(residuals),
        float(grid.mean()),
        tuple(warnings),
    )


def _solve(
    views: Sequence[BoardView],
    image_size_wh: tuple[int, int],
    *,
    model: DistortionModel,
    fix_hfov_deg: float | None,
    fix_aspect: bool,
) -> tuple[
    float, CameraIntrinsics, list[FloatArray], list[FloatArray], tuple[float, float, float, float]
]:
    """cv2.calibrateCameraExtended: (rms px, camera, rvecs, tvecs, 1-sigma fx fy cx cy px)."""
    w, h = image_size_wh
    flags = _MODEL_FLAGS[model]
    k0 = np.array([[max(w, h), 0.0, (w - 1) / 2.0], [0.0, max(w, h), (h - 1) / 2.0], [0, 0, 1]])
    if fix_hfov_deg is not None:
        f = CameraIntrinsics.from_fov(w, h, fix_hfov_deg).fx
        k0[0, 0] = k0[1, 1] = f
        flags |= cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_FIX_FOCAL_LENGTH
    elif fix_aspect:
        flags |= cv2.CALIB_FIX_ASPECT_RATIO
    obj = [v.corners_board_m.astype(np.float32).reshape(-1, 1, 3) for v in views]
    img = [v.corners_uv.astype(np.float32).reshape(-1, 1, 2) for v in views]
    n_dist = 8 if model == "rational" else 5
    try:
        out = cv2.calibrateCameraExtended(
            obj, img, (w, h), k0, np.zeros(n_dist), flags=flags, criteria=_CRITERIA
        )
    except cv2.error as exc:
        raise CalibrationError(f"OpenCV could not calibrate from these views: {exc.err}") from exc
    rms, k_raw, dist_raw, rvecs_raw, tvecs_raw, std_intr, _, _ = out
    k = np.asarray(k_raw, dtype=np.float64)
    if not (0 <= k[0, 2] <= w and 0 <= k[1, 2] <= h) or k[0, 0] <= 0 or k[1, 1] <= 0:
        raise CalibrationError(
            f"calibration diverged (fx={k[0, 0]:.1f}, cx={k[0, 2]:.1f}, cy={k[1, 2]:.1f} for a "
            f"{w}x{h} image): add tilted views that cover the whole image"
        )
    dist = np.asarray(dist_raw, dtype=np.float64).reshape(-1)[:n_dist]
    std = np.asarray(std_intr, dtype=np.float64).reshape(-1)
    sfx, sfy = float(std[0]), float(std[1])
    if fix_aspect:  # OpenCV reports the one focal sigma under fy
        sfx = sfy = max(sfx, sfy)
    return (
        float(rms),
        CameraIntrinsics(k, dist, (w, h)),
        [np.asarray(r, dtype=np.float64) for r in rvecs_raw],
        [np.asarray(t, dtype=np.float64) for t in tvecs_raw],
        (sfx, sfy, float(std[2]), float(std[3])),
    )


def _per_view(
    views: Sequence[BoardView],
    camera: CameraIntrinsics,
    rvecs: Sequence[npt.NDArray[np.float64]],
    tvecs: Sequence[npt.NDArray[np.float64]],
) -> tuple[list[ViewReport], list[FloatArray]]:
    reports: list[ViewReport] = []
    residuals: list[FloatArray] = []
    for v, rv, tv in zip(views, rvecs, tvecs, strict=True):
        proj, _ = cv2.projectPoints(
            v.corners_board_m.reshape(-1, 1, 3), rv, tv, camera.camera_matrix, camera.dist_coeffs
        )
        res = v.corners_uv - np.asarray(proj, dtype=np.float64).reshape(-1, 2)
        err = np.linalg.norm(res, axis=1)
        r, _ = cv2.Rodrigues(rv)
        t = np.asarray(tv, dtype=np.float64).reshape(3)
        centre = np.asarray(r, dtype=np.float64) @ v.corners_board_m.mean(axis=0) + t
        normal = np.asarray(r, dtype=np.float64)[:, 2]
        cos_tilt = abs(float(normal @ centre)) / float(np.linalg.norm(centre))
        reports.append(
            ViewReport(
                v.name,
                len(v.corners_uv),
                float(np.sqrt(np.mean(err**2))),
                float(err.max()),
                math.degrees(math.acos(min(1.0, cos_tilt))),
                float(np.linalg.norm(centre)),
            )
        )
        residuals.append(res)
    return reports, residuals


def _warnings(
    spec: BoardSpec,
    *,
    fov: FieldOfView,
    rms: float,
    std_px: tuple[float, float, float, float],
    reports: Sequence[ViewReport],
    focal_fixed: bool,
) -> list[str]:
    out: list[str] = []
    n = len(reports)
    if n < RECOMMENDED_VIEWS:
        out.append(
            f"only {n} views: {RECOMMENDED_VIEWS - n} more recommended (>= "
            f"{RECOMMENDED_VIEWS}), tilted and spread over the image"
        )
    if rms > MAX_RMS_PX:
        out.append(
            f"RMS reprojection error {rms:.2f} px > {MAX_RMS_PX:g} px: blurred or moving views, "
            "a board that is not flat, a wrong SPEC square size, or a lens the distortion model "
            "cannot follow (try --model rational); check the per-view table for bad views"
        )
    med = float(np.median([r.rms_px for r in reports]))
    bad = [r.name for r in reports if r.rms_px > max(3.0 * med, 0.5)]
    if bad:
        out.append(f"views with large residuals (consider removing them): {', '.join(bad)}")
    tilted = sum(r.tilt_deg >= MIN_TILT_DEG for r in reports)
    rel_std = max(std_px[0] / fov.fx_px, std_px[1] / fov.fy_px)
    if not focal_fixed and (tilted < MIN_TILTED_VIEWS or rel_std > MAX_REL_STD_FOCAL):
        out.append(
            f"too little tilt to fix the focal length: {tilted} views tilted >= "
            f"{MIN_TILT_DEG:g} deg (want >= {MIN_TILTED_VIEWS}), focal length 1-sigma "
            f"{rel_std:.2%} (want <= {MAX_REL_STD_FOCAL:.1%}): add views with the board "
            "turned 30-45 deg left, right, up and down"
        )
    if fov.hfov_deg < LONG_LENS_HFOV_DEG:
        out.append(long_lens_advice(spec, fov.hfov_deg))
    return out


def long_lens_advice(spec: BoardSpec, hfov_deg: float) -> str:
    """Guidance for narrow lenses: how far the board must be and how large it must be."""
    board_w_m = spec.size_mm[0] / 1000.0
    d_half = board_distance_for_fill_m(board_w_m, hfov_deg, 0.5)
    need_w = 2.0 * 10.0 * math.tan(math.radians(hfov_deg) / 2.0) * 0.5
    return (
        f"long lens (HFOV {hfov_deg:.1f} deg): the {board_w_m:.2f} m wide board fills half the "
        f"image width at {d_half:.2f} m; it must be in focus there (refocusing afterwards "
        f"changes f). At 10 m it would need to be {need_w:.2f} m wide. Narrow lenses see "
        "little perspective, so tilt the board 40-50 deg; if the focal length stays "
        "uncertain, measure the FOV instead (calibrate fov) and pass --fix-hfov"
    )
