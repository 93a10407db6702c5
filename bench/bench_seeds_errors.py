"""How the chain's span fixes err, from what bench_seeds / bench_tracking leave behind.

    .venv/bin/python bench/bench_seeds_errors.py [--work DIR] [--seeds 1,2,3,4]
        [--scenario approach]

Reads WORK/seed<N>/<scenario>/fixes.npz (the fixes the chain measured, bench_tracking's
`_chain`), track_filter.csv (the measured tips) and truth.csv. Prints per seed:
- the span error of the fixes against truth (px; the truth's span over the fix's range
  ratio) by band: mean and sd;
- its correlation between frames k apart at 100-800 m (how much of it a filter cannot
  average out: a white error is uncorrelated from k = 1 on);
- each tip's error along the wing axis (px, + = outward) by 50 m of range at 300-800 m: when
  both move in or out together the span is off for as long, which no filter removes.

Run bench_seeds first (the same WORK, codec and seeds; the default WORK is bench_seeds'
default, which `make bench` fills just before); nothing is rendered here.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

BANDS_M = ((100.0, 300.0), (300.0, 500.0), (500.0, 800.0))
LAGS = (1, 2, 3, 5, 10, 20, 30, 45, 60, 90)


def _floats(rows: list[dict[str, str]], key: str) -> np.ndarray:
    out = np.full(len(rows), np.nan)
    for i, r in enumerate(rows):
        with contextlib.suppress(KeyError, ValueError):
            out[i] = float(r[key])
    return out


def span_errors(run: Path) -> tuple[np.ndarray, np.ndarray]:
    """(true range m, span error px) per frame; NaN where the frame has no span fix."""
    fx = np.load(run / "fixes.npz")
    with (run / "truth.csv").open(encoding="utf-8") as fh:
        truth = list(csv.DictReader(fh))
    n = min(len(truth), len(fx["rs"]))
    rng = _floats(truth, "range_m")[:n]
    span = _floats(truth, "span_px")[:n]
    meas = np.asarray(fx["rs"][:n, 0], dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        err = span * (rng / meas - 1.0)  # the fix's span is f b / range, the truth's f b / R
    return rng, err


def autocorr(err: np.ndarray, lag: int) -> float:
    """Correlation of err with itself lag frames later, over the pairs where both exist."""
    a, b = err[:-lag], err[lag:]
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 10:
        return math.nan
    return float(np.corrcoef(a[ok], b[ok])[0, 1])


def tip_errors(run: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(true range m, left tip, right tip error px along the wing, + = outward) per frame."""
    with (run / "truth.csv").open(encoding="utf-8") as fh:
        truth = list(csv.DictReader(fh))
    with (run / "track_filter.csv").open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    n = min(len(truth), len(rows))
    truth, rows = truth[:n], rows[:n]
    tl = np.stack([_floats(truth, "tip_left_u"), _floats(truth, "tip_left_v")], axis=1)
    tr = np.stack([_floats(truth, "tip_right_u"), _floats(truth, "tip_right_v")], axis=1)
    ml = np.stack([_floats(rows, "tip_l_u"), _floats(rows, "tip_l_v")], axis=1)
    mr = np.stack([_floats(rows, "tip_r_u"), _floats(rows, "tip_r_v")], axis=1)
    axis = tr - tl
    axis /= np.linalg.norm(axis, axis=1)[:, None]
    return (
        _floats(truth, "range_m"),
        -np.sum((ml - tl) * axis, axis=1),
        np.sum((mr - tr) * axis, axis=1),
    )


def report(run: Path, label: str) -> str:
    rng, err = span_errors(run)
    lines = [f"{label}: span error of the fixes against truth, px"]
    for lo, hi in BANDS_M:
        m = (rng >= lo) & (rng < hi) & np.isfinite(err)
        if m.any():
            lines.append(
                f"  {lo:4.0f}-{hi:4.0f} m  n {int(m.sum()):4d}  mean {np.mean(err[m]):+.3f}"
                f"  sd {np.std(err[m]):.3f}"
            )
    near = np.where((rng >= 100.0) & (rng < 800.0), err - np.nanmean(err), np.nan)
    acf = "  ".join(f"{k}: {autocorr(near, k):+.2f}" for k in LAGS)
    lines.append(f"  correlation k frames apart (100-800 m)  {acf}")
    if (run / "track_filter.csv").is_file():
        rng_t, left, right = tip_errors(run)
        lines.append("  tips along the wing, px (+ = outward): mean left / right / span")
        for lo in range(300, 800, 50):
            m = (rng_t >= lo) & (rng_t < lo + 50) & np.isfinite(left) & np.isfinite(right)
            if m.sum() >= 3:
                lines.append(
                    f"  {lo:4d}-{lo + 50:4d} m  n {int(m.sum()):3d}  {np.mean(left[m]):+.2f}"
                    f" / {np.mean(right[m]):+.2f} / {np.mean(left[m] + right[m]):+.2f}"
                )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--work",
        default=str(Path(tempfile.gettempdir()) / "runway-bench-seeds"),
        help="bench_seeds' --work",
    )
    ap.add_argument("--seeds", default="1,2,3,4", help="comma-separated seeds")
    ap.add_argument("--scenario", default="approach")
    args = ap.parse_args(argv)
    try:
        seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    except ValueError:
        ap.error(f"--seeds must be whole numbers separated by commas, got {args.seeds!r}")
    for seed in seeds:
        run = Path(args.work) / f"seed{seed}" / args.scenario
        if not (run / "fixes.npz").is_file() or not (run / "truth.csv").is_file():
            print(
                f"{run}: no fixes.npz or truth.csv (run bench/bench_seeds.py --work "
                f"{args.work} --seeds {seed} --only {args.scenario} first)",
                file=sys.stderr,
            )
            return 2
        print(report(run, f"seed {seed}"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
