"""How much of the chain's error is the codec's? One approach, several encodings, one table.

    .venv/bin/python bench/bench_codecs.py [--work DIR] [--seed 1] [--start-range-m 800]
        [--end-range-m 200] [--codecs lossless,mp4v,mjpeg,h264-4M,h264-2M,h265-2M]

Renders the simulator's approach once, frame by frame, to lossless PNG (WORK/png, with the
scenario's truth.csv and camera.yaml), then encodes those same frames:

- lossless: the PNG folder itself (`track --fps`);
- any `runway-tracker simulate --codec` (service/sim/encode.py, the same encoder code):
  mp4v: OpenCV's VideoWriter, the simulator's default; mjpeg: OpenCV's VideoWriter, MJPG in
  AVI (OpenCV's default JPEG quality); ffv1: lossless FFV1 in AVI through ffmpeg;
  h264-NM / h265-NM: the ffmpeg command-line tool with libx264 / libx265 at N Mbit/s
  (constant bit rate, a 2 s GOP, as an IP camera streams; one encoder thread, since threaded
  rate control made the files, and the figures, differ from run to run); when ffmpeg or the
  encoder is missing the row says so instead of a figure.

Each is tracked with `runway-tracker track` and scored with `runway-tracker evaluate`
against the same truth. Prints, per encoding, the file's bit rate and, by band, the
detected (valid) fraction, the range RMSE and the mean absolute range error (%), with the
core chain's bars of issue 2 beside them. Figures only: nothing is asserted.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from calibration.camera_file import save_opencv_camera  # noqa: E402
from service.errors import InputError  # noqa: E402
from service.sim.encode import VideoSpec, VideoWriter, video_spec  # noqa: E402
from service.sim.output import TRUTH_COLUMNS, truth_row  # noqa: E402
from service.sim.render import Renderer  # noqa: E402
from service.sim.scenario import make_scenario  # noqa: E402

CODECS = ("lossless", "mp4v", "mjpeg", "h264-4M", "h264-2M", "h265-2M")
BANDS = ("<300", "300-800")
WINGSPAN_M = 8.5
# Issue 2's bars for the bands printed.
BARS = {"<300": "range RMSE <= 0.6 m", "300-800": "mean |range err| <= 0.4 %"}


def render_lossless(work: Path, seed: int, start_m: float, end_m: float) -> tuple[int, float]:
    """WORK/png/NNNNN.png, WORK/truth.csv, WORK/camera.yaml; (frames, fps). Reused when the
    same clip is already there."""
    sc = make_scenario("approach", seed=seed, start_range_m=start_m, end_range_m=end_m)
    stamp = work / "scenario.json"
    key = json.dumps(sc.to_dict(), sort_keys=True)
    png = work / "png"
    if stamp.exists() and stamp.read_text(encoding="utf-8") == key:
        return len(list(png.glob("*.png"))), sc.fps
    if work.exists():
        shutil.rmtree(work)
    png.mkdir(parents=True)
    ren = Renderer(sc)
    save_opencv_camera(work / "camera.yaml", ren.cam)
    with (work / "truth.csv").open("w", newline="", encoding="utf-8") as fh:
        wr = csv.writer(fh)
        wr.writerow(TRUTH_COLUMNS)
        for i in range(ren.n_frames):
            img, tr = ren.render(i)
            cv2.imwrite(str(png / f"{i:05d}.png"), img, [cv2.IMWRITE_PNG_COMPRESSION, 1])
            wr.writerow(truth_row(tr))
    stamp.write_text(key, encoding="utf-8")
    return ren.n_frames, sc.fps


def _encode_pngs(png: Path, out: Path, spec: VideoSpec, fps: float) -> str | None:
    """The PNG frames through service.sim.encode (what `simulate --codec` writes)."""
    frames = sorted(png.glob("*.png"))
    first = cv2.imread(str(frames[0]))
    if first is None:
        return f"cannot read {frames[0]}"
    h, w = first.shape[:2]
    try:
        with VideoWriter(out, spec, fps, (w, h)) as vw:
            for f in frames:
                img = cv2.imread(str(f))
                if img is None:
                    return f"cannot read {f}"
                vw.write(img)
    except InputError as exc:
        return str(exc)
    return None


def encode(work: Path, codec: str, fps: float) -> tuple[Path | None, str | None]:
    """(input for `track`, None) or (None, why not). codec: lossless, or a `simulate --codec`
    name with an optional bit rate, e.g. mp4v, mjpeg, ffv1, h264-4M, h265-2M."""
    png = work / "png"
    if codec == "lossless":
        return png, None
    name, _, rate = codec.partition("-")
    try:
        spec = video_spec(name, float(rate.rstrip("M")) if rate else None)
    except (InputError, ValueError) as exc:
        return None, str(exc)
    out = work / f"{codec}{Path(spec.file_name).suffix}"
    why = _encode_pngs(png, out, spec, fps)
    return (None, why) if why else (out, None)


def _cli(*args: str) -> None:
    """Run a `runway-tracker` subcommand; its own summary is not printed (one table here)."""
    res = subprocess.run(
        [sys.executable, "-m", "service", *args], capture_output=True, text=True, cwd=ROOT
    )
    if res.returncode != 0:
        raise SystemExit(f"runway-tracker {args[0]} failed ({res.returncode}): {res.stderr}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", default=str(Path(tempfile.gettempdir()) / "runway-bench-codecs"))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--start-range-m", type=float, default=800.0)
    ap.add_argument("--end-range-m", type=float, default=200.0)
    ap.add_argument("--codecs", default=",".join(CODECS))
    args = ap.parse_args()
    work = Path(args.work)
    t0 = time.perf_counter()
    n, fps = render_lossless(work, args.seed, args.start_range_m, args.end_range_m)
    took_s = time.perf_counter() - t0
    print(f"approach seed {args.seed}, {args.start_range_m:g} -> {args.end_range_m:g} m: "
          f"{n} frames at {fps:g} fps ({took_s:.0f} s to render or reuse)")  # fmt: skip
    head = f"{'encoding':<10} {'Mbit/s':>7}"
    for b in BANDS:
        head += f" | {b + ' valid':>13} {'r_rmse m':>9} {'|r| %':>6}"
    print(head)
    for codec in args.codecs.split(","):
        src, why = encode(work, codec, fps)
        if src is None or why is not None:
            print(f"{codec:<10} not available: {why}")
            continue
        size = (
            sum(p.stat().st_size for p in src.glob("*.png")) if src.is_dir() else src.stat().st_size
        )
        mbps = size * 8 / (n / fps) / 1e6
        trk = work / f"track_{codec}.csv"
        extra = ["--fps", f"{fps:g}"] if src.is_dir() else []
        _cli("track", str(src), "--camera", str(work / "camera.yaml"), "--wingspan",
             f"{WINGSPAN_M:g}", "--out", str(trk), "--no-progress", *extra)  # fmt: skip
        ev = work / f"eval_{codec}"
        _cli("evaluate", "--track", str(trk), "--truth", str(work / "truth.csv"), "--out", str(ev))
        bands = json.loads((ev / "metrics.json").read_text(encoding="utf-8"))["bands"]
        row = f"{codec:<10} {mbps:7.2f}"
        for b in BANDS:
            m = bands[b]

            def num(key: str, scale: float = 1.0, prec: int = 2, m: dict[str, float] = m) -> str:
                v = m.get(key)
                return "-" if v is None else f"{float(v) * scale:.{prec}f}"

            row += f" | {num('detection_rate', 100, 1):>13} {num('range_rmse_m'):>9}"
            row += f" {num('range_mean_abs_pct'):>6}"
        print(row, flush=True)
    print("bars (issue 2): " + "; ".join(f"{b}: {BARS[b]}" for b in BANDS))


if __name__ == "__main__":
    main()
