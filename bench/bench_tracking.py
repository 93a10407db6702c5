"""Issue 4's table: the approach filter + integrity monitor against paper B, by band.

    .venv/bin/python bench/bench_tracking.py [--work DIR] [--only approach,crab20] [--replay]

Renders each scenario once into WORK/<name> (kept between runs; a different scenario
definition re-renders), runs the whole chain (service.pipeline) with `ApproachFilter` as the
track stage and the integrity monitor on every output, writes WORK/<name>/track_filter.csv
(the `track` CSV columns), scores it with `evaluate` against truth.csv, and prints the bars
of issue 4 with paper B's figure beside each.

--replay re-runs only the filter on the fixes the chain measured last time (saved in
WORK/<name>/fixes.npz): seconds instead of minutes, for tuning; the gated search then does
not react to the new filter, so the final figures must come from a full run.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from calibration.camera_file import load_camera  # noqa: E402
from service.adapters.sources import VideoFileSource  # noqa: E402
from service.commands.track import COLUMNS, row_for  # noqa: E402
from service.evaluation.run import evaluate  # noqa: E402
from service.pipeline import ChainConfig, initial_state, step  # noqa: E402
from service.sim.output import simulate_to_dir  # noqa: E402
from service.sim.scenario import make_scenario  # noqa: E402
from service.tracking import integrity  # noqa: E402
from service.tracking.filter import ApproachFilter  # noqa: E402
from service.tracking.output import CameraFix, TrackOutput, TrackStatus  # noqa: E402
from service.tracking.tracker import TrackState  # noqa: E402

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


def _render(work: Path, name: str, max_frames: int | None) -> Path:
    scen, seed, over = SCENARIOS[name]
    sc = make_scenario(scen, seed=seed, **over)
    run = work / name
    meta = run / "scenario.json"
    if meta.is_file():
        old = json.loads(meta.read_text(encoding="utf-8"))
        want = json.loads(json.dumps(sc.to_dict()))
        frames_ok = max_frames is None or old.get("frames") == min(max_frames, sc.n_frames)
        if old.get("scenario") == want and frames_ok and (run / "video.mp4").is_file():
            return run
    print(f"rendering {name} ...", file=sys.stderr)
    simulate_to_dir(sc, run, max_frames=max_frames)
    return run


def _fix_arrays(fixes: list[CameraFix | None], ts: list[float]) -> dict[str, np.ndarray]:
    n = len(ts)
    pos = np.full((n, 3), np.nan)
    cov = np.full((n, 3, 3), np.nan)
    rs = np.full((n, 2), np.nan)
    for i, f in enumerate(fixes):
        if f is not None:
            pos[i], cov[i], rs[i] = f.pos_cam_m, f.cov_cam_m2, (f.range_m, f.sigma_range_m)
    return {"t_s": np.asarray(ts), "pos": pos, "cov": cov, "rs": rs}


def _chain(run: Path, filt: ApproachFilter, icfg: integrity.IntegrityConfig) -> list[Any]:
    cam = load_camera(run / "camera.yaml")
    wingspan = json.loads((run / "scenario.json").read_text(encoding="utf-8"))["scenario"][
        "wingspan_m"
    ]
    state = initial_state(cam, ChainConfig(wingspan_m=float(wingspan), tracker=filt))
    outs: list[tuple[TrackOutput, TrackState | None]] = []
    fixes: list[CameraFix | None] = []
    ts: list[float] = []
    with VideoFileSource(str(run / "video.mp4")) as src:
        while (frame := src.read()) is not None:
            state, out = step(state, frame)
            outs.append((integrity.apply(out, state.track, icfg), state.track))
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


def _score(run: Path, name: str, outs: list[Any], fps: float) -> Run:
    path = run / "track_filter.csv"
    with path.open("w", newline="", encoding="utf-8") as fh:
        wr = csv.writer(fh)
        wr.writerow(COLUMNS)
        for out, _ in outs:
            wr.writerow(row_for(out))
    ev = evaluate(path, run / "truth.csv")
    truth = {int(r["frame"]): r for r in csv.DictReader((run / "truth.csv").open())}
    inside = inside3 = n_valid = n6 = v6 = not_vis = wild = 0
    for out, _ in outs:
        t = truth.get(out.seq)
        if t is None:
            continue
        vis = t["visible"] == "1"
        span = float(t["span_px"]) if t["span_px"] else 0.0
        if vis and span >= 6.0:
            n6 += 1
            v6 += out.valid
        if not out.valid:
            continue
        n_valid += 1
        if not vis:
            not_vis += 1
            continue
        true = np.array([float(t["x_m"]), float(t["y_m"]), float(t["z_m"])])
        err = out.pos_cam_m - true
        rng = float(np.linalg.norm(out.pos_cam_m))
        u = out.pos_cam_m / rng
        sig_r = math.sqrt(float(u @ out.cov_cam_m2 @ u))
        inside += abs(rng - float(t["range_m"])) <= 2.0 * sig_r
        inside3 += float(err @ np.linalg.solve(out.cov_cam_m2, err)) <= 8.0249  # chi2 3dof 95.45%
        wild += float(np.linalg.norm(err)) > 0.2 * float(t["range_m"])
    nv = max(n_valid - not_vis, 1)
    return Run(name, ev.bands, inside / nv, inside3 / nv, v6 / max(n6, 1), not_vis, wild,
               n_valid, fps)  # fmt: skip


def _get(r: Run | None, band: str, key: str) -> float | None:
    if r is None:
        return None
    v = r.bands.get(band, {}).get(key)
    return None if v is None else float(v)


def _line(label: str, value: float | None, bar: str, ok: bool | None, paper: str) -> str:
    v = "-" if value is None else f"{value:.3f}"
    verdict = "n/a" if ok is None else ("MET" if ok else "NOT MET")
    return f"{label:<44} {v:>10}  bar {bar:<10} {verdict:<8} paper B {paper}"


def report(runs: dict[str, Run]) -> str:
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
    for deg, paper in ((0, "1.85"), (10, "4.37"), (20, "14.78")):
        r = runs.get(f"crab{deg}")
        v = _get(r, "<300", "range_rmse_m")
        bar_ok = chk(v, 0.5) if deg == 20 else None
        lines.append(_line(f"crab {deg} deg: <300 m range RMSE (m)", v,
                           "<= 0.5" if deg == 20 else "-", bar_ok, paper))  # fmt: skip
    dist = runs.get("distractors")
    if dist is not None:
        lines.append(_line("distractors: valid points off > 20 % (count)", float(dist.wild_valid),
                           "0", dist.wild_valid == 0, "-"))  # fmt: skip
        nv = dist.valid_not_visible
        lines.append(_line("distractors: valid rows, nothing in view", float(nv), "0", nv == 0,
                           "-"))  # fmt: skip
    lines.append("")
    lines.append(f"{'scenario':<12} {'valid@>=6px':>11} {'2sig range':>10} {'2sig 3D':>8} "
                 f"{'valid':>6} {'wild':>5} {'notvis':>6} {'fps':>6}")  # fmt: skip
    for r in runs.values():
        lines.append(f"{r.name:<12} {r.valid_6px:>11.4f} {r.cover2:>10.4f} {r.cover2_3d:>8.4f} "
                     f"{r.n_valid:>6} {r.wild_valid:>5} {r.valid_not_visible:>6} "
                     f"{r.fps:>6.1f}")  # fmt: skip
    lines.append("bars: valid@>=6px >= 0.99; 2-sigma coverage in [0.90, 0.98]")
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--work", default=str(Path(tempfile.gettempdir()) / "runway-bench-tracking"))
    ap.add_argument("--only", default=",".join(SCENARIOS), help="comma-separated scenarios")
    ap.add_argument("--frames", type=int, default=None, help="render only N frames")
    ap.add_argument("--replay", action="store_true", help="filter only, on saved fixes")
    args = ap.parse_args(argv)
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    filt, icfg = ApproachFilter(), integrity.IntegrityConfig()
    runs: dict[str, Run] = {}
    for name in [n for n in args.only.split(",") if n]:
        if name not in SCENARIOS:
            ap.error(f"unknown scenario {name!r}: expected one of {', '.join(SCENARIOS)}")
        run = _render(work, name, args.frames)
        t0 = time.perf_counter()
        if args.replay and (run / "fixes.npz").is_file():
            outs = _replay(run, filt, icfg)
        else:
            outs = _chain(run, filt, icfg)
        fps = len(outs) / max(time.perf_counter() - t0, 1e-9)
        runs[name] = _score(run, name, outs, fps)
        print(f"{name}: {len(outs)} frames at {fps:.1f} frames/s", file=sys.stderr)
    print(report(runs))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
