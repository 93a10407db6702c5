"""Which wing tip is off, by how much, by band: the chain's tip measurement on its own
difference images against the simulator's truth (service.vision.wingtips, line_tips).

    .venv/bin/python bench/bench_tip_bias.py --run DIR [--video FILE_OR_FOLDER]
        [--cache FILE.pkl] [--set NAME=VALUE ...]

DIR is a render (bench_tracking's or `runway-tracker simulate`'s: camera.yaml, truth.csv,
scenario.json and the video; --video another encoding of the same frames, e.g. a folder of
lossless PNG frames). The whole chain runs over it once (the aircraft heading model, as
bench_tracking configures it); at every frame the track measures with a predicted span of
25-130 px (about 240-1250 m) the inputs of the tip stage (the difference window, the
target, the noise, the prediction) are kept (in --cache, reused when given and present).
Then the tip stage measures each kept frame again, with the module constants of
service.vision.wingtips or line_tips changed by --set (e.g. `--set
wingtips.CROSS_MARGIN_PX=3.0 --set wingtips.CROSS_FRACTION=0.15`, session 5's window), and
the measurements the chain would pass on (span within the prediction's ratio, a fuselage
between the tips) are compared with truth.csv's tips (plus the frame's jitter).

Printed per 100 m band of true range: frames measured / kept, the mean span error (px,
measured - truth), the mean error of each tip along the wing (px, + = too far out), the
span error's standard deviation and the mean span error as a percentage of the predicted
span (the range error it makes); then the mean of the 300-800 m bands' |%|. The re-measure
does not feed the track or the background: it shows the estimator on the same images.
"""

from __future__ import annotations

import argparse
import csv
import json
import pickle
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import bench_tracking as bt  # noqa: E402

import service.pipeline as pl  # noqa: E402
import service.vision.line_tips as line_tips  # noqa: E402
import service.vision.wingtips as wingtips  # noqa: E402
from calibration.camera_file import load_camera  # noqa: E402
from service.adapters.sources import ImageFolderSource, VideoFileSource  # noqa: E402
from service.sim.output import video_path  # noqa: E402
from service.sim.scenario import make_scenario  # noqa: E402
from service.sim.site import build_camera  # noqa: E402
from service.tracking import integrity  # noqa: E402
from service.tracking.filter import ApproachFilter  # noqa: E402
from service.vision.target import fuselage_peak  # noqa: E402

SPAN_RANGE_PX = (25.0, 130.0)
KEEP_MARGIN_PX = 24
MODULES = {"wingtips": wingtips, "line_tips": line_tips}


def _record(run: Path, video: Path | None) -> dict[int, dict[str, Any]]:
    """The tip stage's inputs at every frame tracked with a predicted span in SPAN_RANGE_PX."""
    meta = json.loads((run / "scenario.json").read_text(encoding="utf-8"))
    sc_meta = meta.get("scenario", meta)
    sc = make_scenario("approach", seed=int(sc_meta["seed"]))
    wingspan = float(sc_meta.get("wingspan_m", 8.5))
    fin_arm_m, tip_chord_m = bt.aircraft_model(wingspan)
    cam = load_camera(run / "camera.yaml")
    filt = ApproachFilter(up_cam=bt._up_cam(sc), crab_rad=0.0)
    icfg = integrity.IntegrityConfig(
        bearing_floor_rad=bt.BEARING_FLOOR_PX / build_camera(sc).fx,
        max_range_rate_sigma_mps=integrity.RANGE_RATE_SIGMA_MPS,
    )
    cfg = pl.ChainConfig(
        wingspan_m=wingspan, tracker=filt, integrity=icfg,
        bearing_floor_px=icfg.bearing_floor_rad * cam.fx,
        fin_arm_m=fin_arm_m, tip_chord_m=tip_chord_m,
    )  # fmt: skip
    kept: dict[int, dict[str, Any]] = {}
    seq = {"frame": -1}
    measure = pl._measure_tips

    def keep(*args: Any) -> Any:
        diff, origin, target, sigma, _cfg, expect = args[:6]
        receding = bool(args[6]) if len(args) > 6 else False
        res = measure(*args)
        if expect is not None and SPAN_RANGE_PX[0] <= expect.span_px <= SPAN_RANGE_PX[1]:
            x0, y0, x1, y1 = target.bbox_xyxy
            ox, oy = origin
            m = KEEP_MARGIN_PX
            a0, b0 = max(x0 - ox - m, 0), max(y0 - oy - m, 0)
            a1, b1 = min(x1 - ox + m, diff.shape[1]), min(y1 - oy + m, diff.shape[0])
            kept[seq["frame"]] = {
                "diff": diff[b0:b1, a0:a1].copy(), "origin": (ox + a0, oy + b0),
                "target": target, "sigma": sigma, "expect": expect,
                "receding": receding,
            }  # fmt: skip
        return res

    pl._measure_tips = keep  # type: ignore[assignment]
    try:
        state = pl.initial_state(cam, cfg)
        src = (
            ImageFolderSource(video, fps=float(sc_meta.get("fps", 30.0)))
            if video is not None and video.is_dir()
            else VideoFileSource(str(video if video is not None else video_path(run)))
        )
        with src:
            while (frame := src.read()) is not None:
                seq["frame"] = frame.seq
                state, _ = pl.step(state, frame)
    finally:
        pl._measure_tips = measure
    return kept


def _truth(run: Path) -> dict[int, tuple[float, np.ndarray, np.ndarray]]:
    """frame -> (range_m, left tip (2,), right tip (2,)), the tips with the frame's jitter."""
    out = {}
    with (run / "truth.csv").open(encoding="utf-8") as fh:
        for r in csv.DictReader(fh):
            try:
                j = np.array([float(r["jitter_u_px"]), float(r["jitter_v_px"])])
                left = np.array([float(r["tip_left_u"]), float(r["tip_left_v"])]) + j
                right = np.array([float(r["tip_right_u"]), float(r["tip_right_v"])]) + j
            except ValueError:
                continue
            out[int(r["frame"])] = (float(r["range_m"]), left, right)
    return out


def _errors(kept: dict[int, dict[str, Any]], truth: dict[int, Any]) -> np.ndarray:
    """(n, 5) per kept frame: range, span error, left / right tip error, predicted span (NaN
    errors where the chain would pass nothing on)."""
    cfg = pl.ChainConfig(wingspan_m=8.5)
    rows = []
    for fr, d in sorted(kept.items()):
        if fr not in truth:
            continue
        rng, left, right = truth[fr]
        ex = d["expect"]
        m = pl._measure_tips(
            d["diff"], d["origin"], d["target"], d["sigma"], cfg, ex, d.get("receding", False)
        )
        if m is not None and not 1.0 / ex.max_span_ratio <= m.span_px / ex.span_px <= (
            ex.max_span_ratio
        ):
            m = None
        if m is not None:
            pk = fuselage_peak(d["diff"], d["origin"], m.tips_uv, d["sigma"])
            if pk.ratio < cfg.min_fuselage_ratio or abs(pk.offset_frac) > cfg.max_fuselage_offset:
                m = None
        if m is None:
            rows.append((rng, np.nan, np.nan, np.nan, ex.span_px))
            continue
        true_span = float(np.linalg.norm(right - left))
        axis = (right - left) / true_span
        rows.append((
            rng, m.span_px - true_span, float(-(m.tips_uv[0] - left) @ axis),
            float((m.tips_uv[1] - right) @ axis), ex.span_px,
        ))  # fmt: skip
    return np.asarray(rows, dtype=np.float64).reshape(-1, 5)


def _print(a: np.ndarray) -> None:
    print(f"{'band_m':>9} {'meas':>8} {'dspan':>6} {'dL':>6} {'dR':>6} {'sd':>5} {'pct':>6}")
    pcts = []
    for lo in range(200, 1300, 100):
        band = (a[:, 0] >= lo) & (a[:, 0] < lo + 100)
        ok = band & np.isfinite(a[:, 1])
        if not np.any(ok):
            continue
        b = a[ok]
        pct = 100.0 * float(np.mean(b[:, 1] / b[:, 4]))
        if 300 <= lo < 800:
            pcts.append(abs(pct))
        print(
            f"{lo:>4d}-{lo + 100:<4d} {int(ok.sum()):>3d}/{int(band.sum()):<4d}"
            f" {np.mean(b[:, 1]):+6.2f} {np.mean(b[:, 2]):+6.2f} {np.mean(b[:, 3]):+6.2f}"
            f" {np.std(b[:, 1]):5.2f} {pct:+6.2f}"
        )
    if pcts:
        print(f"mean |pct| over the 300-800 m bands: {np.mean(pcts):.3f} %")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", required=True, help="render directory (truth.csv, camera.yaml)")
    ap.add_argument("--video", help="another encoding of the same frames (file or folder)")
    ap.add_argument("--cache", help="pickle of the kept tip-stage inputs (reused if present)")
    ap.add_argument(
        "--set", action="append", default=[], metavar="MODULE.NAME=VALUE",
        help="change a constant of wingtips or line_tips for the re-measure",
    )  # fmt: skip
    args = ap.parse_args(argv)
    run = Path(args.run)
    cache = Path(args.cache) if args.cache else None
    if cache is not None and cache.is_file():
        with cache.open("rb") as fh:
            kept = pickle.load(fh)
    else:
        kept = _record(run, Path(args.video) if args.video else None)
        if cache is not None:
            with cache.open("wb") as out:
                pickle.dump(kept, out)
    for item in args.set:
        name, value = item.split("=", 1)
        mod_name, const = name.split(".", 1)
        mod = MODULES[mod_name]
        if not hasattr(mod, const):
            ap.error(f"{mod_name} has no constant {const}")
        setattr(mod, const, type(getattr(mod, const))(float(value)))
    wingtips._cross_axis.cache_clear()
    print(f"{run} ({args.video or 'its video'}): {len(kept)} frames kept; set: {args.set}")
    _print(_errors(kept, _truth(run)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
