"""Image folders, live sources, coverage grid and picture, and the check's own errors."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from calibration.board import parse_board_spec
from calibration.camera_file import CameraIntrinsics
from calibration.check import check_views
from calibration.coverage import _nice_scale, coverage_warnings, covered_cells, draw_coverage
from calibration.detect import BoardDetector
from calibration.errors import CalibrationError
from calibration.images import capture_views, list_images, parse_source, read_gray_images


def test_list_and_read_images(tmp_path: Path) -> None:
    cv2.imwrite(str(tmp_path / "b.png"), np.full((20, 30, 3), 200, np.uint8))
    cv2.imwrite(str(tmp_path / "a.JPG"), np.full((20, 30), 100, np.uint8))
    (tmp_path / "readme.txt").write_text("x")
    assert [p.name for p in list_images(tmp_path)] == ["a.JPG", "b.png"]
    images = list(read_gray_images(tmp_path))
    assert [n for n, _ in images] == ["a.JPG", "b.png"]
    assert all(g.shape == (20, 30) and g.dtype == np.uint8 for _, g in images)


def test_folder_errors(tmp_path: Path) -> None:
    with pytest.raises(CalibrationError, match="image folder not found"):
        list_images(tmp_path / "missing")
    with pytest.raises(CalibrationError, match="no images in"):
        list_images(tmp_path)
    (tmp_path / "broken.png").write_bytes(b"not a png")
    with pytest.raises(CalibrationError, match="cannot read image"):
        list(read_gray_images(tmp_path))


def test_parse_source_and_bad_source(tmp_path: Path) -> None:
    assert parse_source("0") == 0
    assert parse_source("rtsp://127.0.0.1/cam") == "rtsp://127.0.0.1/cam"
    det = BoardDetector(parse_board_spec("checkerboard:9x6:30"))
    with pytest.raises(CalibrationError, match="cannot open camera source"):
        capture_views(str(tmp_path / "no-such-video.avi"), det, 10, 10)


def test_covered_cells_and_warnings() -> None:
    pts = np.array([[5.0, 5.0], [635.0, 5.0], [320.0, 240.0]])
    grid = covered_cells([pts], (640, 480))
    assert grid.shape == (4, 6)
    assert grid[0, 0] and grid[0, -1] and grid[2, 3] and int(grid.sum()) == 3
    text = " ".join(coverage_warnings(grid))
    assert "poor coverage: corners seen in 12%" in text
    assert "bottom-left, bottom-right" in text
    assert coverage_warnings(np.ones((4, 6), dtype=bool)) == []


def test_nice_scale() -> None:
    assert _nice_scale(0.1, 30.0) == 200.0
    assert _nice_scale(0.02, 30.0) == 1000.0
    assert _nice_scale(0.0, 30.0) == 1.0


def test_coverage_picture_draws_corners_and_vectors() -> None:
    rng = np.random.default_rng(1)
    pts = rng.uniform([0, 0], [300, 480], (80, 2))  # left half only
    res = np.tile([[0.05, 0.0]], (80, 1))
    img = draw_coverage((640, 480), [pts], [res], "title")
    assert img.shape == (720 + 72, 960, 3)  # >= 960 px wide, 3-line banner below
    empty = img[400, 900]  # right-hand cell, no corners: red tint (BGR)
    seen = img[400, 60 + 4]
    assert empty[2] > empty[1]
    assert seen[1] > seen[2]  # left cells hold corners: green tint
    assert (img[300:700, 0:440] > 200).all(axis=2).sum() > 200  # white residual lines


def test_check_errors() -> None:
    cam = CameraIntrinsics.from_fov(640, 480, 40.0)
    with pytest.raises(
        CalibrationError, match="images are 320x240 but the camera file is for 640x480"
    ):
        check_views(cam, [], (320, 240))
    with pytest.raises(CalibrationError, match="no board found"):
        check_views(cam, [], (640, 480))
