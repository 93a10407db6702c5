"""GPS -> camera frame, 1-D linear interpolation to image times, clock-offset estimate."""

from __future__ import annotations

import numpy as np
import pytest

from calibration.station import (
    CameraPose,
    GeodeticPoint,
    Runway,
    Station,
    camera_to_geodetic,
    rotation_enu_from_camera,
)
from service.errors import InputError
from service.evaluation.align import (
    estimate_clock_offset,
    gps_in_camera,
    interpolate_positions,
    match_frames,
    match_gps,
)
from service.evaluation.inputs import FrameTruth, GpsTruth, Track

OFFSET_S = 95.35  # receiver clock minus image clock


def _station() -> Station:
    cam = GeodeticPoint(lat_deg=35.18, lon_deg=128.94, height_m=6.5)
    rot = rotation_enu_from_camera(233.0, 1.2, 0.0)
    return Station(
        camera_pose=CameraPose(position=cam, rotation_enu_from_camera=rot.tolist()),
        runway=Runway(
            threshold=GeodeticPoint(lat_deg=35.1795, lon_deg=128.9382, height_m=5.0),
            heading_deg=53.0,
        ),
        geoid_separation_m=26.0,
    )


def _approach_cam(t_image: np.ndarray) -> np.ndarray:
    """Camera-frame truth: 3 km -> ~200 m at 30 m/s, slight curve (so interpolation matters)."""
    z = 3000.0 - 30.0 * t_image
    x = -200.0 + 2.0 * t_image + 4.0 * np.sin(t_image / 3.0)
    y = -150.0 + 1.5 * t_image
    return np.column_stack([x, y, z])


def _gps(station: Station, rate_hz: float = 5.0, noise_m: float = 0.0, seed: int = 0) -> GpsTruth:
    rng = np.random.default_rng(seed)
    t_rx = np.arange(OFFSET_S - 1.0 + 0.037, OFFSET_S + 95.0, 1.0 / rate_hz)
    pos = _approach_cam(t_rx - OFFSET_S) + rng.normal(0, noise_m, (len(t_rx), 3))
    lla = camera_to_geodetic(station, pos)
    lla[:, 2] -= station.geoid_separation_m  # logged as MSL, like GLOBAL_POSITION_INT
    return GpsTruth(t_rx, lla, height_is_msl=True)


def _track(t_image: np.ndarray, scale: float = 1.0, noise_rel: float = 0.0, seed: int = 1) -> Track:
    rng = np.random.default_rng(seed)
    pos = _approach_cam(t_image) * scale
    pos *= 1.0 + rng.normal(0, noise_rel, (len(t_image), 1))
    return Track(
        np.arange(len(t_image)),
        t_image,
        np.ones(len(t_image), bool),
        pos,
        np.linalg.norm(pos, axis=1),
    )


def test_gps_goes_through_the_camera_pose() -> None:
    st = _station()
    gps = _gps(st)
    cam = gps_in_camera(gps, st)
    assert np.allclose(cam, _approach_cam(gps.t_s - OFFSET_S), atol=1e-4)


def test_interpolation_matches_hand_computation() -> None:
    st = _station()
    gps = _gps(st)
    cam = gps_in_camera(gps, st)
    t_img = np.array([0.0, 0.4, 10.01, 33.3333, 80.5])
    tr = _track(t_img)
    m = match_gps(tr, gps.t_s, cam, OFFSET_S)
    for i, t in enumerate(t_img):
        tq = t + OFFSET_S
        j = int(np.searchsorted(gps.t_s, tq)) - 1  # fix before
        a = (tq - gps.t_s[j]) / (gps.t_s[j + 1] - gps.t_s[j])
        want = (1 - a) * cam[j] + a * cam[j + 1]
        assert m.pos_true_m[i] == pytest.approx(want, abs=1e-9)
        # and the linear interpolation of a 5 Hz log of this gentle curve is within 2 cm
        assert np.linalg.norm(m.pos_true_m[i] - _approach_cam(np.array([t]))[0]) < 0.02


def test_times_outside_the_log_get_no_truth() -> None:
    q = interpolate_positions(
        np.array([-1.0, 0.5, 3.0]), np.array([0.0, 1.0, 2.0]), np.arange(9.0).reshape(3, 3)
    )
    assert np.isnan(q[0]).all() and np.isnan(q[2]).all()
    assert q[1] == pytest.approx([1.5, 2.5, 3.5])


def test_no_overlap_is_a_clear_error() -> None:
    st = _station()
    gps = _gps(st)
    with pytest.raises(InputError, match="does not cover"):
        match_gps(_track(np.linspace(0, 10, 50)), gps.t_s, gps_in_camera(gps, st), -500.0)


@pytest.mark.parametrize(
    ("scale", "noise_rel", "gps_noise"),
    [(1.0, 0.0, 0.0), (1.02, 0.01, 1.5)],
    ids=["exact", "biased-noisy"],
)
def test_clock_offset_is_recovered(scale: float, noise_rel: float, gps_noise: float) -> None:
    st = _station()
    gps = _gps(st, noise_m=gps_noise)
    t_img = np.arange(0.0, 90.0, 1 / 30.0)
    tr = _track(t_img, scale=scale, noise_rel=noise_rel)
    est = estimate_clock_offset(tr, gps.t_s, gps_in_camera(gps, st))
    tol = 0.005 if noise_rel == 0 else 0.06
    assert est.clock_offset_s == pytest.approx(OFFSET_S, abs=tol)
    assert est.range_scale == pytest.approx(scale, abs=0.005)


def test_clock_offset_survives_wild_points() -> None:
    """A quarter of the valid points locked on something else (30 % range errors)."""
    st = _station()
    gps = _gps(st, noise_m=1.5)
    t_img = np.arange(0.0, 90.0, 1 / 10.0)
    tr = _track(t_img, noise_rel=0.01)
    rng = np.random.default_rng(4)
    wild = rng.random(len(t_img)) < 0.25
    pos = tr.pos_m.copy()
    pos[wild] *= rng.choice([0.7, 1.3], size=(int(wild.sum()), 1))
    tr = Track(tr.frame, tr.t_s, tr.valid, pos, np.linalg.norm(pos, axis=1))
    est = estimate_clock_offset(tr, gps.t_s, gps_in_camera(gps, st))
    assert est.clock_offset_s == pytest.approx(OFFSET_S, abs=0.1)


def test_clock_offset_needs_enough_points() -> None:
    st = _station()
    gps = _gps(st)
    tr = _track(np.linspace(0, 1, 5))
    with pytest.raises(InputError, match="need >= 10"):
        estimate_clock_offset(tr, gps.t_s, gps_in_camera(gps, st))


def test_frame_join_uses_only_common_frames() -> None:
    truth = FrameTruth(
        np.array([0, 1, 2, 3]),
        np.arange(4) / 30,
        np.ones((4, 3)) * 100,
        np.full(4, 173.2),
        np.array([True, True, False, True]),
    )
    pos = np.ones((2, 3)) * 101
    track = Track(
        np.array([1, 3]),
        np.array([1, 3]) / 30,
        np.array([True, False]),
        pos,
        np.linalg.norm(pos, axis=1),
    )
    m = match_frames(track, truth)
    assert m.t_s == pytest.approx([1 / 30, 3 / 30])
    assert list(m.detected) == [True, False]
    bad = Track(np.array([9]), np.array([0.3]), np.array([True]), pos[:1], np.array([1.0]))
    with pytest.raises(InputError, match="no frame"):
        match_frames(bad, truth)


def test_gps_log_shorter_than_the_track() -> None:
    st = _station()
    gps = _gps(st)
    short_t = gps.t_s[:10]  # 2 s of GPS for a 90 s track
    tr = _track(np.arange(0.0, 90.0, 0.5))
    with pytest.raises(InputError, match="shorter than half the track"):
        estimate_clock_offset(tr, short_t, gps_in_camera(gps, st)[:10])
