"""Paper B's accuracy tables: per range band, error statistics of the camera track.

Per band (by TRUE range) over the frames where the aircraft is visible:
- n_visible: visible frames in the band; detection_rate: the share of them with a valid track;
- over the detected frames (valid track and visible): for each camera axis (x right, y down,
  z forward) the mean error, RMSE and STD of (track - truth), with STD the population
  standard deviation (ddof=0, so RMSE^2 = mean^2 + STD^2 exactly); range_rmse_m of
  (track range - true range); range_mean_abs_pct = 100 * mean(|range error| / true range);
  wild_rate: the share of detected frames whose 3-D position error exceeds 20 % of the true
  range; over_pl_count: the detected frames whose 3-D position error exceeds the protection
  level the track reported for them (integrity failures), max_error_over_pl the largest
  error / protection level among them (both None when the track carries no protection
  level);
- cover2_range: the share of the detected frames whose range error is within twice the
  track's reported range 1-sigma, cover2_samples the independent samples that share rests
  on (the errors are slow, service.evaluation.coverage), cover2_low / cover2_high its 95 %
  interval (all four None when the track carries no range sigma; issue 4's bar: 0.90-0.98,
  judged on the interval).
Bands with no detected frame report None for the error statistics (null in JSON).

Paper B reports Table 1 (1.5-2.5 km) and Table 2 (< 2 km) in this form; its printed RMSE and
STD do not satisfy RMSE^2 = mean^2 + STD^2, so its exact STD convention is unknown.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from service.evaluation import coverage

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

# (key, lower bound inclusive, upper bound exclusive), metres of true range
BANDS: tuple[tuple[str, float, float], ...] = (
    ("<300", 0.0, 300.0),
    ("300-800", 300.0, 800.0),
    ("800-1500", 800.0, 1500.0),
    ("1500-2500", 1500.0, 2500.0),
    ("<2000", 0.0, 2000.0),
    ("all", 0.0, math.inf),
)
METRIC_KEYS = (
    "n_visible", "detection_rate",
    "x_mean_m", "x_rmse_m", "x_std_m",
    "y_mean_m", "y_rmse_m", "y_std_m",
    "z_mean_m", "z_rmse_m", "z_std_m",
    "range_rmse_m", "range_mean_abs_pct", "wild_rate",
    "over_pl_count", "max_error_over_pl",
    "cover2_range", "cover2_samples", "cover2_low", "cover2_high",
)  # fmt: skip
WILD_FRACTION = 0.2


@dataclass(frozen=True, slots=True)
class Matched:
    """Track and truth on common samples (one per frame).

    t_s: (N,) image time. pos_true_m, pos_track_m: (N, 3) camera frame (NaN where unknown).
    range_true_m, range_track_m: (N,). visible: (N,) truth says the aircraft is in view.
    detected: (N,) the track is valid with a finite position. protection_level_m: (N,) the
    track's protection level (NaN where none), or None when the track has no such column.
    sigma_range_m: (N,) the track's reported range 1-sigma (NaN where none), or None likewise.
    """

    t_s: FloatArray
    pos_true_m: FloatArray
    pos_track_m: FloatArray
    range_true_m: FloatArray
    range_track_m: FloatArray
    visible: BoolArray
    detected: BoolArray
    protection_level_m: FloatArray | None = None
    sigma_range_m: FloatArray | None = None


def _f(x: float) -> float | None:
    return None if not math.isfinite(x) else float(x)


def band_metrics(m: Matched, lo_m: float, hi_m: float) -> dict[str, float | int | None]:
    in_band = m.visible & (m.range_true_m >= lo_m) & (m.range_true_m < hi_m)
    n_vis = int(in_band.sum())
    det = in_band & m.detected
    n_det = int(det.sum())
    out: dict[str, float | int | None] = {
        "n_visible": n_vis,
        "detection_rate": _f(n_det / n_vis) if n_vis else None,
    }
    err = m.pos_track_m[det] - m.pos_true_m[det]  # (n_det, 3)
    for k, axis in enumerate("xyz"):
        if n_det:
            e = err[:, k]
            out[f"{axis}_mean_m"] = _f(float(e.mean()))
            out[f"{axis}_rmse_m"] = _f(math.sqrt(float(np.mean(e**2))))
            out[f"{axis}_std_m"] = _f(float(e.std()))
        else:
            out[f"{axis}_mean_m"] = out[f"{axis}_rmse_m"] = out[f"{axis}_std_m"] = None
    if n_det:
        r_err = m.range_track_m[det] - m.range_true_m[det]
        out["range_rmse_m"] = _f(math.sqrt(float(np.mean(r_err**2))))
        out["range_mean_abs_pct"] = _f(100.0 * float(np.mean(np.abs(r_err) / m.range_true_m[det])))
        wild = np.linalg.norm(err, axis=1) > WILD_FRACTION * m.range_true_m[det]
        out["wild_rate"] = _f(float(wild.mean()))
    else:
        out["range_rmse_m"] = out["range_mean_abs_pct"] = out["wild_rate"] = None
    out["over_pl_count"], out["max_error_over_pl"] = _integrity(m, det, err)
    out.update(_coverage(m, det))
    return out


def _coverage(m: Matched, det: BoolArray) -> dict[str, float | None]:
    """cover2_range and its independent samples and 95 % interval over the detected frames
    with a reported range sigma (see the module's doc); all None without any."""
    keys = ("cover2_range", "cover2_samples", "cover2_low", "cover2_high")
    if m.sigma_range_m is None:
        return dict.fromkeys(keys)
    sig = m.sigma_range_m
    has = det & np.isfinite(sig) & (sig > 0.0)
    if not has.any():
        return dict.fromkeys(keys)
    # In frame order, NaN where the band has no scored frame: the correlation's lags stay
    # in frames across the gaps.
    z = np.full(len(sig), np.nan)
    z[has] = (m.range_track_m[has] - m.range_true_m[has]) / sig[has]
    share = float(np.mean(np.abs(z[has]) <= 2.0))
    samples = coverage.effective_samples(z)
    lo, hi = coverage.wilson_interval(share, samples)
    return dict(zip(keys, (share, samples, lo, hi), strict=True))


def _integrity(m: Matched, det: BoolArray, err: FloatArray) -> tuple[int | None, float | None]:
    """(frames whose 3-D error exceeds their protection level, the largest error / PL) over
    the detected frames with a protection level; (None, None) without any."""
    if m.protection_level_m is None:
        return None, None
    pl = m.protection_level_m[det]
    has = np.isfinite(pl) & (pl > 0.0)
    if not has.any():
        return None, None
    ratio = np.linalg.norm(err[has], axis=1) / pl[has]
    return int(np.count_nonzero(ratio > 1.0)), _f(float(ratio.max()))


def all_bands(m: Matched) -> dict[str, dict[str, float | int | None]]:
    return {key: band_metrics(m, lo, hi) for key, lo, hi in BANDS}


def format_table(bands: dict[str, dict[str, float | int | None]]) -> str:
    """A plain-text table, one row per band (paper B Tables 1-2 layout, all axes)."""
    head = (f"{'band (m)':>10} {'n_vis':>6} {'det%':>6} "
            + " ".join(f"{a + '_' + s:>8}" for a in "xyz" for s in ("mean", "rmse", "std"))
            + f" {'r_rmse':>8} {'|r|%':>6} {'wild%':>6} {'overPL':>6} {'e/PL':>5}"
            + f" {'2sig':>5} {'indep':>5}")  # fmt: skip
    lines = [head, "-" * len(head)]

    def num(v: float | int | None, w: int, scale: float = 1.0, prec: int = 2) -> str:
        return f"{'-':>{w}}" if v is None else f"{float(v) * scale:>{w}.{prec}f}"

    for key, row in bands.items():
        cells = [f"{key:>10}", f"{row['n_visible']:>6}", num(row["detection_rate"], 6, 100, 1)]
        cells += [num(row[f"{a}_{s}_m"], 8) for a in "xyz" for s in ("mean", "rmse", "std")]
        over = row["over_pl_count"]
        cells += [num(row["range_rmse_m"], 8), num(row["range_mean_abs_pct"], 6),
                  num(row["wild_rate"], 6, 100, 1), f"{'-' if over is None else over:>6}",
                  num(row["max_error_over_pl"], 5), num(row["cover2_range"], 5),
                  num(row["cover2_samples"], 5, prec=0)]  # fmt: skip
        lines.append(" ".join(cells))
    return "\n".join(lines)
