"""`runway-tracker replay SESSION`: feed a recorded session's frames back through the chain.

The session must have been recorded with `recorder.record_frames: true`. Its frames carry
their original capture times, and the session holds the station, camera intrinsics,
wingspan, aircraft model (fin arm, tip chord) and sun direction it was recorded with, so the
replay runs the station's own chain (service.runtime.station_chain) and needs nothing else.
The new track is recorded as a new session (reason "replay of N") and, with --out, written
as CSV.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from calibration.camera_file import CameraIntrinsics
from calibration.station import Station
from service.adapters.recorder import Recorder, RecordingReader, export_csv, row_from
from service.errors import InputError
from service.guidance.compute import guidance_from_track
from service.pipeline import (
    MAX_UNMEASURED_CRAB_DEG,
    UNMEASURED_CRAB_DEG,
    ChainConfig,
    initial_state,
    step,
)
from service.runtime import setup_json, station_chain
from service.settings import RecorderSettings


def register(subparsers: Any) -> None:
    p: argparse.ArgumentParser = subparsers.add_parser(
        "replay",
        help="run a recorded session's frames through the chain again",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("session", type=int, help="session id (see GET /api/sessions)")
    p.add_argument(
        "--recordings",
        type=Path,
        default=RecorderSettings().path,
        help="SQLite file of recorded sessions (default %(default)s)",
    )
    p.add_argument("--out", type=Path, help="also write the replayed track as CSV")
    p.add_argument("--wingspan", type=float, help="override the recorded wingspan, metres")
    p.add_argument("--no-record", action="store_true", help="do not store the replay")
    p.set_defaults(func=run)


def _setup(doc: dict[str, Any], session: int) -> tuple[Station, CameraIntrinsics, float]:
    try:
        station = Station.model_validate(doc["station"])
        cam = doc["camera"]
        intr = CameraIntrinsics(
            np.asarray(cam["camera_matrix"], dtype=np.float64),
            np.asarray(cam["dist_coeffs"], dtype=np.float64),
            (int(cam["image_size_wh"][0]), int(cam["image_size_wh"][1])),
        )
        return station, intr, float(doc["wingspan_m"])
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"session {session}: recorded setup is incomplete ({exc})") from exc


def chain_from_setup(
    doc: dict[str, Any], station: Station, wingspan_m: float, session: int
) -> tuple[ChainConfig, str | None]:
    """The chain the station ran when it recorded the session (service.runtime.station_chain
    with the recorded aircraft model and sun), and a note when the recording predates them
    (then: no aircraft model, no sun, as the station would run without them)."""
    chain = doc.get("chain")
    if chain is None:
        note = (
            f"session {session} was recorded without the chain's aircraft model and sun: "
            "replayed without them"
        )
        return station_chain(wingspan_m, station, None, 0.0), note
    try:
        fin = chain["fin_arm_m"]
        sun = chain["sun_cam"]
        # Sessions recorded before the speed range was recorded ran with the generic one.
        speeds = chain.get("speed_range_mps")
        speed_range = None if speeds is None else (float(speeds[0]), float(speeds[1]))
        # Sessions recorded before the unmeasured crab's allowance was recorded replay with
        # today's default (the refusal of off-centre spans came with it and replays anyway).
        crab_deg = float(chain.get("unmeasured_crab_deg", UNMEASURED_CRAB_DEG))
        if not 0.0 <= crab_deg <= MAX_UNMEASURED_CRAB_DEG:
            raise ValueError(
                f"unmeasured_crab_deg {crab_deg} not in [0, {MAX_UNMEASURED_CRAB_DEG:g}]"
            )
        cfg = station_chain(
            wingspan_m, station, None if fin is None else float(fin), float(chain["tip_chord_m"]),
            speed_range, unmeasured_crab_deg=crab_deg,
        )  # fmt: skip
        if sun is not None:
            sx, sy, sz = (float(v) for v in sun)
            cfg = replace(cfg, sun_cam=(sx, sy, sz))
        return cfg, None
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(
            f"session {session}: recorded chain setup is malformed ({exc!r}); expected "
            "fin_arm_m (number or null), tip_chord_m (number), sun_cam (3 numbers or null), "
            "speed_range_mps (2 numbers, optional), unmeasured_crab_deg (0-45, optional)"
        ) from exc


def run(args: argparse.Namespace) -> int:
    if not Path(args.recordings).is_file():
        raise InputError(f"recording database not found: {args.recordings}")
    reader = RecordingReader(args.recordings)
    info = reader.session(args.session)
    if info is None:
        raise InputError(f"no session {args.session} in {args.recordings}")
    if info.frames == 0:
        raise InputError(
            f"session {args.session} has no recorded frames: record with "
            "recorder.record_frames: true"
        )
    doc = reader.setup(args.session)
    station, cam, wingspan = _setup(doc, args.session)
    if args.wingspan is not None:
        if not args.wingspan > 0:
            raise InputError(f"--wingspan must be a positive number of metres, got {args.wingspan}")
        wingspan = args.wingspan
    chain, note = chain_from_setup(doc, station, wingspan, args.session)
    if note is not None:
        print(note, file=sys.stderr)
    state = initial_state(cam, chain)
    rows = []
    t0 = time.perf_counter()
    with Recorder(args.recordings) as rec:
        if not args.no_record:
            rec.start_session(
                f"replay of {args.session}",
                f"replay of {args.session}",
                setup_json(station, cam, chain),
            )
        for frame in reader.frames(args.session):
            if frame.size_wh != cam.image_size_wh:
                raise InputError(
                    f"session {args.session}: frame {frame.seq} is {frame.size_wh}, the "
                    f"recorded camera is {cam.image_size_wh}"
                )
            state, out = step(state, frame)
            g = guidance_from_track(out, station)
            row = row_from(out, g, time.time())
            rows.append(row)
            rec.record(row)
        new_id = rec.session_id
    dt = time.perf_counter() - t0
    if args.out is not None:
        args.out.write_text(export_csv(rows), encoding="utf-8")
    valid = sum(r.valid for r in rows)
    print(
        f"replayed session {args.session}: {len(rows)} frames, {valid} valid "
        f"({100.0 * valid / max(1, len(rows)):.1f} %), {len(rows) / max(dt, 1e-9):.1f} fps"
        + ("" if new_id is None else f"; recorded as session {new_id}")
        + ("" if args.out is None else f"; CSV {args.out}")
    )
    return 0
