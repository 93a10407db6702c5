"""`runway-tracker simulate SCENARIO --out DIR`: render a video with exact truth."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

from service.errors import InputError
from service.sim.encode import CODECS, DEFAULT_BITRATE_MBPS, FILE_NAMES, video_spec
from service.sim.output import simulate_to_dir
from service.sim.scenario import SCENARIO_NAMES, make_scenario


def register(subparsers: Any) -> None:
    p: argparse.ArgumentParser = subparsers.add_parser(
        "simulate",
        help="render a simulated approach/departure video with truth, camera and GPS files",
        description=(
            "Render a scenario to DIR: video.mp4 (video.avi with --codec mjpeg or ffv1), "
            "camera.yaml, station.yaml, truth.csv, scenario.json, gps.csv, flight.tlog. "
            f"Scenarios: {', '.join(SCENARIO_NAMES)}."
        ),
    )
    p.add_argument("scenario", help=f"one of: {', '.join(SCENARIO_NAMES)}")
    p.add_argument("--out", required=True, type=Path, help="output folder (created)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument(
        "--frames",
        type=int,
        default=None,
        help="render only the first N frames (default: the whole scenario)",
    )
    p.add_argument("--fps", type=float, default=None, help="frame rate (default 30)")
    p.add_argument("--wingspan-m", type=float, default=None, help="wingspan (default 8.5 m)")
    p.add_argument(
        "--crab-deg",
        type=float,
        default=None,
        help="heading error / crab angle (crab scenario default 10)",
    )
    p.add_argument("--bank-deg", type=float, default=None, help="constant bank angle")
    p.add_argument("--pitch-deg", type=float, default=None, help="pitch attitude (default 1)")
    p.add_argument(
        "--colour",
        type=_colour,
        default=None,
        metavar="B,G,R",
        help="aircraft colour, three numbers 0..255 (default 225,225,228)",
    )
    p.add_argument("--start-range-m", type=float, default=None, help="range at the start")
    p.add_argument("--end-range-m", type=float, default=None, help="range at the end")
    p.add_argument(
        "--gain-steps",
        type=_gain_steps,
        default=None,
        metavar="T:G,...",
        help="steps of the camera's gain: from T seconds on the image is G times as bright "
        "(auto exposure), e.g. 3:1.25,6:1.0 (the exposure scenario has four)",
    )
    files = ", ".join(f"{c} -> {FILE_NAMES[c]}" for c in CODECS)
    p.add_argument(
        "--codec",
        choices=CODECS,
        default="mp4v",
        help=f"video codec (default mp4v, OpenCV's writer); h264, h265 and ffv1 (lossless) "
        f"need the ffmpeg command-line tool. Files: {files}",
    )
    rates = ", ".join(f"{c} {r:g}" for c, r in DEFAULT_BITRATE_MBPS.items())
    p.add_argument(
        "--bitrate-mbps",
        type=float,
        default=None,
        help=f"constant bit rate of h264/h265 in Mbit/s (default {rates})",
    )
    p.set_defaults(func=run)


def _colour(text: str) -> tuple[float, float, float]:
    try:
        parts = tuple(float(v) for v in text.split(","))
    except ValueError:
        parts = ()
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected B,G,R (three numbers), got {text!r}")
    return parts[0], parts[1], parts[2]


def _gain_steps(text: str) -> tuple[tuple[float, float], ...]:
    steps = []
    for item in text.split(","):
        t, sep, g = item.partition(":")
        try:
            steps.append((float(t), float(g)))
        except ValueError:
            sep = ""
        if not sep:
            raise argparse.ArgumentTypeError(
                f"expected T:G pairs separated by commas (seconds:gain), got {text!r}"
            )
    return tuple(steps)


def run(args: argparse.Namespace) -> int:
    overrides: dict[str, Any] = {}
    for field in ("fps", "wingspan_m", "crab_deg", "bank_deg", "pitch_deg", "start_range_m",
                  "end_range_m"):  # fmt: skip
        value = getattr(args, field)
        if value is not None:
            overrides[field] = value
    if args.colour is not None:
        overrides["colour_bgr"] = args.colour
    if args.gain_steps is not None:
        base = make_scenario(args.scenario, seed=args.seed, **overrides)
        overrides["sensor"] = dataclasses.replace(base.sensor, gain_steps=args.gain_steps)
    if args.frames is not None and args.frames < 1:
        raise InputError(f"--frames must be >= 1, got {args.frames}")
    spec = video_spec(args.codec, args.bitrate_mbps)
    sc = make_scenario(args.scenario, seed=args.seed, **overrides)
    summary = simulate_to_dir(sc, args.out, args.frames, progress=True, video=spec)
    print(
        f"{sc.name}: {summary.n_frames} frames ({summary.duration_s:.1f} s), range "
        f"{summary.first_range_m:.0f} -> {summary.last_range_m:.0f} m, "
        f"{summary.visible_frames} with the aircraft fully in view, "
        f"render {summary.render_ms_mean:.1f} ms/frame -> {summary.video_path}"
    )
    return 0
