"""bench/bench_tracking.py: the far band's z RMSE of the confirmed track, valid or not, printed
under issue 4's 1.5-2.5 km bar (no row is valid there); the lens what-if (--hfov-deg)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from service.tracking.output import TrackOutput, TrackStatus
from tests.unit.bench_module import load_bench


def test_far_confirmed_track_error_is_reported_though_no_row_is_valid() -> None:
    bt = load_bench("bench_tracking")
    range_m = np.array([2400.0, 2000.0, 1600.0, 1200.0])
    pos = np.stack([np.zeros(4), np.zeros(4), range_m], axis=1)
    truth = bt.Truth(pos, range_m, np.ones(4, bool), 8.5 * 3628.0 / range_m)
    dz_m = (30.0, -40.0, 50.0, 500.0)  # the 1.2 km frame is outside the band
    statuses = (TrackStatus.CONFIRMED, TrackStatus.CONFIRMED, TrackStatus.COASTING,
                TrackStatus.CONFIRMED)  # fmt: skip
    outs = [
        (TrackOutput(i, i / 30.0, False, st, pos_cam_m=pos[i] + [0.0, 0.0, dz]), None)
        for i, (dz, st) in enumerate(zip(dz_m, statuses, strict=True))
    ]
    run = bt._score("approach", outs, truth, 30.0)
    assert run.n_valid == 0
    # Only the two confirmed frames at 1.5-2.5 km count (coasting is not confirmed).
    assert math.isclose(run.extra["far_confirmed_z_rmse_m"], math.sqrt((30.0**2 + 40.0**2) / 2))
    line = next(s for s in bt.report({"approach": run}).splitlines() if "valid or not" in s)
    assert "35.355" in line and "n/a" in line


def test_hfov_override_reaches_the_scenario_and_is_checked() -> None:
    bt = load_bench("bench_tracking")
    args = bt.build_parser().parse_args(["--hfov-deg", "10"])
    sc = bt._scenario("crab20", args.seed, args.hfov_deg)
    assert sc.hfov_deg == 10.0 and sc.crab_deg == 20.0  # the scenario's own overrides kept
    assert bt._scenario("approach", None).hfov_deg == 20.0
    for bad in ("0", "200", "wide"):
        with pytest.raises(SystemExit):
            bt.build_parser().parse_args(["--hfov-deg", bad])
