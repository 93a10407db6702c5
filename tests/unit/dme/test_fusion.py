"""Fusing unsynchronised range+bearing fixes from several ground cameras."""

import math

import numpy as np
import numpy.typing as npt
import pytest

from service.dme import ekf
from service.dme.errors import InsufficientStationsError
from service.dme.fusion import (
    CameraObservation,
    estimate_at,
    fuse_at_epoch,
    observation_from_camera_fix,
    range_az_el,
    step_camera,
    track_cameras,
)
from service.errors import InputError
from service.tracking.output import CameraFix

FloatArray = npt.NDArray[np.float64]

# Approach along +North on a 3 deg glide path at 70 m/s; two cameras beside the runway.
V = np.array([0.0, 70.0, -70.0 * math.tan(math.radians(3.0))])
P0 = np.array([0.0, -3000.0, 160.0])
CAMS = (np.array([-60.0, 0.0, 2.0]), np.array([60.0, -600.0, 2.0]))
PERIOD_S = 0.1


def _camera_stream(
    rng: np.random.Generator, cam: FloatArray, offset_s: float, n: int = 280
) -> list[CameraObservation]:
    out = []
    for k in range(n):
        t = offset_s + k * PERIOD_S
        r, az, el = range_az_el(cam, P0 + V * t)
        sr, sa = 0.02 * r, 1e-3  # wingspan ranging: poor in range, good in bearing
        out.append(
            CameraObservation(
                t,
                cam,
                r + rng.normal(0, sr),
                az + rng.normal(0, sa),
                el + rng.normal(0, sa),
                sr,
                sa,
            )
        )
    return out


def _rms(pos: FloatArray, t: FloatArray) -> float:
    return float(np.sqrt(np.mean(np.sum((pos - (P0 + V * t[:, None])) ** 2, axis=1))))


def test_two_cameras_half_a_period_apart_beat_either_alone() -> None:
    rng = np.random.default_rng(11)
    a = _camera_stream(rng, CAMS[0], 0.0)
    b = _camera_stream(rng, CAMS[1], PERIOD_S / 2)  # frames offset by half a period
    t_out = np.arange(3.0, 27.0, PERIOD_S / 2)
    rms_a = _rms(track_cameras(a, t_out, 4.0)[0], t_out)
    rms_b = _rms(track_cameras(b, t_out, 4.0)[0], t_out)
    rms_ab = _rms(track_cameras(a + b, t_out, 4.0)[0], t_out)
    assert rms_ab < 0.9 * min(rms_a, rms_b)


def test_batch_projection_fuses_better_and_unprojected_lags() -> None:
    rng = np.random.default_rng(5)
    a = _camera_stream(rng, CAMS[0], 0.0, n=200)
    b = _camera_stream(rng, CAMS[1], 0.5, n=200)  # 0.5 s offset: 35 m of motion
    err_fused, err_a, err_b, lag = [], [], [], []
    for oa, ob in zip(a, b, strict=True):
        t = ob.t_s  # epoch = the latest measurement (paper C)
        truth = P0 + V * t
        fused = fuse_at_epoch([oa, ob], t, V)
        err_fused.append(fused.pos_enu_m - truth)
        err_a.append(fuse_at_epoch([oa], t, V).pos_enu_m - truth)
        err_b.append(ob.position_enu_m() - truth)
        lag.append(fuse_at_epoch([oa, ob], t, None).pos_enu_m - truth)

    def rms(e: list[FloatArray]) -> float:
        return float(np.sqrt(np.mean(np.sum(np.square(e), axis=1))))

    assert rms(err_fused) < min(rms(err_a), rms(err_b))
    along_lag_m = float(np.mean(lag, axis=0) @ V) / float(np.linalg.norm(V))
    assert along_lag_m < -5.0  # without projection the fused fix lags behind the aircraft


def test_fused_covariance_is_tighter_than_each() -> None:
    rng = np.random.default_rng(2)
    oa = _camera_stream(rng, CAMS[0], 0.0, n=1)[0]
    ob = _camera_stream(rng, CAMS[1], 0.0, n=1)[0]
    f = fuse_at_epoch([oa, ob], 0.0, V)
    assert f.n_used == 2
    assert np.trace(f.cov_enu_m2) < min(
        np.trace(oa.covariance_enu_m2()), np.trace(ob.covariance_enu_m2())
    )


def test_from_camera_fix_recovers_position() -> None:
    r_enu_from_cam = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])  # looks North
    target = np.array([30.0, 1500.0, 80.0])
    cam = np.array([-60.0, 0.0, 2.0])
    pos_cam = r_enu_from_cam.T @ (target - cam)
    fix = CameraFix(
        t_s=1.5,
        pos_cam_m=pos_cam,
        cov_cam_m2=np.eye(3),
        range_m=float(np.linalg.norm(pos_cam)),
        sigma_range_m=20.0,
    )
    o = observation_from_camera_fix(fix, cam, r_enu_from_cam, 1e-3)
    np.testing.assert_allclose(o.position_enu_m(), target, atol=1e-9)
    assert o.t_s == 1.5


def test_bad_camera_inputs() -> None:
    cam = np.zeros(3)
    with pytest.raises(InputError, match="range must be > 0"):
        CameraObservation(0.0, cam, -1.0, 0.0, 0.1, 1.0, 1e-3)
    with pytest.raises(InputError, match="sigmas must be > 0"):
        CameraObservation(0.0, cam, 100.0, 0.0, 0.1, 0.0, 1e-3)
    with pytest.raises(InputError, match="finite"):
        CameraObservation(math.nan, cam, 100.0, 0.0, 0.1, 1.0, 1e-3)
    with pytest.raises(InsufficientStationsError):
        fuse_at_epoch([], 0.0, None)
    with pytest.raises(InsufficientStationsError):
        track_cameras([], np.array([0.0]), 1.0)
    fix = CameraFix(0.0, np.zeros(3), np.eye(3), 1.0, 1.0)
    with pytest.raises(InputError, match="non-zero"):
        observation_from_camera_fix(fix, cam, np.eye(3), 1e-3)


def test_live_step_matches_the_batch_filter_for_in_order_frames() -> None:
    rng = np.random.default_rng(4)
    obs = sorted(
        _camera_stream(rng, CAMS[0], 0.0, 60) + _camera_stream(rng, CAMS[1], 0.05, 60),
        key=lambda o: o.t_s,
    )
    state: ekf.EkfState | None = None
    for o in obs:
        state = step_camera(state, o, 4.0)
    assert state is not None
    pos, cov = estimate_at(state, 6.5, 4.0)
    batch_pos, batch_cov = track_cameras(obs, np.array([6.5]), 4.0)
    np.testing.assert_allclose(pos, batch_pos[0], atol=1e-6)
    np.testing.assert_allclose(cov, batch_cov[0], atol=1e-6)


def test_late_frames_are_projected_and_help() -> None:
    """Camera B's frames arrive 0.3 s late (after A's newer frames): projecting them to the
    state's time (paper C) beats dropping them."""
    rng = np.random.default_rng(8)
    a = _camera_stream(rng, CAMS[0], 0.0)
    b = _camera_stream(rng, CAMS[1], 0.05)
    arrivals = sorted([(o.t_s, o) for o in a] + [(o.t_s + 0.3, o) for o in b], key=lambda x: x[0])
    with_late: ekf.EkfState | None = None
    dropped: ekf.EkfState | None = None
    err_late, err_drop = [], []
    for _, o in arrivals:
        with_late = step_camera(with_late, o, 4.0)
        if dropped is None or o.t_s >= dropped.t_s:
            dropped = step_camera(dropped, o, 4.0)
        if o.t_s > 3.0 and o.camera_enu_m is CAMS[0]:
            truth = P0 + V * with_late.t_s
            err_late.append(with_late.pos_m - truth)
            err_drop.append(dropped.pos_m - P0 - V * dropped.t_s)
    rms_late = float(np.sqrt(np.mean(np.sum(np.square(err_late), axis=1))))
    rms_drop = float(np.sqrt(np.mean(np.sum(np.square(err_drop), axis=1))))
    assert rms_late < 0.95 * rms_drop


def test_too_late_frame_is_refused() -> None:
    rng = np.random.default_rng(1)
    o1, o2 = _camera_stream(rng, CAMS[0], 0.0, 2)
    state = step_camera(step_camera(None, o2, 4.0), o1, 4.0, max_late_s=1.0)  # 0.1 s late: ok
    assert state.t_s == o2.t_s
    with pytest.raises(InputError, match="older than the fused state"):
        step_camera(state, o1, 4.0, max_late_s=0.05)
