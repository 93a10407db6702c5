"""The chain's state/step contract on a synthetic approach built in code."""

import numpy as np
import pytest

from calibration.camera_file import CameraIntrinsics
from service.frame import Frame
from service.pipeline import (
    ChainConfig,
    ChainState,
    _image_sigma_px,
    _keep_old_inside,
    _receding,
    initial_state,
    reset_background,
    step,
)
from service.tracking.output import TrackOutput, TrackStatus
from service.tracking.tracker import TrackState
from service.vision.background import BackgroundModel
from tests.unit.vision.synthetic import sky_with_aircraft

CAM = CameraIntrinsics.from_fov(640, 360, 10.0)
B = 8.5


def _pos(t_s: float) -> np.ndarray:
    return np.array([5.0 + 0.5 * t_s, -8.0, 320.0 - 30.0 * t_s])


def _sequence(times: list[float], present: list[bool], seed: int = 5) -> list[Frame]:
    rng = np.random.default_rng(seed)
    return [
        Frame(sky_with_aircraft(CAM, _pos(t) if p else None, B, rng=rng, noise_sigma=1.0), t, i)
        for i, (t, p) in enumerate(zip(times, present, strict=True))
    ]


def _run(frames: list[Frame]) -> tuple[ChainState, list[TrackOutput]]:
    state = initial_state(CAM, ChainConfig(wingspan_m=B))
    outs = []
    for f in frames:
        state, out = step(state, f)
        outs.append(out)
    return state, outs


Approach = tuple[ChainState, list[TrackOutput], list[float]]


@pytest.fixture(scope="module")
def approach() -> Approach:
    rng = np.random.default_rng(2)
    # Irregular timestamps (a live camera): the filter must use them, not frame counts.
    times = [float(t) for t in np.cumsum(np.r_[0.0, rng.uniform(0.025, 0.045, 59)])]
    frames = _sequence(times, [i >= 2 for i in range(60)])
    state, outs = _run(frames)
    return state, outs, times


def test_not_valid_before_consistent_fixes(approach: Approach) -> None:
    _, outs, _ = approach
    first = next(i for i, o in enumerate(outs) if o.valid)
    assert first >= 2 + 4  # aircraft appears at frame 2; five fixes before valid
    assert outs[0].status == TrackStatus.SEARCHING and outs[0].pos_cam_m is None


def test_valid_positions_are_accurate(approach: Approach) -> None:
    _, outs, times = approach
    valid = [(o, t) for o, t in zip(outs, times, strict=True) if o.valid]
    assert len(valid) >= 25
    for o, t in valid:
        assert o.pos_cam_m is not None and o.cov_cam_m2 is not None
        truth_m = float(np.linalg.norm(_pos(t)))
        range_m = o.range_m
        assert range_m is not None
        assert abs(range_m - truth_m) < 0.005 * truth_m
        assert o.measurement is not None and o.measurement.tips_uv.shape == (2, 2)
        assert o.protection_level_m is not None and o.protection_level_m > 0
    last = valid[-1][0]
    assert last.vel_cam_mps is not None
    assert last.vel_cam_mps[2] == pytest.approx(-30.0, abs=6.0)


def test_gated_window_once_tracking(approach: Approach) -> None:
    _, outs, _ = approach
    valid = [o for o in outs if o.valid]
    gated = [o for o in valid if o.gate_xyxy is not None]
    # All but the periodic whole-frame checks search a small window around the prediction.
    assert len(gated) >= 0.8 * len(valid)
    for o in gated:
        assert o.gate_xyxy is not None
        x0, y0, x1, y1 = o.gate_xyxy
        assert (x1 - x0) * (y1 - y0) < 0.5 * 640 * 360


def test_invalid_immediately_when_target_lost(approach: Approach) -> None:
    state, _, times = approach
    gone = _sequence([times[-1] + 0.033 * k for k in range(1, 4)], [False] * 3, seed=9)
    for f in gone:
        state, out = step(state, f)
        assert not out.valid
        assert out.fix is None


def test_step_does_not_modify_its_input_state(approach: Approach) -> None:
    state, _, times = approach
    assert state.bg is not None
    before = state.bg.mean.copy()
    track_x = None if state.track is None else state.track.x.copy()
    frame = _sequence([times[-1] + 0.05], [True], seed=4)[0]
    for _ in range(6):  # across a background refresh
        new, _ = step(state, frame)
    assert new is not state
    np.testing.assert_array_equal(state.bg.mean, before)
    if track_x is not None and state.track is not None:
        np.testing.assert_array_equal(state.track.x, track_x)


def test_reset_background_keeps_the_track(approach: Approach) -> None:
    state, _, _ = approach
    reset = reset_background(state)
    assert reset.bg is None and reset.keep_box is None
    assert reset.track is state.track
    frame = _sequence([100.0], [False])[0]
    after, out = step(reset, frame)
    assert after.bg is not None and after.bg.size_wh == (640, 360)
    assert not out.valid


def test_config_rejects_bad_wingspan() -> None:
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="wingspan_m"):
            ChainConfig(wingspan_m=bad)


def test_span_far_from_the_prediction_is_no_fix(approach: Approach) -> None:
    # Same bearing, half the range: the span doubles from one frame to the next, which no
    # aircraft does (a cloud edge joined to a wing looks like that). Not used as a fix.
    state, _, times = approach
    rng = np.random.default_rng(12)
    t = times[-1] + 0.033
    frame = Frame(sky_with_aircraft(CAM, _pos(t), B, rng=rng, noise_sigma=1.0), t, 9_999)
    state, _ = step(state, frame)
    # a gated frame (not one of the periodic whole-frame searches, which may switch targets)
    assert state.frames % state.cfg.confirmed_full_every != 0
    assert state.track is not None and state.track.status == TrackStatus.CONFIRMED
    t += 0.033
    near = 0.5 * _pos(t)
    frame = Frame(sky_with_aircraft(CAM, near, B, rng=rng, noise_sigma=1.0), t, 10_000)
    _, out = step(state, frame)
    assert out.fix is None
    # the same frame with the aircraft where predicted is measured
    frame = Frame(sky_with_aircraft(CAM, _pos(t), B, rng=rng, noise_sigma=1.0), t, 10_000)
    _, out = step(state, frame)
    assert out.fix is not None


def test_reinitialised_background_keeps_the_old_one_inside_the_track_box() -> None:
    # A re-initialisation takes its background from one frame: where the tracked aircraft
    # stands in it cut by the image border (not erased), the old background must stay, or
    # the aircraft's ghost would be protected by the track's box from then on.
    fresh = BackgroundModel(np.full((40, 60), 100.0, np.float32), 1.0)
    old = BackgroundModel(np.full((40, 60), 150.0, np.float32), 2.0)
    out = _keep_old_inside(fresh, old, (10, 0, 30, 12))
    assert np.all(out.mean[0:12, 10:30] == 150.0)
    outside = np.ones((40, 60), bool)
    outside[0:12, 10:30] = False
    assert np.all(out.mean[outside] == 100.0)
    assert out.noise_sigma == 1.0 and out.edge is not None
    assert np.all(fresh.mean == 100.0)  # the inputs are not written
    assert _keep_old_inside(fresh, None, (10, 0, 30, 12)) is fresh
    assert _keep_old_inside(fresh, old, None) is fresh
    # away from the border the fresh background is kept whole
    assert _keep_old_inside(fresh, old, (10, 5, 30, 12)) is fresh


def test_image_sigma_ignores_the_range_variance_along_the_line_of_sight() -> None:
    # The gate's slack comes from the position covariance carried into the image: a range
    # uncertainty along the line of sight does not move the image point, a lateral one does.
    on_axis = np.array([0.0, 0.0, 1000.0])
    along = np.diag([0.0, 0.0, 100.0**2])
    assert _image_sigma_px(CAM, on_axis, along) == pytest.approx(0.0, abs=1e-9)
    lateral = np.diag([2.0**2, 0.0, 0.0])
    assert _image_sigma_px(CAM, on_axis, lateral) == pytest.approx(2.0 * CAM.fx / 1000.0)
    # Off axis, the range error moves the point along the image ray by x/z per metre.
    off = np.array([100.0, 0.0, 1000.0])
    assert _image_sigma_px(CAM, off, along) == pytest.approx(CAM.fx * 100.0 * 100.0 / 1000.0**2)


def _slow(t_s: float) -> np.ndarray:
    return np.array([5.0 + 0.5 * t_s, -8.0, 320.0 - 12.0 * t_s])


def test_decimated_search_acquires_and_reacquires_after_a_loss() -> None:
    # search_every=3: without a track only every third frame is searched whole; the
    # aircraft is still acquired (within two frames), tracked, lost, dropped and found again.
    cfg = ChainConfig(wingspan_m=B, search_every=3)
    rng = np.random.default_rng(21)
    first = [0.033 * i for i in range(30)]
    gap = [first[-1] + 0.45 * k for k in range(1, 13)]  # 5.4 s without the aircraft
    back = [gap[-1] + 0.033 * k for k in range(1, 41)]
    times = first + gap + back
    present = [i >= 2 for i in range(30)] + [False] * len(gap) + [True] * len(back)
    state = initial_state(CAM, cfg)
    outs: list[TrackOutput] = []
    searched: list[bool] = []
    for i, (t, p) in enumerate(zip(times, present, strict=True)):
        img = sky_with_aircraft(CAM, _slow(t) if p else None, B, rng=rng, noise_sigma=1.0)
        no_track = state.track is None
        n = state.frames
        state, out = step(state, Frame(img, t, i))
        outs.append(out)
        searched.append(not no_track or n % cfg.search_every == 0)
        if no_track and n % cfg.search_every != 0:
            # a frame that is not searched measures nothing and starts no track
            assert out.measurement is None and out.fix is None and state.track is None
    # acquired at the first searched frame with the aircraft in view (frame 3)
    first_fix = next(i for i, o in enumerate(outs) if o.fix is not None)
    assert first_fix == 3
    assert any(o.valid for o in outs[:30])
    assert not any(o.valid for o in outs[30 : 30 + len(gap)])
    assert outs[30 + len(gap) - 1].status == TrackStatus.SEARCHING  # the track was dropped
    again = [o for o in outs[30 + len(gap) :] if o.fix is not None]
    assert again, "re-acquired"
    assert next(i for i, o in enumerate(outs) if i >= 30 + len(gap) and o.fix is not None) <= (
        30 + len(gap) + cfg.search_every
    )
    assert sum(o.valid for o in outs[30 + len(gap) :]) >= 10
    assert not all(searched)  # the search was decimated


def test_receding_needs_a_sure_outbound_range_rate() -> None:
    """Only a track whose range surely grows gets the wide across-wing window (a departure);
    none, a young one (velocity unknown) and an approaching one keep the narrow one."""

    def track(v: tuple[float, float, float], sigma_v: float) -> TrackState:
        x = np.array([10.0, -20.0, 400.0, *v])
        p = np.diag([4.0, 4.0, 25.0, sigma_v**2, sigma_v**2, sigma_v**2])
        return TrackState(x, p, 0.0, TrackStatus.CONFIRMED, 10, 0, 0.0, 0)

    assert _receding(None) is False
    assert _receding(track((0.5, -1.0, 30.0), 0.5)) is True
    assert _receding(track((0.5, -1.0, 30.0), 60.0)) is False  # a new track: speed unknown
    assert _receding(track((0.5, -1.0, -30.0), 0.5)) is False  # approaching
    assert _receding(track((0.0, 0.0, 3.0), 1.0)) is False  # not surely faster than 2 m/s
