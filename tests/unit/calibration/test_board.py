"""Board SPEC parsing, board geometry and rendering, printable page sizes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from calibration.board import board_corners_m, parse_board_spec, render_board
from calibration.detect import BoardDetector
from calibration.errors import CalibrationError
from calibration.printable import page_size_mm, write_printable_board


@pytest.mark.parametrize(
    ("text", "kind", "squares", "corners", "size_mm"),
    [
        ("checkerboard:9x6:30", "checkerboard", (10, 7), 54, (300.0, 210.0)),
        ("CHECKERBOARD:7X4:25.5", "checkerboard", (8, 5), 28, (204.0, 127.5)),
        ("checkerboard:7x7:20", "checkerboard", (8, 8), 49, (160.0, 160.0)),
        ("charuco:7x5:30:22:DICT_5X5_100", "charuco", (7, 5), 24, (210.0, 150.0)),
        ("charuco:11x8:15:11:dict_4x4_50", "charuco", (11, 8), 70, (165.0, 120.0)),
    ],
    ids=["checker", "checker-upper", "checker-square", "charuco", "charuco-lower-dict"],
)
def test_parse_spec(
    text: str, kind: str, squares: tuple[int, int], corners: int, size_mm: tuple[float, float]
) -> None:
    spec = parse_board_spec(text)
    assert spec.kind == kind
    assert spec.squares_xy == squares
    assert spec.n_corners == corners == len(board_corners_m(spec))
    assert spec.size_mm == pytest.approx(size_mm)
    assert parse_board_spec(str(spec)) == spec


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("", "unknown board spec"),
        ("chess:9x6:30", "unknown board spec"),
        ("checkerboard:9x6", "unknown board spec"),
        ("checkerboard:9x6:30:1", "unknown board spec"),
        ("checkerboard:9by6:30", "must look like 9x6"),
        ("checkerboard:2x5:30", ">= 3x3 inner corners"),
        ("checkerboard:9x6:-3", "must be in (0, 10000) mm"),
        ("checkerboard:9x6:wide", "must be a number of millimetres"),
        ("charuco:7x5:30:22", "unknown board spec"),
        ("charuco:7x5:30:30:DICT_5X5_100", "MARKER_MM must be smaller"),
        ("charuco:7x5:30:22:DICT_7X7_9", "unknown ArUco dictionary"),
        ("charuco:7x5:30:22:cv2", "unknown ArUco dictionary"),
        ("charuco:20x20:30:22:DICT_4X4_50", "need 200 markers but DICT_4X4_50 has only 50"),
    ],
)
def test_bad_spec_names_the_problem(text: str, needle: str) -> None:
    with pytest.raises(CalibrationError, match=None) as info:
        parse_board_spec(text)
    assert needle in str(info.value)


def test_checkerboard_geometry_and_render() -> None:
    spec = parse_board_spec("checkerboard:9x6:30")
    pts = board_corners_m(spec)
    assert pts[0].tolist() == [0.0, 0.0, 0.0]
    assert pts[1] == pytest.approx([0.03, 0.0, 0.0])
    assert pts[9] == pytest.approx([0.0, 0.03, 0.0])
    img = render_board(spec, px_per_mm=2.0, margin_mm=10.0)
    assert img.shape == (210 * 2 + 40, 300 * 2 + 40)
    assert img[0, 0] == 255 and img[25, 25] == 0  # margin white, first square black
    view = BoardDetector(spec).detect(img)
    assert view is not None and len(view.ids) == 54
    # Detected corners sit on the square grid: 60 px apart (2 px/mm x 30 mm).
    d = np.linalg.norm(np.diff(view.corners_uv[:9], axis=0), axis=1)
    assert d == pytest.approx(60.0, abs=0.2)


def test_charuco_render_is_detected_whole() -> None:
    spec = parse_board_spec("charuco:7x5:30:22:DICT_5X5_100")
    img = render_board(spec, px_per_mm=3.0, margin_mm=10.0)
    view = BoardDetector(spec).detect(img)
    assert view is not None
    assert sorted(view.ids.tolist()) == list(range(24))
    # Corner id 0 is at one square from the board's top-left outer corner.
    i0 = int(np.flatnonzero(view.ids == 0)[0])
    assert view.corners_uv[i0] == pytest.approx([(10 + 30) * 3 - 0.5] * 2, abs=0.6)


def test_charuco_partial_view_still_detected() -> None:
    spec = parse_board_spec("charuco:7x5:30:22:DICT_5X5_100")
    img = render_board(spec, px_per_mm=3.0, margin_mm=10.0)
    half = img[:, : img.shape[1] // 2].copy()
    view = BoardDetector(spec).detect(half)
    assert view is not None and 6 <= len(view.ids) < 24


def test_page_sizes(tmp_path: Path) -> None:
    spec = parse_board_spec("checkerboard:9x6:30")
    assert page_size_mm(spec, "A3", 10.0) == (420.0, 297.0)  # turned to landscape
    w, _ = page_size_mm(spec, "fit", 10.0)
    assert w == pytest.approx(320.0)
    with pytest.raises(CalibrationError, match="A4 is 210 x 297 mm"):
        page_size_mm(spec, "A4", 10.0)
    with pytest.raises(CalibrationError, match="unknown paper"):
        page_size_mm(spec, "B5", 10.0)
    with pytest.raises(CalibrationError, match=r"\.png or \.pdf"):
        write_printable_board(spec, tmp_path / "board.jpg")
    with pytest.raises(CalibrationError, match="--dpi"):
        write_printable_board(spec, tmp_path / "board.png", dpi=20)
