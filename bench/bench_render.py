"""Simulator figures: render speed on one core, and the realism checks quoted in
docs/simulator.md (prints figures; with --realism also writes the crops under docs/img/).

    .venv/bin/python bench/bench_render.py              # speed, 720p and FHD
    .venv/bin/python bench/bench_render.py --realism    # contrast, noise, blur + crops
    .venv/bin/python bench/bench_render.py --realism --scenario low-contrast

CPU time (time.process_time) is reported beside wall time because the machine may be shared;
OpenCV runs on one thread, so the figure is a one-core figure.
"""

from __future__ import annotations

import argparse
import itertools
import math
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
from scipy.optimize import curve_fit

from service.sim.render import FrameTruth, Renderer
from service.sim.scenario import Sensor, make_scenario

CROP_RANGES_M = (300.0, 1000.0, 2500.0)
CROP_NAMES = {300.0: "sim_300m.png", 1000.0: "sim_1km.png", 2500.0: "sim_2500m.png"}
IMG_DIR = Path(__file__).resolve().parent.parent / "docs" / "img"


def speed(name: str, frames: int) -> None:
    sc = make_scenario(name, seed=1)
    t0 = time.perf_counter()
    r = Renderer(sc)
    _ = r.prep  # the per-run scene (background, noise pool) is built lazily
    setup_s = time.perf_counter() - t0
    n = r.n_frames
    idx = [round(i * (n - 1) / max(1, frames - 1)) for i in range(frames)]
    cpu_ms, wall_ms, by_range = [], [], []
    for i in idx:
        c0, w0 = time.process_time(), time.perf_counter()
        _, tr = r.render(i)
        cpu_ms.append(1000 * (time.process_time() - c0))
        wall_ms.append(1000 * (time.perf_counter() - w0))
        by_range.append((tr.range_m, cpu_ms[-1]))
    w, h = r.cam.image_size_wh
    print(f"{name} {w}x{h}: set-up {setup_s:.2f} s; {len(idx)} frames")
    print(f"  cpu ms/frame: mean {statistics.mean(cpu_ms):.1f}  median "
          f"{statistics.median(cpu_ms):.1f}  max {max(cpu_ms):.1f}")  # fmt: skip
    print(f"  wall ms/frame: mean {statistics.mean(wall_ms):.1f}  max {max(wall_ms):.1f}")
    for lo, hi in ((0, 300), (300, 1000), (1000, 2000), (2000, math.inf)):
        sel = [c for rg, c in by_range if lo <= rg < hi]
        if sel:
            print(f"  range {lo:>4}-{hi:<5} m: cpu mean {statistics.mean(sel):.1f} ms "
                  f"({len(sel)} frames)")  # fmt: skip


def _frame_at(r: Renderer, range_m: float) -> int:
    lo, hi = 0, r.n_frames - 1  # range decreases with frame on an approach
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if r.truth(mid).range_m > range_m:
            lo = mid
        else:
            hi = mid
    return hi


def _codec_round_trip(
    frames: list[npt.NDArray[np.uint8]], fps: float
) -> list[npt.NDArray[np.uint8]]:
    with tempfile.TemporaryDirectory() as d:
        path = str(Path(d) / "clip.mp4")
        h, w = frames[0].shape[:2]
        wr = cv2.VideoWriter(path, cv2.VideoWriter.fourcc(*"mp4v"), fps, (w, h))
        for f in frames:
            wr.write(f)
        wr.release()
        cap = cv2.VideoCapture(path)
        out = []
        while True:
            ok, img = cap.read()
            if not ok:
                break
            out.append(np.asarray(img, dtype=np.uint8))
        cap.release()
    return out


def _grey(img: npt.NDArray[np.uint8]) -> npt.NDArray[np.float64]:
    return np.asarray(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), dtype=np.float64)


def _wing_contrast(grey: npt.NDArray[np.float64], tr: FrameTruth) -> tuple[float, float]:
    """Mean grey level along the outer half of each wing minus the sky 6-10 px above it;
    and the peak (most negative) contrast along the same samples."""
    (ul, vl), (ur, vr) = tr.tips_uv[np.argsort(tr.tips_uv[:, 0])]
    vals, sky = [], []
    for a in np.concatenate([np.linspace(0.05, 0.3, 12), np.linspace(0.7, 0.95, 12)]):
        u, v = ul + a * (ur - ul), vl + a * (vr - vl)
        iu, iv = round(u), round(v)
        vals.append(grey[iv - 1 : iv + 2, iu].min())
        sky.append(np.median(grey[iv - 10 : iv - 5, iu - 2 : iu + 3]))
    d = np.asarray(vals) - np.asarray(sky)
    return float(np.mean(d)), float(np.min(d))


def _lsf_fwhm(grey: npt.NDArray[np.float64], tr: FrameTruth) -> float:
    """FWHM (px) of a Gaussian fitted to the wing's vertical cross-profile near the tips,
    averaged over 20 columns aligned on the tip-to-tip line. Far out the wing is a line
    thinner than a pixel, so this is the line-spread function (PSF x pixel aperture, plus up
    to 1/12 px^2 from aligning on whole pixels)."""
    (ul, vl), (ur, vr) = tr.tips_uv[np.argsort(tr.tips_uv[:, 0])]
    acc = np.zeros(21)
    for a in np.concatenate([np.linspace(0.04, 0.2, 10), np.linspace(0.8, 0.96, 10)]):
        u, v = ul + a * (ur - ul), vl + a * (vr - vl)
        iu, iv = round(u), round(v)
        col = grey[iv - 10 : iv + 11, iu]
        acc += float(np.median(np.r_[col[:4], col[-4:]])) - col
    y = np.arange(21.0)

    def model(y: npt.NDArray[np.float64], a: float, mu: float, sig: float, c: float) -> Any:
        return a * np.exp(-0.5 * ((y - mu) / sig) ** 2) + c

    p, _ = curve_fit(model, y, acc, p0=(float(acc.max()), 10.0, 1.0, 0.0), maxfev=5000)
    return 2.355 * abs(float(p[2]))


def realism(write_crops: bool, name: str = "approach") -> None:
    sc = make_scenario(name, seed=1)
    r = Renderer(sc)
    # the same scene without noise or jitter, to measure the blur of the renderer itself
    quiet = Renderer(
        make_scenario(
            name, seed=1, sensor=Sensor(read_noise_dn=0.0, shot_gain_dn=0.0, jitter_px=0.0)
        )
    )
    write_crops = write_crops and name == "approach"
    print(f"{name} seed 1, {r.cam.image_size_wh[0]}x{r.cam.image_size_wh[1]}, "
          f"HFOV {sc.hfov_deg} deg, PSF sigma {sc.sensor.psf_sigma_px} px, visibility "
          f"{sc.lighting.visibility_m / 1000:.0f} km")  # fmt: skip
    print(f"{'range':>6} {'span px':>8} {'wing-sky raw':>13} {'wing-sky mp4':>13} "
          f"{'peak mp4':>9} {'sky noise raw':>14} {'sky noise mp4':>14} "
          f"{'LSF FWHM (noise-free)':>22}")  # fmt: skip
    if write_crops:
        IMG_DIR.mkdir(parents=True, exist_ok=True)
    for rng_m in CROP_RANGES_M:
        k = _frame_at(r, rng_m)
        raw = [r.render(i)[0] for i in range(k - 4, k + 5)]
        tr = r.truth(k)
        dec = _codec_round_trip(raw, sc.fps)
        g_raw, g_dec = _grey(raw[4]), _grey(dec[4])
        c_raw, _ = _wing_contrast(g_raw, tr)
        c_dec, pk = _wing_contrast(g_dec, tr)
        u, v = (round(x) for x in tr.tips_uv.mean(axis=0))

        # temporal noise in a sky patch 40 px above the aircraft: std of frame differences
        def tnoise(frames: list[npt.NDArray[np.uint8]], u: int = u, v: int = v) -> float:
            ps = [_grey(f)[v - 60 : v - 30, u - 40 : u + 40] for f in frames]
            d = [np.std(b - a) for a, b in itertools.pairwise(ps)]
            return float(np.mean(d)) / math.sqrt(2)

        fwhm = _lsf_fwhm(_grey(quiet.render(k)[0]), quiet.truth(k))
        print(f"{tr.range_m:>6.0f} {tr.span_px:>8.1f} {c_raw:>13.1f} {c_dec:>13.1f} {pk:>9.1f} "
              f"{tnoise(raw):>14.2f} {tnoise(dec):>14.2f} {fwhm:>22.2f}")  # fmt: skip
        if write_crops:
            half_w = max(48, int(0.8 * tr.span_px))
            half_h = max(27, int(half_w * 9 / 16))
            crop = dec[4][v - half_h : v + half_h, u - half_w : u + half_w]
            zoom = max(1, 320 // (2 * half_w))
            crop = np.asarray(
                cv2.resize(crop, None, fx=zoom, fy=zoom, interpolation=cv2.INTER_NEAREST),
                dtype=np.uint8,
            )
            cv2.imwrite(str(IMG_DIR / CROP_NAMES[rng_m]), crop)
            print(f"       wrote docs/img/{CROP_NAMES[rng_m]} ({2 * half_w}x{2 * half_h} px "
                  f"crop of the decoded mp4 frame, x{zoom} nearest-neighbour)")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--frames", type=int, default=60, help="frames spread over the scenario")
    ap.add_argument("--realism", action="store_true", help="contrast / noise / blur checks")
    ap.add_argument("--no-crops", action="store_true", help="with --realism: write no PNGs")
    ap.add_argument("--scenario", default="approach",
                    help="with --realism: the scenario (crops only for approach)")  # fmt: skip
    args = ap.parse_args()
    cv2.setNumThreads(1)
    if args.realism:
        realism(write_crops=not args.no_crops, name=args.scenario)
        return
    for name in ("approach", "fhd-approach"):
        speed(name, args.frames)


if __name__ == "__main__":
    main()
