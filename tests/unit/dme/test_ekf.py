"""The recursive estimator: prediction, Joseph update, time order, convergence."""

from functools import partial

import numpy as np
import pytest

from service.dme import ekf
from service.errors import InputError


def test_predict_moves_with_velocity_and_grows_covariance() -> None:
    s = ekf.initial_state(0.0, np.zeros(3), np.array([10.0, 0, 0]), 1.0, 1.0)
    p = ekf.predict(s, 2.0, q_m2_s3=0.5)
    np.testing.assert_allclose(p.pos_m, [20.0, 0, 0])
    # var = 1 + dt^2 * 1 + q dt^3 / 3
    assert p.p_cov[0, 0] == pytest.approx(1 + 4 + 0.5 * 8 / 3)
    assert p.p_cov[0, 3] == pytest.approx(2 + 0.5 * 4 / 2)


def test_out_of_order_measurement_is_refused() -> None:
    s = ekf.initial_state(5.0, np.zeros(3), np.zeros(3), 1.0, 1.0)
    with pytest.raises(InputError, match="time order"):
        ekf.predict(s, 4.0, 1.0)


def test_range_update_shrinks_variance_along_the_line_of_sight_only() -> None:
    s = ekf.initial_state(0.0, np.zeros(3), np.zeros(3), 100.0, 1.0)
    u = ekf.update_range(s, np.array([1000.0, 0, 0]), 1000.0, 5.0)
    assert u.p_cov[0, 0] < 30.0
    assert u.p_cov[1, 1] == pytest.approx(100.0**2)
    np.testing.assert_allclose(u.p_cov, u.p_cov.T)


def test_moving_target_from_unsynchronised_ranges() -> None:
    rng = np.random.default_rng(7)
    stations = np.array([[5e3, 0, 0], [0, 5e3, 0], [-5e3, -1e3, 0], [1e3, -5e3, 0], [0, 0, 3e3]])
    v = np.array([50.0, 20.0, 0.0])
    truth0 = np.array([100.0, -200.0, 500.0])
    ups = []
    for t in np.sort(rng.uniform(0.0, 30.0, 300)):
        i = int(rng.integers(len(stations)))
        rho = float(np.linalg.norm(truth0 + v * t - stations[i])) + rng.normal(0, 2.0)
        ups.append(
            ekf.TimedUpdate(
                float(t),
                partial(ekf.update_range, station_m=stations[i], range_m=rho, sigma_m=2.0),
            )
        )
    s0 = ekf.initial_state(0.0, truth0 + 100.0, np.zeros(3), 200.0, 100.0)
    t_out = np.array([20.0, 25.0, 30.0])
    pos, cov = ekf.run_filter(s0, ups, t_out, q_m2_s3=0.1)
    err = np.linalg.norm(pos - (truth0 + v * t_out[:, None]), axis=1)
    assert np.all(err < 5.0)
    assert cov.shape == (3, 3, 3)


def test_output_times_must_be_sorted() -> None:
    s = ekf.initial_state(0.0, np.zeros(3), np.zeros(3), 1.0, 1.0)
    with pytest.raises(InputError, match="non-decreasing"):
        ekf.run_filter(s, [], np.array([2.0, 1.0]), 1.0)
