"""The paper-C simulation: Table 4 (method 1 vs method 2), HDOP/VDOP, Fig. 9, and the EKF.

Pure: every random draw comes from np.random.default_rng(seed); nothing is read or written.

Per fix interval [kP, (k+1)P) (P = 5 s) every station answers once at a uniformly random
instant; the range is formed by eq. (2) from a simulated round trip with N(0, sigma^2) range
error. The fix epoch t_j is the latest range of the interval. The altitude sensor and the
velocity source are sampled at t_j. Method 1 solves with every range taken as measured at
t_j; method 2 projects each with the velocity (eqs. 5-7). Both coast to the 1 s output
instants by eq. (11) with the same velocity. The EKF gets exactly the same ranges (each at
its own instant), altitude and velocity samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial
from typing import Literal

import numpy as np
import numpy.typing as npt

from service.dme import ekf
from service.dme.dop import dop_at
from service.dme.geodesy import ecef_to_geodetic, geodetic_to_ecef, rotation_enu_from_ecef
from service.dme.layouts import GroundStation, layout_stations
from service.dme.projection import LosModel
from service.dme.range_model import DmeChannel, reply_time_s, slant_range_m
from service.dme.solver import Fix, RangeObservation, coast, solve_fix
from service.dme.trajectory import DEPARTURE_DEG, END_S, GROUND_HEIGHT_M, PaperTrajectory
from service.errors import InputError

FloatArray = npt.NDArray[np.float64]
VelocitySource = Literal["sensor", "differenced"]


@dataclass(frozen=True, slots=True)
class SimConfig:
    """Simulation settings; the paper's where it gives them, chosen (documented) elsewhere."""

    layout: str = "ring"
    n_stations: int = 5
    seed: int = 0
    fix_period_s: float = 5.0  # paper
    output_period_s: float = 1.0  # paper
    range_sigma_m: float = 30.0  # paper
    altimeter_sigma_m: float = 75.0  # chosen: the paper does not state its altitude error
    velocity_source: VelocitySource = "sensor"
    velocity_sigma_m_s: float = 0.5  # chosen: IRU-grade velocity, per axis
    ekf_q_m2_s3: float = 2.0  # chosen: white-acceleration PSD of the EKF
    altitude_aiding: bool = True  # paper: horizontal from DME, vertical from a sensor
    los_model: LosModel = "exact"  # "paper": eqs. (6)-(7) as printed
    channel: DmeChannel = DmeChannel.X

    def validate(self) -> None:
        checks = [
            (self.fix_period_s > 0, f"fix period must be > 0 s, got {self.fix_period_s}"),
            (
                self.output_period_s > 0,
                f"output period must be > 0 s, got {self.output_period_s}",
            ),
            (self.range_sigma_m > 0, f"range sigma must be > 0 m, got {self.range_sigma_m}"),
            (
                self.altimeter_sigma_m > 0,
                f"altimeter sigma must be > 0 m, got {self.altimeter_sigma_m}",
            ),
            (
                self.velocity_sigma_m_s >= 0,
                f"velocity sigma must be >= 0 m/s, got {self.velocity_sigma_m_s}",
            ),
        ]
        for ok, msg in checks:
            if not ok:
                raise InputError(msg)
        layout_stations(self.layout, self.n_stations)


@dataclass(frozen=True, slots=True)
class MethodErrors:
    """Output errors of one method. t_s: (m,); err_enu_m: (m, 3) estimate - truth in the
    local ENU at the truth; along_m / cross_m: (m,) horizontal error along / left of the
    flight direction. fix_err_enu_m: (k, 3) errors at the fix epochs."""

    t_s: FloatArray
    err_enu_m: FloatArray
    along_m: FloatArray
    cross_m: FloatArray
    fix_err_enu_m: FloatArray

    def rms(self) -> dict[str, float]:
        """Table 4 columns: RMS North, East, horizontal, vertical error, metres."""
        e = self.err_enu_m
        return {
            "north_m": float(np.sqrt(np.mean(e[:, 1] ** 2))),
            "east_m": float(np.sqrt(np.mean(e[:, 0] ** 2))),
            "horizontal_m": float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2))),
            "vertical_m": float(np.sqrt(np.mean(e[:, 2] ** 2))),
        }

    def horizontal_m(self) -> FloatArray:
        return np.asarray(np.hypot(self.err_enu_m[:, 0], self.err_enu_m[:, 1]))


@dataclass(frozen=True, slots=True)
class SimRun:
    config: SimConfig
    stations: tuple[GroundStation, ...]
    t_dop_s: FloatArray  # (m,) every output instant of the trajectory
    hdop: FloatArray  # (m,) 3-D solution HDOP (the paper's Fig. 6)
    vdop: FloatArray  # (m,)
    hdop_aided: FloatArray  # (m,) HDOP of the altitude-aided (horizontal-only) solution
    fix_hdop: FloatArray  # (k,) aided HDOP of the fixes actually computed (method 2)
    method1: MethodErrors
    method2: MethodErrors
    ekf: MethodErrors
    n_ranges: int = 0


def _enu_errors(
    est_ecef: FloatArray, true_ecef: FloatArray, vel_ecef: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(m, 3) ENU errors at the truth, plus along/cross-track components."""
    lat, lon, _ = ecef_to_geodetic(true_ecef)
    err = np.empty_like(est_ecef)
    along = np.empty(len(est_ecef))
    cross = np.empty(len(est_ecef))
    for i in range(len(est_ecef)):
        rot = rotation_enu_from_ecef(float(lat[i]), float(lon[i]))
        err[i] = rot @ (est_ecef[i] - true_ecef[i])
        v = (rot @ vel_ecef[i])[:2]
        u = v / np.linalg.norm(v)
        along[i] = float(err[i, :2] @ u)
        cross[i] = float(u[0] * err[i, 1] - u[1] * err[i, 0])
    return err, along, cross


def _coast_outputs(
    fixes: list[tuple[Fix, FloatArray]], t_out: FloatArray
) -> tuple[npt.NDArray[np.bool_], FloatArray]:
    """Eq. (11) from the latest fix at or before each output time; returns (mask, pos)."""
    epochs = np.array([f.t_s for f, _ in fixes])
    idx = np.searchsorted(epochs, t_out, side="right") - 1
    mask = idx >= 0
    pos = np.empty((int(mask.sum()), 3))
    for j, (t, i) in enumerate(zip(t_out[mask], idx[mask], strict=True)):
        fix, vel = fixes[i]
        pos[j] = coast(fix.pos_ecef_m, vel, fix.t_s, float(t))
    return mask, pos


@dataclass(frozen=True, slots=True)
class _Interval:
    """What one fix interval delivers: ranges, the epoch, altitude and velocity samples."""

    obs: tuple[RangeObservation, ...]
    t_epoch_s: float
    altitude_m: float
    v_sensor_ecef_m_s: FloatArray  # (3,)


def _measure_intervals(
    cfg: SimConfig, rng: np.random.Generator, traj: PaperTrajectory, st_ecef: FloatArray
) -> list[_Interval]:
    """Every station answers once per interval at a uniform random instant (eq. 2 ranges)."""
    out = []
    for k in range(math.ceil(END_S / cfg.fix_period_s)):
        t0 = k * cfg.fix_period_s
        t1 = min((k + 1) * cfg.fix_period_s, END_S)
        t_meas = rng.uniform(t0, t1, size=len(st_ecef))
        rho_true = np.linalg.norm(st_ecef - traj.position_ecef_m(t_meas), axis=1)
        rho_noisy = rho_true + rng.normal(0.0, cfg.range_sigma_m, size=len(st_ecef))
        obs = []
        for i in range(len(st_ecef)):
            t_i = float(t_meas[i])
            t_r = reply_time_s(t_i, float(rho_noisy[i]), cfg.channel)
            rho = slant_range_m(t_i, t_r, cfg.channel)  # eq. (2)
            obs.append(RangeObservation(t_i, st_ecef[i], rho, cfg.range_sigma_m))
        t_epoch = float(t_meas.max())
        alt = float(traj.height_m(t_epoch)) + float(rng.normal(0.0, cfg.altimeter_sigma_m))
        v_sensor = traj.velocity_ecef_m_s(t_epoch) + rng.normal(0.0, cfg.velocity_sigma_m_s, 3)
        out.append(_Interval(tuple(obs), t_epoch, alt, v_sensor))
    return out


def _batch_fixes(
    cfg: SimConfig, intervals: list[_Interval], project: bool
) -> list[tuple[Fix, FloatArray]]:
    """Method 1 (project=False) or method 2: one fix per interval and its coasting velocity."""
    prior = geodetic_to_ecef(*DEPARTURE_DEG, GROUND_HEIGHT_M)  # known departure aerodrome
    fixes: list[tuple[Fix, FloatArray]] = []
    for iv in intervals:
        vel: FloatArray | None
        if cfg.velocity_source == "sensor":
            vel = iv.v_sensor_ecef_m_s
        elif len(fixes) >= 2:  # differenced from this method's own last two fixes
            (fa, _), (fb, _) = fixes[-2], fixes[-1]
            vel = (fb.pos_ecef_m - fa.pos_ecef_m) / (fb.t_s - fa.t_s)
        else:
            vel = None
        init = (
            coast(fixes[-1][0].pos_ecef_m, fixes[-1][1], fixes[-1][0].t_s, iv.t_epoch_s)
            if fixes
            else prior
        )
        fix = solve_fix(
            iv.obs,
            iv.t_epoch_s,
            init,
            vel if project else None,
            iv.altitude_m if cfg.altitude_aiding else None,
            los_model=cfg.los_model,
        )
        fixes.append((fix, vel if vel is not None else np.zeros(3)))
    return fixes


def _ekf_updates(cfg: SimConfig, intervals: list[_Interval]) -> list[ekf.TimedUpdate]:
    """The same measurements for the EKF, each at its own timestamp."""
    ups: list[ekf.TimedUpdate] = []
    for iv in intervals:
        for o in iv.obs:
            ups.append(
                ekf.TimedUpdate(
                    o.t_s,
                    partial(
                        ekf.update_range,
                        station_m=o.station_ecef_m,
                        range_m=o.range_m,
                        sigma_m=o.sigma_m,
                    ),
                )
            )
        ups.append(
            ekf.TimedUpdate(
                iv.t_epoch_s,
                partial(
                    ekf.update_altitude_ecef, height_m=iv.altitude_m, sigma_m=cfg.altimeter_sigma_m
                ),
            )
        )
        if cfg.velocity_source == "sensor":
            ups.append(
                ekf.TimedUpdate(
                    iv.t_epoch_s,
                    partial(
                        ekf.update_velocity,
                        vel_m_s=iv.v_sensor_ecef_m_s,
                        sigma_m_s=max(cfg.velocity_sigma_m_s, 1e-3),
                    ),
                )
            )
    return ups


def _fix_errors(traj: PaperTrajectory, fixes: list[tuple[Fix, FloatArray]]) -> FloatArray:
    epochs = np.array([f.t_s for f, _ in fixes])
    err, _, _ = _enu_errors(
        np.array([f.pos_ecef_m for f, _ in fixes]),
        traj.position_ecef_m(epochs),
        traj.velocity_ecef_m_s(epochs),
    )
    return err


def run_simulation(cfg: SimConfig) -> SimRun:
    """One Monte-Carlo run of the paper's simulation (see module docstring)."""
    cfg.validate()
    rng = np.random.default_rng(cfg.seed)
    traj = PaperTrajectory.build()
    stations = layout_stations(cfg.layout, cfg.n_stations)
    st_ecef = np.array([s.ecef_m() for s in stations])  # (n, 3)
    intervals = _measure_intervals(cfg, rng, traj, st_ecef)
    t_out = np.arange(0.0, END_S + 1e-9, cfg.output_period_s)
    true_out = traj.position_ecef_m(t_out)
    vel_out = traj.velocity_ecef_m_s(t_out)

    results: list[MethodErrors] = []
    fixes2: list[tuple[Fix, FloatArray]] = []
    for project in (False, True):
        fixes = _batch_fixes(cfg, intervals, project)
        mask, pos = _coast_outputs(fixes, t_out)
        err, along, cross = _enu_errors(pos, true_out[mask], vel_out[mask])
        results.append(MethodErrors(t_out[mask], err, along, cross, _fix_errors(traj, fixes)))
        fixes2 = fixes

    # EKF: starts from the first method-2 fix, then every measurement at its own time.
    f0, v0 = fixes2[0]
    sigma_v0 = 20.0 if cfg.velocity_source == "sensor" else 300.0
    state = ekf.initial_state(f0.t_s, f0.pos_ecef_m, v0, 100.0, sigma_v0)
    later = [u for u in _ekf_updates(cfg, intervals) if u.t_s > f0.t_s]
    t_ekf = results[1].t_s
    ekf_pos, _ = ekf.run_filter(state, later, t_ekf, cfg.ekf_q_m2_s3)
    ekf_mask = np.isin(t_out, t_ekf)
    e_err, e_along, e_cross = _enu_errors(ekf_pos, true_out[ekf_mask], vel_out[ekf_mask])

    d3 = [dop_at(p, st_ecef) for p in true_out]
    d2 = [dop_at(p, st_ecef, horizontal_only=True) for p in true_out]
    return SimRun(
        config=cfg,
        stations=stations,
        t_dop_s=t_out,
        hdop=np.array([d.hdop for d in d3]),
        vdop=np.array([d.vdop for d in d3]),
        hdop_aided=np.array([d.hdop for d in d2]),
        fix_hdop=np.array([f.dop.hdop for f, _ in fixes2]),
        method1=results[0],
        method2=results[1],
        ekf=MethodErrors(t_ekf, e_err, e_along, e_cross, np.empty((0, 3))),
        n_ranges=sum(len(iv.obs) for iv in intervals),
    )
