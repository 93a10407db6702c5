"""Band tables against an independent hand computation on constructed data."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from service.evaluation.tables import BANDS, METRIC_KEYS, Matched, all_bands, format_table


def _constructed() -> tuple[Matched, np.ndarray]:
    rng = np.random.default_rng(11)
    n = 400
    ranges = np.linspace(120.0, 2900.0, n)
    # truth points along a ray with a small lateral offset
    dirs = np.column_stack([0.05 * np.ones(n), -0.03 * np.ones(n), np.ones(n)])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    pos_true = dirs * ranges[:, None]
    # known offsets (2, -1, 1.5 % of range) plus noise
    err = np.column_stack(
        [
            2.0 + rng.normal(0, 1.0, n),
            -1.0 + rng.normal(0, 0.5, n),
            0.015 * ranges + rng.normal(0, 3.0, n),
        ]
    )
    wild = (np.arange(n) % 37 == 0) & (ranges > 1500)
    err[wild] *= 80.0  # some wild points, far out only
    pos_track = pos_true + err
    visible = np.ones(n, bool)
    visible[::10] = False
    detected = np.ones(n, bool)
    detected[::7] = False
    m = Matched(
        t_s=np.arange(n) / 30.0,
        pos_true_m=pos_true,
        pos_track_m=pos_track,
        range_true_m=ranges,
        range_track_m=np.linalg.norm(pos_track, axis=1),
        visible=visible,
        detected=detected,
    )
    return m, err


def _hand(m: Matched, lo: float, hi: float) -> dict[str, float | None]:
    """Plain loops, written independently of the module."""
    vis = [i for i in range(len(m.t_s)) if m.visible[i] and lo <= m.range_true_m[i] < hi]
    det = [i for i in vis if m.detected[i]]
    out: dict[str, float | None] = {"n_visible": len(vis), "detection_rate": len(det) / len(vis)}
    for k, a in enumerate("xyz"):
        e = [m.pos_track_m[i][k] - m.pos_true_m[i][k] for i in det]
        mean = sum(e) / len(e)
        out[f"{a}_mean_m"] = mean
        out[f"{a}_rmse_m"] = math.sqrt(sum(v * v for v in e) / len(e))
        out[f"{a}_std_m"] = math.sqrt(sum((v - mean) ** 2 for v in e) / len(e))
    re = [m.range_track_m[i] - m.range_true_m[i] for i in det]
    out["range_rmse_m"] = math.sqrt(sum(v * v for v in re) / len(re))
    out["range_mean_abs_pct"] = (
        100 * sum(abs(re[j]) / m.range_true_m[i] for j, i in enumerate(det)) / len(det)
    )
    wild = 0
    for i in det:
        d = math.dist(m.pos_track_m[i], m.pos_true_m[i])
        wild += d > 0.2 * m.range_true_m[i]
    out["wild_rate"] = wild / len(det)
    out["over_pl_count"] = out["max_error_over_pl"] = None
    if m.protection_level_m is not None:
        ratios = [
            math.dist(m.pos_track_m[i], m.pos_true_m[i]) / m.protection_level_m[i]
            for i in det
            if m.protection_level_m[i] > 0
        ]
        out["over_pl_count"] = sum(r > 1.0 for r in ratios)
        out["max_error_over_pl"] = max(ratios)
    out["cover2_range"] = None
    if m.sigma_range_m is not None:
        sig = m.sigma_range_m
        inside = [abs(m.range_track_m[i] - m.range_true_m[i]) <= 2 * sig[i] for i in det]
        out["cover2_range"] = sum(inside) / len(inside)
    return out


# Computed by service.evaluation.coverage (tested there); checked below on their own.
SAMPLE_KEYS = ("cover2_samples", "cover2_low", "cover2_high")


def _with_sigma(m: Matched) -> Matched:
    """A reported range sigma of 0.5-2 % of the range: some errors fall outside 2 sigma."""
    frac = 0.005 + 0.015 * np.random.default_rng(5).random(len(m.t_s))
    return dataclasses.replace(m, sigma_range_m=frac * m.range_true_m)


@pytest.mark.parametrize("with_pl", [False, True], ids=["no-pl", "pl"])
@pytest.mark.parametrize(("key", "lo", "hi"), BANDS, ids=[b[0] for b in BANDS])
def test_band_matches_hand_computation(key: str, lo: float, hi: float, with_pl: bool) -> None:
    m, _ = _constructed()
    if with_pl:
        # a protection level of 1-4 % of the range: some rows' errors exceed it
        frac = 0.01 + 0.03 * np.random.default_rng(3).random(len(m.t_s))
        m = _with_sigma(dataclasses.replace(m, protection_level_m=frac * m.range_true_m))
    got = all_bands(m)[key]
    want = _hand(m, lo, hi)
    assert set(got) == set(METRIC_KEYS)
    for k in METRIC_KEYS:
        if k in SAMPLE_KEYS:
            assert (got[k] is None) == (want["cover2_range"] is None), k
        elif want[k] is None:
            assert got[k] is None, k
        else:
            assert got[k] == pytest.approx(want[k], rel=1e-9, abs=1e-9), k
    if with_pl:
        assert isinstance(got["over_pl_count"], int) and got["over_pl_count"] > 0


def test_rows_without_a_protection_level_are_not_scored_for_integrity() -> None:
    m, _ = _constructed()
    none = dataclasses.replace(m, protection_level_m=np.full(len(m.t_s), np.nan))
    b = all_bands(none)["all"]
    assert b["over_pl_count"] is None and b["max_error_over_pl"] is None
    assert "overPL" in format_table(all_bands(none))


def _num(v: float | int | None) -> float:
    assert v is not None
    return float(v)


def test_the_coverage_rests_on_its_independent_samples() -> None:
    # White range errors: about one sample a scored frame, and the interval holds the share.
    m = _with_sigma(_constructed()[0])
    b = all_bands(m)["all"]
    n_scored = int(np.sum(m.visible & m.detected))
    assert b["cover2_samples"] == pytest.approx(n_scored, rel=0.3)
    assert _num(b["cover2_low"]) <= _num(b["cover2_range"]) <= _num(b["cover2_high"])
    # Range errors of 1 sigma (1 % of the range), each held for 20 frames (a slow error):
    # a twentieth of the samples, and a wider interval.
    n = len(m.t_s)
    sigma = 0.01 * m.range_true_m
    slow = np.repeat(np.random.default_rng(7).normal(size=n // 20), 20) * sigma
    held = dataclasses.replace(m, range_track_m=m.range_true_m + slow, sigma_range_m=sigma,
                               detected=np.ones(n, bool), visible=np.ones(n, bool))  # fmt: skip
    h = all_bands(held)["all"]
    assert h["cover2_samples"] == pytest.approx(n / 20, rel=0.3)
    width = _num(h["cover2_high"]) - _num(h["cover2_low"])
    assert width > _num(b["cover2_high"]) - _num(b["cover2_low"])
    text = format_table(all_bands(m))
    assert "2sig" in text and "indep" in text


def test_known_offsets_are_recovered_in_a_clean_band() -> None:
    m, _ = _constructed()
    b = all_bands(m)["300-800"]
    assert b["x_mean_m"] == pytest.approx(2.0, abs=0.4)
    assert b["y_mean_m"] == pytest.approx(-1.0, abs=0.3)
    assert b["n_visible"] == pytest.approx(0.9 * 400 * 500 / 2780, rel=0.1)
    assert b["detection_rate"] == pytest.approx(6 / 7, abs=0.05)


def test_band_keys_are_the_issue_keys() -> None:
    m, _ = _constructed()
    assert list(all_bands(m)) == ["<300", "300-800", "800-1500", "1500-2500", "<2000", "all"]


def test_empty_band_reports_none() -> None:
    m, _ = _constructed()
    far = Matched(
        m.t_s,
        m.pos_true_m,
        m.pos_track_m,
        m.range_true_m + 5000.0,
        m.range_track_m,
        m.visible,
        m.detected,
    )
    b = all_bands(far)["<300"]
    assert b["n_visible"] == 0
    assert all(b[k] is None for k in METRIC_KEYS if k != "n_visible")
    text = format_table(all_bands(far))
    assert "<300" in text and "1500-2500" in text


def test_rmse_std_mean_identity() -> None:
    m, _ = _constructed()
    for row in all_bands(m).values():
        for a in "xyz":
            mean, rmse, std = row[f"{a}_mean_m"], row[f"{a}_rmse_m"], row[f"{a}_std_m"]
            assert isinstance(mean, float) and isinstance(rmse, float) and isinstance(std, float)
            assert rmse**2 == pytest.approx(mean**2 + std**2, rel=1e-9)
