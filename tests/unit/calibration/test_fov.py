"""FOV <-> focal length (paper B §2.2) and the long-lens advice."""

from __future__ import annotations

import math

import pytest

from calibration.board import parse_board_spec
from calibration.errors import CalibrationError
from calibration.fov import (
    board_distance_for_fill_m,
    focal_from_fov,
    focal_px_from_mm,
    fov_from_focal,
)
from calibration.intrinsics import long_lens_advice


@pytest.mark.parametrize("hfov", [5.0, 20.0, 63.5, 120.0])
def test_round_trip(hfov: float) -> None:
    fov = focal_from_fov(1280, 720, hfov_deg=hfov)
    assert fov.fx_px == pytest.approx(1280 / (2 * math.tan(math.radians(hfov) / 2)))
    back = fov_from_focal(1280, 720, fov.fx_px)
    assert back.hfov_deg == pytest.approx(hfov, abs=1e-12)
    assert focal_from_fov(1280, 720, vfov_deg=back.vfov_deg).fx_px == pytest.approx(fov.fx_px)
    assert focal_from_fov(1280, 720, dfov_deg=back.dfov_deg).fx_px == pytest.approx(fov.fx_px)
    assert back.vfov_deg < back.hfov_deg < back.dfov_deg


def test_paper_b_camera() -> None:
    fov = focal_from_fov(1280, 720, hfov_deg=20.0)
    f = 640.0 / math.tan(math.radians(10.0))  # ~3629.6 px
    assert fov.fx_px == pytest.approx(f, rel=1e-12)
    assert fov.vfov_deg == pytest.approx(math.degrees(2 * math.atan(360.0 / f)), abs=1e-12)
    assert 11.3 < fov.vfov_deg < 11.4


def test_focal_from_mm() -> None:
    assert focal_px_from_mm(25.0, 3.45) == pytest.approx(7246.377, abs=1e-3)
    with pytest.raises(CalibrationError, match="--pixel-um"):
        focal_px_from_mm(25.0, 0.0)


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({}, "exactly one"),
        ({"hfov_deg": 20.0, "vfov_deg": 10.0}, "exactly one"),
        ({"hfov_deg": 180.0}, "(0, 180)"),
        ({"hfov_deg": -5.0}, "(0, 180)"),
    ],
)
def test_bad_fov(kwargs: dict[str, float], needle: str) -> None:
    with pytest.raises(CalibrationError) as info:
        focal_from_fov(1280, 720, **kwargs)
    assert needle in str(info.value)


def test_bad_focal_and_size() -> None:
    with pytest.raises(CalibrationError, match="positive number of pixels"):
        fov_from_focal(1280, 720, 0.0)
    with pytest.raises(CalibrationError, match="image size"):
        fov_from_focal(0, 720, 1000.0)


def test_long_lens_advice_gives_distance_and_size() -> None:
    spec = parse_board_spec("checkerboard:9x6:30")  # 0.30 m wide
    d = board_distance_for_fill_m(0.30, 20.0, 0.5)
    assert d == pytest.approx(0.30 / (2 * math.tan(math.radians(10.0)) * 0.5))
    text = long_lens_advice(spec, 20.0)
    assert f"{d:.2f} m" in text
    assert "1.76 m wide" in text  # half of the 3.53 m the view spans at 10 m
    assert "--fix-hfov" in text
