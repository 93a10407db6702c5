"""Image measurement of the mark: extents in the paper's convention, quality, no mark found."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from calibration.camera_file import CameraIntrinsics
from service.errors import InputError
from service.mark.attitude import Attitude
from service.mark.measure import MarkMeasurement, fit_ellipse, measure_mark, to_gray
from service.mark.render import MarkScene, project_rim, render_mark

DEG = math.pi / 180.0
CAM = CameraIntrinsics.from_fov(640, 480, 40.0)


def _view(dep_deg: float, h_m: float, roll_deg: float = 0.0) -> tuple[MarkScene, Attitude]:
    scene = MarkScene(h_m / math.tan(dep_deg * DEG), 1.0 * DEG, h_m)
    return scene, Attitude(0.0, roll_deg * DEG, 0.0, (dep_deg - 1.0) * DEG)


def _measure(img: np.ndarray) -> MarkMeasurement:
    m = measure_mark(img)
    assert m is not None
    return m


@pytest.mark.parametrize(
    ("dep", "h", "roll"),
    [(10.0, 30.0, 0.0), (30.0, 100.0, 0.0), (45.0, 60.0, 8.0), (70.0, 200.0, -5.0)],
    ids=["10deg", "30deg", "45deg-roll8", "70deg-roll-5"],
)
def test_extents_match_projected_rim(dep: float, h: float, roll: float) -> None:
    scene, att = _view(dep, h, roll)
    rim = project_rim(CAM, scene, att)
    true_x = rim[:, 0].max() - rim[:, 0].min()
    true_y = rim[:, 1].max() - rim[:, 1].min()
    m = _measure(render_mark(CAM, scene, att, noise_sigma=2.0, seed=3))
    assert m.x_px == pytest.approx(true_x, abs=0.3)
    assert m.y_px == pytest.approx(true_y, abs=0.3)
    assert m.x_px >= m.y_px  # seen from above the ground the mark is wider than deep
    assert m.quality > 0.85
    truth = fit_ellipse(rim)
    assert truth is not None
    assert np.allclose(m.centre_uv, truth.centre_uv, atol=0.1)
    assert m.major_px == pytest.approx(truth.major_px, abs=0.3)
    assert m.minor_px == pytest.approx(truth.minor_px, abs=0.3)
    assert m.span_px == m.major_px >= m.minor_px


def test_roll_turns_the_ellipse() -> None:
    scene, att = _view(30.0, 100.0, 20.0)
    m = _measure(render_mark(CAM, scene, att))
    truth = fit_ellipse(project_rim(CAM, scene, att))
    assert truth is not None
    # camera rolls right with the wing -> the ground ellipse turns the other way in the image
    # (by about the roll; perspective adds a few degrees off the image centre)
    assert -25.0 < math.degrees(m.angle_rad) < -15.0
    assert m.angle_rad == pytest.approx(truth.angle_rad, abs=0.3 * DEG)


def test_no_mark_in_plain_or_noisy_ground() -> None:
    rng = np.random.default_rng(1)
    assert measure_mark(np.full((480, 640), 60, np.uint8)) is None
    noisy = np.clip(rng.normal(60, 8, (480, 640)), 0, 255).astype(np.uint8)
    assert measure_mark(noisy) is None


def test_no_mark_when_blob_is_square_or_cut_by_the_border() -> None:
    img = np.full((480, 640), 40, np.uint8)
    img[200:260, 300:360] = 210
    assert measure_mark(img) is None
    edge = np.full((480, 640), 40, np.uint8)
    cv2.ellipse(edge, (10, 240), (40, 20), 0.0, 0.0, 360.0, (210,), -1)
    assert measure_mark(edge) is None


def test_faint_mark_is_not_found() -> None:
    scene, att = _view(30.0, 100.0)
    img = render_mark(CAM, scene, att, background=60.0, foreground=70.0)
    assert measure_mark(img) is None
    bright = render_mark(CAM, scene, att, background=60.0, foreground=200.0)
    assert measure_mark(bright) is not None


def test_picks_the_mark_over_a_smaller_spot_and_accepts_colour() -> None:
    scene, att = _view(30.0, 100.0)
    img = render_mark(CAM, scene, att)
    img[20:23, 20:23] = 250
    colour = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    m = _measure(colour)
    assert m.span_px > 30


def test_to_gray_rejects_bad_shapes() -> None:
    with pytest.raises(InputError, match=r"image must be \(H, W\)"):
        to_gray(np.zeros((4, 4, 2), np.uint8))
    with pytest.raises(InputError, match="at least 8x8"):
        to_gray(np.zeros((4, 4), np.uint8))
    assert to_gray(np.full((8, 8), 65535, np.uint16)).max() == pytest.approx(255.0)


def test_fit_ellipse_round_trip() -> None:
    t = np.linspace(0, 2 * math.pi, 50, endpoint=False)
    a, b, ang = 30.0, 12.0, 0.4
    u = 300 + a * np.cos(t) * math.cos(ang) - b * np.sin(t) * math.sin(ang)
    v = 200 + a * np.cos(t) * math.sin(ang) + b * np.sin(t) * math.cos(ang)
    ell = fit_ellipse(np.column_stack([u, v]))
    assert ell is not None
    assert ell.major_px == pytest.approx(2 * a, abs=1e-3)
    assert ell.minor_px == pytest.approx(2 * b, abs=1e-3)
    assert ell.angle_rad == pytest.approx(ang, abs=1e-4)
    assert np.allclose(ell.centre_uv, [300, 200], atol=1e-4)
    assert ell.rms_distance_px(np.column_stack([u, v])) < 1e-3
    assert fit_ellipse(np.zeros((3, 2))) is None
