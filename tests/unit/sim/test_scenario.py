"""Named scenarios: every name builds, bad input is refused, trajectories match the brief."""

from __future__ import annotations

import math

import numpy as np
import pytest

from service.errors import InputError
from service.sim.render import Renderer
from service.sim.scenario import SCENARIO_NAMES, make_scenario, state_at
from service.sim.site import build_station, camera_from_runway


@pytest.mark.parametrize("name", SCENARIO_NAMES)
def test_every_scenario_builds(name: str) -> None:
    sc = make_scenario(name, seed=3)
    assert sc.name == name and sc.n_frames > 100
    st = state_at(sc, 0.0)
    assert np.all(np.isfinite(st.pos_rwy_m))


def test_unknown_scenario_and_parameters() -> None:
    with pytest.raises(InputError, match="unknown scenario 'loop'"):
        make_scenario("loop")
    with pytest.raises(InputError, match="unknown scenario parameter"):
        make_scenario("approach", wingspan=3.0)
    with pytest.raises(InputError, match="wingspan must be a positive"):
        make_scenario("approach", wingspan_m=-1.0)
    with pytest.raises(InputError, match="crab angle"):
        make_scenario("crab", crab_deg=60.0)


def test_approach_ranges_and_glide_path() -> None:
    sc = make_scenario("approach", seed=0, lateral_wander_m=0.0, vertical_wander_m=0.0)
    station = build_station(sc)
    t = camera_from_runway(station)
    r0 = np.linalg.norm(t.apply(state_at(sc, 0.0).pos_rwy_m[None])[0])
    r1 = np.linalg.norm(t.apply(state_at(sc, sc.duration_s).pos_rwy_m[None])[0])
    assert r0 == pytest.approx(3000.0, abs=1.0)
    assert r1 == pytest.approx(100.0, abs=1.0)
    a, b = state_at(sc, 10.0).pos_rwy_m, state_at(sc, 20.0).pos_rwy_m
    slope = math.degrees(math.atan2(a[2] - b[2], b[0] - a[0]))
    assert slope == pytest.approx(3.0, abs=1e-6)
    speed = np.linalg.norm(b - a) / 10.0
    assert speed == pytest.approx(30.0, rel=1e-6)


def test_departure_climbs_away_to_1km() -> None:
    sc = make_scenario("departure", seed=0)
    r = Renderer(sc)
    first, last = r.truth(0), r.truth(r.n_frames - 1)
    assert first.range_m < 60 and not first.visible
    assert last.range_m == pytest.approx(1000.0, abs=5.0) and last.visible
    assert abs(last.yaw_rel_los_deg) > 170  # seen from behind


@pytest.mark.parametrize("crab", [0.0, 10.0, 20.0])
def test_crab_sets_the_heading_error(crab: float) -> None:
    sc = make_scenario("crab", seed=1, crab_deg=crab, lateral_wander_m=0.0)
    r = Renderer(sc)
    tr = r.truth(r.n_frames // 2)
    # nose relative to the line of sight: the crab plus the camera's small off-axis angle
    assert abs(tr.yaw_rel_los_deg) == pytest.approx(crab, abs=4.0)


def test_deterministic_per_seed() -> None:
    a = make_scenario("approach", seed=5)
    b = make_scenario("approach", seed=5)
    c = make_scenario("approach", seed=6)
    assert np.array_equal(state_at(a, 12.3).pos_rwy_m, state_at(b, 12.3).pos_rwy_m)
    assert not np.array_equal(state_at(a, 12.3).pos_rwy_m, state_at(c, 12.3).pos_rwy_m)
