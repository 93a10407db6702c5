"""Why frames are not valid, and how honest the reported 2 sigma is, by range band (issue 4).

    .venv/bin/python bench/bench_validity.py [--work DIR] [--seeds 1,2,3,4|own] [--only approach]
        [--codec mp4v|h264 [--bitrate-mbps X]] [--rerun] [--per-run] [--set FIELD=VALUE ...]

The same renders and chain as bench_seeds (WORK/seed<N>/<scenario>). The first run steps the
whole chain (bench_tracking.run_scenario) and records, per frame, what the validity rules
read: the track state, the recent range residuals, fixes and tip offsets
(WORK/seed<N>/<scenario>/validity_diag.pkl). Later runs only re-evaluate the rules and the
reported covariance of the current code on that record (seconds): neither feeds back into
the track, so this is exact for changes to the rules and the covariance floor, not for
changes to the measurement or the filter (then pass --rerun). --set overrides a ChainConfig
field for the re-evaluation (e.g. --set scatter_floor_k=0.7). --seeds own reads
bench_tracking's six scenarios (WORK/<scenario>, each with its own seed).

Printed for all runs together, per band of true range: the frames whose true span is
>= 6 px, the share of them that is valid, the first rule that blocks the others (the
integrity monitor's reason, then the chain's: service.pipeline.chain_rules_reason), and over
the valid frames the 2-sigma coverage of the range and of the 3-D position, the p95 of
|range error| / sigma_range, the wild rows (> 20 % off), and the integrity: the largest
3-D error over the protection level and the valid rows whose error exceeds it (the
protection level must bound every error: any row over it is a failure of the monitor).
"""

from __future__ import annotations

import argparse
import json
import math
import pickle
import sys
import tempfile
from collections import Counter
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import bench_tracking as bt  # noqa: E402

from calibration.camera_file import load_camera  # noqa: E402
from service import pipeline  # noqa: E402
from service.evaluation import coverage  # noqa: E402
from service.sim.encode import CODECS, video_spec  # noqa: E402
from service.tracking import integrity  # noqa: E402
from service.tracking.output import TrackStatus  # noqa: E402

BANDS_M = ((0.0, 100.0), (100.0, 300.0), (300.0, 800.0), (800.0, 1100.0), (1100.0, 1500.0),
           (1500.0, 2500.0), (2500.0, 3100.0))  # fmt: skip
CHI2_3DOF_2SIGMA = 8.0249  # 95.45 %
DIAG_NAME = "validity_diag.pkl"


@dataclass(frozen=True, slots=True)
class FrameDiag:
    """What the validity rules of one frame read (service.pipeline.step)."""

    t_s: float
    track: Any  # TrackState | None
    residuals: tuple[tuple[float, float], ...]
    fixes: tuple[tuple[float, float, float, float], ...]
    offsets: tuple[tuple[float, float, float], ...]
    valid: bool  # as the chain said when recorded


def _record(name: str, run_args: argparse.Namespace, work: Path, video: Any) -> list[FrameDiag]:
    """Run the chain as bench_tracking does, recording each frame's FrameDiag."""
    rec: list[FrameDiag] = []
    real_step = pipeline.step  # bench_tracking calls it as its module global `step`

    def recording_step(state: Any, frame: Any) -> Any:
        new, out = real_step(state, frame)
        rec.append(FrameDiag(out.t_s, new.track, new.range_residuals, new.recent_fixes,
                             new.tip_offsets, bool(out.valid)))  # fmt: skip
        return new, out

    setattr(bt, "step", recording_step)  # noqa: B010 - a module global (mypy: not exported)
    try:
        bt.run_scenario(name, run_args, work, video)
    finally:
        setattr(bt, "step", real_step)  # noqa: B010
    with (work / name / DIAG_NAME).open("wb") as fh:
        pickle.dump(rec, fh)
    return rec


# The monitor's fields the chain sets each frame (pipeline.integrity_config), and what sets
# them: a --set of the field itself would change nothing.
CHAIN_SET_INTEGRITY = {
    "integrity.bearing_floor_rad": "bearing_floor_px / bearing_scatter_k",
    "integrity.range_floor_frac": "min_span_floor_px / line_span_floor_px / scatter_floor_k",
    "integrity.range_bias_frac": "pl_span_bias_px",
}


def _cfg(
    run: Path, overrides: dict[str, Any] | None = None, monitor: dict[str, Any] | None = None
) -> tuple[Any, pipeline.ChainConfig]:
    """The camera, and the chain configuration (with its monitor's) bench_tracking uses
    (rules and floors only: the track stage is not run here), with overrides of ChainConfig
    fields and monitor ones of IntegrityConfig fields."""
    cam = load_camera(run / "camera.yaml")
    wingspan = float(json.loads((run / "scenario.json").read_text(encoding="utf-8"))["scenario"]
                     ["wingspan_m"])  # fmt: skip
    icfg = integrity.IntegrityConfig(
        bearing_floor_rad=bt.BEARING_FLOOR_PX / cam.fx,
        max_range_rate_sigma_mps=integrity.RANGE_RATE_SIGMA_MPS,
    )
    # The aircraft model bench_tracking configures (its heading "aircraft", the default):
    # without it the protection level would carry the unmeasured crab's allowance, which the
    # recorded chain did not.
    fin_arm_m, tip_chord_m = bt.aircraft_model(wingspan)
    cfg = pipeline.ChainConfig(wingspan_m=wingspan, integrity=icfg,
                               bearing_floor_px=bt.BEARING_FLOOR_PX, fin_arm_m=fin_arm_m,
                               tip_chord_m=tip_chord_m)  # fmt: skip
    cfg = replace(cfg, integrity=replace(cfg.integrity, **(monitor or {})))
    return cam, replace(cfg, **(overrides or {}))


def _evaluate(
    run: Path,
    rec: list[FrameDiag],
    overrides: dict[str, Any] | None = None,
    monitor: dict[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """Per frame: truth, reason ("ok" = valid), and for valid frames the errors."""
    cam, cfg = _cfg(run, overrides, monitor)
    truth = bt._truth_csv(run)
    rows = []
    for i, d in enumerate(rec[: len(truth.range_m)]):
        state = replace(pipeline.initial_state(cam, cfg), range_residuals=d.residuals,
                        recent_fixes=d.fixes, tip_offsets=d.offsets)  # fmt: skip
        row: dict[str, Any] = {
            "range": float(truth.range_m[i]), "span": float(truth.span_px[i]),
            "visible": bool(truth.visible[i]), "recorded_valid": d.valid,
        }  # fmt: skip
        track = d.track
        if track is None:
            row["reason"] = "no-track"
            rows.append(row)
            continue
        icfg = pipeline.integrity_config(state, track, d.fixes, d.residuals)
        rep = integrity.assess(track, d.t_s, icfg)
        reason = rep.reason
        if reason == "ok":
            reason = pipeline.chain_rules_reason(d.residuals, d.fixes, d.offsets, cfg)
        if reason == "ok" and track.status != TrackStatus.CONFIRMED:
            reason = f"status-{track.status}"
        row["reason"] = reason
        if track.status == TrackStatus.CONFIRMED and truth.visible[i]:
            # What the confirmed track says, valid or not (beyond ~1.1 km none is valid).
            rng_m = float(np.linalg.norm(track.x[:3]))
            row["c_dr_frac"] = (rng_m - float(truth.range_m[i])) / float(truth.range_m[i])
            row["c_dz_m"] = float(track.x[2]) - float(truth.pos[i, 2])
            row["c_pl_frac"] = rep.protection_level_m / float(truth.range_m[i])
        if reason == "ok" and truth.visible[i]:
            pos = np.asarray(track.x[:3], dtype=np.float64)
            cov = integrity.reported_cov(pos, track.p[:3, :3], icfg.bearing_floor_rad,
                                         icfg.range_floor_frac)  # fmt: skip
            err = pos - truth.pos[i]
            rng = float(np.linalg.norm(pos))
            u = pos / rng
            sig_r = math.sqrt(float(u @ cov @ u))
            row["dr"] = rng - float(truth.range_m[i])
            row["z_r"] = abs(row["dr"]) / sig_r
            row["in3"] = float(err @ np.linalg.solve(cov, err)) <= CHI2_3DOF_2SIGMA
            row["wild"] = float(np.linalg.norm(err)) > 0.2 * float(truth.range_m[i])
            row["e_pl"] = float(np.linalg.norm(err)) / rep.protection_level_m
        rows.append(row)
    return rows


def _pl_figures(val: list[dict[str, Any]]) -> str:
    """The largest 3-D error over the protection level, and the rows above 1, of valid rows."""
    e_pl = np.asarray([r["e_pl"] for r in val])
    return f"{np.max(e_pl):10.2f}  {int(np.sum(e_pl > 1.0)):7d}"


def signed_z(rows: list[dict[str, Any]]) -> list[float]:
    """Per frame, in frame order: the valid frame's range error over its reported sigma
    (signed), NaN for the others (the series whose correlation time sets how many
    independent samples the coverage rests on)."""
    return [math.copysign(r["z_r"], r["dr"]) if "z_r" in r else math.nan for r in rows]


def _coverage_interval(val: list[dict[str, Any]], n_eff: float) -> str:
    """The range and 3-D coverage's 95 % intervals over n_eff independent samples."""
    r_lo, r_hi = coverage.wilson_interval(float(np.mean([r["z_r"] <= 2.0 for r in val])), n_eff)
    d_lo, d_hi = coverage.wilson_interval(float(np.mean([r["in3"] for r in val])), n_eff)
    return (
        f"independent samples ~{n_eff:.0f}: 95 % interval of the coverage, range "
        f"{r_lo:.2f}-{r_hi:.2f}, 3-D {d_lo:.2f}-{d_hi:.2f}"
    )


def _band_table(rows: list[dict[str, Any]], n_eff: float | None = None) -> str:
    lines = ["band m        >=6px  valid  top blocking reasons (share of the >=6px frames)"]
    cov = ["band m        valid  2sig range  2sig 3-D  p95 |dr|/sig  wild  max err/PL  over PL"]
    for lo, hi in BANDS_M:
        inb = [r for r in rows if lo <= r["range"] < hi and r["visible"]]
        six = [r for r in inb if r["span"] >= 6.0]
        if six:
            n = len(six)
            c = Counter(r["reason"] for r in six if r["reason"] != "ok")
            top = ", ".join(f"{k} {v / n:.2f}" for k, v in c.most_common(4))
            ok = sum(r["reason"] == "ok" for r in six) / n
            lines.append(f"{lo:5.0f}-{hi:<5.0f} {n:7d}  {ok:5.2f}  {top}")
        val = [r for r in inb if "z_r" in r]
        if val:
            z = np.asarray([r["z_r"] for r in val])
            cov.append(
                f"{lo:5.0f}-{hi:<5.0f} {len(val):7d}  {np.mean(z <= 2.0):10.2f}"
                f"  {np.mean([r['in3'] for r in val]):8.2f}  {np.percentile(z, 95):12.2f}"
                f"  {sum(r['wild'] for r in val):4d}  {_pl_figures(val)}"
            )
    conf = [
        "band m    confirmed  range err mean / RMS %   z RMSE m   median PL / range   "
        "(the confirmed track, valid or not)"
    ]
    for lo, hi in BANDS_M:
        cf = [r for r in rows if lo <= r["range"] < hi and "c_dr_frac" in r]
        if cf:
            dr = 100.0 * np.asarray([r["c_dr_frac"] for r in cf])
            dz = np.asarray([r["c_dz_m"] for r in cf])
            pl = np.median([r["c_pl_frac"] for r in cf])
            rms_pct, z_rmse_m = np.sqrt(np.mean(dr**2)), np.sqrt(np.mean(dz**2))
            conf.append(
                f"{lo:5.0f}-{hi:<5.0f} {len(cf):7d}  {np.mean(dr):+10.2f} / {rms_pct:6.2f}"
                f"  {z_rmse_m:11.1f}  {pl:14.3f}"
            )
    six = [r for r in rows if r["visible"] and r["span"] >= 6.0]
    val = [r for r in rows if "z_r" in r]
    z = np.asarray([r["z_r"] for r in val]) if val else np.zeros(0)
    nv = sum(r["reason"] == "ok" and not r["visible"] for r in rows)
    lines.append(f"all         {len(six):7d}  {np.mean([r['reason'] == 'ok' for r in six]):5.2f}")
    if val:
        cov.append(
            f"all         {len(val):7d}  {np.mean(z <= 2.0):10.2f}"
            f"  {np.mean([r['in3'] for r in val]):8.2f}  {np.percentile(z, 95):12.2f}"
            f"  {sum(r['wild'] for r in val):4d}  {_pl_figures(val)}"
            f"   valid while not visible: {nv}"
        )
        n_eff = coverage.effective_samples(signed_z(rows)) if n_eff is None else n_eff
        cov.append(_coverage_interval(val, n_eff))
    near = [r["dr"] for r in val if r["range"] < 300.0]
    mid = [abs(r["dr"]) / r["range"] for r in val if 300.0 <= r["range"] < 800.0]
    if near and mid:
        rmse = math.sqrt(float(np.mean(np.square(near))))
        cov.append(f"valid frames pooled: <300 m range RMSE {rmse:.3f} m, 300-800 m mean |dr| "
                   f"{100 * np.mean(mid):.3f} %")  # fmt: skip
    return "\n".join(lines) + "\n\n" + "\n".join(cov) + "\n\n" + "\n".join(conf)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--work", default=str(Path(tempfile.gettempdir()) / "runway-bench-seeds"))
    ap.add_argument(
        "--seeds", default="1,2,3,4",
        help='comma-separated seeds, or "own": each scenario\'s own, in WORK/<scenario>',
    )  # fmt: skip
    ap.add_argument("--only", default="approach", help="comma-separated scenarios")
    ap.add_argument("--codec", choices=CODECS, default="mp4v", help="video codec of the renders")
    ap.add_argument("--bitrate-mbps", type=float, default=None, help="h264/h265 bit rate")
    ap.add_argument("--hfov-deg", type=bt._hfov_deg, default=None,
                    help="as bench_tracking --hfov-deg")  # fmt: skip
    ap.add_argument("--rerun", action="store_true", help="step the chain again, new record")
    ap.add_argument("--per-run", action="store_true", help="also print each run's table")
    ap.add_argument(
        "--set", action="append", default=[], metavar="FIELD=VALUE",
        help="a numeric ChainConfig field for the re-evaluation (not with --rerun's chain); "
        "integrity.FIELD=VALUE for one of the monitor's (IntegrityConfig)",
    )  # fmt: skip
    args = ap.parse_args(argv)
    overrides: dict[str, Any] = {}
    monitor: dict[str, float] = {}
    for item in args.set:
        key, _, value = item.partition("=")
        field_name = key.removeprefix("integrity.")
        fields = (integrity.IntegrityConfig if key.startswith("integrity.")
                  else pipeline.ChainConfig).__dataclass_fields__  # fmt: skip
        if field_name not in fields:
            ap.error(f"--set: no ChainConfig field {key!r} (integrity.FIELD for the monitor's)")
        if key in CHAIN_SET_INTEGRITY:
            ap.error(f"--set {key}: the chain sets it each frame; set {CHAIN_SET_INTEGRITY[key]}")
        try:
            number = float(value)
        except ValueError:
            ap.error(f"--set {key}: expected a number, got {value!r}")
        if key.startswith("integrity."):
            monitor[field_name] = number
        else:
            overrides[key] = number
    # "own": each scenario's own seed, rendered in WORK/<scenario> (bench_tracking's layout).
    own = args.seeds.strip() == "own"
    seeds: list[int | None] = (
        [None] if own else [int(s) for s in args.seeds.split(",") if s.strip()]
    )
    names = [n for n in args.only.split(",") if n]
    for name in names:
        if name not in bt.SCENARIOS:
            ap.error(f"unknown scenario {name!r}: expected one of {', '.join(bt.SCENARIOS)}")
    video = video_spec(args.codec, args.bitrate_mbps)
    every: list[dict[str, Any]] = []
    every_n_eff = 0.0  # the runs' independent samples add up
    for seed in seeds:
        flags = ["--codec", args.codec] + ([] if seed is None else ["--seed", str(seed)])
        if args.bitrate_mbps is not None:
            flags += ["--bitrate-mbps", str(args.bitrate_mbps)]
        if args.hfov_deg is not None:
            flags += ["--hfov-deg", str(args.hfov_deg)]
        run_args = bt.build_parser().parse_args(flags)
        work = Path(args.work) / ("" if seed is None else f"seed{seed}")
        work.mkdir(parents=True, exist_ok=True)
        for name in names:
            diag = work / name / DIAG_NAME
            if args.rerun or not diag.is_file():
                rec = _record(name, run_args, work, video)
            else:
                with diag.open("rb") as fh:
                    rec = pickle.load(fh)  # our own record
            rows = _evaluate(work / name, rec, overrides, monitor)
            changed = sum(r["recorded_valid"] != (r["reason"] == "ok") for r in rows)
            label = "own" if seed is None else str(seed)
            print(f"seed {label} {name}: {len(rows)} frames, {changed} differ in valid from the "
                  "record", file=sys.stderr)  # fmt: skip
            n_eff = coverage.effective_samples(signed_z(rows))
            if args.per_run:
                print(f"\nseed {label} {name}\n{_band_table(rows, n_eff)}")
            every += rows
            every_n_eff += n_eff
    extra = "".join(f", {k}={v:g}" for k, v in overrides.items())
    extra += "".join(f", integrity.{k}={v:g}" for k, v in monitor.items())
    print(f"\ncodec {args.codec}, seeds {args.seeds}, {args.only}{extra}: all runs together")
    print(_band_table(every, every_n_eff))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
