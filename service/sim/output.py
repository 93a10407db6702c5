"""Write a simulated run to a folder: video, camera file, station file, truth, scenario, GPS.

DIR/video.mp4      mp4v (MPEG-4 Part 2) via cv2.VideoWriter, sc.fps (the default codec);
                   other codecs: video.mp4 (h264, h265) or video.avi (mjpeg, ffv1), see
                   service.sim.encode; scenario.json's "video" names the file
DIR/camera.yaml    OpenCV FileStorage (calibration.camera_file.save_opencv_camera)
DIR/station.yaml   surveyed camera pose and runway (calibration.station.save_station)
DIR/truth.csv      one row per frame, TRUTH_COLUMNS (camera frame x right, y down, z forward)
DIR/scenario.json  every parameter of the run
DIR/gps.csv        the aircraft's GPS receiver log (service.sim.gps)
DIR/flight.tlog    the same fixes as MAVLink GLOBAL_POSITION_INT
DIR/birds.csv      (scenarios with birds) frame, bird, x_m, y_m, z_m, u_px, v_px per bird drawn
"""

from __future__ import annotations

import csv
import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from calibration.camera_file import save_opencv_camera
from calibration.station import save_station
from service.errors import InputError
from service.sim.encode import VideoSpec, VideoWriter
from service.sim.gps import simulate_gps, write_gps_csv, write_tlog
from service.sim.render import FrameTruth, Renderer
from service.sim.scenario import Scenario

log = logging.getLogger(__name__)

TRUTH_COLUMNS = (
    "frame",
    "time_s",
    "x_m",
    "y_m",
    "z_m",
    "range_m",
    "visible",
    "span_px",
    "tip_left_u",
    "tip_left_v",
    "tip_right_u",
    "tip_right_v",
    "heading_deg",
    "pitch_deg",
    "bank_deg",
    "yaw_rel_los_deg",
    "x_rwy_m",
    "y_rwy_m",
    "z_rwy_m",
    "jitter_u_px",
    "jitter_v_px",
)


@dataclass(frozen=True, slots=True)
class SimulationSummary:
    out_dir: Path
    video_path: Path
    n_frames: int
    duration_s: float
    render_ms_mean: float
    first_range_m: float
    last_range_m: float
    visible_frames: int


def truth_row(tr: FrameTruth) -> list[str]:
    # row 0 = the tip left-most in the image (NaN when a tip is behind the camera)
    tips = (
        tr.tips_uv[np.argsort(tr.tips_uv[:, 0])]
        if np.all(np.isfinite(tr.tips_uv))
        else (tr.tips_uv)
    )
    x, y, z = tr.pos_cam_m
    xr, yr, zr = tr.pos_rwy_m
    return [
        str(tr.frame),
        f"{tr.t_s:.6f}",
        f"{x:.4f}",
        f"{y:.4f}",
        f"{z:.4f}",
        f"{tr.range_m:.4f}",
        str(int(tr.visible)),
        f"{tr.span_px:.4f}",
        f"{tips[0, 0]:.4f}",
        f"{tips[0, 1]:.4f}",
        f"{tips[1, 0]:.4f}",
        f"{tips[1, 1]:.4f}",
        f"{tr.heading_deg:.4f}",
        f"{tr.pitch_deg:.4f}",
        f"{tr.bank_deg:.4f}",
        f"{tr.yaw_rel_los_deg:.4f}",
        f"{xr:.4f}",
        f"{yr:.4f}",
        f"{zr:.4f}",
        f"{tr.jitter_uv[0]:.4f}",
        f"{tr.jitter_uv[1]:.4f}",
    ]


def prepare_out_dir(out: Path) -> None:
    """Create `out` and prove it is writable, or raise InputError naming it."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise InputError(f"output folder {out} is not writable: {exc.strerror or exc}") from exc


def video_path(run_dir: Path) -> Path:
    """The video of a simulated run: the file scenario.json names (video.mp4 for runs
    written before the codec was a choice)."""
    try:
        meta = json.loads((run_dir / "scenario.json").read_text(encoding="utf-8"))
        name = str(meta["video"]["file"])
    except (OSError, ValueError, KeyError, TypeError):
        name = "video.mp4"
    return run_dir / name


def simulate_to_dir(
    sc: Scenario,
    out: Path,
    max_frames: int | None = None,
    progress: bool = False,
    video: VideoSpec | None = None,
) -> SimulationSummary:
    """Render sc to `out`; video (default mp4v) is the codec and bit rate of the video file."""
    spec = VideoSpec() if video is None else video
    prepare_out_dir(out)
    renderer = Renderer(sc)
    n = renderer.n_frames if max_frames is None else min(max_frames, renderer.n_frames)
    if n < 1:
        raise InputError(f"--frames must be >= 1, got {max_frames}")
    w, h = renderer.cam.image_size_wh
    with VideoWriter(out / spec.file_name, spec, sc.fps, (w, h)) as writer:
        meta = {
            "scenario": sc.to_dict(),
            "frames": n,
            "video": {"file": spec.file_name, "codec": spec.codec,
                      "bitrate_mbps": spec.bitrate_mbps},
        }  # fmt: skip
        (out / "scenario.json").write_text(json.dumps(meta, indent=2), encoding="utf-8")
        save_opencv_camera(out / "camera.yaml", renderer.cam)
        save_station(out / "station.yaml", renderer.station)
        render_ms, first, last, visible, bird_rows = _render_frames(
            renderer, writer, out / "truth.csv", n, progress
        )
    if sc.birds:
        with (out / "birds.csv").open("w", newline="", encoding="utf-8") as fh:
            wr = csv.writer(fh)
            wr.writerow(["frame", "bird", "x_m", "y_m", "z_m", "u_px", "v_px"])
            wr.writerows(bird_rows)
    duration = (n - 1) / sc.fps
    gps = simulate_gps(sc, renderer.station, duration)
    write_gps_csv(out / "gps.csv", gps)
    write_tlog(out / "flight.tlog", gps, renderer.station.runway.threshold.height_m)
    return SimulationSummary(
        out, out / spec.file_name, n, duration, render_ms, first.range_m, last.range_m, visible
    )


def _render_frames(
    renderer: Renderer, writer: VideoWriter, truth_csv: Path, n: int, progress: bool
) -> tuple[float, FrameTruth, FrameTruth, int, list[list[str]]]:
    """Frames 0..n-1 into writer and truth_csv: (mean render ms, first and last truth,
    frames with the aircraft in view, birds.csv rows)."""
    render_s = 0.0
    first = last = None
    visible = 0
    bird_rows: list[list[str]] = []
    with truth_csv.open("w", newline="", encoding="utf-8") as fh:
        wr = csv.writer(fh)
        wr.writerow(TRUTH_COLUMNS)
        for i in range(n):
            t0 = time.perf_counter()
            img, tr = renderer.render(i)
            render_s += time.perf_counter() - t0
            writer.write(img)
            wr.writerow(truth_row(tr))
            for k, pos, uv in renderer.birds_in_view(i):
                bird_rows.append([str(i), str(k), *(f"{v:.3f}" for v in pos),
                                  f"{uv[0]:.2f}", f"{uv[1]:.2f}"])  # fmt: skip
            visible += int(tr.visible)
            first = tr if first is None else first
            last = tr
            if progress and i % 100 == 0:
                log.info("frame %d/%d range %.0f m", i, n, tr.range_m)
    assert first is not None and last is not None
    return 1000.0 * render_s / n, first, last, visible, bird_rows
