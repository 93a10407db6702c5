"""bench_tracking's figures over several seeds: one seed is one cloud field, noise and path,
and a chain change that helps on one seed often hurts on another (docs/core.md, session 5).

    .venv/bin/python bench/bench_seeds.py [--work DIR] [--seeds 1,2,3,4] [--only approach]
        [--codec mp4v|h264|... [--bitrate-mbps X]] [--no-sun] [--heading aircraft|paper]
        [--smooth] [--background chain|ideal]

Each seed is rendered once into WORK/seed<N>/<scenario> (bench_tracking's renders, reused
while the scenario definition and codec are unchanged; keep one WORK per codec), run through
the whole chain, and scored as bench_tracking scores it. Printed per scenario: one row per
seed and their mean: < 300 m range RMSE, 300-800 m mean |range error|, 300-800 m detection
rate, valid rows, wild valid rows (> 20 % off), the 2-sigma coverage (range / 3-D) and the valid
rows whose 3-D error exceeds their protection level (over PL: integrity failures).
--smooth scores the offline smoothed track (bench_tracking --smooth, `track --smooth`).
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import bench_tracking as bt  # noqa: E402

from service.sim.encode import CODECS, video_spec  # noqa: E402


def _cells(run: bt.Run) -> list[float]:
    def band(name: str, key: str) -> float:
        v = bt._get(run, name, key)
        return math.nan if v is None else v

    return [
        band("<300", "range_rmse_m"),
        band("300-800", "range_mean_abs_pct"),
        band("300-800", "detection_rate"),
        float(run.n_valid),
        float(run.wild_valid),
        run.cover2,
        run.cover2_3d,
        float(run.over_pl),
    ]


HEADER = "seed    <300 m   300-800 m  det 300-800  valid  wild  2sig range / 3D  over PL"


def _row(label: str, c: list[float]) -> str:
    return (
        f"{label:>6} {c[0]:7.3f} m {c[1]:8.3f} % {c[2]:10.2f} {c[3]:8.0f} {c[4]:5.0f}"
        f"   {c[5]:.2f} / {c[6]:.2f}    {c[7]:5.0f}"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--work", default=str(Path(tempfile.gettempdir()) / "runway-bench-seeds"))
    ap.add_argument("--seeds", default="1,2,3,4", help="comma-separated seeds")
    ap.add_argument("--only", default="approach", help="comma-separated scenarios")
    ap.add_argument("--codec", choices=CODECS, default="mp4v", help="video codec of the renders")
    ap.add_argument("--bitrate-mbps", type=float, default=None, help="h264/h265 bit rate")
    ap.add_argument("--no-sun", action="store_true", help="as bench_tracking --no-sun")
    ap.add_argument("--heading", choices=("aircraft", "paper"), default="aircraft")
    ap.add_argument("--smooth", action="store_true", help="as bench_tracking --smooth")
    ap.add_argument("--hfov-deg", type=bt._hfov_deg, default=None,
                    help="as bench_tracking --hfov-deg")  # fmt: skip
    ap.add_argument("--background", choices=("chain", "ideal"), default="chain",
                    help="as bench_tracking --background")  # fmt: skip
    args = ap.parse_args(argv)
    try:
        seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    except ValueError:
        ap.error(f"--seeds must be whole numbers separated by commas, got {args.seeds!r}")
    names = [n for n in args.only.split(",") if n]
    for name in names:
        if name not in bt.SCENARIOS:
            ap.error(f"unknown scenario {name!r}: expected one of {', '.join(bt.SCENARIOS)}")
    video = video_spec(args.codec, args.bitrate_mbps)
    table: dict[str, list[tuple[int, list[float]]]] = {n: [] for n in names}
    runs: dict[str, list[bt.Run]] = {n: [] for n in names}
    for seed in seeds:
        flags = ["--seed", str(seed), "--codec", args.codec, "--heading", args.heading,
                 "--background", args.background]  # fmt: skip
        if args.bitrate_mbps is not None:
            flags += ["--bitrate-mbps", str(args.bitrate_mbps)]
        if args.no_sun:
            flags.append("--no-sun")
        if args.smooth:
            flags.append("--smooth")
        if args.hfov_deg is not None:
            flags += ["--hfov-deg", str(args.hfov_deg)]
        run_args = bt.build_parser().parse_args(flags)
        work = Path(args.work) / f"seed{seed}"
        work.mkdir(parents=True, exist_ok=True)
        for name in names:
            run = bt.run_scenario(name, run_args, work, video)
            table[name].append((seed, _cells(run)))
            runs[name].append(run)
    sun = "no sun" if args.no_sun else "the scenario's sun"
    kind = "offline smoothed track (--smooth)" if args.smooth else "causal track"
    lens = "" if args.hfov_deg is None else f", HFOV {args.hfov_deg:g} deg"
    if args.background == "ideal":
        lens += ", ideal background (what-if)"
    print(f"codec {args.codec}, heading model {args.heading}, {sun}, seeds {args.seeds}, "
          f"{kind}{lens}")  # fmt: skip
    for name in names:
        print(f"\n{name}\n{HEADER}")
        rows = table[name]
        for seed, c in rows:
            print(_row(str(seed), c))
        mean = [sum(c[k] for _, c in rows) / len(rows) for k in range(8)]
        for k in (3, 4, 7):
            mean[k] = sum(c[k] for _, c in rows)
        print(_row("mean", mean) + "   (valid, wild and over PL: totals)")
        print(bt.pooled_coverage(runs[name]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
