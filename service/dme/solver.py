"""Eqs. (8)-(11) of paper C: iterated weighted least squares fix and coasting.

(8)  z_i = rho~_i - rho^_i = e_i^T dX + eps_i        (indirect measurement per range)
(9)  Z = H dX + E,  H rows e_i^T                      (e_i: unit LOS aircraft -> station)
(10) dX = (H^T R^-1 H)^-1 H^T R^-1 Z,  X+ = X- - dX   (repeat until dX is negligible)
(11) X^_t = X^_j + V_j (t - t_j)                       (coasting to the output instants)

The sign convention is the paper's: with e pointing from the aircraft to the station,
z = -e^T (X_true - X^), so subtracting dX moves the estimate onto the truth.

The state is solved in the local East-North-Up frame at the current estimate, moved with
pymap3d. With `altitude_m` given (a separate altitude sensor, as in the paper's simulation)
only East and North are unknowns and the height is held at the sensor's value; otherwise the
full 3-D position is solved.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from service.dme.dop import MIN_RCOND, Dop, dop_from_los
from service.dme.errors import (
    DegenerateGeometryError,
    InsufficientStationsError,
    NoConvergenceError,
)
from service.dme.geodesy import (
    ecef_to_enu,
    ecef_to_geodetic,
    enu_to_ecef,
    geodetic_to_ecef,
    rotation_enu_from_ecef,
)
from service.dme.projection import LosModel, predicted_ranges
from service.errors import InputError

FloatArray = npt.NDArray[np.float64]

# Ratio of the second to the first singular value of the stations' horizontal spread below
# which the stations are taken as collinear (mirror-ambiguous horizontal fix).
COLLINEAR_RATIO = 1e-6


@dataclass(frozen=True, slots=True)
class RangeObservation:
    """One range to one station. station_ecef_m: (3,); t_s: measurement instant, s."""

    t_s: float
    station_ecef_m: FloatArray
    range_m: float
    sigma_m: float


@dataclass(frozen=True, slots=True)
class Fix:
    """A least-squares fix at epoch t_s.

    pos_ecef_m: (3,). cov_enu_m2: (k, k) covariance in local ENU at the fix (k = 2 when
    altitude-aided, 3 otherwise). dop: geometry of the ranges used. residuals_m: (n,)
    post-fit rho~ - rho^. iterations: eq. (10) passes until |dX| < tolerance.
    """

    t_s: float
    pos_ecef_m: FloatArray
    cov_enu_m2: FloatArray
    dop: Dop
    residuals_m: FloatArray
    iterations: int
    altitude_aided: bool


def _check_inputs(obs: Sequence[RangeObservation], n_unknowns: int) -> None:
    if len(obs) < n_unknowns:
        raise InsufficientStationsError(
            f"need at least {n_unknowns} ranges for {n_unknowns} unknowns, got {len(obs)}"
        )
    for o in obs:
        if not (math.isfinite(o.range_m) and o.range_m > 0.0):
            raise InputError(f"range must be a positive finite number of metres, got {o.range_m}")
        if not (math.isfinite(o.sigma_m) and o.sigma_m > 0.0):
            raise InputError(f"range sigma must be positive and finite, got {o.sigma_m}")
        if not math.isfinite(o.t_s):
            raise InputError(f"measurement time must be finite, got {o.t_s}")


def _check_collinear(stations_m: FloatArray, lat0: float, lon0: float, h0: float) -> None:
    """Horizontal solution: stations on one line leave a mirror image fix -> refuse."""
    enu = ecef_to_enu(stations_m, lat0, lon0, h0)[:, :2]
    spread = enu - enu.mean(axis=0)
    sv = np.linalg.svd(spread, compute_uv=False)
    if sv.size < 2 or sv[0] == 0.0 or sv[1] / sv[0] < COLLINEAR_RATIO:
        raise DegenerateGeometryError(
            f"the {len(stations_m)} stations lie on one line: the horizontal fix is ambiguous "
            "(mirror image across that line); need stations off the line"
        )


def solve_fix(
    observations: Sequence[RangeObservation],
    t_epoch_s: float,
    initial_ecef_m: FloatArray,
    velocity_ecef_m_s: FloatArray | None,
    altitude_m: float | None = None,
    *,
    los_model: LosModel = "exact",
    max_iterations: int = 20,
    tolerance_m: float = 1e-4,
) -> Fix:
    """Eqs. (5)-(10): fix at t_epoch_s from ranges taken at their own instants.

    velocity_ecef_m_s: (3,) aircraft velocity used to project each range to the epoch
    (method 2); None treats every range as taken at the epoch (method 1).
    altitude_m: ellipsoid height from a separate altitude sensor -> horizontal-only solution.
    Raises InsufficientStationsError, DegenerateGeometryError or NoConvergenceError.
    """
    aided = altitude_m is not None
    k = 2 if aided else 3
    _check_inputs(observations, k)
    stations = np.array([o.station_ecef_m for o in observations], dtype=np.float64)  # (n, 3)
    rho_meas = np.array([o.range_m for o in observations])
    t_meas = np.array([o.t_s for o in observations])
    w = 1.0 / np.array([o.sigma_m for o in observations]) ** 2  # R^-1, diagonal
    x = np.asarray(initial_ecef_m, dtype=np.float64).copy()
    height_m = 0.0
    if altitude_m is not None:
        height_m = float(altitude_m)
        lat0, lon0, _ = ecef_to_geodetic(x)
        x = geodetic_to_ecef(lat0, lon0, height_m)
        _check_collinear(stations, float(lat0), float(lon0), height_m)
    for it in range(1, max_iterations + 1):
        lat_a, lon_a, h_a = ecef_to_geodetic(x)
        lat, lon, h = float(lat_a), float(lon_a), float(h_a)
        rot = rotation_enu_from_ecef(lat, lon)
        rho_hat, los = predicted_ranges(
            stations, t_meas, t_epoch_s, x, velocity_ecef_m_s, los_model
        )
        z = rho_meas - rho_hat  # eq. (8)
        hmat = (los @ rot.T)[:, :k]  # eq. (9), rows e^T in local ENU
        normal = hmat.T @ (w[:, None] * hmat)
        rcond = 1.0 / float(np.linalg.cond(normal))
        if rcond < MIN_RCOND:
            raise DegenerateGeometryError(
                f"range geometry is singular at the current estimate (rcond {rcond:.1e}): "
                f"lines of sight do not span the {k} unknowns "
                "(stations collinear with the aircraft?)"
            )
        cov = np.asarray(np.linalg.inv(normal), dtype=np.float64)
        dx = cov @ (hmat.T @ (w * z))  # eq. (10)
        step = np.zeros(3)
        step[:k] = -dx  # X+ = X- - dX
        x = enu_to_ecef(step, lat, lon, h)
        if aided:
            la, lo, _ = ecef_to_geodetic(x)
            x = geodetic_to_ecef(la, lo, height_m)
        if float(np.linalg.norm(dx)) < tolerance_m:
            rho_hat, los = predicted_ranges(
                stations, t_meas, t_epoch_s, x, velocity_ecef_m_s, los_model
            )
            lat_f, lon_f, _ = ecef_to_geodetic(x)
            los_enu = los @ rotation_enu_from_ecef(float(lat_f), float(lon_f)).T
            return Fix(
                t_s=t_epoch_s,
                pos_ecef_m=x,
                cov_enu_m2=cov,
                dop=dop_from_los(los_enu, horizontal_only=aided),
                residuals_m=rho_meas - rho_hat,
                iterations=it,
                altitude_aided=aided,
            )
    raise NoConvergenceError(
        f"least squares did not converge to {tolerance_m} m in {max_iterations} iterations"
    )


def coast(
    pos_m: FloatArray, velocity_m_s: FloatArray, t_fix_s: float, t_out_s: float
) -> FloatArray:
    """Eq. (11): X^_t = X^_j + V_j (t - t_j), any Cartesian frame (ECEF here)."""
    return np.asarray(pos_m, dtype=np.float64) + np.asarray(velocity_m_s) * (t_out_s - t_fix_s)
