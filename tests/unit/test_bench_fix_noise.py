"""bench/bench_seeds_errors.py: the fixes' span error against truth, its correlation between
frames, and the tips' errors along the wing, on a run directory written here."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from tests.unit.bench_module import load_bench

FB_PX_M = 30000.0  # focal length (px) x wingspan (m): span_px = FB / range


def _run(tmp: Path, span_err_px: np.ndarray, tip_out_px: float) -> Path:
    n = len(span_err_px)
    rng = np.linspace(700.0, 150.0, n)
    span = FB_PX_M / rng
    meas = FB_PX_M / (span + span_err_px)
    meas[::7] = np.nan  # frames without a span fix
    pos = np.zeros((n, 3))
    np.savez(tmp / "fixes.npz", t_s=np.arange(n) / 30.0, pos=pos, cov=np.zeros((n, 3, 3)),
             rs=np.stack([meas, 0.01 * meas], axis=1))  # fmt: skip
    with (tmp / "truth.csv").open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["frame", "range_m", "span_px", "tip_left_u", "tip_left_v",
                    "tip_right_u", "tip_right_v"])  # fmt: skip
        for i in range(n):
            w.writerow([i, rng[i], span[i], 640 - span[i] / 2, 360, 640 + span[i] / 2, 360])
    with (tmp / "track_filter.csv").open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["frame", "tip_l_u", "tip_l_v", "tip_r_u", "tip_r_v"])
        for i in range(n):
            h = span[i] / 2 + tip_out_px
            w.writerow([i, 640 - h, 360, 640 + h, "" if i % 5 == 0 else 360])
    return tmp


def test_span_error_and_tips_are_recovered(tmp_path: Path) -> None:
    mod = load_bench("bench_seeds_errors")
    err = np.full(900, 0.5)
    run = _run(tmp_path, err, tip_out_px=-0.25)
    rng, got = mod.span_errors(run)
    ok = np.isfinite(got)
    assert ok.sum() == 900 - len(range(0, 900, 7))
    np.testing.assert_allclose(got[ok], 0.5, atol=1e-9)
    rng_t, left, right = mod.tip_errors(run)
    np.testing.assert_allclose(rng_t, rng)
    np.testing.assert_allclose(left[np.isfinite(left)], -0.25, atol=1e-9)
    assert np.isnan(right[0]) and right[1] == pytest.approx(-0.25)
    text = mod.report(run, "seed 9")
    assert "mean +0.500" in text and "-0.25 / -0.25 / -0.50" in text


def test_correlation_tells_white_from_slow_error() -> None:
    mod = load_bench("bench_seeds_errors")
    gen = np.random.default_rng(3)
    white = gen.normal(size=3000)
    slow = np.convolve(gen.normal(size=3100), np.ones(60) / 60.0, mode="valid")[:3000]
    white[::9] = np.nan
    assert abs(mod.autocorr(white, 5)) < 0.1
    assert mod.autocorr(slow, 5) > 0.8 and mod.autocorr(slow, 90) < 0.2
    assert np.isnan(mod.autocorr(np.full(20, np.nan), 1))


def test_missing_run_names_what_to_run_first(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mod = load_bench("bench_seeds_errors")
    assert mod.main(["--work", str(tmp_path), "--seeds", "3"]) == 2
    assert "bench/bench_seeds.py --work" in capsys.readouterr().err


def test_filter_limit_bench_scores_white_fixes_better_than_slow_ones() -> None:
    # bench/bench_filter_limit.py: the same span sigma, all white against mostly slow.
    mod = load_bench("bench_filter_limit")
    filt = mod.ApproachFilter(heading=False)
    white = np.array([mod.score(mod.one_run(filt, 0.7, 0.0, 1.5, s)) for s in range(2)])
    slow = np.array([mod.score(mod.one_run(filt, 0.7, 0.6, 3.0, s)) for s in range(2)])
    assert white[:, 2].min() >= 0.9  # white fixes: the filter's 2-sigma is honest
    assert slow[:, 1].mean() > 2.0 * white[:, 1].mean()  # the slow error does not average out
    assert slow[:, 2].mean() < white[:, 2].mean()
