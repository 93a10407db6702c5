"""The paper's findings reproduced on the chosen layout (Table 4, Fig. 9, relation 12)."""

from dataclasses import replace

import numpy as np
import pytest

from service.dme.errors import GeometryError
from service.dme.simulation import SimConfig, SimRun, run_simulation
from service.dme.study import Direction, fig9_cell, improvement, pooled_rms, run_many
from service.errors import InputError


@pytest.fixture(scope="module")
def runs() -> list[SimRun]:
    return run_many(SimConfig(seed=100), 2)


def test_method2_improves_horizontal_by_85_percent(runs: list[SimRun]) -> None:
    for r in runs:
        m1 = r.method1.rms()["horizontal_m"]
        m2 = r.method2.rms()["horizontal_m"]
        assert improvement(m1, m2) >= 0.85


def test_magnitudes_of_the_papers_order(runs: list[SimRun]) -> None:
    m1 = pooled_rms([r.method1 for r in runs])
    m2 = pooled_rms([r.method2 for r in runs])
    assert 250.0 <= m1["horizontal_m"] <= 600.0
    assert 15.0 <= m2["horizontal_m"] <= 45.0
    # the vertical comes from the same altitude sensor in both methods
    assert m1["vertical_m"] == pytest.approx(m2["vertical_m"], rel=0.05)


def test_method1_errors_lie_opposite_the_flight_direction(runs: list[SimRun]) -> None:
    for r in runs:
        d = Direction.of(r.method1)
        assert d.mean_along_m < -200.0
        assert abs(d.mean_cross_m) < 0.3 * abs(d.mean_along_m)
        assert d.fraction_behind > 0.9
        # and the North/East means point south-west (the flight goes north-east)
        mean_en = r.method1.err_enu_m[:, :2].mean(axis=0)
        assert mean_en[0] < 0 and mean_en[1] < 0
        assert abs(Direction.of(r.method2).mean_along_m) < 10.0


def test_hdop_and_vdop_of_the_ring_layout(runs: list[SimRun]) -> None:
    r = runs[0]
    assert float(r.hdop.max()) < 1.0  # aircraft inside the network (paper: HDOP < 1)
    cruise = r.vdop[(r.t_dop_s >= 100) & (r.t_dop_s <= 265)]
    assert 4.0 < float(np.median(cruise)) < 8.0  # paper: about 6
    assert float(r.vdop[0]) > 10.0  # paper: > 10 in the transitions


def test_ekf_beats_batch_projection_on_the_same_runs(runs: list[SimRun]) -> None:
    for r in runs:
        assert r.ekf.rms()["horizontal_m"] < r.method2.rms()["horizontal_m"]


def test_fewer_stations_and_one_side_give_larger_errors_per_relation_12() -> None:
    base = SimConfig(seed=200)
    ring5 = fig9_cell(base, 2)
    ring3 = fig9_cell(replace(base, n_stations=3), 2)
    side3 = fig9_cell(replace(base, layout="one_side", n_stations=3), 2)
    assert ring5.method2_horizontal_rms_m < ring3.method2_horizontal_rms_m
    assert ring3.method2_horizontal_rms_m < side3.method2_horizontal_rms_m
    assert side3.hdop_rms > 2.0 * ring3.hdop_rms
    for cell in (ring5, ring3, side3):
        assert cell.ratio == pytest.approx(1.0, abs=0.25)


def test_differenced_velocity_still_corrects_most_of_the_bias() -> None:
    r = run_simulation(SimConfig(seed=300, velocity_source="differenced"))
    assert improvement(r.method1.rms()["horizontal_m"], r.method2.rms()["horizontal_m"]) > 0.6


def test_same_seed_same_result() -> None:
    a = run_simulation(SimConfig(seed=9, n_stations=3))
    b = run_simulation(SimConfig(seed=9, n_stations=3))
    np.testing.assert_array_equal(a.method2.err_enu_m, b.method2.err_enu_m)


@pytest.mark.parametrize(
    ("cfg", "msg"),
    [
        (SimConfig(range_sigma_m=0.0), "range sigma"),
        (SimConfig(fix_period_s=-1.0), "fix period"),
        (SimConfig(layout="moon"), "unknown layout"),
        (SimConfig(n_stations=7), "3..5"),
    ],
    ids=["sigma", "period", "layout", "count"],
)
def test_bad_config_is_rejected(cfg: SimConfig, msg: str) -> None:
    with pytest.raises(InputError, match=msg):
        run_simulation(cfg)


def test_runs_must_be_positive() -> None:
    with pytest.raises(InputError, match="--runs"):
        run_many(SimConfig(), 0)


def test_dme_only_3d_fixes_near_the_ground_are_refused_not_wrong() -> None:
    # Near the ground the aircraft is almost in the plane of the stations (VDOP ~ 40):
    # the 3-D solution does not settle and says so.
    with pytest.raises(GeometryError):
        run_simulation(SimConfig(seed=0, altitude_aiding=False))


def test_printed_eq7_form_changes_little_at_dme_distances() -> None:
    exact = run_simulation(SimConfig(seed=4))
    paper = run_simulation(SimConfig(seed=4, los_model="paper"))
    a = exact.method2.rms()["horizontal_m"]
    b = paper.method2.rms()["horizontal_m"]
    assert a != b
    assert abs(a - b) < 0.05 * a
