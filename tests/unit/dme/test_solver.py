"""Eqs. (8)-(11): iterated weighted least squares, altitude aiding, degeneracy, coasting."""

import numpy as np
import numpy.typing as npt
import pytest

from service.dme.errors import (
    DegenerateGeometryError,
    InsufficientStationsError,
    NoConvergenceError,
)
from service.dme.geodesy import ecef_to_enu, ecef_to_geodetic, enu_to_ecef, geodetic_to_ecef
from service.dme.solver import RangeObservation, coast, solve_fix
from service.errors import InputError
from tests.unit.dme.scene import ORIGIN, enu_stations

FloatArray = npt.NDArray[np.float64]


def _obs(stations: FloatArray, truth: FloatArray, t_s: float = 0.0) -> list[RangeObservation]:
    return [RangeObservation(t_s, s, float(np.linalg.norm(s - truth)), 30.0) for s in stations]


def _offset(p: FloatArray, e: float, n: float, u: float) -> FloatArray:
    lat, lon, h = ecef_to_geodetic(p)
    return enu_to_ecef(np.array([e, n, u]), float(lat), float(lon), float(h))


def test_noise_free_3d_fix_to_millimetres(ring_stations: FloatArray, aircraft: FloatArray) -> None:
    init = _offset(aircraft, 3000.0, -2500.0, 1500.0)
    fix = solve_fix(_obs(ring_stations, aircraft), 0.0, init, None)
    assert float(np.linalg.norm(fix.pos_ecef_m - aircraft)) < 1e-3
    assert fix.iterations <= 6
    assert not fix.altitude_aided
    assert np.max(np.abs(fix.residuals_m)) < 1e-3


def test_noise_free_altitude_aided_fix_to_millimetres(
    ring_stations: FloatArray, aircraft: FloatArray
) -> None:
    init = _offset(aircraft, -5000.0, 4000.0, 0.0)
    _, _, h = ecef_to_geodetic(aircraft)
    fix = solve_fix(_obs(ring_stations, aircraft), 0.0, init, None, altitude_m=float(h))
    assert float(np.linalg.norm(fix.pos_ecef_m - aircraft)) < 1e-3
    assert fix.iterations <= 6
    assert fix.cov_enu_m2.shape == (2, 2)
    # R = 30^2 I: covariance = sigma^2 (H^T H)^-1, so its trace is (sigma HDOP)^2.
    assert np.trace(fix.cov_enu_m2) == pytest.approx((30.0 * fix.dop.hdop) ** 2, rel=1e-6)


def test_projection_exact_for_constant_velocity(ring_stations: FloatArray) -> None:
    """Unsynchronised noise-free ranges: method 2 recovers the epoch position exactly,
    method 1 lands hundreds of metres behind the aircraft."""
    lat, lon, _ = ORIGIN
    v_enu = np.array([150.0, 185.0, 0.0])  # 238 m/s towards the north-east
    x_epoch = enu_to_ecef(np.array([0.0, 0.0, 10_000.0]), lat, lon, 0.0)
    v = enu_to_ecef(v_enu, lat, lon, 0.0) - enu_to_ecef(np.zeros(3), lat, lon, 0.0)
    t_meas = np.array([0.4, 1.9, 2.8, 3.3, 5.0])
    obs = [
        RangeObservation(float(t), s, float(np.linalg.norm(s - (x_epoch - v * (5.0 - t)))), 30.0)
        for s, t in zip(ring_stations, t_meas, strict=True)
    ]
    _, _, h = ecef_to_geodetic(x_epoch)
    init = _offset(x_epoch, 800.0, 600.0, 0.0)
    m2 = solve_fix(obs, 5.0, init, v, altitude_m=float(h))
    assert float(np.linalg.norm(m2.pos_ecef_m - x_epoch)) < 1e-3
    m1 = solve_fix(obs, 5.0, init, None, altitude_m=float(h))
    err1 = m1.pos_ecef_m - x_epoch
    assert float(np.linalg.norm(err1)) > 200.0
    assert float(err1 @ v) < 0.0  # behind: opposite to the flight direction


def test_collinear_stations_raise_for_horizontal_fix(aircraft: FloatArray) -> None:
    line = enu_stations([(-100, -100), (0, 0), (100, 100), (50, 50)])
    with pytest.raises(DegenerateGeometryError, match="one line"):
        solve_fix(_obs(line, aircraft), 0.0, aircraft, None, altitude_m=9000.0)


def test_collinear_stations_raise_for_3d_fix(aircraft: FloatArray) -> None:
    line = enu_stations([(-100, -100), (0, 0), (100, 100), (50, 50)])
    with pytest.raises(DegenerateGeometryError, match="singular"):
        solve_fix(_obs(line, aircraft), 0.0, _offset(aircraft, 10.0, 0.0, 0.0), None)


@pytest.mark.parametrize(
    ("n", "altitude"), [(1, 9000.0), (2, None), (0, 9000.0)], ids=["1-aided", "2-3d", "none"]
)
def test_fewer_stations_than_unknowns(
    ring_stations: FloatArray, aircraft: FloatArray, n: int, altitude: float | None
) -> None:
    with pytest.raises(InsufficientStationsError, match="need at least"):
        solve_fix(_obs(ring_stations[:n], aircraft), 0.0, aircraft, None, altitude_m=altitude)


def test_insufficient_is_an_input_error() -> None:
    assert issubclass(InsufficientStationsError, InputError)
    assert issubclass(DegenerateGeometryError, InputError)


@pytest.mark.parametrize(
    ("rng", "sigma", "msg"),
    [(-1.0, 30.0, "range must be a positive"), (np.nan, 30.0, "range"), (1e5, 0.0, "sigma")],
    ids=["negative", "nan", "zero-sigma"],
)
def test_bad_observation_values(
    ring_stations: FloatArray, aircraft: FloatArray, rng: float, sigma: float, msg: str
) -> None:
    obs = _obs(ring_stations, aircraft)
    obs[0] = RangeObservation(0.0, ring_stations[0], rng, sigma)
    with pytest.raises(InputError, match=msg):
        solve_fix(obs, 0.0, aircraft, None, altitude_m=9000.0)


def test_no_convergence_is_reported(ring_stations: FloatArray, aircraft: FloatArray) -> None:
    with pytest.raises(NoConvergenceError, match="did not converge"):
        solve_fix(
            _obs(ring_stations, aircraft),
            0.0,
            _offset(aircraft, 20e3, 20e3, 0.0),
            None,
            altitude_m=9000.0,
            max_iterations=1,
        )


def test_noisy_fix_error_follows_relation_12(ring_stations: FloatArray) -> None:
    """Monte Carlo: RMS horizontal error = range sigma x HDOP (relation 12)."""
    rng = np.random.default_rng(3)
    truth = geodetic_to_ecef(36.3, 127.2, 9000.0)
    errs = []
    hdop = 0.0
    for _ in range(300):
        obs = [
            RangeObservation(0.0, s, float(np.linalg.norm(s - truth)) + rng.normal(0, 30.0), 30.0)
            for s in ring_stations
        ]
        fix = solve_fix(obs, 0.0, truth, None, altitude_m=9000.0)
        hdop = fix.dop.hdop
        lat, lon, h = ecef_to_geodetic(truth)
        errs.append(ecef_to_enu(fix.pos_ecef_m, float(lat), float(lon), float(h))[:2])
    rms = float(np.sqrt(np.mean(np.sum(np.square(errs), axis=1))))
    assert rms == pytest.approx(30.0 * hdop, rel=0.12)


def test_coast_is_eq_11() -> None:
    out = coast(np.array([1.0, 2.0, 3.0]), np.array([10.0, 0.0, -1.0]), 5.0, 7.5)
    np.testing.assert_allclose(out, [26.0, 2.0, 0.5])


def test_3d_fix_vertical_error_follows_vdop(ring_stations: FloatArray) -> None:
    """Without altitude aiding the vertical error is range sigma x VDOP: large for
    distant ground stations, which is why the paper takes height from a sensor."""
    rng = np.random.default_rng(5)
    truth = geodetic_to_ecef(36.3, 127.2, 9000.0)
    lat, lon, h = ecef_to_geodetic(truth)
    errs = []
    vdop = 0.0
    for _ in range(300):
        obs = [
            RangeObservation(0.0, s, float(np.linalg.norm(s - truth)) + rng.normal(0, 30.0), 30.0)
            for s in ring_stations
        ]
        fix = solve_fix(obs, 0.0, truth, None)
        vdop = fix.dop.vdop
        errs.append(ecef_to_enu(fix.pos_ecef_m, float(lat), float(lon), float(h)))
    vert_rms = float(np.sqrt(np.mean(np.square(errs)[:, 2])))
    assert vdop > 2.0
    assert vert_rms == pytest.approx(30.0 * vdop, rel=0.15)
