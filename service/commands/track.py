"""`runway-tracker track VIDEO --camera CAMERA_FILE --wingspan METRES --out TRACK.csv [--smooth]`
`[--search-every N]` `[--station STATION.yaml (--sun-az-el AZ,EL | --start-utc ISO8601)]`.

Runs the core chain (service.pipeline) over a video file (or an image folder) and writes one
CSV row per decoded frame. Columns:

    frame, time_s, valid, range_m, x_m, y_m, z_m        the contract (position empty if invalid)
    vx_mps, vy_mps, vz_mps, sigma_x_m, sigma_y_m, sigma_z_m, protection_level_m   the track
    status, span_px, sigma_span_px, quality, meas_range_m, sigma_range_m,   this frame's
    meas_x_m, meas_y_m, meas_z_m, tip_l_u, tip_l_v, tip_r_u, tip_r_v        raw measurement
    fix_kind                    span (the wingspan measured), bearing (a far track held on its
                                fuselage: meas_x/y/z on the ray at the predicted range, the
                                span and range columns empty) or empty (no fix)

--search-every N searches the whole frame only every N-th frame while there is no track
(service.pipeline.ChainConfig.search_every; default 1, every frame).

--station with --sun-az-el or --start-utc gives the span model the sun's direction (the tip
chord's sunlit near tip; service.commands.track_sun).

--smooth (offline only) writes each track's RTS-smoothed positions and velocities instead
of the causal filter's; the valid column, the protection level and the sigma columns stay
the causal integrity monitor's (service.tracking.filter.smooth_outputs: conservative, the
smoother's own covariance is not honest; docs/core.md, session 11).

Frames are decoded a few frames ahead in a thread (service.adapters.sources.ReadAheadSource),
in order, and converted to grey there (the chain's own service.vision.background.to_gray,
bit for bit what the chain would compute; the chain reads grey only, and its frozen-frame
guard then compares grey images: a repeated colour image is a repeated grey one); the
guard's signature of each grey image is taken there too (Frame.signature, the bytes the
chain would take, while the image is still in the cache). The chain
itself runs in the main thread, its freed frame-sized arrays kept for reuse
(retain_freed_memory), with OpenCV's own worker threads off (CV_THREADS): its OpenCV calls
work on one 720p frame or less, where handing rows to a second worker costs more than it
saves while the decoder keeps the other core busy (same CSVs; bench/bench_track.py). The
compiled kernels of the whole-frame search (service.vision.kernels, numba) load in a third
thread meanwhile (~0.8 s); until they are ready the chain runs its OpenCV code, bit for bit
the same values.

Exit 0 when done; bad input (missing or unreadable video, malformed camera file, wingspan not
a positive number, camera image size different from the video's, unwritable output) raises
InputError, which the CLI turns into a one-line message and exit code 2.
"""

from __future__ import annotations

import argparse
import csv
import ctypes
import math
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any, TextIO

import cv2
from tqdm import tqdm

from calibration.camera_file import CameraIntrinsics, load_camera
from calibration.station import camera_up
from service.adapters.sources import ImageFolderSource, ReadAheadSource, VideoFileSource
from service.commands.track_sun import VideoSun, add_sun_options, parse_sun, sun_summary
from service.errors import InputError
from service.pipeline import (
    MAX_UNMEASURED_CRAB_DEG,
    UNMEASURED_CRAB_DEG,
    ChainConfig,
    initial_state,
    step,
    with_speed_range,
)
from service.tracking.filter import ApproachFilter, smooth_outputs
from service.tracking.integrity import accuracies, frame_signature
from service.tracking.output import TrackOutput
from service.tracking.tracker import TrackState
from service.vision import kernels
from service.vision.background import to_gray

COLUMNS = (
    "frame",
    "time_s",
    "valid",
    "range_m",
    "x_m",
    "y_m",
    "z_m",
    "vx_mps",
    "vy_mps",
    "vz_mps",
    "sigma_x_m",
    "sigma_y_m",
    "sigma_z_m",
    "protection_level_m",
    "status",
    "span_px",
    "sigma_span_px",
    "quality",
    "meas_range_m",
    "sigma_range_m",
    "meas_x_m",
    "meas_y_m",
    "meas_z_m",
    "tip_l_u",
    "tip_l_v",
    "tip_r_u",
    "tip_r_v",
    "fix_kind",
    "sigma_track_range_m",
)

# OpenCV worker threads for the chain (1: its calls run in the calling thread, see above).
CV_THREADS = 1
# glibc malloc (mallopt): blocks from this size are mapped on their own, and free memory at
# the top of the heap is given back to the system beyond this much (see retain_freed_memory).
MMAP_THRESHOLD_BYTES = 32 << 20  # glibc's largest allowed value on 64-bit systems
TRIM_THRESHOLD_BYTES = 512 << 20
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3


def retain_freed_memory() -> bool:
    """Keep the chain's freed full-frame arrays in the heap for the next frame (glibc only;
    False elsewhere, nothing changed).

    Each step allocates and frees a few full-frame float32 arrays (3.7 MB at 720p). With
    glibc's default, adaptive thresholds they are mapped and unmapped, or the heap grows and
    is trimmed, frame after frame: every page of each is faulted in and zeroed again by the
    kernel (measured: 457 000 page faults and 0.67 s of system time on a 240-frame 720p
    search clip; 25 000 and 0.08 s with these thresholds, 15 % less wall time). Only where
    memory comes from changes, never what is computed.
    """
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError, TypeError):  # no C library by that name, or no mallopt
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    ok_mmap = mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)
    ok_trim = mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES)
    return bool(ok_mmap and ok_trim)


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "track",
        help="track the aircraft in a video by its wingspan; write TRACK.csv",
        description="Run the core chain (paper B) over a video and write one row per frame.",
    )
    p.add_argument("video", metavar="VIDEO", help="video file (or a folder of images)")
    p.add_argument(
        "--camera",
        required=True,
        metavar="CAMERA_FILE",
        help="OpenCV FileStorage (YAML/XML/JSON) or ROS camera_info YAML",
    )
    p.add_argument(
        "--wingspan",
        required=True,
        metavar="METRES",
        help="the aircraft's wingspan in metres (> 0)",
    )
    p.add_argument("--out", required=True, metavar="TRACK.csv", help="output CSV file")
    p.add_argument(
        "--fps",
        type=float,
        default=None,
        help="frame rate for an image folder without a timestamps.csv",
    )
    p.add_argument(
        "--smooth",
        action="store_true",
        help="offline only: replace each track's positions by a fixed-interval (RTS) smoother "
        "over the whole run (validity and the sigma columns stay the causal monitor's)",
    )
    p.add_argument(
        "--search-every",
        type=int,
        default=1,
        metavar="N",
        help="without a track, search the whole frame only every N-th frame (default 1: every "
        "frame; 3 is ~2x faster on a far approach, but changes when a track starts)",
    )
    p.add_argument(
        "--fin-arm-m",
        default=None,
        metavar="METRES",
        help="aircraft model: distance from the wing tips back to the top of the fin; turns on "
        "the crab (yaw) measurement from the fin (default: off, paper B's cos psi only)",
    )
    p.add_argument(
        "--tip-chord-m",
        default=None,
        metavar="METRES",
        help="aircraft model: wing chord at the tips, which lengthens the seen span when the "
        "aircraft is yawed (default 0: not modelled)",
    )
    p.add_argument(
        "--unmeasured-crab-deg",
        default=None,
        metavar="DEG",
        help="without --fin-arm-m the crab is not measured: the protection level allows for "
        f"the range error of a crab up to DEG degrees (default {UNMEASURED_CRAB_DEG:g}; 0 to "
        f"{MAX_UNMEASURED_CRAB_DEG:g}; unused with --fin-arm-m)",
    )
    p.add_argument(
        "--speed-range-mps",
        default=None,
        metavar="MIN,MAX",
        help="the aircraft's flying speeds in m/s: a track confidently outside them, or "
        "without evidence of flying faster than MIN, is not valid (default 8,120: any flying "
        "object; e.g. 20,45 for an aircraft that approaches at 30 m/s)",
    )
    add_sun_options(p)
    p.add_argument("--no-progress", action="store_true", help="never show the progress bar")
    p.set_defaults(func=run)


def parse_wingspan(text: str) -> float:
    value = _number(text)
    if not value > 0:
        raise InputError(f"--wingspan must be a positive number of metres, got {text!r}")
    return value


def parse_aircraft(
    fin_arm: str | None, tip_chord: str | None, wingspan_m: float
) -> tuple[float | None, float]:
    """(fin_arm_m or None, tip_chord_m) from --fin-arm-m / --tip-chord-m; InputError naming
    the option when a value is not a number in its range."""
    fin_arm_m = None
    if fin_arm is not None:
        fin_arm_m = _number(fin_arm)
        if not 0.0 < fin_arm_m <= 10.0 * wingspan_m:
            raise InputError(
                f"--fin-arm-m must be a positive number of metres (at most 10 wingspans), "
                f"got {fin_arm!r}"
            )
    tip_chord_m = 0.0
    if tip_chord is not None:
        tip_chord_m = _number(tip_chord)
        if not 0.0 <= tip_chord_m < wingspan_m:
            raise InputError(
                f"--tip-chord-m must be a number of metres from 0 up to the wingspan "
                f"({wingspan_m:g}), got {tip_chord!r}"
            )
    return fin_arm_m, tip_chord_m


def parse_unmeasured_crab(text: str | None) -> float:
    """The unmeasured crab's allowance in radians from --unmeasured-crab-deg (the default
    without it); InputError naming the option when it is not a number of degrees in
    [0, MAX_UNMEASURED_CRAB_DEG]."""
    if text is None:
        return math.radians(UNMEASURED_CRAB_DEG)
    deg = _number(text)
    if not 0.0 <= deg <= MAX_UNMEASURED_CRAB_DEG:
        raise InputError(
            f"--unmeasured-crab-deg must be a number of degrees from 0 to "
            f"{MAX_UNMEASURED_CRAB_DEG:g}, got {text!r}"
        )
    return math.radians(deg)


def parse_speed_range(text: str | None) -> tuple[float, float] | None:
    """(min, max) m/s from --speed-range-mps MIN,MAX, None without it; InputError naming
    the option when it is not two numbers with 0 <= MIN < MAX <= 300."""
    if text is None:
        return None
    parts = text.split(",")
    lo, hi = (_number(parts[0]), _number(parts[1])) if len(parts) == 2 else (math.nan, math.nan)
    if not 0.0 <= lo < hi <= 300.0:
        raise InputError(
            f"--speed-range-mps must be MIN,MAX in m/s with 0 <= MIN < MAX <= 300, got {text!r}"
        )
    return lo, hi


def _number(text: str) -> float:
    """float(text), or NaN when it is not a finite number."""
    try:
        value = float(text)
    except ValueError:
        return math.nan
    return value if math.isfinite(value) else math.nan


def _fmt(x: float | None, digits: int = 4) -> str:
    return "" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def row_for(out: TrackOutput) -> list[str]:
    """One CSV row (see COLUMNS) for one frame's output."""
    pos = out.pos_cam_m if out.valid else None
    vel = out.vel_cam_mps if out.valid else None
    cov = out.cov_cam_m2 if out.valid else None
    m, fix = out.measurement, out.fix
    row = [str(out.seq), f"{out.t_s:.6f}", "1" if out.valid else "0"]
    row.append(_fmt(out.range_m) if pos is not None else "")
    row += [_fmt(float(v)) for v in pos] if pos is not None else ["", "", ""]
    row += [_fmt(float(v)) for v in vel] if vel is not None else ["", "", ""]
    if cov is not None:
        row += [_fmt(math.sqrt(max(float(cov[i, i]), 0.0))) for i in range(3)]
    else:
        row += ["", "", ""]
    row.append(_fmt(out.protection_level_m) if out.valid else "")
    row.append(str(out.status))
    row += [_fmt(m.span_px), _fmt(m.sigma_span_px), _fmt(m.quality)] if m else ["", "", ""]
    ranged = fix is not None and not fix.bearing_only
    row += [_fmt(fix.range_m), _fmt(fix.sigma_range_m)] if fix and ranged else ["", ""]
    row += [_fmt(float(v)) for v in fix.pos_cam_m] if fix else ["", "", ""]
    row += [_fmt(float(v), 3) for v in m.tips_uv.reshape(-1)] if m else ["", "", "", ""]
    row.append("" if fix is None else "bearing" if fix.bearing_only else "span")
    # The reported range 1-sigma: the covariance along the line of sight.
    row.append(_fmt(accuracies(pos, cov)[2]) if pos is not None and cov is not None else "")
    return row


@contextmanager
def _open_out(path: Path) -> Iterator[TextIO]:
    try:
        fh = path.open("w", newline="", encoding="utf-8")
    except OSError as exc:
        raise InputError(f"cannot write output file {path}: {exc.strerror}") from exc
    try:
        yield fh
    finally:
        fh.close()


def _open_video(spec: str, fps: float | None) -> VideoFileSource | ImageFolderSource:
    if Path(spec).is_dir():
        return ImageFolderSource(spec, fps=fps)
    return VideoFileSource(spec)


def run(args: argparse.Namespace) -> int:
    wingspan_m = parse_wingspan(str(args.wingspan))
    search_every = int(args.search_every)
    if search_every < 1:
        raise InputError(f"--search-every must be a whole number >= 1, got {search_every}")
    fin_arm_m, tip_chord_m = parse_aircraft(args.fin_arm_m, args.tip_chord_m, wingspan_m)
    speed_range = parse_speed_range(args.speed_range_mps)
    unmeasured_crab_rad = parse_unmeasured_crab(args.unmeasured_crab_deg)
    sun = parse_sun(args)
    cfg = ChainConfig(
        wingspan_m=wingspan_m, search_every=search_every, fin_arm_m=fin_arm_m,
        tip_chord_m=tip_chord_m, sun_cam=None if sun is None else sun.current.sun_cam,
        unmeasured_crab_rad=unmeasured_crab_rad,
    )  # fmt: skip
    if speed_range is not None:
        cfg = with_speed_range(cfg, speed_range)
    if sun is not None:
        # --station gives the surveyed pose: the filter's vertical from it (a level camera's
        # otherwise), as for the sun.
        cfg = replace(cfg, tracker=ApproachFilter(up_cam=camera_up(sun.pose)))
    # The compiled kernels (~0.8 s to load) load in a thread of their own: the first frames
    # run on the chain's OpenCV path, which gives the same values.
    kernels.defer()
    threading.Thread(target=kernels.load, name="kernels", daemon=True).start()
    cam = load_camera(args.camera)
    out_path = Path(args.out)
    cv2.setNumThreads(CV_THREADS)
    retain_freed_memory()
    with _open_video(str(args.video), args.fps) as src:
        if cam.image_size_wh != src.size_wh:
            w, h = cam.image_size_wh
            vw, vh = src.size_wh
            raise InputError(
                f"camera file {args.camera} is for {w}x{h} images but the video is {vw}x{vh}"
            )
        # Decode the next frames while the chain works on this one (two cores), and take
        # their grey images and the frame guard's signatures there, as the chain would.
        with (
            _open_out(out_path) as fh,
            ReadAheadSource(src, convert=to_gray, sign=frame_signature) as ahead,
        ):
            stats = _track(
                ahead, cam, cfg, fh, show=not args.no_progress, smooth=args.smooth, sun=sun,
            )  # fmt: skip
    _summary(stats, src, out_path)
    for line in sun_summary(sun):
        print(line)
    return 0


def _track(
    src: ReadAheadSource,
    cam: CameraIntrinsics,
    cfg: ChainConfig,
    fh: TextIO,
    *,
    show: bool,
    smooth: bool = False,
    sun: VideoSun | None = None,
) -> dict[str, float]:
    writer = csv.writer(fh)
    writer.writerow(COLUMNS)
    state = initial_state(cam, cfg)
    held: list[tuple[TrackOutput, TrackState | None]] = []
    total = src.expected_frames or None
    bar = tqdm(
        total=total,
        unit="frame",
        disable=not (show and sys.stderr.isatty()),
        file=sys.stderr,
        dynamic_ncols=True,
    )
    n = n_valid = n_meas = 0
    t0 = time.perf_counter()
    first_valid: float | None = None
    try:
        while (frame := src.read()) is not None:
            if sun is not None:  # the sun at this frame's time (--start-utc)
                state = sun.update(state, frame.t_capture_s)
            state, out = step(state, frame)
            if smooth:
                held.append((out, state.track))
            else:
                writer.writerow(row_for(out))
            n += 1
            n_meas += out.measurement is not None
            if out.valid:
                n_valid += 1
                if first_valid is None:
                    first_valid = out.t_s
            bar.update(1)
    finally:
        bar.close()
    if smooth and isinstance(cfg.tracker, ApproachFilter):
        for out in smooth_outputs(held, cfg.tracker):
            writer.writerow(row_for(out))
    elif smooth:
        for out, _ in held:
            writer.writerow(row_for(out))
    wall = time.perf_counter() - t0
    return {
        "frames": n,
        "valid": n_valid,
        "measured": n_meas,
        "wall_s": wall,
        "first_valid_s": math.nan if first_valid is None else first_valid,
    }


def _summary(
    stats: dict[str, float], src: VideoFileSource | ImageFolderSource, out_path: Path
) -> None:
    n = int(stats["frames"])
    frac = stats["valid"] / n if n else 0.0
    fps = n / stats["wall_s"] if stats["wall_s"] > 0 else 0.0
    lines = [
        f"frames decoded      {n}",
        f"corrupt / skipped   {src.corrupt_frames}",
        f"measured            {int(stats['measured'])} ({stats['measured'] / max(n, 1):.1%})",
        f"tracked (valid)     {int(stats['valid'])} ({frac:.1%})",
        f"first valid at      {_fmt(stats['first_valid_s'], 2) or '-'} s",
        f"speed               {fps:.1f} frames/s ({stats['wall_s']:.1f} s)",
        f"track written to    {out_path}",
    ]
    print("\n".join(lines))
