"""Find the luminous circular mark in a monochrome image and measure its ellipse.

Steps: threshold above the robust ground level (median + max(contrast / 2, 6 sigma_MAD); the
mark must be a minority of the view) -> connected bright components (largest first) -> for
each, a sub-pixel iso-intensity contour (scikit-image marching squares, level halfway between the
ground and the blob's plateau) -> direct least-squares ellipse fit (OpenCV) -> quality.

The paper's extents (paper A, section 2): x = the fitted ellipse's extent across the image
(horizontal, u), y = its extent along the line of sight (vertical, v), both in pixels. These
are the *measured* x' and y'' of eqs. (8)-(15): the image axes, not the ellipse's own axes.

Quality in [0, 1]: 1 minus the contour's RMS distance from the fitted ellipse relative to a
tolerance of (0.5 px + 5 % of the semi-major axis), times an area-agreement factor (contour
polygon area vs the ellipse's pi a b). A clean rendered mark scores > 0.9; a square ~0.
Nothing usable is `None` ("no mark found").
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import cast

import cv2
import numpy as np
import numpy.typing as npt
from skimage import measure as skmeasure

from service.errors import InputError

FloatArray = npt.NDArray[np.float64]

log = logging.getLogger(__name__)

# scikit-image's marching squares: (image (H, W), level) -> list of (N, 2) (row, col) arrays
_find_contours = cast(Callable[[FloatArray, float], list[FloatArray]], skmeasure.find_contours)

MIN_CONTOUR_POINTS = 6
MIN_RING_PIXELS = 8
MAX_CANDIDATES = 5


@dataclass(frozen=True, slots=True)
class MeasureParams:
    """Thresholds of the detector (grey levels on the 8-bit scale, pixels)."""

    min_contrast: float = 25.0
    min_area_px: int = 6
    min_quality: float = 0.5


@dataclass(frozen=True, slots=True)
class MarkMeasurement:
    """The mark's ellipse in the image (distorted pixel coordinates).

    centre_uv: (2,) ellipse centre, px. major_px, minor_px: full axis lengths, px.
    angle_rad: direction of the major axis from +u towards +v.
    x_px, y_px: the paper's x' (across, horizontal extent) and y'' (vertical extent), px.
    contour_uv: (N, 2) sub-pixel contour points, px. quality: 0..1 (module docstring).
    """

    centre_uv: FloatArray
    major_px: float
    minor_px: float
    angle_rad: float
    x_px: float
    y_px: float
    fit_rms_px: float
    quality: float
    contrast: float
    contour_uv: FloatArray

    @property
    def span_px(self) -> float:
        """The mark's largest extent in the image (the major axis), px."""
        return self.major_px


@dataclass(frozen=True, slots=True)
class Ellipse:
    """centre (2,) px, full axes (major >= minor) px, major-axis angle rad."""

    centre_uv: FloatArray
    major_px: float
    minor_px: float
    angle_rad: float

    def sample(self, n: int) -> FloatArray:
        """(n, 2) points evenly spaced in the ellipse's parameter."""
        t = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
        a, b = self.major_px / 2.0, self.minor_px / 2.0
        c, s = math.cos(self.angle_rad), math.sin(self.angle_rad)
        u = a * np.cos(t) * c - b * np.sin(t) * s
        v = a * np.cos(t) * s + b * np.sin(t) * c
        return np.column_stack([u, v]) + self.centre_uv

    def extents_uv(self) -> tuple[float, float]:
        """Full extents along u and v of the ellipse (its axis-aligned bounding box)."""
        a, b = self.major_px / 2.0, self.minor_px / 2.0
        c, s = math.cos(self.angle_rad), math.sin(self.angle_rad)
        return 2.0 * math.hypot(a * c, b * s), 2.0 * math.hypot(a * s, b * c)

    def rms_distance_px(self, pts_uv: FloatArray) -> float:
        """RMS geometric distance (px) of (N, 2) points from the ellipse
        (cv2.getClosestEllipsePoints; coordinates centred first for float32 precision)."""
        rel = (np.asarray(pts_uv, dtype=np.float64) - self.centre_uv).astype(np.float32)
        rect = ((0.0, 0.0), (self.major_px, self.minor_px), math.degrees(self.angle_rad))
        closest = cv2.getClosestEllipsePoints(rect, rel.reshape(-1, 1, 2))
        diff = np.asarray(closest, dtype=np.float64).reshape(-1, 2) - rel
        return float(np.sqrt(np.mean(np.sum(diff * diff, axis=1))))


def fit_ellipse(pts_uv: FloatArray) -> Ellipse | None:
    """Direct least-squares ellipse (cv2.fitEllipseDirect) through (N >= 6, 2) points.

    Points are centred before the float32 conversion OpenCV needs, to keep precision.
    """
    pts = np.asarray(pts_uv, dtype=np.float64).reshape(-1, 2)
    if len(pts) < MIN_CONTOUR_POINTS:
        return None
    mean = pts.mean(axis=0)
    try:
        (cu, cv), (w, h), ang_deg = cv2.fitEllipseDirect((pts - mean).astype(np.float32))
    except cv2.error:
        return None
    if not (math.isfinite(w) and math.isfinite(h)) or min(w, h) <= 0.0:
        return None
    ang = math.radians(ang_deg)
    if h > w:  # make axis 1 the major one
        w, h = h, w
        ang += math.pi / 2.0
    ang = (ang + math.pi / 2.0) % math.pi - math.pi / 2.0
    return Ellipse(np.array([cu, cv]) + mean, float(w), float(h), ang)


def to_gray(image: npt.NDArray[np.generic]) -> FloatArray:
    """(H, W) or (H, W, 3|4) uint8/uint16/float image -> (H, W) float64 on the 0..255 scale."""
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] in (3, 4):
        img = img[:, :, :3].astype(np.float64) @ np.array([0.114, 0.587, 0.299])  # BGR
    elif img.ndim != 2:
        raise InputError(f"image must be (H, W) or (H, W, 3), got shape {img.shape}")
    out = img.astype(np.float64)
    if np.asarray(image).dtype == np.uint16:
        out = out / 257.0
    if min(out.shape) < 8:
        raise InputError(f"image must be at least 8x8 pixels, got {out.shape[1]}x{out.shape[0]}")
    return out


def _subpixel_contour(
    gray: FloatArray,
    labels: npt.NDArray[np.int32],
    label: int,
    stats_row: npt.NDArray[np.int32],
    background: float,
) -> tuple[FloatArray, float] | None:
    """The longest closed iso-contour of one component, in (u, v) pixels, and its contrast.

    The ground level is taken locally, from a 3-px ring of non-blob pixels around the
    component (falling back to the global level), so a brightness gradient across the view
    does not shift the iso-contour.
    """
    x0, y0, bw, bh = (int(v) for v in stats_row[:4])
    h_img, w_img = gray.shape
    ring_pad = 3
    ya, yb = max(y0 - ring_pad, 0), min(y0 + bh + ring_pad, h_img)
    xa, xb = max(x0 - ring_pad, 0), min(x0 + bw + ring_pad, w_img)
    lab_big = labels[ya:yb, xa:xb]
    near_big = cv2.dilate((lab_big == label).astype(np.uint8), np.ones((5, 5), np.uint8))
    ring = gray[ya:yb, xa:xb][(near_big == 0) & (lab_big == 0)]
    if ring.size >= MIN_RING_PIXELS:
        background = float(np.median(ring))
    pad = 2
    roi = np.full((bh + 2 * pad, bw + 2 * pad), background, dtype=np.float64)
    sub = gray[y0 : y0 + bh, x0 : x0 + bw]
    own = labels[y0 : y0 + bh, x0 : x0 + bw] == label
    # keep only this blob and its 1-px anti-aliased rim, so neighbours do not join in
    near = cv2.dilate(own.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    roi[pad : pad + bh, pad : pad + bw] = np.where(near, sub, background)
    plateau = float(np.percentile(sub[own], 90))
    level = 0.5 * (background + plateau)
    contours = [c for c in _find_contours(roi, level) if np.allclose(c[0], c[-1])]
    if not contours:
        return None
    best = max(contours, key=len)
    uv = np.column_stack([best[:, 1] + x0 - pad, best[:, 0] + y0 - pad])[:-1]
    return np.asarray(uv, dtype=np.float64), plateau - background


def _polygon_area(pts: FloatArray) -> float:
    x, y = pts[:, 0], pts[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _quality(ell: Ellipse, contour_uv: FloatArray) -> tuple[float, float]:
    rms = ell.rms_distance_px(contour_uv)
    fit_q = 1.0 - rms / (0.5 + 0.05 * ell.major_px / 2.0)
    ellipse_area = math.pi * ell.major_px * ell.minor_px / 4.0
    fill = _polygon_area(contour_uv) / ellipse_area
    fill_q = 1.0 - 3.0 * abs(fill - 1.0)
    return float(np.clip(fit_q, 0.0, 1.0) * np.clip(fill_q, 0.0, 1.0)), rms


def measure_mark(
    image: npt.NDArray[np.generic], params: MeasureParams | None = None
) -> MarkMeasurement | None:
    """The brightest large elliptical blob not touching the border, or None (no mark found)."""
    p = params or MeasureParams()
    gray = to_gray(image)
    # Robust ground level and noise: the mark is a small bright part of the view.
    background = float(np.median(gray))
    noise = 1.4826 * float(np.median(np.abs(gray - background)))
    threshold = background + max(p.min_contrast / 2.0, 6.0 * noise)
    binary = (gray > threshold).astype(np.uint8)
    if not binary.any():
        log.debug("no mark: nothing brighter than %.1f (ground %.1f)", threshold, background)
        return None
    _, labels_any, stats, _ = cv2.connectedComponentsWithStats(binary, connectivity=8)
    labels = np.asarray(labels_any, dtype=np.int32)
    order = np.argsort(-stats[1:, cv2.CC_STAT_AREA]) + 1
    h, w = gray.shape
    for label in order[:MAX_CANDIDATES]:
        row = stats[label]
        if row[cv2.CC_STAT_AREA] < p.min_area_px:
            break
        x0, y0, bw, bh = (int(v) for v in row[:4])
        if x0 == 0 or y0 == 0 or x0 + bw >= w or y0 + bh >= h:
            log.debug("candidate %d touches the image border: cannot measure", label)
            continue
        found = _subpixel_contour(gray, labels, int(label), row, background)
        if found is None:
            continue
        contour, blob_contrast = found
        if blob_contrast < p.min_contrast:
            log.debug("candidate %d: contrast %.1f < %.1f", label, blob_contrast, p.min_contrast)
            continue
        ell = fit_ellipse(contour)
        if ell is None:
            continue
        quality, rms = _quality(ell, contour)
        if quality < p.min_quality:
            log.debug("candidate %d: quality %.2f < %.2f", label, quality, p.min_quality)
            continue
        x_px, y_px = ell.extents_uv()
        return MarkMeasurement(
            centre_uv=ell.centre_uv,
            major_px=ell.major_px,
            minor_px=ell.minor_px,
            angle_rad=ell.angle_rad,
            x_px=x_px,
            y_px=y_px,
            fit_rms_px=rms,
            quality=quality,
            contrast=blob_contrast,
            contour_uv=contour,
        )
    return None
