"""Quality baseline (norfair's metrics idea): the tracker on a short simulated approach must
not get worse than the committed figures in tests/data/quality_baseline.json.

The whole chain runs for real: the simulator writes an mp4v video, `runway-tracker track`
decodes and tracks it, `runway-tracker evaluate`'s code scores the track against truth.
When the tracker improves, regenerate the file (and commit it) with

    .venv/bin/python -m tests.integration.test_quality_baseline --write

Each checked figure may be worse than the committed one by at most its margin: absolute for
rates, relative (plus a small absolute floor) for errors.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path
from typing import Any

import pytest

from service.cli import main as cli_main
from service.evaluation.run import evaluate
from service.sim.output import simulate_to_dir
from service.sim.scenario import make_scenario

BASELINE = Path(__file__).resolve().parent.parent / "data" / "quality_baseline.json"
# a short final approach: 800 m -> 150 m at 10 frames/s (217 frames)
SCENARIO: dict[str, Any] = {"name": "approach", "seed": 1, "fps": 10.0,
                            "start_range_m": 800.0, "end_range_m": 150.0}  # fmt: skip
BANDS = ("<300", "300-800", "all")
# metric -> (higher is better?, relative margin, absolute margin)
CHECKS: dict[str, tuple[bool, float, float]] = {
    "detection_rate": (True, 0.0, 0.05),
    "range_mean_abs_pct": (False, 0.25, 0.3),
    "range_rmse_m": (False, 0.25, 1.0),
    "x_rmse_m": (False, 0.25, 0.5),
    "y_rmse_m": (False, 0.25, 0.5),
    "z_rmse_m": (False, 0.25, 1.0),
    "wild_rate": (False, 0.0, 0.05),
}


def measure(work: Path) -> dict[str, dict[str, float | int | None]]:
    sc_args = dict(SCENARIO)
    sc = make_scenario(sc_args.pop("name"), seed=sc_args.pop("seed"), **sc_args)
    run = work / "sim"
    simulate_to_dir(sc, run)
    code = cli_main(["track", str(run / "video.mp4"), "--camera", str(run / "camera.yaml"),
                     "--wingspan", str(sc.wingspan_m), "--out", str(run / "track.csv"),
                     "--no-progress"])  # fmt: skip
    assert code == 0
    return evaluate(run / "track.csv", run / "truth.csv").bands


def worse_than(now: float | None, base: float | None, higher_better: bool, rel: float,
               abs_: float) -> bool:  # fmt: skip
    if base is None:
        return False  # nothing committed for this figure
    if now is None or not math.isfinite(now):
        return True
    if higher_better:
        return now < base - abs_ - rel * abs(base)
    return now > base + abs_ + rel * abs(base)


@pytest.fixture(scope="module")
def measured(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    return measure(tmp_path_factory.mktemp("quality"))


@pytest.mark.slow
@pytest.mark.parametrize("band", BANDS)
def test_not_worse_than_baseline(measured: dict[str, dict[str, Any]], band: str) -> None:
    base = json.loads(BASELINE.read_text(encoding="utf-8"))
    assert base["scenario"] == SCENARIO, "baseline was made on another scenario: regenerate it"
    failures = []
    for metric, (higher, rel, abs_) in CHECKS.items():
        b, now = base["bands"][band][metric], measured[band][metric]
        if worse_than(now, b, higher, rel, abs_):
            failures.append(f"{band} {metric}: {now} vs baseline {b}")
    assert not failures, (
        "; ".join(failures)
        + " -- if the change is a deliberate trade-off, regenerate the baseline: "
        "python -m tests.integration.test_quality_baseline --write"
    )


def test_margin_rule() -> None:
    assert worse_than(0.80, 0.90, True, 0.0, 0.05)
    assert not worse_than(0.86, 0.90, True, 0.0, 0.05)
    assert worse_than(2.0, 1.0, False, 0.25, 0.3)
    assert not worse_than(1.5, 1.0, False, 0.25, 0.3)
    assert worse_than(None, 1.0, False, 0.25, 0.3)
    assert not worse_than(None, None, False, 0.25, 0.3)


def _write() -> None:
    with tempfile.TemporaryDirectory() as d:
        bands = measure(Path(d))
    doc = {
        "about": "tracker accuracy on a short simulated approach; regenerate with "
        "`python -m tests.integration.test_quality_baseline --write`",
        "scenario": SCENARIO,
        "bands": {b: {k: bands[b][k] for k in ("n_visible", *CHECKS)} for b in BANDS},
    }
    BASELINE.parent.mkdir(parents=True, exist_ok=True)
    BASELINE.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    json.dump(doc["bands"], sys.stdout, indent=2)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description="regenerate the quality baseline")
    ap.add_argument("--write", action="store_true", help="measure and write the baseline")
    if ap.parse_args().write:
        _write()
