"""`runway-tracker track --station STATION.yaml --sun-az-el AZ,EL | --start-utc ISO8601`: the
sun reaches the chain, the CSV contract is unchanged, and every bad value is a one-line exit 2
naming the option."""

from __future__ import annotations

import datetime as dt
from pathlib import Path
from typing import Any

import pytest

import service.commands.track as track_cmd
from calibration.camera_file import save_opencv_camera
from calibration.station import CameraPose, camera_up, load_station, save_station
from service.cli import main
from service.geometry.sun import sun_at, sun_in_camera
from service.pipeline import ChainState, step
from service.settings import default_station
from tests.integration.test_track_cli import CAM, REQUIRED, N, _rows, _run, _video

START = "2026-06-21T03:00:00Z"  # 11:28 local solar time at 35 N 127 E (the sample station)


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("sunclip")
    cam = d / "camera.yaml"
    save_opencv_camera(cam, CAM)
    station = d / "station.yaml"
    save_station(station, default_station())
    return {"video": _video(d / "approach.mp4"), "camera": cam, "station": station}


def _base(files: dict[str, Path], out: Path) -> list[str]:
    return [
        str(files["video"]),
        "--camera",
        str(files["camera"]),
        "--wingspan",
        "8.5",
        "--out",
        str(out),
        "--tip-chord-m",
        "0.9",
        "--no-progress",
    ]


def _pose(files: dict[str, Path]) -> CameraPose:
    return load_station(files["station"]).camera_pose


def test_sun_az_el_keeps_the_contract_and_says_so(files: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "t.csv"
    res = _run(*_base(files, out), "--station", str(files["station"]), "--sun-az-el", "135,40")
    assert res.returncode == 0, res.stderr
    rows = _rows(out)
    assert len(rows) == N
    assert list(rows[0])[: len(REQUIRED)] == REQUIRED
    assert list(rows[0]) == list(track_cmd.COLUMNS)
    assert sum(r["valid"] == "1" for r in rows) >= N // 2
    assert "az 135.0 deg, el 40.0 deg, given to the chain; fixed (--sun-az-el)" in res.stdout


def _spy(monkeypatch: pytest.MonkeyPatch) -> list[tuple[float, float, float] | None]:
    """Record the cfg.sun_cam of every state the command steps."""
    seen: list[tuple[float, float, float] | None] = []

    def spy_step(state: ChainState, frame: Any) -> Any:
        seen.append(state.cfg.sun_cam)
        return step(state, frame)

    monkeypatch.setattr(track_cmd, "step", spy_step)
    return seen


def test_the_given_sun_reaches_the_chain(
    files: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen = _spy(monkeypatch)
    args = _base(files, tmp_path / "t.csv")
    code = main(["track", *args, "--station", str(files["station"]), "--sun-az-el", "200,25.5"])
    assert code == 0
    want = sun_in_camera(_pose(files), 200.0, 25.5)
    assert want is not None
    assert len(seen) == N and all(s == pytest.approx(want, abs=1e-12) for s in seen)


def test_the_station_gives_the_filter_its_vertical(
    files: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    ups: list[tuple[float, float, float]] = []

    def spy_step(state: ChainState, frame: Any) -> Any:
        ups.append(tuple(state.cfg.tracker.up_cam))  # type: ignore[attr-defined]
        return step(state, frame)

    monkeypatch.setattr(track_cmd, "step", spy_step)
    args = _base(files, tmp_path / "t.csv")
    assert main(["track", *args, "--station", str(files["station"]), "--sun-az-el", "200,25"]) == 0
    want = camera_up(_pose(files))
    assert abs(want[2]) > 1e-3  # the sample station's camera is not level
    assert len(ups) == N and all(u == pytest.approx(want, abs=1e-12) for u in ups)
    ups.clear()
    assert main(["track", *args]) == 0  # no station: a level camera's
    assert all(u == pytest.approx((0.0, -1.0, 0.0)) for u in ups)


def test_start_utc_gives_the_sites_sun_at_the_first_frame(
    files: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen = _spy(monkeypatch)
    args = _base(files, tmp_path / "t.csv")
    code = main(["track", *args, "--station", str(files["station"]), "--start-utc", START])
    assert code == 0
    want = sun_at(_pose(files), dt.datetime(2026, 6, 21, 3, 0, tzinfo=dt.UTC))
    assert want.elevation_deg > 70.0 and want.sun_cam is not None  # midsummer noon at 35 N
    assert len(seen) == N and all(s == pytest.approx(want.sun_cam, abs=1e-12) for s in seen)


def test_a_night_start_gives_no_sun(
    files: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen = _spy(monkeypatch)
    args = _base(files, tmp_path / "t.csv")
    night = "2026-06-21T00:00:00+09:00"  # midnight at the sample station
    code = main(["track", *args, "--station", str(files["station"]), "--start-utc", night])
    assert code == 0
    assert len(seen) == N and all(s is None for s in seen)


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--sun-az-el", "135,40"], "--sun-az-el needs --station"),
        (["--start-utc", START], "--start-utc needs --station"),
        (["--station", "@S", "--sun-az-el", "east,40"], "--sun-az-el must be AZ,EL"),
        (["--station", "@S", "--sun-az-el", "135"], "--sun-az-el must be AZ,EL"),
        (["--station", "@S", "--sun-az-el", "135,40,1"], "--sun-az-el must be AZ,EL"),
        (["--station", "@S", "--sun-az-el", "400,40"], "--sun-az-el must be AZ,EL"),
        (["--station", "@S", "--sun-az-el", "135,95"], "--sun-az-el must be AZ,EL"),
        (["--station", "@S", "--sun-az-el", "nan,40"], "--sun-az-el must be AZ,EL"),
        (["--station", "@S", "--start-utc", "yesterday"], "--start-utc must be an ISO 8601"),
        (["--station", "@S", "--start-utc", "2026-13-01T00:00Z"], "--start-utc must be"),
        (["--station", "@NOFILE", "--sun-az-el", "135,40"], "--station: station file not found"),
        (["--station", "@BAD", "--start-utc", START], "--station: station file"),
        (["--station", "@S"], "--station is used with --sun-az-el or --start-utc"),
        (
            ["--station", "@S", "--sun-az-el", "135,40", "--start-utc", START],
            "not allowed with argument",
        ),
    ],
    ids=[
        "az-el-no-station",
        "utc-no-station",
        "az-text",
        "az-only",
        "three-values",
        "az-range",
        "el-range",
        "az-nan",
        "utc-text",
        "utc-month",
        "station-missing",
        "station-malformed",
        "station-alone",
        "both",
    ],
)
def test_bad_sun_options_exit_2_with_one_line(
    files: dict[str, Path], tmp_path: Path, extra: list[str], needle: str
) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("camera_pose: 3\n", encoding="utf-8")
    paths = {"@S": str(files["station"]), "@NOFILE": str(tmp_path / "no.yaml"), "@BAD": str(bad)}
    out = tmp_path / "t.csv"
    res = _run(*_base(files, out), *[paths.get(a, a) for a in extra])
    assert res.returncode == 2
    lines = [ln for ln in res.stderr.strip().splitlines() if ln.startswith("runway-tracker")]
    assert len(lines) == 1 and needle in lines[0], res.stderr
    assert not out.exists()  # refused before anything was tracked
