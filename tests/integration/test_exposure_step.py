"""Issue 4's illumination steps: the camera's gain goes to x1.25 at 2 s and to x0.8 at 4 s
(a step of +25 %, then of -36 %) while the simulator's aircraft comes in from 500 m
(`simulate --gain-steps`, mp4v). `track` holds the
track through both, its valid rows within their protection level; the same chain without
`_follow_gain` (gain_step_frac 0) drops out after each step (lost after the first; after the
second, since session 16's narrow fuselage-offset limit refuses its spans, it coasts for
0.7 s instead of taking them), so the clip does test it."""

from __future__ import annotations

import csv
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from calibration.camera_file import load_camera
from service.adapters.sources import VideoFileSource
from service.pipeline import ChainConfig, initial_state, step

STEPS_S = (2.0, 4.0)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("exposure") / "run"
    subprocess.run(
        [sys.executable, "-m", "service", "simulate", "approach", "--out", str(out), "--seed",
         "3", "--start-range-m", "500", "--frames", "180", "--gain-steps", "2:1.25,4:0.8"],
        check=True, capture_output=True,
    )  # fmt: skip
    return out


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_track_holds_through_gain_steps(run_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "track.csv"
    subprocess.run(
        [sys.executable, "-m", "service", "track", str(run_dir / "video.mp4"), "--camera",
         str(run_dir / "camera.yaml"), "--wingspan", "8.5", "--out", str(out)],
        check=True, capture_output=True,
    )  # fmt: skip
    rows, truth = _rows(out), _rows(run_dir / "truth.csv")
    assert len(rows) == len(truth) == 180
    first = next(i for i, r in enumerate(rows) if r["valid"] == "1")
    assert first < 30
    statuses = {r["status"] for r in rows[first:]}
    assert statuses <= {"confirmed", "coasting"}, statuses
    assert sum(r["valid"] == "1" for r in rows[first:]) >= 0.9 * (len(rows) - first)
    for r, t in zip(rows, truth, strict=True):
        if r["valid"] == "1":
            err = np.hypot.reduce([float(r[k]) - float(t[k]) for k in ("x_m", "y_m", "z_m")])
            assert err < float(r["protection_level_m"])
            assert abs(float(r["range_m"]) - float(t["range_m"])) < 0.02 * float(t["range_m"])


def _statuses(run_dir: Path, cfg: ChainConfig) -> list[tuple[float, str, bool]]:
    state = initial_state(load_camera(run_dir / "camera.yaml"), cfg)
    got = []
    with VideoFileSource(str(run_dir / "video.mp4")) as src:
        while (frame := src.read()) is not None:
            state, out = step(state, frame)
            got.append((out.t_s, str(out.status), out.valid))
    return got


def _longest_unheld_s(statuses: list[tuple[float, str, bool]], t0: float, t1: float) -> float:
    """The longest run of frames in [t0, t1) whose track is not confirmed, seconds."""
    longest, since = 0.0, None
    for t, s, _ in statuses:
        if not t0 <= t < t1:
            continue
        if s == "confirmed":
            since = None
            continue
        since = t if since is None else since
        longest = max(longest, t - since + 1.0 / 30.0)
    return longest


def test_without_following_the_gain_the_track_drops_out(run_dir: Path) -> None:
    cfg = ChainConfig(wingspan_m=8.5)
    with_gain = _statuses(run_dir, cfg)
    without = _statuses(run_dir, replace(cfg, gain_step_frac=0.0))
    assert "lost" in [s for t, s, _ in without if STEPS_S[0] <= t < STEPS_S[0] + 1.5]
    for t_step in STEPS_S:
        assert _longest_unheld_s(without, t_step, t_step + 1.5) >= 0.5, t_step
        held = [s for t, s, _ in with_gain if t_step <= t < t_step + 1.5]
        assert "lost" not in held and "searching" not in held, (t_step, held)
        assert _longest_unheld_s(with_gain, t_step, t_step + 1.5) <= 0.2, t_step
    # Before the first step the two are the same chain.
    assert [v for t, _, v in with_gain if t < STEPS_S[0]] == [
        v for t, _, v in without if t < STEPS_S[0]
    ]
