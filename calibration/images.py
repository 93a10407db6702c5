"""Calibration image sources: a folder of stills, or a live camera / video via cv2.VideoCapture.

This package never imports `service`, so it opens the capture itself. Images are converted to
8-bit grey; all views must share one size (the calibration is for one sensor mode).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from calibration.coverage import covered_cells
from calibration.detect import BoardDetector, BoardView
from calibration.errors import CalibrationError

UInt8Array = npt.NDArray[np.uint8]
FloatArray = npt.NDArray[np.float64]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".webp")
LIVE_GRID = (8, 6)  # finer than the report grid: a view must add cells to be kept
MIN_NEW_CELLS = 2
TILT_BIN = 0.08  # foreshortening across the board that counts as a new tilt direction

log = logging.getLogger(__name__)


def list_images(folder: Path) -> list[Path]:
    """Image files in `folder` (not recursive), sorted by name."""
    if not folder.is_dir():
        raise CalibrationError(f"image folder not found: {folder}")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise CalibrationError(
            f"no images in {folder}: expected files ending in {', '.join(IMAGE_SUFFIXES)}"
        )
    return files


def _to_gray(image: npt.NDArray[np.integer[Any] | np.floating[Any]]) -> UInt8Array:
    if image.ndim == 3:
        image = cv2.cvtColor(
            image, cv2.COLOR_BGR2GRAY if image.shape[2] == 3 else cv2.COLOR_BGRA2GRAY
        )
    if image.dtype != np.uint8:
        image = cv2.normalize(image, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    return np.asarray(image, dtype=np.uint8)


def read_gray_images(folder: Path) -> Iterator[tuple[str, UInt8Array]]:
    """Yield (file name, (H, W) uint8) for each image; all must have the first image's size."""
    size: tuple[int, int] | None = None
    first = ""
    for path in list_images(folder):
        raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if raw is None:
            raise CalibrationError(f"cannot read image {path}: not an image OpenCV can decode")
        gray = _to_gray(raw)
        wh = (gray.shape[1], gray.shape[0])
        if size is None:
            size, first = wh, path.name
        elif wh != size:
            raise CalibrationError(
                f"images of different sizes: {path.name} is {wh[0]}x{wh[1]} but {first} is "
                f"{size[0]}x{size[1]}; calibrate one resolution at a time"
            )
        yield path.name, gray


def detect_in_folder(
    folder: Path, detector: BoardDetector
) -> tuple[list[BoardView], tuple[int, int], int, list[str]]:
    """Detect the board in every image: (views, size_wh, n_images, names without a board)."""
    views: list[BoardView] = []
    missed: list[str] = []
    size = (0, 0)
    n = 0
    for name, gray in read_gray_images(folder):
        n += 1
        size = (gray.shape[1], gray.shape[0])
        view = detector.detect(gray, name)
        if view is None:
            missed.append(name)
            log.info("no board in %s", name)
        else:
            views.append(view)
    return views, size, n, missed


def parse_source(source: str) -> int | str:
    """A camera index ("0") or a device path, file or stream URL as OpenCV takes them."""
    return int(source) if source.isdigit() else source


@dataclass(frozen=True, slots=True)
class LiveProgress:
    frames: int
    detected: int
    kept: int
    coverage: float


def _tilt_bin(view: BoardView) -> tuple[int, int]:
    """Sign of the board's foreshortening along x and y from its plane->image homography."""
    hmat, _ = cv2.findHomography(view.corners_board_m[:, :2], view.corners_uv, 0)
    if hmat is None:
        return 0, 0
    extent = np.ptp(view.corners_board_m[:, :2], axis=0)
    gx, gy = hmat[2, 0] / hmat[2, 2] * extent[0], hmat[2, 1] / hmat[2, 2] * extent[1]
    return int(np.sign(gx) * (abs(gx) > TILT_BIN)), int(np.sign(gy) * (abs(gy) > TILT_BIN))


def capture_views(
    source: str,
    detector: BoardDetector,
    target_views: int,
    max_frames: int,
    on_progress: Callable[[LiveProgress], None] | None = None,
) -> tuple[list[BoardView], tuple[int, int], int]:
    """Read frames until target_views useful views are kept, max_frames pass or the source ends.

    A detected view is kept when it adds >= MIN_NEW_CELLS cells of a LIVE_GRID coverage grid
    or a tilt direction not seen yet. Returns (views, size_wh, frames read).
    """
    cap = cv2.VideoCapture(parse_source(source))
    try:
        if not cap.isOpened():
            raise CalibrationError(
                f"cannot open camera source {source!r}: expected a camera index (0), a device "
                "path, a video file or a stream URL that OpenCV can open"
            )
        views: list[BoardView] = []
        tilts: set[tuple[int, int]] = set()
        size: tuple[int, int] | None = None
        frames = detected = 0
        grid = np.zeros((LIVE_GRID[1], LIVE_GRID[0]), dtype=bool)
        while frames < max_frames and len(views) < target_views:
            ok, frame = cap.read()
            if not ok or frame is None:
                break
            gray = _to_gray(np.asarray(frame))
            frames += 1
            wh = (gray.shape[1], gray.shape[0])
            if size is None:
                size = wh
            elif wh != size:
                raise CalibrationError(
                    f"camera source changed size from {size[0]}x{size[1]} to {wh[0]}x{wh[1]}"
                )
            view = detector.detect(gray, f"frame{frames:05d}")
            if view is None:
                continue
            detected += 1
            cells = covered_cells([view.corners_uv], wh, *LIVE_GRID)
            tilt = _tilt_bin(view)
            if int((cells & ~grid).sum()) >= MIN_NEW_CELLS or tilt not in tilts:
                views.append(view)
                grid |= cells
                tilts.add(tilt)
                if on_progress is not None:
                    on_progress(LiveProgress(frames, detected, len(views), float(grid.mean())))
        if size is None:
            raise CalibrationError(f"camera source {source!r} delivered no frames")
        return views, size, frames
    finally:
        cap.release()
