"""A 20 deg crab from 300 m (`simulate crab --crab-deg 20`, mp4v) tracked by the product's
default chain, which has no aircraft model (fin_arm_m None) and so cannot measure the crab
(session 16): spans whose fuselage stands off the tips' midpoint are refused and say so, and
the protection level carries the range error of an unmeasured crab up to
unmeasured_crab_rad, so no valid row's error exceeds it. Without that allowance the same
rows are 2-4.6 % long and exceed it, so the clip does test it."""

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
from service.tracking.output import REFUSED_OFF_CENTRE


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("crab") / "run"
    subprocess.run(
        [sys.executable, "-m", "service", "simulate", "crab", "--crab-deg", "20", "--out",
         str(out), "--seed", "1", "--start-range-m", "300", "--frames", "150"],
        check=True, capture_output=True,
    )  # fmt: skip
    return out


def _run(run_dir: Path, cfg: ChainConfig) -> tuple[int, list[float]]:
    """(frames whose span was refused as off-centre, error / PL of every valid row)."""
    with (run_dir / "truth.csv").open(newline="", encoding="utf-8") as fh:
        truth = list(csv.DictReader(fh))
    state = initial_state(load_camera(run_dir / "camera.yaml"), cfg)
    refused, ratios = 0, []
    with VideoFileSource(str(run_dir / "video.mp4")) as src:
        while (frame := src.read()) is not None:
            state, out = step(state, frame)
            refused += out.refused == REFUSED_OFF_CENTRE
            if out.valid:
                assert out.pos_cam_m is not None and out.protection_level_m is not None
                t = truth[frame.seq]
                true = np.array([float(t[k]) for k in ("x_m", "y_m", "z_m")])
                err = float(np.linalg.norm(out.pos_cam_m - true))
                ratios.append(err / out.protection_level_m)
    return refused, ratios


def test_an_unmeasured_crab_is_refused_or_within_the_protection_level(run_dir: Path) -> None:
    cfg = ChainConfig(wingspan_m=8.5)
    assert cfg.fin_arm_m is None
    refused, ratios = _run(run_dir, cfg)
    assert refused >= 10
    assert len(ratios) >= 30
    assert max(ratios) < 1.0
    _, bare = _run(run_dir, replace(cfg, unmeasured_crab_rad=0.0))
    assert sum(r > 1.0 for r in bare) >= 10


def _cli_over_pl(run_dir: Path, out: Path, *extra: str) -> tuple[int, int]:
    """`track` on the clip: (valid rows, valid rows whose error exceeds their PL)."""
    subprocess.run(
        [sys.executable, "-m", "service", "track", str(run_dir / "video.mp4"), "--camera",
         str(run_dir / "camera.yaml"), "--wingspan", "8.5", "--out", str(out), "--no-progress",
         *extra],
        check=True, capture_output=True,
    )  # fmt: skip
    with (run_dir / "truth.csv").open(newline="", encoding="utf-8") as fh:
        truth = list(csv.DictReader(fh))
    with out.open(newline="", encoding="utf-8") as fh:
        rows = [r for r in csv.DictReader(fh) if r["valid"] == "1"]
    over = 0
    for r in rows:
        t = truth[int(r["frame"])]
        err = np.linalg.norm([float(r[k]) - float(t[k]) for k in ("x_m", "y_m", "z_m")])
        over += bool(err > float(r["protection_level_m"]))
    return len(rows), over


def test_the_allowance_is_a_track_option(run_dir: Path, tmp_path: Path) -> None:
    # --unmeasured-crab-deg reaches the chain: the default covers the clip's crab, 0 does not.
    n_default, over_default = _cli_over_pl(run_dir, tmp_path / "a.csv")
    n_bare, over_bare = _cli_over_pl(run_dir, tmp_path / "b.csv", "--unmeasured-crab-deg", "0")
    assert n_default >= 30 and over_default == 0
    assert over_bare >= 10 and n_bare >= n_default
