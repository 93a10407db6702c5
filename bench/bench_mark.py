"""Paper A study and timing: prints the depression-angle table of docs/mark_range.md and the
per-view time of rendering, measuring and solving.

    .venv/bin/python bench/bench_mark.py
"""

from __future__ import annotations

import math
import time

import cv2
import numpy as np

from service.mark.exact import solve_exact
from service.mark.measure import measure_mark
from service.mark.render import render_mark
from service.mark.study import (
    PITCH_ERROR_DEG,
    SPAN_GOAL_PX,
    run_study,
    scenario_grid,
    study_cameras,
    summarise,
    true_span_px,
)


def _fmt(pair: tuple[float, float], digits: int) -> str:
    med, mx = pair
    if math.isnan(med):
        return "-"
    return f"{med:.{digits}f} / {mx:.{digits}f}"


def print_table() -> None:
    t0 = time.perf_counter()
    rows = run_study()
    dt = time.perf_counter() - t0
    print(
        "| depression (deg) | views | found | span >= 20 px | paper theta err (deg) "
        "| paper GR err (%) | asin(y/x) GR err (%) | exact GR err (%) "
        "| exact GR err, span >= 20 px (%) | exact theta err (deg) | h from D err (%) "
        f"| exact GR err, pitch off by {PITCH_ERROR_DEG:g} deg (%) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for s in summarise(rows):
        print(
            f"| {s.depression_deg:g} | {s.views} | {s.found} | {s.views_span_ge_goal} "
            f"| {_fmt(s.paper_theta_err_deg, 2)} | {_fmt(s.paper_gr_err_pct, 1)} "
            f"| {_fmt(s.asin_gr_err_pct, 1)} | {_fmt(s.exact_gr_err_pct, 3)} "
            f"| {_fmt(s.exact_gr_err_pct_span_ge_goal, 3)} | {_fmt(s.exact_theta_err_deg, 4)} "
            f"| {_fmt(s.altitude_from_d_err_pct, 2)} "
            f"| {_fmt(s.exact_gr_err_pct_pitch_error, 2)} |"
        )
    big = [r for r in rows if r.true_span_px >= SPAN_GOAL_PX]
    worst = max(
        (abs(r.exact_gr_err_pct) for r in big if r.exact_gr_err_pct is not None), default=math.nan
    )
    missed = sum(not r.found for r in big)
    print(
        f"\n{len(rows)} views in view ({len(big)} with span >= {SPAN_GOAL_PX:g} px, "
        f"{missed} of them not found); worst exact GR error at span >= 20 px: {worst:.3f} %; "
        f"study time {dt:.1f} s"
    )


def print_robustness() -> None:
    """Exact GR on every third view with span >= 20 px, under blur, noise and a left-to-right
    ground brightness gradient (grey levels across the image)."""
    cams = study_cameras()
    rng = np.random.default_rng(0)
    for blur, noise, gradient in (
        (0.0, 2.0, 0.0),
        (1.0, 6.0, 0.0),
        (1.5, 10.0, 0.0),
        (1.0, 6.0, 60.0),
    ):
        errs: list[float] = []
        views = missed = 0
        for sc in scenario_grid(cams):
            cam = cams[sc.camera_name]
            span = true_span_px(cam, sc)
            if sc.seed % 3 or span is None or span < SPAN_GOAL_PX:
                continue
            views += 1
            img = render_mark(cam, sc.scene, sc.attitude).astype(np.float64)
            if blur > 0.0:
                img = np.asarray(cv2.GaussianBlur(img, (0, 0), blur), dtype=np.float64)
            img = img + np.linspace(0.0, gradient, img.shape[1])[None, :]
            img = img + rng.normal(0.0, noise, img.shape)
            m = measure_mark(np.clip(img, 0, 255).astype(np.uint8))
            if m is None:
                missed += 1
                continue
            ex = solve_exact(cam, m.contour_uv, sc.attitude, sc.scene.altitude_m)
            errs.append(abs(ex.gr_m / sc.scene.gr_m - 1.0) * 100.0)
        print(
            f"blur {blur:g} px, noise {noise:g}, gradient {gradient:g}: {views} views, "
            f"{missed} not found, exact GR error median {np.median(errs):.3f} % "
            f"max {max(errs):.3f} %"
        )


def print_timing(n: int = 40) -> None:
    cams = study_cameras()
    scenarios = [s for s in scenario_grid(cams) if s.depression_deg == 30.0][:n]
    t_render = t_measure = t_exact = 0.0
    count = 0
    for sc in scenarios:
        cam = cams[sc.camera_name]
        t0 = time.perf_counter()
        img = render_mark(cam, sc.scene, sc.attitude, noise_sigma=2.0, seed=sc.seed)
        t1 = time.perf_counter()
        m = measure_mark(img)
        t2 = time.perf_counter()
        if m is None:
            continue
        solve_exact(cam, m.contour_uv, sc.attitude, sc.scene.altitude_m, sc.scene.diameter_m)
        t3 = time.perf_counter()
        t_render += t1 - t0
        t_measure += t2 - t1
        t_exact += t3 - t2
        count += 1
    print(
        f"per 640x480 view over {count} views: render {1e3 * t_render / count:.1f} ms, "
        f"measure {1e3 * t_measure / count:.1f} ms, exact solve {1e3 * t_exact / count:.2f} ms"
    )


if __name__ == "__main__":
    print_table()
    print()
    print_robustness()
    print_timing()
