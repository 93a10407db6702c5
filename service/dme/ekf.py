"""A recursive estimator for time-misaligned ranges (beyond paper C).

Instead of projecting a batch of ranges to one epoch with an assumed velocity (eqs. 5-7),
the extended Kalman filter predicts its [position, velocity] state to each measurement's own
timestamp and updates there, so no range is ever "moved" in time. The filter is written in
any Cartesian frame (ECEF for DME, a local ENU frame for ground cameras).

State x: (6,) [p (3) m, v (3) m/s]; covariance P: (6, 6). Motion model: constant velocity
with white acceleration noise of power spectral density q (m^2/s^3) on each axis.
Updates use the Joseph form so P stays symmetric positive definite.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from service.dme.geodesy import ecef_to_geodetic, up_ecef
from service.errors import InputError

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class EkfState:
    """t_s: time of the state, s; x: (6,) [p m, v m/s]; p_cov: (6, 6)."""

    t_s: float
    x: FloatArray
    p_cov: FloatArray

    @property
    def pos_m(self) -> FloatArray:
        return self.x[:3]

    @property
    def vel_m_s(self) -> FloatArray:
        return self.x[3:]


def initial_state(
    t_s: float, pos_m: FloatArray, vel_m_s: FloatArray, sigma_pos_m: float, sigma_vel_m_s: float
) -> EkfState:
    """A state with diagonal covariance."""
    x = np.concatenate([np.asarray(pos_m, np.float64), np.asarray(vel_m_s, np.float64)])
    p = np.diag([sigma_pos_m**2] * 3 + [sigma_vel_m_s**2] * 3)
    return EkfState(t_s=t_s, x=x, p_cov=p)


def predict(state: EkfState, t_s: float, q_m2_s3: float) -> EkfState:
    """Constant-velocity prediction to t_s (t_s >= state.t_s)."""
    dt = t_s - state.t_s
    if dt < -1e-9:
        raise InputError(
            f"measurements must arrive in time order: state at {state.t_s} s, got {t_s} s"
        )
    dt = max(dt, 0.0)
    f = np.eye(6)
    f[:3, 3:] = dt * np.eye(3)
    q = q_m2_s3 * np.block(
        [
            [dt**3 / 3.0 * np.eye(3), dt**2 / 2.0 * np.eye(3)],
            [dt**2 / 2.0 * np.eye(3), dt * np.eye(3)],
        ]
    )
    return EkfState(t_s=t_s, x=f @ state.x, p_cov=f @ state.p_cov @ f.T + q)


def update(
    state: EkfState,
    innovation: FloatArray,
    h_jac: FloatArray,
    r_cov: FloatArray,
) -> EkfState:
    """Joseph-form update with innovation (m,), Jacobian (m, 6) and noise covariance (m, m)."""
    p = state.p_cov
    s = h_jac @ p @ h_jac.T + r_cov
    k = np.linalg.solve(s, h_jac @ p).T  # (6, m)
    i_kh = np.eye(6) - k @ h_jac
    p_new = i_kh @ p @ i_kh.T + k @ r_cov @ k.T
    return EkfState(t_s=state.t_s, x=state.x + k @ innovation, p_cov=0.5 * (p_new + p_new.T))


def update_range(
    state: EkfState, station_m: FloatArray, range_m: float, sigma_m: float
) -> EkfState:
    """Range to a station (same frame as the state): h(x) = ||p - s||."""
    d = state.pos_m - np.asarray(station_m, np.float64)
    rho = float(np.linalg.norm(d))
    h = np.zeros((1, 6))
    h[0, :3] = d / rho
    return update(state, np.array([range_m - rho]), h, np.array([[sigma_m**2]]))


def update_altitude_ecef(state: EkfState, height_m: float, sigma_m: float) -> EkfState:
    """Ellipsoid height from an altitude sensor, state in ECEF (pymap3d for the height)."""
    lat, lon, h = ecef_to_geodetic(state.pos_m)
    jac = np.zeros((1, 6))
    jac[0, :3] = up_ecef(float(lat), float(lon))
    return update(state, np.array([height_m - float(h)]), jac, np.array([[sigma_m**2]]))


def update_velocity(state: EkfState, vel_m_s: FloatArray, sigma_m_s: float) -> EkfState:
    """Velocity from an IRU / air data (same frame), isotropic sigma."""
    jac = np.hstack([np.zeros((3, 3)), np.eye(3)])
    return update(state, np.asarray(vel_m_s) - state.vel_m_s, jac, sigma_m_s**2 * np.eye(3))


@dataclass(frozen=True, slots=True)
class TimedUpdate:
    """A measurement to apply at t_s: apply(state) -> state (already predicted to t_s)."""

    t_s: float
    apply: Callable[[EkfState], EkfState]


def run_filter(
    state: EkfState,
    updates: list[TimedUpdate],
    t_out_s: FloatArray,
    q_m2_s3: float,
) -> tuple[FloatArray, FloatArray]:
    """Process updates in time order; return (m, 3) positions and (m, 3, 3) position
    covariances predicted to each output time t_out_s (m,), using only data up to it."""
    events = sorted(updates, key=lambda u: u.t_s)
    t_out = np.asarray(t_out_s, dtype=np.float64)
    if np.any(np.diff(t_out) < 0):
        raise InputError("output times must be non-decreasing")
    pos = np.empty((t_out.size, 3))
    cov = np.empty((t_out.size, 3, 3))
    i = 0
    for j, t in enumerate(t_out):
        while i < len(events) and events[i].t_s <= t:
            state = events[i].apply(predict(state, events[i].t_s, q_m2_s3))
            i += 1
        out = predict(state, max(float(t), state.t_s), q_m2_s3)
        pos[j] = out.pos_m
        cov[j] = out.p_cov[:3, :3]
    return pos, cov
