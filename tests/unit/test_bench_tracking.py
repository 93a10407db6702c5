"""bench/bench_tracking.py: the far band's z RMSE of the confirmed track, valid or not, printed
under issue 4's 1.5-2.5 km bar (no row is valid there); the lens what-if (--hfov-deg); the
ideal background what-if (--background ideal)."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest

from service.tracking.output import TrackOutput, TrackStatus
from service.vision.background import BackgroundModel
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


def test_ideal_background_is_the_sky_of_the_same_frame_without_aircraft_or_noise() -> None:
    bt = load_bench("bench_tracking")
    sc = bt._scenario("approach", 1, None)
    sky = bt._SkyOnly(sc)
    frame = 2000  # ~900 m: the aircraft spans ~31 px
    full, truth = bt.Renderer(sc).render(frame)
    clear = sky.render(frame)[0]
    # No sensor noise: neighbouring pixels of the smooth sky mostly equal (the noise's ~2.7
    # grey levels make them differ by 2 in the median).
    steps = np.abs(np.diff(cv2.cvtColor(clear, cv2.COLOR_BGR2GRAY).astype(np.int16), axis=1))
    assert float(np.median(steps)) == 0.0
    diff = np.abs(full.astype(np.int16) - clear.astype(np.int16)).max(axis=2)
    (u0, v0), (u1, v1) = truth.tips_uv.min(axis=0), truth.tips_uv.max(axis=0)
    box = (slice(int(v0) - 6, int(v1) + 7), slice(int(u0) - 3, int(u1) + 4))
    assert diff[box].max() >= 20  # the aircraft is only in the full render
    away = np.ones(diff.shape, bool)
    away[box] = False
    assert float(np.median(diff[away])) <= 6  # elsewhere only the noise: same clouds, jitter

    cam = bt.build_camera(sc)
    state = bt.initial_state(cam, bt.ChainConfig(wingspan_m=sc.wingspan_m))
    assert bt._ideal_background(state, sky, frame) is state  # no background yet
    old = np.full((cam.image_size_wh[1], cam.image_size_wh[0]), 50.0, np.float32)
    state = dataclasses.replace(
        state, bg=BackgroundModel(old, 1.5, 2, edge=old, local_edge=old[:4, :4],
                                  local_edge_box=(0, 0, 4, 4)))  # fmt: skip
    new = bt._ideal_background(state, sky, frame)
    assert new.bg is not None and new.bg.mean.dtype == np.float32
    assert np.array_equal(new.bg.mean, cv2.cvtColor(clear, cv2.COLOR_BGR2GRAY))
    assert new.bg.edge is None and new.bg.local_edge is None and new.bg.local_edge_box is None
    assert (new.bg.noise_sigma, new.bg.frames_since_update) == (1.5, 2)


def test_ideal_background_is_refused_where_no_chain_runs() -> None:
    bt = load_bench("bench_tracking")
    for extra in (["--replay"], ["--vision", "oracle"]):
        with pytest.raises(SystemExit) as exc:
            bt.main(["--background", "ideal", "--only", "approach", *extra])
        assert exc.value.code == 2
