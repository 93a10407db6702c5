"""Calibration boards: the SPEC syntax, their 3D corner layout, and printable images.

SPEC (the same for `calibrate board`, `intrinsics` and `check`):
- `checkerboard:COLSxROWS:SQUARE_MM` with COLS x ROWS *inner* corners, e.g. `checkerboard:9x6:30`
  (a 10 x 7 grid of 30 mm squares).
- `charuco:SQUARESXxSQUARESY:SQUARE_MM:MARKER_MM:DICT`, e.g. `charuco:7x5:30:22:DICT_5X5_100`
  (7 x 5 squares, 6 x 4 = 24 inner corners, 22 mm ArUco markers from DICT_5X5_100).

Board frame: origin at the first inner corner (checkerboard) or at the board's top-left
outer corner (ChArUco, OpenCV's convention); x along the columns, y along the rows, z = 0 on
the board, all in metres.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
import numpy.typing as npt

from calibration.errors import CalibrationError

FloatArray = npt.NDArray[np.float64]
UInt8Array = npt.NDArray[np.uint8]

MM_PER_INCH = 25.4
SPEC_HELP = (
    "checkerboard:COLSxROWS:SQUARE_MM (inner corners, e.g. checkerboard:9x6:30) or "
    "charuco:SQUARESXxSQUARESY:SQUARE_MM:MARKER_MM:DICT (e.g. charuco:7x5:30:22:DICT_5X5_100)"
)
_GRID = re.compile(r"^(\d+)x(\d+)$", re.IGNORECASE)


@dataclass(frozen=True, slots=True)
class BoardSpec:
    """A parsed board SPEC. Sizes in millimetres as printed."""

    kind: Literal["checkerboard", "charuco"]
    cols: int  # checkerboard: inner corners per row; charuco: squares along x
    rows: int  # checkerboard: inner corners per column; charuco: squares along y
    square_mm: float
    marker_mm: float = 0.0  # charuco only
    dictionary: str = ""  # charuco only, e.g. "DICT_5X5_100"

    @property
    def squares_xy(self) -> tuple[int, int]:
        """Number of squares along x and y."""
        if self.kind == "checkerboard":
            return self.cols + 1, self.rows + 1
        return self.cols, self.rows

    @property
    def inner_corners_xy(self) -> tuple[int, int]:
        sx, sy = self.squares_xy
        return sx - 1, sy - 1

    @property
    def n_corners(self) -> int:
        cx, cy = self.inner_corners_xy
        return cx * cy

    @property
    def size_mm(self) -> tuple[float, float]:
        """Printed width and height of the squares area (without the white margin), mm."""
        sx, sy = self.squares_xy
        return sx * self.square_mm, sy * self.square_mm

    def __str__(self) -> str:
        if self.kind == "checkerboard":
            return f"checkerboard:{self.cols}x{self.rows}:{self.square_mm:g}"
        return (
            f"charuco:{self.cols}x{self.rows}:{self.square_mm:g}:{self.marker_mm:g}:"
            f"{self.dictionary}"
        )


def parse_board_spec(spec: str) -> BoardSpec:
    """Parse a SPEC string; raise CalibrationError naming the bad part and the expected form."""
    parts = spec.strip().split(":")
    kind = parts[0].lower()
    if kind == "checkerboard":
        if len(parts) != 3:
            raise CalibrationError(f"unknown board spec {spec!r}: expected {SPEC_HELP}")
        cols, rows = _grid(parts[1], spec)
        if cols < 3 or rows < 3:
            raise CalibrationError(
                f"board spec {spec!r}: a checkerboard needs >= 3x3 inner corners, got {cols}x{rows}"
            )
        return BoardSpec("checkerboard", cols, rows, _mm(parts[2], "SQUARE_MM", spec))
    if kind == "charuco":
        if len(parts) != 5:
            raise CalibrationError(f"unknown board spec {spec!r}: expected {SPEC_HELP}")
        sx, sy = _grid(parts[1], spec)
        if sx < 3 or sy < 3:
            raise CalibrationError(
                f"board spec {spec!r}: a ChArUco board needs >= 3x3 squares, got {sx}x{sy}"
            )
        square = _mm(parts[2], "SQUARE_MM", spec)
        marker = _mm(parts[3], "MARKER_MM", spec)
        if marker >= square:
            raise CalibrationError(
                f"board spec {spec!r}: MARKER_MM must be smaller than SQUARE_MM, got "
                f"{marker:g} >= {square:g}"
            )
        name = parts[4].upper()
        dict_id = getattr(cv2.aruco, name, None) if name.startswith("DICT_") else None
        if not isinstance(dict_id, int):
            raise CalibrationError(
                f"board spec {spec!r}: unknown ArUco dictionary {parts[4]!r}, expected a name "
                "like DICT_4X4_50, DICT_5X5_100, DICT_6X6_250"
            )
        n_markers = (sx * sy) // 2
        size = cv2.aruco.getPredefinedDictionary(dict_id).bytesList.shape[0]
        if n_markers > size:
            raise CalibrationError(
                f"board spec {spec!r}: {sx}x{sy} squares need {n_markers} markers but {name} "
                f"has only {size}"
            )
        return BoardSpec("charuco", sx, sy, square, marker, name)
    raise CalibrationError(f"unknown board spec {spec!r}: expected {SPEC_HELP}")


def _grid(text: str, spec: str) -> tuple[int, int]:
    m = _GRID.match(text.strip())
    if m is None:
        raise CalibrationError(f"board spec {spec!r}: grid {text!r} must look like 9x6")
    return int(m.group(1)), int(m.group(2))


def _mm(text: str, name: str, spec: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise CalibrationError(
            f"board spec {spec!r}: {name} must be a number of millimetres, got {text!r}"
        ) from None
    if not 0.0 < value < 10000.0:
        raise CalibrationError(f"board spec {spec!r}: {name} must be in (0, 10000) mm, got {text}")
    return value


def charuco_board(spec: BoardSpec) -> cv2.aruco.CharucoBoard:
    """The OpenCV 5 CharucoBoard object for a charuco spec (lengths in metres)."""
    if spec.kind != "charuco":
        raise CalibrationError(f"not a ChArUco board spec: {spec}")
    dictionary = cv2.aruco.getPredefinedDictionary(int(getattr(cv2.aruco, spec.dictionary)))
    return cv2.aruco.CharucoBoard(
        (spec.cols, spec.rows), spec.square_mm / 1000.0, spec.marker_mm / 1000.0, dictionary
    )


def board_corners_m(spec: BoardSpec) -> FloatArray:
    """(N, 3) inner-corner positions in the board frame, metres, in detector id order.

    Checkerboard: row-major from the first inner corner, as cv2.findChessboardCorners orders
    them. ChArUco: CharucoBoard.getChessboardCorners (corner id = row index).
    """
    if spec.kind == "charuco":
        return np.asarray(charuco_board(spec).getChessboardCorners(), dtype=np.float64).reshape(
            -1, 3
        )
    nx, ny = spec.inner_corners_xy
    gx, gy = np.meshgrid(np.arange(nx), np.arange(ny))
    pts = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(nx * ny)])
    return np.asarray(pts * spec.square_mm / 1000.0, dtype=np.float64)


def render_board(spec: BoardSpec, px_per_mm: float, margin_mm: float) -> UInt8Array:
    """Grey image of the board with a white margin; 1 px = 1 / px_per_mm millimetres.

    The squares area starts at (margin_mm, margin_mm). Returns (H, W) uint8.
    """
    w_mm, h_mm = spec.size_mm
    square_px = spec.square_mm * px_per_mm
    margin_px = round(margin_mm * px_per_mm)
    sx, sy = spec.squares_xy
    w_px, h_px = round(w_mm * px_per_mm), round(h_mm * px_per_mm)
    if spec.kind == "charuco":
        inner = charuco_board(spec).generateImage((w_px, h_px), marginSize=0, borderBits=1)
        inner = np.asarray(inner, dtype=np.uint8)
    else:
        # Pixel centres' square index; the top-left square is black, as OpenCV draws it.
        ix = np.floor((np.arange(w_px) + 0.5) / square_px).astype(int).clip(0, sx - 1)
        iy = np.floor((np.arange(h_px) + 0.5) / square_px).astype(int).clip(0, sy - 1)
        inner = np.where((iy[:, None] + ix[None, :]) % 2 == 0, 0, 255).astype(np.uint8)
    out = np.full((h_px + 2 * margin_px, w_px + 2 * margin_px), 255, dtype=np.uint8)
    out[margin_px : margin_px + h_px, margin_px : margin_px + w_px] = inner
    return out
