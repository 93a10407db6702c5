"""Speed of the paper-C solver: one altitude-aided fix, one EKF range update, one full run.

Prints figures; asserts nothing. Run: .venv/bin/python bench/bench_dme.py
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from service.dme import ekf
from service.dme.geodesy import geodetic_to_ecef
from service.dme.layouts import LAYOUTS
from service.dme.simulation import SimConfig, run_simulation
from service.dme.solver import RangeObservation, solve_fix


def _per_call(fn: Callable[[], object], n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n


def main() -> None:
    stations = np.array([s.ecef_m() for s in LAYOUTS["ring"]])
    truth = geodetic_to_ecef(36.3, 127.2, 10_000.0)
    rng = np.random.default_rng(0)
    obs = [
        RangeObservation(0.0, s, float(np.linalg.norm(s - truth)) + rng.normal(0, 30.0), 30.0)
        for s in stations
    ]
    init = geodetic_to_ecef(36.31, 127.19, 10_000.0)
    fix = solve_fix(obs, 0.0, init, np.array([100.0, 100.0, 0.0]), 10_000.0)
    t_fix = _per_call(lambda: solve_fix(obs, 0.0, init, np.zeros(3), 10_000.0), 200)
    print(
        f"solve_fix (5 ranges, altitude-aided): {t_fix * 1e3:.2f} ms, {fix.iterations} iterations"
    )
    state = ekf.initial_state(0.0, init, np.zeros(3), 100.0, 10.0)
    t_upd = _per_call(
        lambda: ekf.update_range(ekf.predict(state, 0.5, 2.0), stations[0], obs[0].range_m, 30.0),
        2000,
    )
    print(f"EKF predict + range update: {t_upd * 1e6:.1f} us")
    t_run = _per_call(lambda: run_simulation(SimConfig()), 3)
    print(f"run_simulation (363 s trajectory, 5 stations, both methods + EKF): {t_run:.2f} s")


if __name__ == "__main__":
    main()
