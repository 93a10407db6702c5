"""`runway-tracker dme-sim` end to end: a real subprocess writing real files."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import matplotlib.image as mpimg
import pytest

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "service", "dme-sim", *args],
        capture_output=True,
        text=True,
        timeout=240,
    )


@pytest.fixture(scope="module")
def out_dir(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("dme")
    res = _run("--out", str(out), "--seed", "3", "--runs", "1")
    assert res.returncode == 0, res.stderr
    return out, res.stdout


def test_table4_json_has_exactly_the_papers_columns(out_dir: tuple[Path, str]) -> None:
    out, _ = out_dir
    table = json.loads((out / "table4.json").read_text())
    assert set(table) == {"method1", "method2"}
    for row in table.values():
        assert set(row) == {"north_m", "east_m", "horizontal_m", "vertical_m"}
    m1, m2 = table["method1"]["horizontal_m"], table["method2"]["horizontal_m"]
    assert 1.0 - m2 / m1 >= 0.85
    assert 250.0 <= m1 <= 600.0
    assert 15.0 <= m2 <= 45.0


def test_stations_dop_and_plots_are_written(out_dir: tuple[Path, str]) -> None:
    out, stdout = out_dir
    stations = json.loads((out / "stations.json").read_text())
    assert stations["layout"] == "ring"
    assert len(stations["stations"]) == 5
    for s in stations["stations"]:
        assert s["name"] in stdout  # printed as well as saved
    with (out / "dop.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 363
    assert max(float(r["hdop"]) for r in rows) < 1.0
    for name in ("dme_horizontal_error", "dme_error_scatter", "dme_dop", "dme_fig9"):
        path = out / f"{name}.png"
        assert path.read_bytes()[:8] == PNG_MAGIC
        assert mpimg.imread(path).shape[0] > 100


def test_results_hold_fig9_and_ekf(out_dir: tuple[Path, str]) -> None:
    out, stdout = out_dir
    res = json.loads((out / "results.json").read_text())
    cells = {(c["layout"], c["n_stations"]): c for c in res["fig9"]}
    assert len(cells) == 15
    assert (
        cells[("one_side", 3)]["method2_horizontal_rms_m"]
        > cells[("ring", 3)]["method2_horizontal_rms_m"]
    )
    assert res["method1_direction"]["mean_along_m"] < 0
    assert "ekf" in res["table4_seed"]
    assert "Table 4" in stdout
    assert "Fig. 9" in stdout


@pytest.mark.parametrize(
    ("args", "msg"),
    [
        (["--stations", "2"], "--stations must be 3..5"),
        (["--stations", "9"], "--stations must be 3..5"),
        (["--layout", "moon"], "unknown layout 'moon'"),
        (["--velocity", "psychic"], "--velocity must be"),
        (["--runs", "0"], "--runs must be >= 1"),
    ],
    ids=["too-few", "too-many", "layout", "velocity", "runs"],
)
def test_bad_input_exits_2_with_a_message(tmp_path: Path, args: list[str], msg: str) -> None:
    res = _run("--out", str(tmp_path / "x"), "--no-fig9", *args)
    assert res.returncode == 2
    assert msg in res.stderr
    assert not (tmp_path / "x" / "table4.json").exists()
