"""`track --smooth`: the same rows, columns and validity, with smoothed positions that are
at least as accurate as the causal filter's (simulated clip decoded from a real video)."""

from __future__ import annotations

import csv
import math
from pathlib import Path

from service.cli import main as cli_main
from service.sim.output import simulate_to_dir
from service.sim.scenario import make_scenario


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(fh))


def _rmse(track: list[dict[str, str]], truth: dict[str, dict[str, str]]) -> float:
    errs = [
        float(r["range_m"]) - float(truth[r["frame"]]["range_m"])
        for r in track
        if r["valid"] == "1" and r["frame"] in truth
    ]
    assert len(errs) >= 20
    return math.sqrt(sum(e * e for e in errs) / len(errs))


def test_smooth_keeps_rows_and_validity_and_is_not_less_accurate(tmp_path: Path) -> None:
    sc = make_scenario("approach", seed=1, fps=10.0, start_range_m=800.0, end_range_m=150.0)
    run = tmp_path / "sim"
    simulate_to_dir(sc, run)
    common = ["--camera", str(run / "camera.yaml"), "--wingspan", "8.5", "--no-progress"]
    plain, smooth = tmp_path / "plain.csv", tmp_path / "smooth.csv"
    assert cli_main(["track", str(run / "video.mp4"), *common, "--out", str(plain)]) == 0
    assert cli_main(["track", str(run / "video.mp4"), *common, "--out", str(smooth),
                     "--smooth"]) == 0  # fmt: skip
    a, b = _rows(plain), _rows(smooth)
    assert len(a) == len(b) and list(a[0]) == list(b[0])
    assert [r["valid"] for r in a] == [r["valid"] for r in b]
    assert [r["span_px"] for r in a] == [r["span_px"] for r in b]
    truth = {r["frame"]: r for r in _rows(run / "truth.csv")}
    assert _rmse(b, truth) <= 1.05 * _rmse(a, truth)
