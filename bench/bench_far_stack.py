"""Far-range span measurements against truth, by band: one frame versus a short stack.

    .venv/bin/python bench/bench_far_stack.py --run DIR --seed N [--stack 15] [--frames 2000]

DIR holds a bench_tracking render of the approach (video.mp4, camera.yaml, truth.csv). The
chain runs as bench_tracking runs it (same configuration); at every frame where a far track
(predicted span below 28 px) exists, the chain's own difference image around the predicted
fuselage (the frame minus the background the chain measured against) is measured three ways:
- chain: the chain's own span fix of that frame (service.pipeline, line method), if any;
- one: the line method (service.vision.line_tips) through the fuselage blob
  (service.vision.far_blob) of this frame alone;
- stack: the same on the mean of the last --stack such frames (within 1 s), each aligned
  on its fuselage and scaled by its predicted span (service.vision.far_stack).
Printed per band of true range: frames with a far track, measured frames, the span error
against truth.csv (median, robust sd = 1.4826 MAD, RMS, px) and the share of measured
frames whose error lies within 2 sigma of the method's reported span sigma.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import bench_tracking as bt  # noqa: E402

from calibration.camera_file import load_camera  # noqa: E402
from service.adapters.sources import VideoFileSource  # noqa: E402
from service.geometry.pinhole import project_points  # noqa: E402
from service.pipeline import ChainConfig, initial_state, step  # noqa: E402
from service.sim.scenario import make_scenario  # noqa: E402
from service.tracking import integrity  # noqa: E402
from service.tracking.bearing_hold import is_bearing_measurement  # noqa: E402
from service.tracking.filter import ApproachFilter  # noqa: E402
from service.tracking.output import WingspanMeasurement  # noqa: E402
from service.vision.background import to_gray  # noqa: E402
from service.vision.far_blob import fuselage_blob  # noqa: E402
from service.vision.far_stack import StackFrame, stack_aligned  # noqa: E402
from service.vision.foreground import difference  # noqa: E402
from service.vision.line_tips import measure_line_tips  # noqa: E402

BANDS = ((1100, 1500), (1500, 2000), (2000, 2500), (2500, 3100))
FAR_SPAN_PX = 28.0
AXIS = np.array([1.0, 0.0])


def _line(diff: np.ndarray, origin: tuple[int, int], centre: np.ndarray, guess: float,
          sigma: float) -> WingspanMeasurement | None:  # fmt: skip
    """The line method with the chain's re-guess (service.pipeline._line_in)."""
    g = max(guess, 6.0)
    meas = measure_line_tips(diff, origin, centre, AXIS, g, sigma)
    for _ in range(2):
        if meas is None or abs(meas.span_px / g - 1.0) < 0.15:
            break
        g = meas.span_px
        meas = measure_line_tips(diff, origin, centre, AXIS, g, sigma)
    return meas


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", required=True, help="bench_tracking render of the approach")
    ap.add_argument("--seed", type=int, default=1, help="the render's seed (sun, station)")
    ap.add_argument("--stack", type=int, default=15, help="frames in the stack")
    ap.add_argument("--frames", type=int, default=2000, help="frames to run (3 km -> 1 km)")
    args = ap.parse_args(argv)
    run = Path(args.run)
    scen, _, over = bt.SCENARIOS["approach"]
    sc = make_scenario(scen, seed=args.seed, **over)
    cam = load_camera(run / "camera.yaml")
    b = float(json.loads((run / "scenario.json").read_text(encoding="utf-8"))["scenario"][
        "wingspan_m"])  # fmt: skip
    icfg = integrity.IntegrityConfig(
        bearing_floor_rad=bt.BEARING_FLOOR_PX / cam.fx,
        max_range_rate_sigma_mps=integrity.RANGE_RATE_SIGMA_MPS,
    )
    filt = ApproachFilter(up_cam=bt._up_cam(sc))
    fin_arm_m, tip_chord_m = bt.aircraft_model(b)
    cfg = ChainConfig(wingspan_m=b, tracker=filt, integrity=icfg,
                      bearing_floor_px=bt.BEARING_FLOOR_PX, fin_arm_m=fin_arm_m,
                      tip_chord_m=tip_chord_m, sun_cam=bt._sun_cam(sc))  # fmt: skip
    truth = list(csv.DictReader((run / "truth.csv").open(encoding="utf-8")))
    f_px = math.sqrt(cam.fx * cam.fy)
    state = initial_state(cam, cfg)
    buf: list[tuple[float, StackFrame]] = []
    rows: list[tuple[float, int, str, float, float]] = []  # (range, frame, method, err, sigma)
    held = np.zeros(len(BANDS), int)
    with VideoFileSource(str(run / "video.mp4")) as src:
        i = 0
        while (frame := src.read()) is not None and i < args.frames:
            pre = state
            state, out = step(state, frame)
            tr = truth[i]
            i += 1
            if pre.track is None or pre.bg is None or not tr["span_px"]:
                buf.clear()
                continue
            rng, span_t, t = float(tr["range_m"]), float(tr["span_px"]), float(frame.t_capture_s)
            pred = cfg.tracker.predict(pre.track, t)
            r_pred = float(np.linalg.norm(pred.pos_cam_m))
            span_p = f_px * b / r_pred
            if not span_p < FAR_SPAN_PX or not pred.pos_cam_m[2] > 1.0:
                continue
            k = next((j for j, (lo, hi) in enumerate(BANDS) if lo <= rng < hi), None)
            if k is None:
                continue
            held[k] += 1
            meas = out.measurement
            if meas is not None and not is_bearing_measurement(meas):
                rows.append((rng, i, "chain", meas.span_px - span_t, meas.sigma_span_px))
            uv = project_points(cam, pred.pos_cam_m.reshape(1, 3))[0]
            half = int(0.8 * span_p + 14)
            w, h = frame.size_wh
            x0, y0 = max(int(uv[0]) - half, 0), max(int(uv[1]) - half, 0)
            x1, y1 = min(int(uv[0]) + half + 1, w), min(int(uv[1]) + half + 1, h)
            if x1 - x0 < 8 or y1 - y0 < 8:
                continue
            gray = to_gray(frame.image[y0:y1, x0:x1])
            diff = difference(gray, pre.bg.mean[y0:y1, x0:x1])
            sigma = max(pre.bg.noise_sigma, 0.5)
            blob = fuselage_blob(diff, (x0, y0), uv, 0.25 * span_p + 6.0, sigma, 6.0)
            if blob is None:
                continue
            one = _line(diff, (x0, y0), blob.centre_uv, span_p, sigma)
            if one is not None:
                rows.append((rng, i, "one", one.span_px - span_t, one.sigma_span_px))
            buf.append((t, StackFrame(diff, (x0, y0), blob.centre_uv, span_p)))
            buf = [e for e in buf if t - e[0] <= 1.0][-args.stack :]
            if len(buf) < args.stack:
                continue
            hw = int(0.8 * span_p + 8)
            st = stack_aligned([e[1] for e in buf], hw, 8)
            if st is None:
                continue
            m = _line(st, (0, 0), np.array([float(hw), 8.0]), span_p, sigma / math.sqrt(len(buf)))
            if m is not None:
                rows.append((rng, i, "stack", m.span_px - span_t, m.sigma_span_px))
    print(f"run {run}, seed {args.seed}, stack {args.stack}, frames {i}")
    print(f"{'band m':>10} {'held':>5} {'method':>6} {'n':>5} {'median':>7} {'rsd':>6} "
          f"{'rms':>6} {'in 2sig':>7}")  # fmt: skip
    for k, (lo, hi) in enumerate(BANDS):
        for method in ("chain", "one", "stack"):
            e = np.array([r[3] for r in rows if lo <= r[0] < hi and r[2] == method])
            s = np.array([r[4] for r in rows if lo <= r[0] < hi and r[2] == method])
            if e.size == 0:
                print(f"{lo:>4}-{hi:<5} {held[k]:>5} {method:>6} {0:>5}")
                continue
            med = float(np.median(e))
            rsd = 1.4826 * float(np.median(np.abs(e - med)))
            rms = float(np.sqrt(np.mean(e**2)))
            cov = float(np.mean(np.abs(e) <= 2.0 * s))
            print(f"{lo:>4}-{hi:<5} {held[k]:>5} {method:>6} {e.size:>5} {med:>7.2f} {rsd:>6.2f} "
                  f"{rms:>6.2f} {cov:>7.2f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
