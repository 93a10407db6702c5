"""Constant-velocity Kalman filter on timestamps (pure predict / Joseph update)."""

import numpy as np
import pytest

from service.tracking import kalman


def test_transition_uses_dt() -> None:
    x = np.array([0.0, 0.0, 100.0, 1.0, -2.0, -30.0])
    x1, _ = kalman.predict(x, np.eye(6), 0.5, 1.0)
    np.testing.assert_allclose(x1[:3], [0.5, -1.0, 85.0])
    np.testing.assert_allclose(x1[3:], x[3:])


def test_process_noise_matches_white_acceleration() -> None:
    q = kalman.process_noise(2.0, 3.0)
    assert q[0, 0] == pytest.approx(3.0 * 8.0 / 3.0)
    assert q[0, 3] == pytest.approx(3.0 * 2.0)
    assert q[3, 3] == pytest.approx(6.0)
    assert np.all(np.linalg.eigvalsh(q) >= -1e-12)


def test_converges_on_straight_flight_with_irregular_timestamps() -> None:
    rng = np.random.default_rng(7)
    v_true = np.array([1.5, 0.4, -30.0])
    t = np.cumsum(rng.uniform(0.02, 0.06, 300))
    x = np.array([0.0, 0.0, 2000.0, 0.0, 0.0, 0.0])
    p = np.diag([100.0, 100.0, 1e4, 1e4, 1e4, 1e4])
    r = np.diag([1.0, 1.0, 400.0])
    last = 0.0
    for ti in t:
        x, p = kalman.predict(x, p, ti - last, 0.5)
        last = ti
        z = np.array([0.0, 0.0, 2000.0]) + v_true * ti + rng.normal(0, np.sqrt(np.diag(r)))
        x, p = kalman.update(x, p, z, r)
    np.testing.assert_allclose(x[3:], v_true, atol=1.5)
    truth = np.array([0.0, 0.0, 2000.0]) + v_true * t[-1]
    assert abs(x[2] - truth[2]) < 3.0 * np.sqrt(p[2, 2]) + 1.0
    assert np.allclose(p, p.T)


def test_update_reduces_uncertainty_and_mahalanobis() -> None:
    x = np.zeros(6)
    p = np.eye(6) * 100.0
    r = np.eye(3)
    y, s = kalman.innovation(x, p, np.array([3.0, 0.0, 0.0]), r)
    assert kalman.mahalanobis2(y, s) == pytest.approx(9.0 / 101.0)
    x1, p1 = kalman.update(x, p, np.array([3.0, 0.0, 0.0]), r)
    assert x1[0] == pytest.approx(3.0 * 100.0 / 101.0)
    assert np.trace(p1[:3, :3]) < np.trace(p[:3, :3])
