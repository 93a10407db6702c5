"""Aggregates over simulation runs: Table 4, the flight-direction test, and Fig. 9.

Pure: runs are seeded with seed, seed + 1, ...; nothing is read or written.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from service.dme.dop import horizontal_error_m
from service.dme.layouts import LAYOUTS
from service.dme.simulation import MethodErrors, SimConfig, SimRun, run_simulation
from service.errors import InputError

FIG9_COUNTS: tuple[int, ...] = (5, 4, 3)


def pooled_rms(errors: Sequence[MethodErrors]) -> dict[str, float]:
    """Table-4 RMS columns over several runs pooled (root of the mean square)."""
    e = np.concatenate([m.err_enu_m for m in errors])
    return {
        "north_m": float(np.sqrt(np.mean(e[:, 1] ** 2))),
        "east_m": float(np.sqrt(np.mean(e[:, 0] ** 2))),
        "horizontal_m": float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2))),
        "vertical_m": float(np.sqrt(np.mean(e[:, 2] ** 2))),
    }


@dataclass(frozen=True, slots=True)
class Direction:
    """Horizontal error resolved along the flight direction (negative = behind)."""

    mean_along_m: float
    mean_cross_m: float
    fraction_behind: float

    @classmethod
    def of(cls, m: MethodErrors) -> Direction:
        return cls(
            mean_along_m=float(np.mean(m.along_m)),
            mean_cross_m=float(np.mean(m.cross_m)),
            fraction_behind=float(np.mean(m.along_m < 0.0)),
        )


@dataclass(frozen=True, slots=True)
class Fig9Cell:
    """One (layout, station count) cell of the Fig. 9 study, pooled over `runs` runs.

    predicted_m: relation (12), range sigma x RMS HDOP of the altitude-aided fixes;
    ratio = measured method-2 horizontal RMS / predicted_m.
    """

    layout: str
    n_stations: int
    runs: int
    method1_horizontal_rms_m: float
    method2_horizontal_rms_m: float
    method2_fix_horizontal_rms_m: float
    method2_horizontal_max_m: float
    ekf_horizontal_rms_m: float
    hdop_rms: float
    hdop_3d_rms: float
    predicted_m: float

    @property
    def ratio(self) -> float:
        return self.method2_horizontal_rms_m / self.predicted_m


def run_many(cfg: SimConfig, runs: int) -> list[SimRun]:
    if runs < 1:
        raise InputError(f"--runs must be >= 1, got {runs}")
    return [run_simulation(replace(cfg, seed=cfg.seed + r)) for r in range(runs)]


def fig9_cell(cfg: SimConfig, runs: int) -> Fig9Cell:
    sims = run_many(cfg, runs)
    hdop = np.concatenate([s.fix_hdop for s in sims])
    hdop_rms = float(np.sqrt(np.mean(hdop**2)))
    fix_h = np.concatenate(
        [np.hypot(s.method2.fix_err_enu_m[:, 0], s.method2.fix_err_enu_m[:, 1]) for s in sims]
    )
    return Fig9Cell(
        layout=cfg.layout,
        n_stations=cfg.n_stations,
        runs=runs,
        method1_horizontal_rms_m=pooled_rms([s.method1 for s in sims])["horizontal_m"],
        method2_horizontal_rms_m=pooled_rms([s.method2 for s in sims])["horizontal_m"],
        method2_fix_horizontal_rms_m=float(np.sqrt(np.mean(fix_h**2))),
        method2_horizontal_max_m=max(float(s.method2.horizontal_m().max()) for s in sims),
        ekf_horizontal_rms_m=pooled_rms([s.ekf for s in sims])["horizontal_m"],
        hdop_rms=hdop_rms,
        hdop_3d_rms=float(np.sqrt(np.mean(np.concatenate([s.hdop for s in sims]) ** 2))),
        predicted_m=horizontal_error_m(cfg.range_sigma_m, hdop_rms),
    )


def fig9_study(base: SimConfig, runs: int, layouts: Sequence[str] | None = None) -> list[Fig9Cell]:
    """Fig. 9: every layout with 5, 4 and 3 stations (nested subsets)."""
    names = list(layouts) if layouts is not None else list(LAYOUTS)
    return [
        fig9_cell(replace(base, layout=name, n_stations=n), runs)
        for name in names
        for n in FIG9_COUNTS
    ]


def improvement(method1_m: float, method2_m: float) -> float:
    """Fractional improvement of method 2 over method 1 (0.9 = 90 % smaller)."""
    if not (math.isfinite(method1_m) and method1_m > 0):
        raise InputError(f"method-1 error must be positive, got {method1_m}")
    return 1.0 - method2_m / method1_m
