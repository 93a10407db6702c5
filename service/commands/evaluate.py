"""`runway-tracker evaluate --track TRACK.csv --truth TRUTH --out DIR`: paper B's tables."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from service.evaluation.run import evaluate, write_outputs
from service.evaluation.tables import format_table


def register(subparsers: Any) -> None:
    p: argparse.ArgumentParser = subparsers.add_parser(
        "evaluate",
        help="compare a camera track with truth (truth.csv, gps.csv or a .tlog)",
        description=(
            "Per range band (<300, 300-800, 800-1500, 1500-2500, <2000 m, all): mean error, "
            "RMSE and STD per camera axis, range RMSE, mean |range error| %%, detection rate "
            "and the rate of points off by more than 20 %% of range. GPS truth goes through "
            "the surveyed camera pose and is interpolated linearly to the image times."
        ),
    )
    p.add_argument("--track", required=True, type=Path, help="track CSV from `track`")
    p.add_argument("--truth", required=True, type=Path,
                   help="truth.csv (simulator), gps.csv or flight.tlog")  # fmt: skip
    p.add_argument("--camera-pose", type=Path, default=None,
                   help="station YAML: the surveyed camera pose (for GPS truth)")  # fmt: skip
    p.add_argument("--camera", type=Path, default=None,
                   help="camera file: with GPS truth, count only frames where the aircraft "
                        "projects inside the image as visible")  # fmt: skip
    p.add_argument("--clock-offset", type=float, default=None, metavar="S",
                   help="GPS clock minus image clock, seconds (default: estimated)")  # fmt: skip
    p.add_argument("--measurements", action="store_true",
                   help="score the raw per-frame measurements (meas_x_m, meas_y_m, meas_z_m, "
                        "meas_range_m) instead of the filtered track")  # fmt: skip
    p.add_argument("--out", required=True, type=Path, help="output folder for plots and CSV")
    p.add_argument("--json", type=Path, default=None, metavar="FILE",
                   help='also write {"bands": {...}} to FILE')  # fmt: skip
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    ev = evaluate(
        args.track,
        args.truth,
        pose_path=args.camera_pose,
        clock_offset_s=args.clock_offset,
        camera_path=args.camera,
        measurements=args.measurements,
    )
    write_outputs(ev, args.out, args.json, title=args.track.stem)
    if ev.offset_estimate is not None:
        e = ev.offset_estimate
        print(f"clock offset (GPS - image) estimated: {e.clock_offset_s:+.3f} s "
              f"(range scale {e.range_scale:.4f}, {e.n_used} points)")  # fmt: skip
    elif ev.clock_offset_s is not None:
        print(f"clock offset (GPS - image): {ev.clock_offset_s:+.3f} s (given)")
    print(format_table(ev.bands))
    print(f"-> {args.out}")
    return 0
