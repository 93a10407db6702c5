"""Yaw from the fin between the wing tips, and the filter's crab estimate built on it."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest

from service.tracking.filter import ApproachFilter
from service.tracking.heading import yaw_from_fin
from service.tracking.output import CameraFix, TrackStatus

from ._approach import fixes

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


def _crabbed(fix: CameraFix, yaw_rad: float, rng: np.random.Generator) -> CameraFix:
    """The fix a crabbed aircraft gives: range too long by 1 / cos(yaw), plus the image yaw."""
    k = 1.0 / math.cos(yaw_rad)
    return dataclasses.replace(
        fix, pos_cam_m=fix.pos_cam_m * k, cov_cam_m2=fix.cov_cam_m2 * k * k,
        range_m=fix.range_m * k, sigma_range_m=fix.sigma_range_m * k,
        yaw_img_rad=yaw_rad + float(rng.normal(0.0, math.radians(0.7))),
        sigma_yaw_img_rad=math.radians(0.7),
    )  # fmt: skip


def test_image_yaw_removes_the_crab_error() -> None:
    rng = np.random.default_rng(4)
    yaw = math.radians(20.0)
    seq = [(t, p, _crabbed(f, yaw, rng)) for t, p, f in fixes(450, r0_m=500.0, seed=9)]
    errs: dict[bool, list[float]] = {True: [], False: []}
    for use_img in (True, False):
        filt = ApproachFilter()
        track = None
        for t, p, f in seq:
            fx = f if use_img else dataclasses.replace(f, yaw_img_rad=None)
            track = filt.advance(track, fx, t)
            if t > 5.0:
                assert track is not None and track.status == TrackStatus.CONFIRMED
                errs[use_img].append(float(np.linalg.norm(track.x[:3]) - np.linalg.norm(p)))
    rmse_img = math.sqrt(float(np.mean(np.square(errs[True]))))
    rmse_none = math.sqrt(float(np.mean(np.square(errs[False]))))
    assert rmse_none > 5.0  # 1 / cos(20 deg) - 1 = 6 % of ~300 m
    assert rmse_img < 0.1 * rmse_none
