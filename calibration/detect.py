"""Find a calibration board in one grey image: sub-pixel corners and their board positions.

Checkerboard: cv2.findChessboardCorners, then cv2.cornerSubPix with a window sized to the
squares as seen (the whole board must be visible). ChArUco: the OpenCV 5 object API,
cv2.aruco.CharucoDetector.detectBoard, which interpolates and refines corners from the markers
it sees, so partial views count.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from calibration.board import BoardSpec, board_corners_m, charuco_board

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int32]
UInt8Array = npt.NDArray[np.uint8]

MIN_CORNERS_PER_VIEW = 6  # fewer cannot fix a homography robustly
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-4)


@dataclass(frozen=True, slots=True)
class BoardView:
    """One image's detected corners.

    corners_uv: (N, 2) float64 pixel positions; corners_board_m: (N, 3) float64 board-frame
    positions (z = 0); ids: (N,) int32 corner ids (row-major index into board_corners_m).
    """

    name: str
    corners_uv: FloatArray
    corners_board_m: FloatArray
    ids: IntArray


class BoardDetector:
    """Reusable detector for one board SPEC (the ChArUco detector is built once)."""

    def __init__(self, spec: BoardSpec) -> None:
        self.spec = spec
        self._corners_m = board_corners_m(spec)
        self._charuco: cv2.aruco.CharucoDetector | None = None
        if spec.kind == "charuco":
            params = cv2.aruco.DetectorParameters()
            params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
            self._charuco = cv2.aruco.CharucoDetector(
                charuco_board(spec), cv2.aruco.CharucoParameters(), params
            )

    def detect(self, gray: UInt8Array, name: str = "") -> BoardView | None:
        """Detect the board in a (H, W) uint8 image; None when it is not found."""
        if self._charuco is not None:
            return self._detect_charuco(gray, name)
        return self._detect_checkerboard(gray, name)

    def _detect_checkerboard(self, gray: UInt8Array, name: str) -> BoardView | None:
        pattern = self.spec.inner_corners_xy
        flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
        found, corners = cv2.findChessboardCorners(gray, pattern, flags=flags)
        if not found or corners is None:
            return None
        pts = np.asarray(corners, dtype=np.float32).reshape(-1, 2)
        win = _subpix_window(pts, pattern)
        refined = cv2.cornerSubPix(
            gray, pts.reshape(-1, 1, 2), (win, win), (-1, -1), _SUBPIX_CRITERIA
        )
        uv = np.asarray(refined, dtype=np.float64).reshape(-1, 2)
        ids = np.arange(len(uv), dtype=np.int32)
        return BoardView(name, uv, self._corners_m[ids], ids)

    def _detect_charuco(self, gray: UInt8Array, name: str) -> BoardView | None:
        assert self._charuco is not None
        corners, ids, _, _ = self._charuco.detectBoard(gray)
        if corners is None or ids is None or len(ids) < MIN_CORNERS_PER_VIEW:
            return None
        idx = np.asarray(ids, dtype=np.int32).reshape(-1)
        uv = np.asarray(corners, dtype=np.float64).reshape(-1, 2)
        obj = self._corners_m[idx]
        if _collinear(obj):
            return None  # one row of corners fixes nothing
        return BoardView(name, uv, obj, idx)


def _subpix_window(pts: npt.NDArray[np.float32], pattern: tuple[int, int]) -> int:
    """Half-window for cornerSubPix: ~40 % of the smallest corner spacing, in [2, 15] px."""
    grid = pts.reshape(pattern[1], pattern[0], 2)
    dx = np.linalg.norm(np.diff(grid, axis=1), axis=2).min()
    dy = np.linalg.norm(np.diff(grid, axis=0), axis=2).min()
    return int(np.clip(0.4 * min(dx, dy), 2, 15))


def _collinear(obj: FloatArray) -> bool:
    c = obj[:, :2] - obj[:, :2].mean(axis=0)
    s = np.linalg.svd(c, compute_uv=False)
    return bool(s[-1] < 1e-6 * max(s[0], 1e-12))
