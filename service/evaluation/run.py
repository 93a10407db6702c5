"""`evaluate` end to end: read inputs, align, compute the tables, write JSON, CSV and plots."""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from calibration.camera_file import load_camera
from calibration.station import load_station
from service.errors import InputError
from service.evaluation.align import (
    OffsetEstimate,
    estimate_clock_offset,
    gps_in_camera,
    match_frames,
    match_gps,
)
from service.evaluation.inputs import FrameTruth, load_track, load_truth
from service.evaluation.plots import write_plots
from service.evaluation.tables import Matched, all_bands
from service.sim.output import prepare_out_dir

BandTable = dict[str, dict[str, float | int | None]]


@dataclass(frozen=True, slots=True)
class Evaluation:
    bands: BandTable
    matched: Matched
    truth_kind: str  # "truth-csv" | "gps"
    clock_offset_s: float | None
    offset_estimate: OffsetEstimate | None


def evaluate(
    track_path: Path,
    truth_path: Path,
    *,
    pose_path: Path | None = None,
    clock_offset_s: float | None = None,
    camera_path: Path | None = None,
    measurements: bool = False,
) -> Evaluation:
    track = load_track(track_path, measurements)
    truth = load_truth(truth_path)
    if isinstance(truth, FrameTruth):
        if clock_offset_s is not None:
            raise InputError(
                "--clock-offset applies to GPS truth (gps.csv or .tlog); a truth CSV is joined "
                "on frame"
            )
        m = match_frames(track, truth)
        return Evaluation(all_bands(m), m, "truth-csv", None, None)
    if pose_path is None:
        raise InputError(
            f"GPS truth {truth_path} needs --camera-pose STATION.yaml (the surveyed camera "
            "pose) to put the fixes into the camera frame"
        )
    station = load_station(pose_path)
    camera = load_camera(camera_path) if camera_path is not None else None
    gps_cam = gps_in_camera(truth, station)
    est = None
    if clock_offset_s is None:
        est = estimate_clock_offset(track, truth.t_s, gps_cam)
        clock_offset_s = est.clock_offset_s
    m = match_gps(track, truth.t_s, gps_cam, clock_offset_s, camera)
    return Evaluation(all_bands(m), m, "gps", clock_offset_s, est)


def write_outputs(ev: Evaluation, out: Path, json_path: Path | None, title: str) -> list[Path]:
    prepare_out_dir(out)
    doc = {"bands": ev.bands}
    written = [out / "metrics.json"]
    (out / "metrics.json").write_text(json.dumps(doc, indent=2), encoding="utf-8")
    if json_path is not None:
        try:
            json_path.write_text(json.dumps(doc, indent=2), encoding="utf-8")
        except OSError as exc:
            raise InputError(f"cannot write --json {json_path}: {exc.strerror or exc}") from exc
        written.append(json_path)
    align = {
        "truth_kind": ev.truth_kind,
        "clock_offset_s": ev.clock_offset_s,
        "clock_offset_estimated": ev.offset_estimate is not None,
        "range_scale_at_estimate": None
        if ev.offset_estimate is None
        else ev.offset_estimate.range_scale,
        "n_samples": len(ev.matched.t_s),
    }
    (out / "alignment.json").write_text(json.dumps(align, indent=2), encoding="utf-8")
    written.append(out / "alignment.json")
    m = ev.matched
    with (out / "aligned.csv").open("w", newline="", encoding="utf-8") as fh:
        wr = csv.writer(fh)
        wr.writerow(["time_s", "visible", "detected", "x_true_m", "y_true_m", "z_true_m",
                     "range_true_m", "x_m", "y_m", "z_m", "range_m"])  # fmt: skip
        for i in range(len(m.t_s)):
            wr.writerow(
                [f"{m.t_s[i]:.4f}", int(m.visible[i]), int(m.detected[i])]
                + [_cell(v) for v in m.pos_true_m[i]]
                + [_cell(m.range_true_m[i])]
                + [_cell(v) for v in m.pos_track_m[i]]
                + [_cell(m.range_track_m[i])]
            )
    written.append(out / "aligned.csv")
    written += write_plots(m, out, title)
    return written


def _cell(v: float) -> str:
    return f"{v:.3f}" if np.isfinite(v) else ""
