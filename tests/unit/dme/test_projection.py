"""Eqs. (5)-(7): projecting time-misaligned ranges to the fix epoch."""

import numpy as np
import numpy.typing as npt

from service.dme.projection import predicted_ranges, virtual_stations_m

FloatArray = npt.NDArray[np.float64]


def _scene() -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, float]:
    stations = np.array([[100e3, 0.0, 0.0], [0.0, 120e3, 0.0], [-90e3, -80e3, 0.0]])
    v = np.array([180.0, 150.0, 3.0])
    x_epoch = np.array([2000.0, -1000.0, 9000.0])
    t_meas = np.array([10.2, 11.7, 14.9])
    return stations, v, x_epoch, t_meas, 14.9


def test_projection_is_exact_for_constant_velocity() -> None:
    stations, v, x_epoch, t_meas, t_epoch = _scene()
    x_at_meas = x_epoch - v * (t_epoch - t_meas)[:, None]  # where the aircraft really was
    measured = np.linalg.norm(stations - x_at_meas, axis=1)
    rho_hat, los = predicted_ranges(stations, t_meas, t_epoch, x_epoch, v)
    np.testing.assert_allclose(rho_hat, measured, atol=1e-8)
    np.testing.assert_allclose(np.linalg.norm(los, axis=1), 1.0, atol=1e-12)


def test_without_velocity_ranges_refer_to_the_epoch() -> None:
    stations, _, x_epoch, t_meas, t_epoch = _scene()
    rho_hat, _ = predicted_ranges(stations, t_meas, t_epoch, x_epoch, None)
    np.testing.assert_allclose(rho_hat, np.linalg.norm(stations - x_epoch, axis=1))
    np.testing.assert_array_equal(virtual_stations_m(stations, t_meas, t_epoch, None), stations)


def test_printed_eq7_form_underreads_by_the_second_order_term() -> None:
    stations, v, x_epoch, t_meas, t_epoch = _scene()
    exact, _ = predicted_ranges(stations, t_meas, t_epoch, x_epoch, v, "exact")
    paper, e = predicted_ranges(stations, t_meas, t_epoch, x_epoch, v, "paper")
    shift = v * (t_epoch - t_meas)[:, None]
    perp = shift - np.einsum("ij,ij->i", shift, e)[:, None] * e
    expected_gap = np.sum(perp**2, axis=1) / (2.0 * exact)
    assert np.all(paper <= exact + 1e-9)
    np.testing.assert_allclose(exact - paper, expected_gap, rtol=0.05, atol=1e-6)
    assert float(np.max(exact - paper)) > 1.0  # metres: not negligible at 100 km
