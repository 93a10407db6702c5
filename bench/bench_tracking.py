"""Issue 4's table: the approach filter + integrity monitor against paper B, by band.

    .venv/bin/python bench/bench_tracking.py [--work DIR] [--only approach,crab20] [--replay]
        [--codec mp4v|mjpeg|h264|h265|ffv1 [--bitrate-mbps X]] [--seed N]

Renders each scenario once into WORK/<name> (kept between runs; a different scenario
definition re-renders), runs the whole chain (service.pipeline) with `ApproachFilter` as the
track stage and the integrity monitor on every output, writes WORK/<name>/track_filter.csv
(the `track` CSV columns), scores it with `evaluate` against truth.csv, and prints the bars
of issue 4 with paper B's figure beside each.

--replay re-runs only the filter on the fixes the chain measured last time (saved in
WORK/<name>/fixes.npz): seconds instead of minutes, for tuning; the gated search then does
not react to the new filter, so the final figures must come from a full run.

--codec / --bitrate-mbps: the renders' video codec (`runway-tracker simulate --codec`,
default mp4v); another codec or rate re-renders, so keep one WORK per codec.

--smooth scores what `track --smooth` writes (offline only): each track's RTS-smoothed
positions (service.tracking.filter.smooth_outputs); validity and the reported covariance
stay the causal monitor's. The live station is causal: its figures are the ones without it.

--background ideal (a what-if, not a product mode): before every frame the chain's background
mean is replaced by the scene rendered without the aircraft and without sensor noise (the
same clouds, drift, jitter and light; service.sim.render.Renderer): what a perfect background
model is worth. The frames are still the coded video, so the codec and the noise remain.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from calibration.camera_file import load_camera  # noqa: E402
from calibration.station import camera_up  # noqa: E402
from service.adapters.sources import VideoFileSource  # noqa: E402
from service.commands.track import COLUMNS, row_for  # noqa: E402
from service.evaluation import coverage  # noqa: E402
from service.evaluation.tables import Matched, all_bands  # noqa: E402
from service.geometry.sun import sun_in_camera  # noqa: E402
from service.geometry.wingspan_range import fix_from_measurement  # noqa: E402
from service.pipeline import ChainConfig, ChainState, initial_state, step  # noqa: E402
from service.sim.encode import CODECS, VideoSpec, video_spec  # noqa: E402
from service.sim.output import simulate_to_dir, video_path  # noqa: E402
from service.sim.render import Renderer  # noqa: E402
from service.sim.scenario import Scenario, make_scenario  # noqa: E402
from service.sim.site import build_camera, build_station  # noqa: E402
from service.tracking import integrity  # noqa: E402
from service.tracking.filter import ApproachFilter, smooth_outputs  # noqa: E402
from service.tracking.heading import yaw_from_fin  # noqa: E402
from service.tracking.output import (  # noqa: E402
    CameraFix,
    TrackOutput,
    TrackStatus,
    WingspanMeasurement,
)
from service.tracking.tracker import CvTracker, TrackStage, TrackState  # noqa: E402

# The simulator's light-sport aircraft (service/sim/aircraft.py, 8.5 m span): fin top 3.83 m
# behind the wing tips, wing chord 0.9 m at the tips (both scale with the span).
FIN_ARM_M = 3.83
TIP_CHORD_M = 0.9
# Direction error that does not average out (mast shake ~0.12 px in the simulator), pixels.
BEARING_FLOOR_PX = 0.15
# name -> (simulator scenario, seed, overrides)
SCENARIOS: dict[str, tuple[str, int, dict[str, Any]]] = {
    "approach": ("approach", 1, {}),
    "departure": ("departure", 2, {}),
    "crab0": ("crab", 3, {"crab_deg": 0.0, "start_range_m": 600.0}),
    "crab10": ("crab", 3, {"crab_deg": 10.0, "start_range_m": 600.0}),
    "crab20": ("crab", 3, {"crab_deg": 20.0, "start_range_m": 600.0}),
    "distractors": ("distractors", 4, {}),
}


@dataclass
class Run:
    name: str
    bands: dict[str, dict[str, float | int | None]]
    cover2: float  # share of valid frames with |range error| <= 2 sigma_range
    cover2_3d: float  # share with the 3-D Mahalanobis distance inside the 2-sigma ellipsoid
    valid_6px: float  # share of frames with true span >= 6 px that are valid
    valid_not_visible: int
    wild_valid: int
    n_valid: int
    fps: float
    extra: dict[str, float] = field(default_factory=dict)
    over_pl: int = 0  # valid frames whose 3-D error exceeds their protection level
    # The independent samples cover2 rests on (service.evaluation.coverage: the errors are
    # slow, so a run's valid frames are far fewer samples), and the frames it was taken on.
    samples: float = math.nan
    n_scored: int = 0


def _scenario(name: str, seed: int | None, hfov_deg: float | None = None) -> Scenario:
    """The table's scenario `name`, with another seed and camera field of view if given."""
    scen, own_seed, over = SCENARIOS[name]
    camera = {} if hfov_deg is None else {"hfov_deg": hfov_deg}
    return make_scenario(scen, seed=own_seed if seed is None else seed, **over, **camera)


def _render(
    work: Path,
    name: str,
    max_frames: int | None,
    video: VideoSpec,
    seed: int | None = None,
    hfov_deg: float | None = None,
) -> Path:
    sc = _scenario(name, seed, hfov_deg)
    run = work / name
    meta = run / "scenario.json"
    if meta.is_file():
        old = json.loads(meta.read_text(encoding="utf-8"))
        want = json.loads(json.dumps(sc.to_dict()))
        frames_ok = max_frames is None or old.get("frames") == min(max_frames, sc.n_frames)
        # runs written before the codec was recorded are mp4v
        codec = old.get("video", {"codec": "mp4v", "bitrate_mbps": None})
        codec_ok = (codec.get("codec"), codec.get("bitrate_mbps")) == (
            video.codec, video.bitrate_mbps)  # fmt: skip
        same = _same_scenario(old.get("scenario"), want)
        if same and frames_ok and codec_ok and video_path(run).is_file():
            return run
    print(f"rendering {name} ({video.codec}) ...", file=sys.stderr)
    simulate_to_dir(sc, run, max_frames=max_frames, video=video)
    return run


def _same_scenario(old: Any, want: Any) -> bool:
    """Whether a scenario.json's scenario is the wanted one. A field added later with an
    empty default (sensor.gain_steps) is missing from older files, which were rendered
    without it: missing and empty are the same."""
    if isinstance(old, dict) and isinstance(want, dict):
        return all(
            _same_scenario(old[k], v) if k in old else v in ([], {}, (), None)
            for k, v in want.items()
        ) and set(old) <= set(want)
    return bool(old == want)


def _fix_arrays(fixes: list[CameraFix | None], ts: list[float]) -> dict[str, np.ndarray]:
    n = len(ts)
    pos = np.full((n, 3), np.nan)
    cov = np.full((n, 3, 3), np.nan)
    rs = np.full((n, 2), np.nan)
    for i, f in enumerate(fixes):
        if f is not None:
            pos[i], cov[i], rs[i] = f.pos_cam_m, f.cov_cam_m2, (f.range_m, f.sigma_range_m)
    return {"t_s": np.asarray(ts), "pos": pos, "cov": cov, "rs": rs}


def aircraft_model(wingspan_m: float, heading: str = "aircraft") -> tuple[float | None, float]:
    """(fin_arm_m, tip_chord_m) the benches configure: with heading "aircraft" the
    simulator's aircraft scaled to the wingspan (fin cue and span model with the tip chord),
    with "paper" neither (paper B's cos psi from the track)."""
    if heading != "aircraft":
        return None, 0.0
    scale = wingspan_m / 8.5
    return FIN_ARM_M * scale, TIP_CHORD_M * scale


class _SkyOnly(Renderer):
    """The scenario's scene without the aircraft and without sensor noise (--background
    ideal)."""

    def _draw_mesh(self, *args: Any, **kwargs: Any) -> None:
        return None

    def _add_noise(self, *args: Any, **kwargs: Any) -> None:
        return None


def _ideal_background(state: ChainState, sky: _SkyOnly, frame: int) -> ChainState:
    """state with its background mean replaced by the sky rendered for this frame."""
    if state.bg is None:
        return state
    mean = np.asarray(cv2.cvtColor(sky.render(frame)[0], cv2.COLOR_BGR2GRAY), np.float32)
    bg = dataclasses.replace(state.bg, mean=mean, edge=None, local_edge=None, local_edge_box=None)
    return dataclasses.replace(state, bg=bg)


def _chain(
    run: Path,
    filt: TrackStage,
    icfg: integrity.IntegrityConfig,
    heading: str = "aircraft",
    sun_cam: tuple[float, float, float] | None = None,
    sky: _SkyOnly | None = None,
) -> list[Any]:
    cam = load_camera(run / "camera.yaml")
    wingspan = json.loads((run / "scenario.json").read_text(encoding="utf-8"))["scenario"][
        "wingspan_m"
    ]
    fin_arm_m, tip_chord_m = aircraft_model(float(wingspan), heading)
    cfg = ChainConfig(wingspan_m=float(wingspan), tracker=filt, integrity=icfg,
                      bearing_floor_px=icfg.bearing_floor_rad * cam.fx, fin_arm_m=fin_arm_m,
                      tip_chord_m=tip_chord_m,
                      sun_cam=sun_cam if fin_arm_m is not None else None)  # fmt: skip
    state = initial_state(cam, cfg)
    outs: list[tuple[TrackOutput, TrackState | None]] = []
    fixes: list[CameraFix | None] = []
    ts: list[float] = []
    with VideoFileSource(str(video_path(run))) as src:
        while (frame := src.read()) is not None:
            if sky is not None:
                state = _ideal_background(state, sky, frame.seq)
            state, out = step(state, frame)  # the chain applies the integrity monitor
            outs.append((out, state.track))
            fixes.append(out.fix)
            ts.append(out.t_s)
    a = _fix_arrays(fixes, ts)
    np.savez(run / "fixes.npz", t_s=a["t_s"], pos=a["pos"], cov=a["cov"], rs=a["rs"])
    return outs


def _replay(run: Path, filt: ApproachFilter, icfg: integrity.IntegrityConfig) -> list[Any]:
    d = np.load(run / "fixes.npz")
    track: TrackState | None = None
    outs: list[tuple[TrackOutput, TrackState | None]] = []
    for i, t in enumerate(d["t_s"]):
        fix = None
        if np.isfinite(d["pos"][i, 0]):
            r, sr = d["rs"][i]
            fix = CameraFix(float(t), d["pos"][i], d["cov"][i], float(r), float(sr))
        track = filt.advance(track, fix, float(t))
        out = TrackOutput(i, float(t), False, TrackStatus.SEARCHING, fix=fix)
        if track is not None:
            out = TrackOutput(
                i, float(t), track.status == TrackStatus.CONFIRMED, track.status,
                pos_cam_m=track.x[:3].copy(), vel_cam_mps=track.x[3:].copy(),
                cov_cam_m2=track.p[:3, :3].copy(), fix=fix,
            )  # fmt: skip
        outs.append((integrity.apply(out, track, icfg), track))
    return outs


@dataclass(frozen=True)
class Truth:
    """Per-frame truth: pos (N, 3) camera frame, range (N,), visible (N,), span_px (N,)."""

    pos: np.ndarray
    range_m: np.ndarray
    visible: np.ndarray
    span_px: np.ndarray


def _truth_csv(run: Path) -> Truth:
    rows = list(csv.DictReader((run / "truth.csv").open(encoding="utf-8")))
    pos = np.array([[float(r[k]) for k in ("x_m", "y_m", "z_m")] for r in rows])
    rng = np.array([float(r["range_m"]) for r in rows])
    vis = np.array([r["visible"] == "1" for r in rows])
    span = np.array([float(r["span_px"]) if r["span_px"] else 0.0 for r in rows])
    return Truth(pos, rng, vis & np.all(np.isfinite(pos), axis=1), np.nan_to_num(span))


def _oracle(
    sc: Scenario, filt: ApproachFilter, icfg: integrity.IntegrityConfig, args: argparse.Namespace
) -> tuple[list[Any], Truth]:
    """The filter on fixes from the simulator's true tips plus Gaussian tip noise and the
    camera's jitter (no rendering): what the filter does with clean, honest measurements."""
    ren = Renderer(sc)
    far = Renderer(dataclasses.replace(sc, start_range_m=29000.0, end_range_m=28000.0))
    rng = np.random.default_rng([sc.seed, 4])
    n = sc.n_frames if args.frames is None else min(args.frames, sc.n_frames)
    sig_tip = float(args.tip_sigma_px)
    sig_span = math.sqrt(2.0) * sig_tip
    track: TrackState | None = None
    outs: list[tuple[TrackOutput, TrackState | None]] = []
    pos, rngs, vis, span = np.zeros((n, 3)), np.zeros(n), np.zeros(n, bool), np.zeros(n)
    for i in range(n):
        tr = ren.truth(i)
        pos[i], rngs[i], vis[i], span[i] = tr.pos_cam_m, tr.range_m, tr.visible, tr.span_px
        fix = None
        if tr.visible and np.all(np.isfinite(tr.tips_uv)):
            tips = tr.tips_uv + np.asarray(tr.jitter_uv) + rng.normal(0.0, sig_tip, (2, 2))
            tips = tips[np.argsort(tips[:, 0])]
            m = WingspanMeasurement(tips, float(np.linalg.norm(tips[1] - tips[0])), sig_span, 1.0)
            fix = fix_from_measurement(ren.cam, m, sc.wingspan_m, tr.t_s)
            if fix is not None and args.image_yaw:
                fix = _with_image_yaw(ren, far, i, tips, fix, sc.wingspan_m)
        track = filt.advance(track, fix, tr.t_s)
        outs.append((integrity.apply(_out_for(i, tr.t_s, track, fix), track, icfg), track))
    return outs, Truth(pos, rngs, vis, np.nan_to_num(span))


def _with_image_yaw(
    ren: Renderer, far: Renderer, i: int, tips: np.ndarray, fix: CameraFix, wingspan_m: float
) -> CameraFix:
    """The fix with the yaw the fin shows in the rendered frame, against an ideal background
    (the same scene with the aircraft 28 km away, next frame's sensor noise)."""
    img = cv2.cvtColor(ren.render(i)[0], cv2.COLOR_BGR2GRAY).astype(np.float64)
    bg = cv2.cvtColor(far.render(i + 1)[0], cv2.COLOR_BGR2GRAY).astype(np.float64)
    c = tips.mean(axis=0)
    span = float(np.linalg.norm(tips[1] - tips[0]))
    h, w = img.shape
    x0, y0 = int(max(0, c[0] - 0.8 * span)), int(max(0, c[1] - 0.6 * span))
    x1, y1 = int(min(w, c[0] + 0.8 * span)), int(min(h, c[1] + 0.6 * span))
    diff = (img - bg)[y0:y1, x0:x1]
    noise = max(1.4826 * float(np.median(np.abs(img - bg)[:64, :64])), 0.5)
    yaw = yaw_from_fin(diff, (x0, y0), tips, noise, wingspan_m, FIN_ARM_M * wingspan_m / 8.5)
    if yaw is None:
        return fix
    return dataclasses.replace(fix, yaw_img_rad=yaw.yaw_rel_los_rad,
                               sigma_yaw_img_rad=yaw.sigma_rad)  # fmt: skip


def _out_for(i: int, t: float, track: TrackState | None, fix: CameraFix | None) -> TrackOutput:
    if track is None:
        return TrackOutput(i, t, False, TrackStatus.SEARCHING, fix=fix)
    return TrackOutput(
        i, t, track.status == TrackStatus.CONFIRMED, track.status,
        pos_cam_m=track.x[:3].copy(), vel_cam_mps=track.x[3:].copy(),
        cov_cam_m2=track.p[:3, :3].copy(), fix=fix,
    )  # fmt: skip


def _score(name: str, outs: list[Any], truth: Truth, fps: float) -> Run:
    n = min(len(outs), len(truth.range_m))
    trk = np.full((n, 3), np.nan)
    det = np.zeros(n, bool)
    inside = inside3 = not_vis = wild = over_pl = 0
    sig_range = np.full(n, np.nan)  # the reported range sigma of the scored valid frames
    far_dz: list[float] = []  # confirmed at 1.5-2.5 km, valid or not (none is valid there)
    for i in range(n):
        out = outs[i][0]
        if (
            out.status == TrackStatus.CONFIRMED and out.pos_cam_m is not None
            and truth.visible[i] and 1500.0 <= truth.range_m[i] < 2500.0
        ):  # fmt: skip
            far_dz.append(float(out.pos_cam_m[2] - truth.pos[i, 2]))
        if not out.valid or out.pos_cam_m is None or out.cov_cam_m2 is None:
            continue
        if not truth.visible[i]:
            not_vis += 1
            continue
        trk[i], det[i] = out.pos_cam_m, True
        err = out.pos_cam_m - truth.pos[i]
        rng = float(np.linalg.norm(out.pos_cam_m))
        u = out.pos_cam_m / rng
        sig_r = math.sqrt(float(u @ out.cov_cam_m2 @ u))
        inside += abs(rng - float(truth.range_m[i])) <= 2.0 * sig_r
        sig_range[i] = sig_r
        inside3 += float(err @ np.linalg.solve(out.cov_cam_m2, err)) <= 8.0249  # chi2 3dof 95.45%
        wild += float(np.linalg.norm(err)) > 0.2 * float(truth.range_m[i])
        pl = out.protection_level_m
        over_pl += pl is not None and float(np.linalg.norm(err)) > pl
    m = Matched(
        np.arange(n, dtype=float), truth.pos[:n], trk, truth.range_m[:n],
        np.linalg.norm(trk, axis=1), truth.visible[:n], det, sigma_range_m=sig_range,
    )  # fmt: skip
    six = truth.visible[:n] & (truth.span_px[:n] >= 6.0)
    nd = max(int(det.sum()), 1)
    extra: dict[str, float] = {}
    if far_dz:
        extra["far_confirmed_z_rmse_m"] = math.sqrt(float(np.mean(np.square(far_dz))))
    bands = all_bands(m)
    samples = bands["all"]["cover2_samples"]  # service.evaluation.coverage, on these frames
    return Run(name, bands, inside / nd, inside3 / nd,
               float(det[six].mean()) if six.any() else math.nan, not_vis, wild,
               int(det.sum()) + not_vis, fps, extra, over_pl,
               math.nan if samples is None else float(samples), int(det.sum()))  # fmt: skip


def pooled_coverage(runs: list[Run]) -> str:
    """The 2-sigma coverage of the runs' scored valid frames together, and its 95 %
    interval over their independent samples (the runs' samples add up)."""
    n = sum(r.n_scored for r in runs)
    if n == 0:
        return "2-sigma coverage, pooled: no valid frame"
    cover = sum(r.cover2 * r.n_scored for r in runs) / n
    cover3 = sum(r.cover2_3d * r.n_scored for r in runs) / n
    samples = sum(r.samples for r in runs if math.isfinite(r.samples))
    lo, hi = coverage.wilson_interval(cover, samples)
    lo3, hi3 = coverage.wilson_interval(cover3, samples)
    return (f"2-sigma coverage, pooled over {n} valid frames (~{samples:.0f} independent "
            f"samples): range {cover:.3f} (95 % interval {lo:.2f}-{hi:.2f}), 3-D {cover3:.3f} "
            f"({lo3:.2f}-{hi3:.2f}); bar 0.90-0.98")  # fmt: skip


def _write_csv(path: Path, outs: list[Any]) -> None:
    with path.open("w", newline="", encoding="utf-8") as fh:
        wr = csv.writer(fh)
        wr.writerow(COLUMNS)
        for out, _ in outs:
            wr.writerow(row_for(out))


def _get(r: Run | None, band: str, key: str) -> float | None:
    if r is None:
        return None
    v = r.bands.get(band, {}).get(key)
    return None if v is None else float(v)


def _line(label: str, value: float | None, bar: str, ok: bool | None, paper: str) -> str:
    v = "-" if value is None else f"{value:.3f}"
    verdict = "n/a" if ok is None else ("MET" if ok else "NOT MET")
    return f"{label:<44} {v:>10}  bar {bar:<10} {verdict:<8} paper B {paper}"


def report(runs: dict[str, Run], vision: str = "chain") -> str:
    a, d = runs.get("approach"), runs.get("departure")
    lines = ["issue 4 bars (ApproachFilter + integrity), truth = simulator truth.csv", ""]

    def chk(v: float | None, lim: float) -> bool | None:
        return None if v is None else v <= lim

    for src, r in (("approach", a), ("departure", d)):
        if r is None:
            continue
        v = _get(r, "<300", "range_rmse_m")
        lines.append(_line(f"{src}: <300 m range RMSE (m)", v, "<= 0.2", chk(v, 0.2), "1.85"))
        v = _get(r, "300-800", "range_mean_abs_pct")
        lines.append(_line(f"{src}: 300-800 m mean |range err| (%)", v, "<= 0.2", chk(v, 0.2),
                           "1.25"))  # fmt: skip
    if a is not None:
        for ax, lim, paper in (("z", 6.0, "67.74"), ("x", 0.5, "5.26"), ("y", 0.5, "5.45")):
            v = _get(a, "<2000", f"{ax}_rmse_m")
            lines.append(_line(f"approach: <2 km {ax} RMSE (m)", v, f"<= {lim}", chk(v, lim),
                               paper))  # fmt: skip
        v = _get(a, "1500-2500", "z_rmse_m")
        lines.append(_line("approach: 1.5-2.5 km z RMSE (m)", v, "<= 25", chk(v, 25.0), "297.11"))
        v = a.extra.get("far_confirmed_z_rmse_m")
        lines.append(_line("  the same, confirmed track, valid or not", v, "-", None, "297.11"))
    for deg, paper in ((0, "1.85"), (10, "4.37"), (20, "14.78")):
        r = runs.get(f"crab{deg}")
        v = _get(r, "<300", "range_rmse_m")
        bar_ok = chk(v, 0.5) if deg == 20 else None
        lines.append(_line(f"crab {deg} deg: <300 m range RMSE (m)", v,
                           "<= 0.5" if deg == 20 else "-", bar_ok, paper))  # fmt: skip
    dist = runs.get("distractors")
    if dist is not None and vision == "oracle":
        lines.append("distractors: n/a with --vision oracle (no vision, so no distractor)")
    elif dist is not None:
        lines.append(_line("distractors: valid points off > 20 % (count)", float(dist.wild_valid),
                           "0", dist.wild_valid == 0, "-"))  # fmt: skip
        nv = dist.valid_not_visible
        lines.append(_line("distractors: valid rows, nothing in view", float(nv), "0", nv == 0,
                           "-"))  # fmt: skip
    lines.append("")
    lines.append(f"{'scenario':<12} {'valid@>=6px':>11} {'2sig range':>10} {'2sig 3D':>8} "
                 f"{'samples':>7} {'valid':>6} {'wild':>5} {'overPL':>6} {'notvis':>6} "
                 f"{'fps':>6}")  # fmt: skip
    for r in runs.values():
        lines.append(f"{r.name:<12} {r.valid_6px:>11.4f} {r.cover2:>10.4f} {r.cover2_3d:>8.4f} "
                     f"{r.samples:>7.0f} {r.n_valid:>6} {r.wild_valid:>5} {r.over_pl:>6} "
                     f"{r.valid_not_visible:>6} {r.fps:>6.1f}")  # fmt: skip
    lines.append("bars: valid@>=6px >= 0.99; 2-sigma coverage in [0.90, 0.98]")
    lines.append(pooled_coverage(list(runs.values())))
    lines.append("  (samples: independent samples behind a run's coverage; its errors are slow)")
    lines.append("")
    lines.append(f"{'scenario':<12} {'band':>10} {'det%':>6} {'x_rmse':>8} {'y_rmse':>8} "
                 f"{'z_rmse':>8} {'r_rmse':>8} {'|r|%':>6}")  # fmt: skip
    for r in runs.values():
        for band, row in r.bands.items():

            def f(k: str, s: float = 1.0, row: dict[str, Any] = row) -> str:
                v = row.get(k)
                return "-" if v is None else f"{float(v) * s:.3f}"

            lines.append(f"{r.name:<12} {band:>10} {f('detection_rate', 100):>6} "
                         f"{f('x_rmse_m'):>8} {f('y_rmse_m'):>8} {f('z_rmse_m'):>8} "
                         f"{f('range_rmse_m'):>8} {f('range_mean_abs_pct'):>6}")  # fmt: skip
    return "\n".join(lines)


def _up_cam(sc: Scenario) -> tuple[float, float, float]:
    """The camera-frame up axis from the (surveyed) station pose, as the station takes it."""
    return camera_up(build_station(sc).camera_pose)


def _sun_cam(sc: Scenario) -> tuple[float, float, float] | None:
    """The camera-frame unit vector to the scenario's sun through the surveyed station pose
    (service.geometry.sun, as the station does for its simulated camera); None below the
    horizon."""
    lt = sc.lighting
    return sun_in_camera(build_station(sc).camera_pose, lt.sun_azimuth_deg, lt.sun_elevation_deg)


def build_parser() -> argparse.ArgumentParser:
    """The command line of main (also bench_seeds')."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--work", default=str(Path(tempfile.gettempdir()) / "runway-bench-tracking"))
    ap.add_argument("--only", default=",".join(SCENARIOS), help="comma-separated scenarios")
    ap.add_argument("--frames", type=int, default=None, help="render only N frames")
    ap.add_argument("--replay", action="store_true", help="filter only, on saved fixes")
    ap.add_argument(
        "--vision", choices=("chain", "oracle"), default="chain",
        help="chain: render and run the whole chain; oracle: fixes from the true tips plus "
        "--tip-sigma-px noise (no rendering; the filter's own figures)",
    )  # fmt: skip
    ap.add_argument("--tip-sigma-px", type=float, default=0.2, help="oracle tip noise (px)")
    ap.add_argument(
        "--stage", choices=("approach", "cv"), default="approach",
        help="track stage: approach = ApproachFilter (issue 4), cv = the first CvTracker",
    )  # fmt: skip
    ap.add_argument(
        "--image-yaw", action="store_true",
        help="oracle: also measure the yaw from the fin in the rendered frame (renders)",
    )  # fmt: skip
    ap.add_argument(
        "--crab-known", action="store_true",
        help="give the filter the scenario's crab angle (as a wind sensor would: crab = "
        "asin(crosswind / airspeed)); without it the filter assumes no crab",
    )  # fmt: skip
    ap.add_argument(
        "--heading", choices=("aircraft", "paper"), default="aircraft",
        help="chain: aircraft = the aircraft's fin arm and tip chord configured (image yaw, "
        "span model with the tip chord); paper = neither (cos psi from the track alone)",
    )  # fmt: skip
    ap.add_argument(
        "--no-sun", action="store_true",
        help="chain, aircraft heading: do not give the chain the sun's direction (the tip "
        "chord's seen fraction is then the configured constant, not the sunlit side's)",
    )  # fmt: skip
    ap.add_argument(
        "--seed", type=int, default=None,
        help="render every scenario with this seed instead of its own (one seed is one "
        "cloud field and noise: keep one WORK per seed)",
    )  # fmt: skip
    ap.add_argument("--codec", choices=CODECS, default="mp4v", help="video codec of the renders")
    ap.add_argument("--bitrate-mbps", type=float, default=None, help="h264/h265 bit rate")
    ap.add_argument(
        "--smooth", action="store_true",
        help="chain: score the offline RTS-smoothed track (`track --smooth`), not the causal one",
    )  # fmt: skip
    ap.add_argument(
        "--hfov-deg", type=_hfov_deg, default=None,
        help="render with this horizontal field of view instead of the scenario's 20 deg (a "
        "what-if for the lens; keep one WORK per field of view)",
    )  # fmt: skip
    ap.add_argument(
        "--background", choices=("chain", "ideal"), default="chain",
        help="chain: the chain's own background model; ideal: replaced before every frame "
        "by the scene rendered without aircraft and noise (a what-if: what a perfect "
        "background is worth)",
    )  # fmt: skip
    return ap


def _hfov_deg(text: str) -> float:
    """--hfov-deg: a field of view in degrees, 1-120."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected degrees, got {text!r}") from None
    if not 1.0 <= v <= 120.0:
        raise argparse.ArgumentTypeError(f"expected 1-120 degrees, got {text}")
    return v


def run_scenario(name: str, args: argparse.Namespace, work: Path, video: VideoSpec) -> Run:
    """One scenario of main's table (rendered into work/name once), scored."""
    sc = _scenario(name, args.seed, args.hfov_deg)
    crab = -math.radians(sc.crab_deg) if args.crab_known else 0.0
    filt = ApproachFilter(up_cam=_up_cam(sc), crab_rad=crab)
    icfg = integrity.IntegrityConfig(
        bearing_floor_rad=BEARING_FLOOR_PX / build_camera(sc).fx,
        max_range_rate_sigma_mps=integrity.RANGE_RATE_SIGMA_MPS,
    )
    t0 = time.perf_counter()
    if args.vision == "oracle":
        outs, truth = _oracle(sc, filt, icfg, args)
    else:
        run = _render(work, name, args.frames, video, args.seed, args.hfov_deg)
        t0 = time.perf_counter()
        if args.replay and (run / "fixes.npz").is_file():
            outs = _replay(run, filt, icfg)
        else:
            stage = CvTracker() if args.stage == "cv" else filt
            sun = None if args.no_sun else _sun_cam(sc)
            sky = _SkyOnly(sc) if args.background == "ideal" else None
            outs = _chain(run, stage, icfg, args.heading, sun, sky)
            if args.smooth and isinstance(stage, ApproachFilter):
                states = [track for _, track in outs]
                outs = list(zip(smooth_outputs(outs, stage), states, strict=True))
        _write_csv(run / "track_filter.csv", outs)
        truth = _truth_csv(run)
    fps = len(outs) / max(time.perf_counter() - t0, 1e-9)
    print(f"{name}: {len(outs)} frames at {fps:.1f} frames/s", file=sys.stderr)
    return _score(name, outs, truth, fps)


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.background == "ideal" and (args.replay or args.vision == "oracle"):
        # Neither runs the chain's background: the flag would be silently ignored.
        ap.error("--background ideal needs the whole chain: not with --replay or --vision oracle")
    video = video_spec(args.codec, args.bitrate_mbps)
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    runs: dict[str, Run] = {}
    for name in [n for n in args.only.split(",") if n]:
        if name not in SCENARIOS:
            ap.error(f"unknown scenario {name!r}: expected one of {', '.join(SCENARIOS)}")
        runs[name] = run_scenario(name, args, work, video)
    tip = f" (tip sigma {args.tip_sigma_px} px)" if args.vision == "oracle" else ""
    crab_txt = ", crab angle given (wind sensor)" if args.crab_known else ", crab unknown"
    if args.image_yaw:
        crab_txt += ", image yaw from the fin (ideal background)"
    head_txt = f", heading model {args.heading}" if args.vision == "chain" else ""
    smooth_txt = ", offline smoothed track (--smooth)" if args.smooth else ""
    print(f"vision: {args.vision}{tip}{crab_txt}{head_txt}, stage {args.stage}{smooth_txt}")
    print(report(runs, args.vision))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
