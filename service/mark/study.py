"""The depression-angle study: paper A's equations on the image measurement vs the exact
camera-model solution vs truth, on rendered views of a mark.

`scenario_grid()` spans depression angles 3-80 deg, altitudes 20-300 m, four attitudes and two
cameras; `run_scenario()` renders one view, measures it and solves it both ways;
`summarise()` groups the rows by depression angle. Used by bench/bench_mark.py (which prints
the table in docs/mark_range.md) and by the unit test of the <= 1 % goal.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from calibration.camera_file import CameraIntrinsics
from service.errors import InputError
from service.mark.attitude import Attitude
from service.mark.equations import solve_paper
from service.mark.exact import solve_exact
from service.mark.measure import MeasureParams, fit_ellipse, measure_mark
from service.mark.render import MarkScene, project_rim, render_mark

DEPRESSIONS_DEG = (3.0, 5.0, 10.0, 15.0, 20.0, 30.0, 45.0, 60.0, 70.0, 80.0)
ALTITUDES_M = (20.0, 50.0, 100.0, 200.0, 300.0)
# (pitch, roll, yaw) in degrees; the third is the paper's worked-example attitude
ATTITUDES_DEG = ((0.0, 0.0, 0.0), (5.0, 0.0, 0.0), (10.0, 5.0, 5.0), (-3.0, -10.0, -8.0))
MARK_DIAMETER_M = 10.0
NOISE_SIGMA = 2.0
SPAN_GOAL_PX = 20.0
VIEW_MARGIN_PX = 2.0
PITCH_ERROR_DEG = 0.2  # an attitude error typical of a small AHRS, for the sensitivity column


def study_cameras() -> dict[str, CameraIntrinsics]:
    """The paper's 640x480 monochrome camera, wide with barrel distortion and narrow."""
    return {
        "wide50": CameraIntrinsics.from_fov(640, 480, 50.0, np.array([-0.12, 0.03, 0, 0, 0])),
        "narrow15": CameraIntrinsics.from_fov(640, 480, 15.0),
    }


@dataclass(frozen=True, slots=True)
class Scenario:
    camera_name: str
    depression_deg: float
    altitude_m: float
    attitude: Attitude
    scene: MarkScene
    seed: int


@dataclass(frozen=True, slots=True)
class StudyRow:
    """One rendered view. Errors are signed, in % of truth or degrees; None = no answer."""

    scenario: Scenario
    true_span_px: float
    found: bool
    quality: float
    paper_gr_err_pct: float | None
    paper_theta_err_deg: float | None
    asin_gr_err_pct: float | None
    exact_gr_err_pct: float | None
    exact_sr_err_pct: float | None
    exact_theta_err_deg: float | None
    exact_bearing_err_deg: float | None
    altitude_from_d_err_pct: float | None
    exact_gr_err_pct_pitch_error: float | None


def scenario_grid(cameras: dict[str, CameraIntrinsics]) -> Iterator[Scenario]:
    """Every camera x depression x altitude x attitude; the camera tilt points the view at
    the mark (the mark sits about 20 % of the half field of view off the image centre)."""
    seed = 0
    for cam_name, cam in cameras.items():
        off_v = 0.2 * math.radians(cam.vfov_deg) / 2.0
        off_h = 0.2 * math.radians(cam.hfov_deg) / 2.0
        for dep in DEPRESSIONS_DEG:
            for h in ALTITUDES_M:
                for pitch, roll, yaw in ATTITUDES_DEG:
                    tilt = min(math.radians(dep + pitch) - off_v, math.radians(89.0))
                    att = Attitude(math.radians(pitch), math.radians(roll), math.radians(yaw), tilt)
                    gr = h / math.tan(math.radians(dep))
                    scene = MarkScene(gr, math.radians(yaw) + off_h, h, MARK_DIAMETER_M)
                    seed += 1
                    yield Scenario(cam_name, dep, h, att, scene, seed)


def _pct(value: float, truth: float) -> float:
    return 100.0 * (value - truth) / truth


def true_span_px(cam: CameraIntrinsics, sc: Scenario) -> float | None:
    """Major axis (px) of the projected rim, or None if the rim is not fully in view."""
    try:
        rim = project_rim(cam, sc.scene, sc.attitude, 360)
    except InputError:
        return None
    w, h = cam.image_size_wh
    m = VIEW_MARGIN_PX
    if rim.min() < m or rim[:, 0].max() > w - 1 - m or rim[:, 1].max() > h - 1 - m:
        return None
    ell = fit_ellipse(rim)
    return None if ell is None else ell.major_px


def run_scenario(cam: CameraIntrinsics, sc: Scenario) -> StudyRow | None:
    """Render, measure and solve one view; None if the mark is not fully in view."""
    span = true_span_px(cam, sc)
    if span is None:
        return None
    att, scene = sc.attitude, sc.scene
    img = render_mark(cam, scene, att, noise_sigma=NOISE_SIGMA, seed=sc.seed)
    m = measure_mark(img, MeasureParams())
    if m is None:
        return StudyRow(sc, span, False, 0.0, *([None] * 9))
    paper = solve_paper(
        m.x_px,
        m.y_px,
        scene.altitude_m,
        pitch_rad=att.pitch_rad,
        roll_rad=att.roll_rad,
        yaw_rad=att.yaw_rad,
        diameter_m=scene.diameter_m,
    )
    ratio = min(m.y_px / m.x_px, 1.0)
    asin_gr = scene.altitude_m / math.tan(max(math.asin(ratio), 1e-9))
    ex = solve_exact(cam, m.contour_uv, att, scene.altitude_m, scene.diameter_m)
    alt_d = ex.altitude_from_diameter_m
    att_err = Attitude(
        att.pitch_rad + math.radians(PITCH_ERROR_DEG),
        att.roll_rad,
        att.yaw_rad,
        att.camera_tilt_rad,
    )
    try:
        ex_err: float | None = solve_exact(cam, m.contour_uv, att_err, scene.altitude_m).gr_m
    except InputError:  # the error tips part of the rim above the horizon
        ex_err = None
    bearing_err = (ex.approach_angle_rad - scene.bearing_rad + math.pi) % (2 * math.pi) - math.pi
    return StudyRow(
        scenario=sc,
        true_span_px=span,
        found=True,
        quality=m.quality,
        paper_gr_err_pct=_pct(paper.gr_m, scene.gr_m),
        paper_theta_err_deg=math.degrees(paper.theta_rad - scene.depression_rad),
        asin_gr_err_pct=_pct(asin_gr, scene.gr_m),
        exact_gr_err_pct=_pct(ex.gr_m, scene.gr_m),
        exact_sr_err_pct=_pct(ex.sr_m, scene.sr_m),
        exact_theta_err_deg=math.degrees(ex.theta_rad - scene.depression_rad),
        exact_bearing_err_deg=math.degrees(bearing_err),
        altitude_from_d_err_pct=None if alt_d is None else _pct(alt_d, scene.altitude_m),
        exact_gr_err_pct_pitch_error=None if ex_err is None else _pct(ex_err, scene.gr_m),
    )


def run_study(cameras: dict[str, CameraIntrinsics] | None = None) -> list[StudyRow]:
    cams = cameras if cameras is not None else study_cameras()
    rows = (run_scenario(cams[sc.camera_name], sc) for sc in scenario_grid(cams))
    return [r for r in rows if r is not None]


def _abs_stats(values: Iterable[float | None]) -> tuple[float, float]:
    v = np.abs(np.array([x for x in values if x is not None], dtype=np.float64))
    if v.size == 0:
        return math.nan, math.nan
    return float(np.median(v)), float(v.max())


@dataclass(frozen=True, slots=True)
class DepressionSummary:
    """Median and max |error| by depression angle over the views where the mark was found."""

    depression_deg: float
    views: int
    found: int
    views_span_ge_goal: int
    paper_theta_err_deg: tuple[float, float]
    paper_gr_err_pct: tuple[float, float]
    asin_gr_err_pct: tuple[float, float]
    exact_gr_err_pct: tuple[float, float]
    exact_gr_err_pct_span_ge_goal: tuple[float, float]
    exact_theta_err_deg: tuple[float, float]
    altitude_from_d_err_pct: tuple[float, float]
    exact_gr_err_pct_pitch_error: tuple[float, float]


def summarise(rows: list[StudyRow]) -> list[DepressionSummary]:
    out = []
    for dep in sorted({r.scenario.depression_deg for r in rows}):
        sel = [r for r in rows if r.scenario.depression_deg == dep]
        big = [r for r in sel if r.true_span_px >= SPAN_GOAL_PX]
        out.append(
            DepressionSummary(
                depression_deg=dep,
                views=len(sel),
                found=sum(r.found for r in sel),
                views_span_ge_goal=len(big),
                paper_theta_err_deg=_abs_stats(r.paper_theta_err_deg for r in sel),
                paper_gr_err_pct=_abs_stats(r.paper_gr_err_pct for r in sel),
                asin_gr_err_pct=_abs_stats(r.asin_gr_err_pct for r in sel),
                exact_gr_err_pct=_abs_stats(r.exact_gr_err_pct for r in sel),
                exact_gr_err_pct_span_ge_goal=_abs_stats(r.exact_gr_err_pct for r in big),
                exact_theta_err_deg=_abs_stats(r.exact_theta_err_deg for r in sel),
                altitude_from_d_err_pct=_abs_stats(r.altitude_from_d_err_pct for r in sel),
                exact_gr_err_pct_pitch_error=_abs_stats(
                    r.exact_gr_err_pct_pitch_error for r in sel
                ),
            )
        )
    return out
