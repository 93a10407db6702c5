"""The rasterizer's coverage is exact in expectation (sample-centre rule), with z-buffering."""

from __future__ import annotations

import numpy as np
import pytest

from service.sim.raster import box_downsample, rasterize


def _quad(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[[x0, y0], [x1, y0], [x1, y1]], [[x0, y0], [x1, y1], [x0, y1]]])


@pytest.mark.parametrize(("x0", "x1"), [(10.3, 50.7), (10.0, 10.5), (3.49, 3.51), (0.1, 63.9)])
def test_rectangle_coverage_matches_area(x0: float, x1: float) -> None:
    s = 8  # supersampling factor
    tris = _quad(x0, 5.2, x1, 9.9) * s  # in sample units (sample j sits at x = j)
    _, cov = rasterize(tris, np.ones((2, 3)), np.ones((2, 3)), np.ones(2), (16 * s, 64 * s))
    got = cov.sum() / s**2
    want = (x1 - x0) * (9.9 - 5.2)
    # each sample stands for 1/s^2 of a pixel: error at most one sample row/column per edge
    assert got == pytest.approx(want, abs=2 * (x1 - x0 + 9.9 - 5.2) / s + 1e-9)


def test_shared_edges_are_not_double_counted_and_unbiased() -> None:
    rng = np.random.default_rng(3)
    errs = []
    for _ in range(50):
        x0, y0 = rng.uniform(2, 10, 2)
        w, h = rng.uniform(3, 20, 2)
        _, cov = rasterize(
            _quad(x0, y0, x0 + w, y0 + h), np.ones((2, 3)), np.ones((2, 3)), np.ones(2), (40, 40)
        )
        errs.append(cov.sum() - w * h)
    assert abs(np.mean(errs)) < 0.6  # fillPoly would be ~ +perimeter (about +25 here)
    assert cov.max() == 1.0


def test_nearer_triangle_wins_whatever_the_order() -> None:
    tri = np.array([[[0, 0], [20, 0], [0, 20]]], dtype=float)
    tris = np.concatenate([tri, tri])
    colours = np.array([[10.0, 10, 10], [200.0, 200, 200]])
    for invz in (np.array([[1.0] * 3, [2.0] * 3]), np.array([[2.0] * 3, [1.0] * 3])):
        col, _ = rasterize(tris, invz, colours, np.ones(2), (21, 21))
        want = 200.0 if invz[1, 0] > invz[0, 0] else 10.0
        assert col[2, 2, 0] == want


def test_translucent_blends_over_opaque() -> None:
    tri = np.array([[[0, 0], [20, 0], [0, 20]]], dtype=float)
    tris = np.concatenate([tri, tri])
    col, cov = rasterize(
        tris,
        np.array([[1.0] * 3, [2.0] * 3]),
        np.array([[100.0] * 3, [0.0] * 3]),
        np.array([1.0, 0.3]),
        (21, 21),
    )
    assert col[2, 2, 0] == pytest.approx(70.0)
    assert cov[2, 2] == pytest.approx(1.0)
    col2, cov2 = rasterize(tri, np.ones((1, 3)), np.array([[50.0] * 3]), np.array([0.4]), (21, 21))
    assert cov2[2, 2] == pytest.approx(0.4) and col2[2, 2, 0] == pytest.approx(20.0)


def test_box_downsample_averages_blocks() -> None:
    img = np.arange(16, dtype=np.float32).reshape(4, 4)
    assert box_downsample(img, 2) == pytest.approx(np.array([[2.5, 4.5], [10.5, 12.5]]))
