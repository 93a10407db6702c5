"""Constant-velocity Kalman filter in the camera frame, on timestamps (never frame counts).

State x = [px, py, pz, vx, vy, vz] (metres, metres/second), P its (6, 6) covariance. Pure
functions in the style of filterpy: predict(x, P, dt, q) and a Joseph-form update.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

H_POS = np.hstack([np.eye(3), np.zeros((3, 3))])  # (3, 6) position measurement


def transition(dt_s: float) -> FloatArray:
    """(6, 6) constant-velocity transition over dt_s seconds."""
    f = np.eye(6)
    f[:3, 3:] = dt_s * np.eye(3)
    return f


def process_noise(dt_s: float, accel_psd_m2ps3: float) -> FloatArray:
    """(6, 6) white-acceleration process noise (continuous PSD q in m^2/s^3)."""
    q = accel_psd_m2ps3
    dt = dt_s
    blk = np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]]) * q
    out = np.zeros((6, 6))
    for i in range(3):
        out[np.ix_([i, i + 3], [i, i + 3])] = blk
    return out


def predict(
    x: FloatArray, p: FloatArray, dt_s: float, accel_psd_m2ps3: float
) -> tuple[FloatArray, FloatArray]:
    """x (6,), P (6, 6) -> predicted x, P after dt_s seconds (dt_s >= 0)."""
    f = transition(dt_s)
    return f @ x, f @ p @ f.T + process_noise(dt_s, accel_psd_m2ps3)


def innovation(
    x: FloatArray, p: FloatArray, z: FloatArray, r: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Innovation y = z - H x (3,) and its covariance S = H P H^T + R (3, 3)."""
    return z - H_POS @ x, H_POS @ p @ H_POS.T + r


def mahalanobis2(y: FloatArray, s: FloatArray) -> float:
    """Squared Mahalanobis distance y^T S^-1 y."""
    return float(y @ np.linalg.solve(s, y))


def update(
    x: FloatArray, p: FloatArray, z: FloatArray, r: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Joseph-form update with a position measurement z (3,), covariance R (3, 3)."""
    y, s = innovation(x, p, z, r)
    k = np.linalg.solve(s, H_POS @ p).T  # (6, 3) = P H^T S^-1 (S symmetric)
    i_kh = np.eye(6) - k @ H_POS
    p_new = i_kh @ p @ i_kh.T + k @ r @ k.T
    return x + k @ y, 0.5 * (p_new + p_new.T)
