"""What the approach filter can make of fixes whose error is partly slow (no video).

    .venv/bin/python bench/bench_filter_limit.py [--span-sigma-px 0.7] [--slow-frac 0,0.3,0.6]
        [--tau-s 0.5,1.5,3] [--runs 8]

A straight approach at 30 m/s from 1000 m to 100 m, 30 fixes a second, 8.5 m wingspan,
f = 3630 px (the simulator's 720p camera). Each fix's inverse range is 1 / R + c + white:
c a first-order Gauss-Markov error (correlation time tau, sd slow_frac x the span error's,
so a share slow_frac^2 of its variance; the rest white), bearings with 0.3 px of white
noise; each fix reports the whole span sigma, as the chain's fixes do. The track is
service.tracking.filter's ApproachFilter (heading correction off), scored from 5 s on:
< 300 m range RMSE, 300-800 m mean |range error| and the share of frames with the truth
inside the filter's own 2-sigma, mean over the runs.

The chain's fixes have a slow part of a third to a half of their variance (slow_frac
0.55-0.7) with 1-2 s of correlation (bench/bench_seeds_errors.py); this bench says how far
the filter alone can take such fixes, and so how much of a band's error is the
measurement's.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from service.tracking.filter import ApproachFilter, measurement_jacobian
from service.tracking.output import CameraFix
from service.tracking.tracker import TrackState

FPS = 30.0
F_PX = 3630.0
WINGSPAN_M = 8.5
BEARING_SIGMA_PX = 0.3
START_M = np.array([-50.0, -20.0, 1000.0])
VEL_MPS = np.array([1.0, 0.5, -30.0])
SETTLE_S = 5.0


def fix_at(
    t_s: float,
    pos_m: np.ndarray,
    slow_rho: float,
    gen: np.random.Generator,
    sig: tuple[float, float],
) -> CameraFix:
    """The fix of the aircraft at pos_m: inverse range + slow error + white, noisy bearings.

    sig: (white inverse-range sigma, the whole inverse-range sigma the fix reports), 1 / m."""
    white_rho, total_rho = sig
    sb = BEARING_SIGMA_PX / F_PX
    rho = 1.0 / float(np.linalg.norm(pos_m)) + slow_rho + white_rho * gen.normal()
    d = np.array(
        [pos_m[0] / pos_m[2] + sb * gen.normal(), pos_m[1] / pos_m[2] + sb * gen.normal(), 1.0]
    )
    p = d / float(np.linalg.norm(d)) / rho
    j_inv = np.linalg.inv(measurement_jacobian(p))
    cov = j_inv @ np.diag([sb * sb, sb * sb, total_rho * total_rho]) @ j_inv.T
    return CameraFix(t_s, p, cov, 1.0 / rho, total_rho / rho**2)


def one_run(
    filt: ApproachFilter,
    span_sigma_px: float,
    slow_frac: float,
    tau_s: float,
    seed: int,
    reported_sigma_px: float | None = None,
) -> np.ndarray:
    """(n, 3): true range, range error, the filter's range 1-sigma, per frame after SETTLE_S.

    reported_sigma_px: the span sigma the fixes report (None: the true one)."""
    gen = np.random.default_rng(seed)
    total = span_sigma_px / (F_PX * WINGSPAN_M)
    told = total if reported_sigma_px is None else reported_sigma_px / (F_PX * WINGSPAN_M)
    slow_sigma, white = slow_frac * total, math.sqrt(max(0.0, 1.0 - slow_frac**2)) * total
    slow = slow_sigma * gen.normal()
    phi = math.exp(-1.0 / FPS / tau_s)
    track: TrackState | None = None
    rows = []
    for k in range(int(30.0 * FPS)):
        t = k / FPS
        pos = START_M + VEL_MPS * t
        slow = phi * slow + math.sqrt(1.0 - phi * phi) * slow_sigma * gen.normal()
        track = filt.advance(track, fix_at(t, pos, slow, gen, (white, told)), t)
        if track is None or t < SETTLE_S:
            continue
        est = track.x[:3]
        u = est / float(np.linalg.norm(est))
        rng = float(np.linalg.norm(pos))
        rows.append(
            (rng, float(np.linalg.norm(est)) - rng, math.sqrt(float(u @ track.p[:3, :3] @ u)))
        )
    return np.array(rows)


def score(rows: np.ndarray) -> tuple[float, float, float]:
    """(< 300 m range RMSE m, 300-800 m mean |range error| %, 2-sigma coverage 100-800 m)."""
    rng, err, sig = rows[:, 0], rows[:, 1], rows[:, 2]
    near = (rng >= 100.0) & (rng < 300.0)
    mid = (rng >= 300.0) & (rng < 800.0)
    return (
        math.sqrt(float(np.mean(err[near] ** 2))),
        100.0 * float(np.mean(np.abs(err[mid]) / rng[mid])),
        float(np.mean(np.abs(err) <= 2.0 * sig)),
    )


def _floats(text: str, name: str, ap: argparse.ArgumentParser) -> list[float]:
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        ap.error(f"{name} must be numbers separated by commas, got {text!r}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--span-sigma-px", type=float, default=0.7, help="span error sd per fix")
    ap.add_argument("--slow-frac", default="0,0.3,0.6", help="slow share of the error's sd")
    ap.add_argument("--tau-s", default="0.5,1.5,3", help="correlation times of the slow part")
    ap.add_argument("--runs", type=int, default=8, help="runs (seeds) per cell")
    ap.add_argument(
        "--reported-sigma-px",
        type=float,
        default=None,
        help="the span sigma the fixes report (default: the true one)",
    )
    args = ap.parse_args(argv)
    fracs = _floats(args.slow_frac, "--slow-frac", ap)
    taus = _floats(args.tau_s, "--tau-s", ap)
    if not args.span_sigma_px > 0.0 or args.runs < 1 or any(not 0.0 <= f < 1.0 for f in fracs):
        ap.error("--span-sigma-px must be > 0, --runs >= 1 and each --slow-frac in [0, 1)")
    if args.reported_sigma_px is not None and not args.reported_sigma_px > 0.0:
        ap.error(f"--reported-sigma-px must be > 0, got {args.reported_sigma_px}")
    if any(not t > 0.0 for t in taus):
        ap.error("each --tau-s must be > 0")
    filt = ApproachFilter(heading=False)
    told = "the true one" if args.reported_sigma_px is None else f"{args.reported_sigma_px} px"
    print(
        f"span sigma {args.span_sigma_px} px per fix (reported: {told}), {args.runs} runs per "
        f"cell, ApproachFilter q_along {filt.q_along_m2ps3} q_cross {filt.q_cross_m2ps3}"
    )
    print(" slow frac  tau s   < 300 m RMSE   300-800 m mean |err|   2-sigma coverage")
    for frac in fracs:
        for tau in taus if frac > 0.0 else taus[:1]:
            cells = np.array(
                [
                    score(one_run(filt, args.span_sigma_px, frac, tau, s, args.reported_sigma_px))
                    for s in range(args.runs)
                ]
            )
            m = cells.mean(axis=0)
            tau_txt = f"{tau:5.1f}" if frac > 0.0 else "    -"
            print(f"{frac:10.2f}  {tau_txt}   {m[0]:10.3f} m   {m[1]:17.3f} %   {m[2]:14.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
