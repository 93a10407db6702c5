"""Yaw from the fin between the wing tips, and the filter's crab estimate built on it."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest

from service.tracking.filter import ApproachFilter, FilterTrack
from service.tracking.heading import (
    _solve_fin_yaw,
    fin_offset_ratio,
    heading_correction,
    yaw_from_fin,
)
from service.tracking.output import CameraFix, TrackStatus

from ._approach import fixes, true_pos

B_M, ARM_M = 8.5, 3.83


def _silhouette(
    yaw_deg: float, span_px: float = 150.0, bank_deg: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """(h, w) difference image of a head-on aircraft: wing line, a broad prop dome offset
    the other way, and a narrow fin offset by span * tan(yaw) * arm / b."""
    img = np.zeros((240, 320), np.float32)
    c = np.array([160.0, 130.0])
    t = math.sin(math.radians(yaw_deg))  # offsets scale with the unforeshortened span
    e = np.array([math.cos(math.radians(bank_deg)), math.sin(math.radians(bank_deg))])
    up = np.array([e[1], -e[0]])
    half = 0.5 * span_px * math.cos(math.radians(yaw_deg))
    p0, p1 = c - half * e, c + half * e

    def pt(v: np.ndarray) -> tuple[int, int]:
        return round(float(v[0])), round(float(v[1]))

    cv2.line(img, pt(p0), pt(p1), 40.0, 2)
    dome = c - (t * 2.35 / B_M) * span_px * e - 0.02 * span_px * up
    cv2.circle(img, pt(dome), round(0.09 * span_px), 40.0, -1)
    fin_top = c + (t * ARM_M / B_M) * span_px * e + 0.105 * span_px * up
    fin_foot = c + (t * ARM_M / B_M) * span_px * e
    cv2.line(img, pt(fin_foot), pt(fin_top), 40.0, 2)
    return img, np.array([p0, p1])


@pytest.mark.parametrize("yaw_deg", [-15.0, 0.0, 10.0, 20.0])
def test_recovers_the_yaw_from_the_fin_offset(yaw_deg: float) -> None:
    diff, tips = _silhouette(yaw_deg)
    got = yaw_from_fin(diff, (0, 0), tips, 2.0, B_M, ARM_M)
    assert got is not None
    assert math.degrees(got.yaw_rel_los_rad) == pytest.approx(yaw_deg, abs=1.0)
    assert 0.0 < got.sigma_rad < math.radians(2.0)


def test_bank_does_not_fool_it() -> None:
    diff, tips = _silhouette(15.0, bank_deg=4.0)
    got = yaw_from_fin(diff, (0, 0), tips, 2.0, B_M, ARM_M)
    assert got is not None
    assert math.degrees(got.yaw_rel_los_rad) == pytest.approx(15.0, abs=1.5)


def test_origin_offsets_the_patch() -> None:
    diff, tips = _silhouette(12.0)
    patch = diff[40:, 30:]
    got = yaw_from_fin(patch, (30, 40), tips, 2.0, B_M, ARM_M)
    assert got is not None
    assert math.degrees(got.yaw_rel_los_rad) == pytest.approx(12.0, abs=1.0)


@pytest.mark.parametrize("case", ["tiny", "no-fin", "nan-tips", "zero-noise", "blank", "bad-shape"])
def test_none_when_the_image_shows_no_fin(case: str) -> None:
    diff, tips = _silhouette(10.0)
    noise = 2.0
    if case == "tiny":
        tips = np.array([[100.0, 100.0], [108.0, 100.0]])
    elif case == "no-fin":
        diff = np.zeros_like(diff)
        cv2.line(diff, (60, 130), (260, 130), 40.0, 2)
    elif case == "nan-tips":
        tips = np.full((2, 2), np.nan)
    elif case == "zero-noise":
        noise = 0.0
    elif case == "blank":
        diff = np.zeros_like(diff)
    else:
        diff = diff[:, :, None]
    assert yaw_from_fin(diff, (0, 0), tips, noise, B_M, ARM_M) is None


def test_faint_cloud_residue_beside_the_fin_does_not_move_it() -> None:
    # Residue of a drifting cloud (a tenth of the aircraft's contrast, well above k sigma of
    # the noise) rises above the wing on the other side: only pixels with a fraction of the
    # aircraft's own contrast form the silhouette.
    diff, tips = _silhouette(18.0)
    cv2.rectangle(diff, (132, 105), (138, 131), 4.0, -1)
    got = yaw_from_fin(diff, (0, 0), tips, 0.5, B_M, ARM_M)
    assert got is not None
    assert math.degrees(got.yaw_rel_los_rad) == pytest.approx(18.0, abs=1.0)
    blind = yaw_from_fin(diff, (0, 0), tips, 0.5, B_M, ARM_M, contrast_frac=0.0)
    assert blind is not None and abs(math.degrees(blind.yaw_rel_los_rad) - 18.0) > 3.0


def test_a_column_running_on_above_the_aircraft_is_no_fin() -> None:
    # The edge of a stale background patch, as dark as the aircraft, joined to the wing
    # beside the fuselage and running up out of the fin's window (held-out approach seed 9,
    # session 15: read as a 26-32 deg crab). It is the narrowest, tallest peak, so without
    # the ceiling it would be taken for the fin; with it, no reading.
    diff, tips = _silhouette(0.0)
    cv2.line(diff, (185, 130), (185, 20), 40.0, 2)
    assert yaw_from_fin(diff, (0, 0), tips, 2.0, B_M, ARM_M) is None
    # A shorter column cut by the top of the patch: it is not known to end, no reading.
    cut, _ = _silhouette(0.0)
    cv2.line(cut, (185, 130), (185, 110), 40.0, 2)
    assert yaw_from_fin(cut[110:, :], (0, 110), tips, 2.0, B_M, ARM_M) is None
    # The same column ending within the window and inside the patch is a fin (one that
    # says 20 deg or so).
    got = yaw_from_fin(cut, (0, 0), tips, 2.0, B_M, ARM_M)
    assert got is not None and math.degrees(got.yaw_rel_los_rad) > 10.0


def test_tip_chord_in_the_span_is_allowed_for() -> None:
    # The measured span is b cos psi + c |sin psi|: tan psi = q b / (arm - |q| c).
    yaw, c = math.radians(20.0), 0.45
    span = 150.0 * (math.cos(yaw) + c / B_M * math.sin(yaw))
    q = ARM_M * math.sin(yaw) * 150.0 / B_M / span
    diff, tips = _silhouette(20.0)
    got0 = yaw_from_fin(diff, (0, 0), tips, 2.0, B_M, ARM_M)
    assert got0 is not None
    # the same fin offset over a longer span: with c the yaw comes out as before
    scale = span / (150.0 * math.cos(yaw))
    mid = tips.mean(axis=0)
    long_tips = mid + (tips - mid) * scale
    plain = yaw_from_fin(diff, (0, 0), long_tips, 2.0, B_M, ARM_M)
    chord = yaw_from_fin(diff, (0, 0), long_tips, 2.0, B_M, ARM_M, tip_chord_seen_m=c)
    assert plain is not None and chord is not None
    assert chord.yaw_rel_los_rad > plain.yaw_rel_los_rad
    assert math.tan(chord.yaw_rel_los_rad) == pytest.approx(
        q * B_M / (ARM_M - abs(q) * c), rel=0.06
    )


CRAB_RAD = math.radians(20.0)


def _crabbed(
    t_s: float, pos: np.ndarray, fix: CameraFix, rng: np.random.Generator, outlier: float = 0.0
) -> CameraFix:
    """The fix a steadily crabbed aircraft gives: its wing yawed by the crab from the
    perpendicular to its path, so the range is too long by 1 / cos(psi), psi = the path's
    yaw to the line of sight + the crab; and the image yaw (a fraction `outlier` of them
    wild, as when the fin detector latches onto something else)."""
    vel = true_pos(t_s + 1.0, 500.0) - true_pos(t_s, 500.0)
    geo = heading_correction(pos, vel, np.eye(3) * 1e-6)
    assert geo is not None
    psi = geo.yaw_rel_los_rad + CRAB_RAD
    k = 1.0 / math.cos(psi)
    yaw_img = psi + float(rng.normal(0.0, math.radians(0.7)))
    if rng.random() < outlier:
        yaw_img = float(rng.uniform(-0.6, 0.6))
    return dataclasses.replace(
        fix, pos_cam_m=fix.pos_cam_m * k, cov_cam_m2=fix.cov_cam_m2 * k * k,
        range_m=fix.range_m * k, sigma_range_m=fix.sigma_range_m * k,
        yaw_img_rad=yaw_img, sigma_yaw_img_rad=math.radians(0.7),
    )  # fmt: skip


def _range_errors(outlier: float, use_img: bool) -> list[float]:
    rng = np.random.default_rng(4)
    seq = [(t, p, _crabbed(t, p, f, rng, outlier)) for t, p, f in fixes(450, r0_m=500.0, seed=9)]
    filt = ApproachFilter()
    track = None
    errs = []
    for t, p, f in seq:
        fx = f if use_img else dataclasses.replace(f, yaw_img_rad=None)
        track = filt.advance(track, fx, t)
        if t > 5.0:
            assert track is not None and track.status == TrackStatus.CONFIRMED
            errs.append(float(np.linalg.norm(track.x[:3]) - np.linalg.norm(p)))
    return errs


def _rmse(errs: list[float]) -> float:
    return math.sqrt(float(np.mean(np.square(errs))))


def test_image_yaw_removes_the_crab_error() -> None:
    rmse_none = _rmse(_range_errors(0.0, use_img=False))
    assert rmse_none > 5.0  # 1 / cos(20 deg) - 1 = 6 % of ~300 m
    assert _rmse(_range_errors(0.0, use_img=True)) < 0.1 * rmse_none


def test_wild_image_yaws_do_not_move_the_crab() -> None:
    # A third of the image yaws anywhere within +-35 deg: the median of the recent ones
    # still holds the crab.
    rmse_none = _rmse(_range_errors(0.0, use_img=False))
    assert _rmse(_range_errors(0.33, use_img=True)) < 0.1 * rmse_none


def test_crab_carries_over_a_restart_and_its_sigma_is_reported() -> None:
    rng = np.random.default_rng(5)
    seq = [(t, p, _crabbed(t, p, f, rng)) for t, p, f in fixes(200, r0_m=500.0, seed=3)]
    filt = ApproachFilter(max_rejects=2)
    track = None
    for t, _p, f in seq[:150]:
        track = filt.advance(track, f, t)
    assert isinstance(track, FilterTrack) and track.crab_sigma_rad is not None
    assert math.degrees(track.crab_rad) == pytest.approx(20.0, abs=1.5)
    assert 0.0 < track.heading_sigma_frac < 0.05
    assert track.yaw_rel_los_rad is not None
    yaw_before = track.yaw_rel_los_rad
    # Fixes 30 % off: rejected twice, the track restarts on them with the crab it had.
    t0, _p0, f0 = seq[150]
    for j in range(2):
        t = t0 + j / 30.0
        bad = dataclasses.replace(f0, t_s=t, pos_cam_m=f0.pos_cam_m * (1.3 + 0.01 * j))
        track = filt.advance(track, bad, t)
    assert isinstance(track, FilterTrack) and track.status == TrackStatus.TENTATIVE
    # Taken to fly along the line of sight, its crab now the whole yaw, applied at once.
    assert track.yaw_rel_los_rad == pytest.approx(yaw_before, abs=math.radians(2.0))
    assert track.crab_applied_rad == pytest.approx(yaw_before, abs=math.radians(2.0))


@pytest.mark.parametrize("yaw_deg", [-18.0, -4.0, 6.0, 17.0, 25.0])
@pytest.mark.parametrize("range_m", [100.0, 250.0, 600.0])
def test_exact_fin_perspective_round_trips_and_tends_to_the_formula(
    yaw_deg: float, range_m: float
) -> None:
    yaw, c = math.radians(yaw_deg), 0.54
    q = fin_offset_ratio(yaw, range_m, B_M, ARM_M, c)
    got = _solve_fin_yaw(q, range_m, B_M, ARM_M, c)
    assert got is not None and got == pytest.approx(yaw, abs=1e-6)
    assert fin_offset_ratio(-yaw, range_m, B_M, ARM_M, c) == pytest.approx(-q)
    far = fin_offset_ratio(yaw, 1e7, B_M, ARM_M, c)
    s, co = math.sin(yaw), math.cos(yaw)
    assert far == pytest.approx(ARM_M * s / (B_M * co + c * abs(s)), rel=1e-5)
    # Nearer, the fin (behind the tips) shows less offset: the formula would read low.
    assert abs(q) < abs(far)


def test_applying_the_crab_rescales_the_track_and_carries_the_scale_error() -> None:
    # When the image crab is first applied, the whole track is re-scaled by g(new) / g(old);
    # how far it should move is known no better than the move itself, so the range sigma
    # after that frame covers it (it was ~0.3 % before).
    rng = np.random.default_rng(6)
    seq = [(t, p, _crabbed(t, p, f, rng)) for t, p, f in fixes(200, r0_m=500.0, seed=4)]
    filt = ApproachFilter()
    track = None
    for t, _p, f in seq:
        before = track
        track = filt.advance(track, f, t)
        assert isinstance(track, FilterTrack)
        if isinstance(before, FilterTrack) and before.crab_applied_rad != track.crab_applied_rad:
            break
    else:
        pytest.fail("the crab was never applied")
    assert before.crab_applied_rad == 0.0 and math.degrees(track.crab_applied_rad) > 15.0
    x_pred, p_pred = filt._predict(before, track.t_s)
    r_pred = float(np.linalg.norm(x_pred[:3]))
    u = x_pred[:3] / r_pred
    sig_before = math.sqrt(float(u @ p_pred[:3, :3] @ u))
    sig_after = math.sqrt(float(u @ track.p[:3, :3] @ u))
    move = abs(float(np.linalg.norm(track.x[:3])) / r_pred - 1.0)
    assert move > 0.02  # cos(20 deg): the range shrinks by ~5 %
    assert move * r_pred > 10.0 * sig_before
    # This frame's fix, not the re-scaled history, then says where the aircraft is.
    sig_fix = f.sigma_range_m * track.heading_factor
    assert sig_after > max(0.8 * sig_fix, 2.0 * sig_before)
