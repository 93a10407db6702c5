"""Where in the image board corners were seen, and the coverage picture (PNG).

Distortion is only measured where corners were seen; elsewhere it is extrapolated. The image
is divided into GRID_COLS x GRID_ROWS cells; coverage is the fraction of cells holding at
least one corner. The picture shows covered cells, every corner (coloured by view) and each
corner's reprojection residual as a vector magnified by a stated factor.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from calibration.errors import CalibrationError

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
UInt8Array = npt.NDArray[np.uint8]

GRID_COLS = 6
GRID_ROWS = 4
MIN_COVERAGE = 0.7  # below this fraction of cells, warn
MIN_RADIAL_REACH = 0.85  # seen corners should reach this fraction of the half-diagonal
MIN_PICTURE_WIDTH_PX = 960
_CORNER_CELLS = {"top-left": (0, 0), "top-right": (0, -1), "bottom-left": (-1, 0)}
_CORNER_CELLS["bottom-right"] = (-1, -1)


def covered_cells(
    points_uv: Sequence[FloatArray],
    size_wh: tuple[int, int],
    cols: int = GRID_COLS,
    rows: int = GRID_ROWS,
) -> BoolArray:
    """(rows, cols) bool: cells of the image holding at least one of the (N, 2) point sets."""
    w, h = size_wh
    grid = np.zeros((rows, cols), dtype=bool)
    for pts in points_uv:
        if len(pts) == 0:
            continue
        c = np.clip((pts[:, 0] / w * cols).astype(int), 0, cols - 1)
        r = np.clip((pts[:, 1] / h * rows).astype(int), 0, rows - 1)
        grid[r, c] = True
    return grid


def coverage_warnings(grid: BoolArray) -> list[str]:
    """Human warnings for poor coverage: overall fraction and empty image corners."""
    out: list[str] = []
    frac = float(grid.mean())
    if frac < MIN_COVERAGE:
        out.append(
            f"poor coverage: corners seen in {frac:.0%} of the image ({int(grid.sum())} of "
            f"{grid.size} cells), want >= {MIN_COVERAGE:.0%}: move the board into the empty "
            "areas shown in the coverage picture, distortion there is extrapolated"
        )
    empty = [name for name, (r, c) in _CORNER_CELLS.items() if not grid[r, c]]
    if empty:
        out.append(
            "no corners near the image's " + ", ".join(empty) + " corner(s): hold the board "
            "there too (partial ChArUco views count) or distortion at the edges is a guess"
        )
    return out


def radial_reach(points_uv: Sequence[FloatArray], size_wh: tuple[int, int]) -> float:
    """Largest distance of a seen corner from the image centre / the half-diagonal (0..1)."""
    w, h = size_wh
    centre = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    pts = [p for p in points_uv if len(p)]
    if not pts:
        return 0.0
    r = np.linalg.norm(np.concatenate(pts) - centre, axis=1)
    return float(r.max() / np.hypot(w / 2.0, h / 2.0))


def reach_warnings(reach: float) -> list[str]:
    if reach >= MIN_RADIAL_REACH:
        return []
    return [
        f"corners seen out to only {reach:.0%} of the image half-diagonal (want >= "
        f"{MIN_RADIAL_REACH:.0%}): radial distortion beyond is extrapolated; show the board "
        "right into the image corners"
    ]


def _nice_scale(residual_px: float, target_px: float) -> float:
    """A 1-2-5 magnification that draws a residual of `residual_px` about `target_px` long."""
    if residual_px <= 0:
        return 1.0
    raw = target_px / residual_px
    exp = 10.0 ** math.floor(math.log10(raw))
    for m in (5.0, 2.0, 1.0):
        if m * exp <= raw:
            return m * exp
    return exp


def draw_coverage(
    size_wh: tuple[int, int],
    corners_uv: Sequence[FloatArray],
    residuals_uv: Sequence[FloatArray],
    title: str,
) -> UInt8Array:
    """(H', W', 3) BGR picture: covered cells, corners by view, residual vectors magnified;
    a text banner below the image area. Drawn >= MIN_PICTURE_WIDTH_PX wide."""
    w, h = size_wh
    zoom = max(1.0, MIN_PICTURE_WIDTH_PX / w)
    pw, ph = round(w * zoom), round(h * zoom)
    img = np.full((ph, pw, 3), 40, dtype=np.uint8)
    grid = covered_cells(corners_uv, size_wh)
    rows, cols = grid.shape
    for r in range(rows):
        for c in range(cols):
            x0, x1 = round(c * pw / cols), round((c + 1) * pw / cols)
            y0, y1 = round(r * ph / rows), round((r + 1) * ph / rows)
            colour = (40, 75, 40) if grid[r, c] else (40, 40, 95)
            cv2.rectangle(img, (x0, y0), (x1 - 1, y1 - 1), colour, -1)
            cv2.rectangle(img, (x0, y0), (x1 - 1, y1 - 1), (90, 90, 90), 1)
    all_res = (
        np.concatenate([np.linalg.norm(r, axis=1) for r in residuals_uv])
        if len(residuals_uv)
        else np.zeros(1)
    )
    p95 = float(np.percentile(all_res, 95)) if all_res.size else 0.0
    scale = _nice_scale(p95, 0.03 * pw)
    n_views = max(len(corners_uv), 1)
    for i, (pts, res) in enumerate(zip(corners_uv, residuals_uv, strict=True)):
        hue = int(180 * i / n_views)
        bgr = cv2.cvtColor(np.array([[[hue, 200, 255]]], dtype=np.uint8), cv2.COLOR_HSV2BGR)
        colour = (int(bgr[0, 0, 0]), int(bgr[0, 0, 1]), int(bgr[0, 0, 2]))
        for (u, v), (du, dv) in zip(pts, res, strict=True):
            p0 = (round(u * zoom), round(v * zoom))
            p1 = (round((u + du * scale) * zoom), round((v + dv * scale) * zoom))
            cv2.line(img, p0, p1, (255, 255, 255), 1, cv2.LINE_AA)
            cv2.circle(img, p0, 2, colour, -1, cv2.LINE_AA)
    lines = [
        title,
        f"{sum(len(p) for p in corners_uv)} corners in {len(corners_uv)} views; coverage "
        f"{grid.mean():.0%} of {grid.size} cells (green = seen, red = empty)",
        f"white lines: reprojection residuals x{scale:g} (95th percentile {p95:.3f} px)",
    ]
    banner = np.zeros((12 + 20 * len(lines), pw, 3), dtype=np.uint8)
    for k, text in enumerate(lines):
        org = (10, 22 + 20 * k)
        cv2.putText(
            banner, text, org, cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA
        )
    return np.vstack([img, banner])


def write_coverage_png(path: Path, picture: UInt8Array) -> None:
    if not cv2.imwrite(str(path), picture):
        raise CalibrationError(f"could not write the coverage picture to {path}")
