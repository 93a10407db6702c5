"""Eqs. (5)-(7) of paper C: project ranges measured at t_i to the fix epoch t_j.

With constant velocity V over the fix interval, the aircraft at t_i was at
X(t_i) = X(t_j) - V (t_j - t_i). A range rho_i = ||S_i - X(t_i)|| to station S_i is therefore
the range from X(t_j) to a *virtual station* S_i + V dt, dt = t_j - t_i >= 0:

    (6)  rho^_i = || S_i - X^_j + V dt ||       (exact form used here)
    (7)  e_i    = (S_i - X^_j + V dt) / rho^_i   (unit line of sight, aircraft -> station)

The paper prints eq. (6) as e^T [S_i - X^_j + V dt] with e from eq. (7) written as the line of
sight at the epoch, ([S_i - X^_i] - V dt)/||.|| = (S_i - X^_j)/||.||. That inner product is the
exact norm only to first order; it under-reads by about |V dt x e|^2 / (2 rho) (a few metres
for 1 km of lateral motion at 100 km). `los_model="paper"` keeps the printed form for
comparison; the default "exact" form is exact for constant-velocity motion.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
LosModel = Literal["exact", "paper"]


def virtual_stations_m(
    stations_m: FloatArray, t_meas_s: FloatArray, t_epoch_s: float, velocity_m_s: FloatArray | None
) -> FloatArray:
    """(n, 3) stations moved by V (t_j - t_i): ranges then refer to the epoch position.

    velocity_m_s None means no time-misalignment correction (paper's method 1).
    """
    s = np.asarray(stations_m, dtype=np.float64)
    if velocity_m_s is None:
        return s.copy()
    dt_s = t_epoch_s - np.asarray(t_meas_s, dtype=np.float64)  # (n,)
    return s + dt_s[:, None] * np.asarray(velocity_m_s, dtype=np.float64)[None, :]


def predicted_ranges(  # noqa: PLR0917 - mirrors the symbols of eqs. (6)-(7)
    stations_m: FloatArray,
    t_meas_s: FloatArray,
    t_epoch_s: float,
    pos_epoch_m: FloatArray,
    velocity_m_s: FloatArray | None,
    los_model: LosModel = "exact",
) -> tuple[FloatArray, FloatArray]:
    """Eqs. (6)-(7): predicted ranges (n,) and unit LOS (n, 3), aircraft -> virtual station.

    All vectors in one Cartesian frame (ECEF in the DME solver), metres and m/s.
    """
    virt = virtual_stations_m(stations_m, t_meas_s, t_epoch_s, velocity_m_s)
    d = virt - np.asarray(pos_epoch_m, dtype=np.float64)[None, :]
    rho = np.linalg.norm(d, axis=1)
    if los_model == "exact":
        return rho, d / rho[:, None]
    # Printed eq. (6)-(7): LOS at the epoch from the true station, projected displacement.
    d_epoch = np.asarray(stations_m, dtype=np.float64) - np.asarray(pos_epoch_m)[None, :]
    e = d_epoch / np.linalg.norm(d_epoch, axis=1)[:, None]
    return np.einsum("ij,ij->i", e, d), e
