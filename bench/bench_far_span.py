"""Where the far-range span error comes from: the line method (service.vision.line_tips) on
the same rendered frames with one error source added at a time.

    .venv/bin/python bench/bench_far_span.py [--work DIR] [--segments 150,450,...] [--frames 60]

The seed-1 approach (by default its 3000 -> 1200 m clip) is rendered in short runs of
consecutive frames (`--segments`: first frame of each run, 30 frames = 30 m), each frame
twice: with the aircraft and without it (same clouds, jitter and sensor noise, so their
difference is the aircraft's signal alone). Both sequences are also written with the
simulator's mp4v codec (or `--fourcc`) and decoded. The line method then measures every
frame from the true centre, axis and span (no detection, no track), on:

    raw          rendered - rendered without aircraft: the method alone (taper of the tip,
                 fuselage, tail and gear beside the wing, PSF, pixel phase, jitter);
    raw+noise    the same plus white noise of the sensor's read level (1.6 DN);
    coded        decoded - decoded without aircraft: the codec (macroblocks, quantisation);
    coded-raw    decoded - rendered without aircraft: the codec's background error too.

Printed per run: the mean range, frames measured / frames, span error median, mean and
standard deviation (px), and the median error of each tip (px, + = too far out).

    .venv/bin/python bench/bench_far_span.py --track TRACK.csv --truth truth.csv

prints instead the chain's own span error (a `track` CSV's span_px against the simulator's
truth.csv) by 250 m band: what the background model, detection and track add.
"""

from __future__ import annotations

import argparse
import csv
import pickle
import sys
import tempfile
from pathlib import Path
from typing import Any

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from service.sim.render import Renderer  # noqa: E402
from service.sim.scenario import make_scenario  # noqa: E402
from service.vision.line_tips import fuselage_centre, measure_line_tips  # noqa: E402

READ_NOISE_DN = 1.6
HALF_WH = (60, 45)  # half size of the window kept around the aircraft, pixels
SOURCES = ("raw", "raw+noise", "coded", "coded-raw")


class _NoAircraft(Renderer):
    """The same scene, noise and jitter, without the aircraft."""

    def _draw_mesh(self, *args: Any, **kwargs: Any) -> None:
        return None


def _coded(frames: list[np.ndarray], path: Path, fourcc: str) -> list[np.ndarray]:
    """The frames through a codec at 30 fps (the simulator's is mp4v), decoded."""
    h, w = frames[0].shape[:2]
    wr = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*fourcc), 30.0, (w, h))
    if not wr.isOpened():
        raise SystemExit(f"OpenCV cannot write the {fourcc} codec here")
    for im in frames:
        wr.write(im)
    wr.release()
    cap = cv2.VideoCapture(str(path))
    out = []
    while True:
        ok, im = cap.read()
        if not ok:
            break
        out.append(im)
    cap.release()
    return out


def _render(
    work: Path, segments: list[int], n: int, fourcc: str, end_range_m: float
) -> dict[int, dict[str, Any]]:
    key = f"{fourcc}_{end_range_m:.0f}_{'_'.join(map(str, segments))}_{n}"
    cache = work / f"far_span_{key}.pkl"
    if cache.is_file():
        with cache.open("rb") as fh:
            data: dict[int, dict[str, Any]] = pickle.load(fh)
            return data
    sc = make_scenario("approach", seed=1, start_range_m=3000.0, end_range_m=end_range_m)
    with_ac, without = Renderer(sc), _NoAircraft(sc)
    data = {}
    for f0 in segments:
        frames = [with_ac.render(f) for f in range(f0, f0 + n)]
        empty = [without.render(f)[0] for f in range(f0, f0 + n)]
        ext = ".avi" if fourcc == "MJPG" else ".mp4"
        coded = _coded([im for im, _ in frames], work / f"far_span_with{ext}", fourcc)
        coded0 = _coded(empty, work / f"far_span_without{ext}", fourcc)
        for k, (im, tr) in enumerate(frames):
            tips = tr.tips_uv + np.asarray(tr.jitter_uv)
            c = tips.mean(axis=0)
            x0, y0 = int(c[0]) - HALF_WH[0], int(c[1]) - HALF_WH[1]

            def crop(img: np.ndarray, x0: int = x0, y0: int = y0) -> np.ndarray:
                g = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
                return g[y0 : y0 + 2 * HALF_WH[1] + 1, x0 : x0 + 2 * HALF_WH[0] + 1].astype(
                    np.float32
                )

            data[f0 + k] = {
                "segment": f0, "origin": (x0, y0), "tips": tips[np.argsort(tips[:, 0])],
                "span": tr.span_px, "range": tr.range_m, "raw": crop(im), "raw0": crop(empty[k]),
                "cod": crop(coded[k]), "cod0": crop(coded0[k]),
            }  # fmt: skip
    with cache.open("wb") as out:
        pickle.dump(data, out)
    return data


def _errors(d: dict[str, Any], diff: np.ndarray, sigma: float) -> tuple[float, float, float]:
    """(span error, left tip error, right tip error) in pixels, NaN when not measured."""
    tips, span = d["tips"], float(d["span"])
    c = tips.mean(axis=0)
    axis = (tips[1] - tips[0]) / span
    box = (
        int(c[0] - 0.3 * span),
        int(c[1] - 0.3 * span),
        int(c[0] + 0.3 * span) + 1,
        int(c[1] + 0.3 * span) + 1,
    )
    centre = fuselage_centre(diff, d["origin"], box)
    m = measure_line_tips(diff, d["origin"], centre, axis, span, sigma)
    if m is None:
        return (np.nan, np.nan, np.nan)
    return (
        m.span_px - span,
        float(-(m.tips_uv[0] - tips[0]) @ axis),
        float((m.tips_uv[1] - tips[1]) @ axis),
    )


def chain_errors(track_csv: Path, truth_csv: Path) -> None:
    """The chain's measured span minus the true span, by 250 m band of true range."""
    with track_csv.open(encoding="utf-8") as fh:
        trk = list(csv.DictReader(fh))
    with truth_csv.open(encoding="utf-8") as fh:
        tru = list(csv.DictReader(fh))
    bands: dict[int, list[float]] = {}
    counts: dict[int, int] = {}
    for k, t in zip(trk, tru, strict=False):
        if not t["span_px"]:
            continue
        band = int(float(t["range_m"]) // 250) * 250
        counts[band] = counts.get(band, 0) + 1
        if k["span_px"]:
            bands.setdefault(band, []).append(float(k["span_px"]) - float(t["span_px"]))
    print(f"chain's span error by band ({track_csv.name} against {truth_csv.name})")
    print(f"{'band_m':>9} {'measured':>9} {'med_px':>7} {'mad_px':>7}")
    for band in sorted(counts):
        e = np.asarray(bands.get(band, []))
        head = f"{band:>4d}-{band + 250:<4d} {len(e):>4d}/{counts[band]:<4d}"
        if len(e) == 0:
            print(head)
            continue
        med = float(np.median(e))
        print(f"{head} {med:>+7.2f} {1.4826 * float(np.median(np.abs(e - med))):>7.2f}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--work", default=str(Path(tempfile.gettempdir()) / "runway-bench-far"))
    ap.add_argument("--segments", default="150,450,750,1000,1250,1500")
    ap.add_argument("--frames", type=int, default=60, help="consecutive frames per run")
    ap.add_argument("--fourcc", default="mp4v", help="codec (the simulator writes mp4v)")
    ap.add_argument(
        "--end-range-m", type=float, default=1200.0,
        help="end of the approach: the camera is aimed at the whole approach, so 1200 puts the "
        "far aircraft in clear sky at the image centre, 100 (bench_tracking's approach) puts it "
        "in front of a cloud at the left",
    )  # fmt: skip
    ap.add_argument("--track", help="a track CSV: print the chain's span error instead")
    ap.add_argument("--truth", help="the simulator's truth.csv for --track")
    args = ap.parse_args(argv)
    if args.track:
        if not args.truth:
            ap.error("--track needs --truth")
        chain_errors(Path(args.track), Path(args.truth))
        return 0
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    segments = [int(s) for s in args.segments.split(",") if s]
    data = _render(work, segments, args.frames, args.fourcc, args.end_range_m)
    rng = np.random.default_rng(0)
    res: dict[tuple[str, int], list[tuple[float, ...]]] = {}
    for _, d in sorted(data.items()):
        sig_white = READ_NOISE_DN
        diffs = {
            "raw": (d["raw"] - d["raw0"], 0.5),
            "raw+noise": (
                d["raw"]
                - d["raw0"]
                + rng.normal(0.0, sig_white, d["raw"].shape).astype(np.float32),
                sig_white,
            ),
            "coded": (d["cod"] - d["cod0"], sig_white),
            "coded-raw": (d["cod"] - d["raw0"], sig_white),
        }
        for name, (diff, sigma) in diffs.items():
            e = _errors(d, np.asarray(diff, np.float32), sigma)
            res.setdefault((name, d["segment"]), []).append((float(d["range"]), *e))
    print(f"line method from the true centre, axis and span (seed-1 approach, 3000 -> "
          f"{args.end_range_m:.0f} m, codec {args.fourcc})")  # fmt: skip
    print(f"{'source':<10} {'range_m':>7} {'ok':>7} {'med_px':>7} {'mean_px':>7} {'sd_px':>6} "
          f"{'left':>6} {'right':>6}")  # fmt: skip
    for name in SOURCES:
        for seg in segments:
            a = np.asarray(res[(name, seg)])
            ok = a[np.isfinite(a[:, 1])]
            head = f"{name:<10} {a[:, 0].mean():>7.0f} {len(ok):>3d}/{len(a):<3d}"
            if len(ok) == 0:
                print(head)
                continue
            e = ok[:, 1]
            print(f"{head} {np.median(e):>+7.2f} {e.mean():>+7.2f} {e.std():>6.2f} "
                  f"{np.median(ok[:, 2]):>+6.2f} {np.median(ok[:, 3]):>+6.2f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
