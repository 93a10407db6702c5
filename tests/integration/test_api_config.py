"""`serve --validate-config` and the settings tree: files, environment, command line, errors."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from pydantic import BaseModel

from calibration.camera_file import CameraIntrinsics, save_opencv_camera
from calibration.station import save_station
from service.api.wiring import open_station
from service.cli import main
from service.commands.serve import cli_overrides
from service.errors import ConfigError
from service.pipeline import MAX_UNMEASURED_CRAB_DEG, UNMEASURED_CRAB_DEG
from service.settings import ChainSettings, Settings, default_station, load_settings


def _validate(cfg: Path, capsys: pytest.CaptureFixture[str], *extra: str) -> tuple[int, str, str]:
    code = main(["serve", "--validate-config", str(cfg), *extra])
    out = capsys.readouterr()
    return code, out.out, out.err


def _write(tmp: Path, text: str) -> Path:
    p = tmp / "station.yaml"
    p.write_text(text, encoding="utf-8")
    return p


def test_default_config_validates(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _validate(_write(tmp_path, ""), capsys)
    assert code == 0
    assert "config OK" in out and "camera sim" in out and "127.0.0.1:8080" in out


@pytest.mark.parametrize(
    ("text", "needles"),
    [
        ("server:\n  port: 70000\n", ["server.port", "65535", "70000"]),
        ("server:\n  colour: red\n", ["unknown field 'server.colour'"]),
        ("camera:\n  read_deadline_s: 0\n", ["camera.read_deadline_s", "0.02"]),
        ("chain:\n  wingspan_m: -3\n", ["chain.wingspan_m", "0.1"]),
        ("chain:\n  fin_arm_m: -1\n", ["chain.fin_arm_m", "0"]),
        ("chain:\n  wingspan_m: 8\n  tip_chord_m: 9\n", ["tip_chord_m", "wingspan_m"]),
        ("chain:\n  speed_range_mps: [40, 20]\n", ["speed_range_mps", "min < max"]),
        ("chain:\n  speed_range_mps: [10, 900]\n", ["chain.speed_range_mps", "300"]),
        ("camera:\n  sim_start_range_m: 5\n", ["camera.sim_start_range_m", "50"]),
        ("recorder:\n  end_after_s: 1e9\n", ["recorder.end_after_s", "600"]),
        ("mavlink:\n  urls: [ftp://x]\n", ["mavlink.urls", "udpout:HOST:PORT"]),
        ("mavlink:\n  rate_hz: 1\n", ["mavlink.rate_hz", "5"]),
        ("server:\n  cors_origins: ['*']\n", ["server.cors_origins"]),
        ("camera:\n  retry_initial_s: 5\n  retry_max_s: 1\n", ["retry_max_s", "retry_initial_s"]),
        ("- a list\n", ["expected a mapping"]),
        ("server: [unclosed\n", ["not readable YAML"]),
    ],
    ids=[
        "port",
        "unknown",
        "deadline",
        "wingspan",
        "fin_arm",
        "tip_chord",
        "speed_order",
        "speed_bound",
        "sim_start",
        "end_after",
        "url",
        "rate",
        "cors",
        "backoff",
        "list",
        "yaml",
    ],
)
def test_bad_config_exits_2_naming_the_field(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, needles: list[str]
) -> None:
    code, _, err = _validate(_write(tmp_path, text), capsys)
    assert code == 2
    assert err.count("\n") == 1  # one line
    for n in needles:
        assert n in err, err


def test_missing_config_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _validate(tmp_path / "nope.yaml", capsys)
    assert code == 2 and "config file not found" in err


def test_a_real_source_needs_a_camera_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, err = _validate(_write(tmp_path, "camera:\n  source: rtsp://cam/stream\n"), capsys)
    assert code == 2 and "camera.camera_file" in err


def _video(path: Path, size_wh: tuple[int, int]) -> Path:
    w = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), 30.0, size_wh)
    for _ in range(3):
        w.write(np.zeros((size_wh[1], size_wh[0], 3), np.uint8))
    w.release()
    return path


def test_file_source_with_matching_and_mismatching_camera(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    video = _video(tmp_path / "v.avi", (320, 240))
    cam = tmp_path / "cam.yaml"
    station = tmp_path / "site.yaml"
    save_station(station, default_station())
    save_opencv_camera(cam, CameraIntrinsics.from_fov(320, 240, 20.0))
    cfg = _write(
        tmp_path,
        f"station_file: {station}\ncamera:\n  source: {video}\n  camera_file: {cam}\n",
    )
    code, out, _ = _validate(cfg, capsys)
    assert code == 0 and "320x240" in out
    save_opencv_camera(cam, CameraIntrinsics.from_fov(640, 480, 20.0))
    code, _, err = _validate(cfg, capsys)
    assert code == 2 and "camera.camera_file" in err and "(320, 240)" in err


def test_environment_overrides_the_file_and_names_itself(tmp_path: Path) -> None:
    cfg = _write(tmp_path, "server:\n  port: 8001\n")
    env = {
        "RUNWAY_TRACKER_SERVER__PORT": "8002",
        "RUNWAY_TRACKER_TOKEN": "a-token-from-the-environment",
        "RUNWAY_TRACKER_SIGNING_KEY": "00" * 32,  # the uplink's, not a settings section
        "RUNWAY_TRACKER_CAMERA__SIM_SEED": "4",
        "OTHER": "x",
    }
    s = load_settings(cfg, env)
    assert s.server.port == 8002 and s.camera.sim_seed == 4
    assert s.control_token() == "a-token-from-the-environment"
    assert "a-token" not in repr(s)  # a secret is never printed
    with pytest.raises(ConfigError, match=r"environment: field 'server.port'"):
        load_settings(cfg, {"RUNWAY_TRACKER_SERVER__PORT": "0"})


def _serve_args(*argv: str) -> argparse.Namespace:
    from service.cli import build_parser  # noqa: PLC0415

    return build_parser().parse_args(["serve", *argv])


def test_command_line_beats_environment_and_wires_the_uplink(tmp_path: Path) -> None:
    key = tmp_path / "k.hex"
    key.write_text("11" * 32, encoding="ascii")
    args = _serve_args(
        "--port",
        "9100",
        "--mavlink",
        "udpout:127.0.0.1:14550",
        "--mavlink",
        "udpin:0.0.0.0:14551",
        "--uplink",
        "gps_input,odometry",
        "--signing-key-file",
        str(key),
        "--arm-uplink",
        "--no-record",
        "--wingspan",
        "10.9",
    )
    s = load_settings(None, {"RUNWAY_TRACKER_SERVER__PORT": "9000"}, cli_overrides(args))
    assert s.server.port == 9100
    m = s.mavlink
    assert m.urls == ["udpout:127.0.0.1:14550", "udpin:0.0.0.0:14551"]
    assert m.profiles == ["gps_input", "odometry"]
    assert m.signing_key_file == key and m.arm_on_valid is True
    assert s.recorder.enabled is False and s.chain.wingspan_m == 10.9


def test_bad_uplink_profile_on_the_command_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, err = _validate(_write(tmp_path, ""), capsys, "--uplink", "gps_input,teleport")
    assert code == 2 and "mavlink.profiles" in err and "command line" in err


def _fields(model: type[BaseModel], prefix: str = "") -> list[tuple[str, Any]]:
    out = []
    for name, f in model.model_fields.items():
        ann = f.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            out += _fields(ann, f"{prefix}{name}.")
        else:
            out.append((prefix + name, f))
    return out


def test_every_setting_has_a_description_and_numbers_have_bounds() -> None:
    fields = _fields(Settings)
    assert len(fields) > 40
    for name, f in fields:
        assert f.description, f"{name} has no description"
        if f.annotation in (int, float):
            bounds = [m for m in f.metadata if type(m).__name__ in ("Ge", "Gt", "Le", "Lt")]
            assert len(bounds) >= 2, f"{name} needs lower and upper bounds"
    assert Settings.model_config.get("extra") == "forbid"


def test_aircraft_model_reaches_the_station_chain(tmp_path: Path) -> None:
    # chain.fin_arm_m / chain.tip_chord_m configure the live chain's heading model (the sim
    # camera here; recorder off so nothing is written).
    cfg = _write(
        tmp_path, "chain:\n  fin_arm_m: 3.83\n  tip_chord_m: 0.9\nrecorder:\n  enabled: false\n"
    )
    settings = load_settings(cfg)
    with open_station(settings) as parts:
        chain = parts.runtime.chain
    assert chain.fin_arm_m == 3.83 and chain.tip_chord_m == 0.9
    with open_station(load_settings(_write(tmp_path, "recorder:\n  enabled: false\n"))) as parts:
        assert parts.runtime.chain.fin_arm_m is None and parts.runtime.chain.tip_chord_m == 0.0
        generic = parts.runtime.chain.integrity
        assert (generic.min_speed_mps, generic.max_speed_mps) == (8.0, 120.0)
    speeds = _write(tmp_path, "chain:\n  speed_range_mps: [20, 45]\nrecorder:\n  enabled: false\n")
    with open_station(load_settings(speeds)) as parts:
        monitor = parts.runtime.chain.integrity
    assert (monitor.min_speed_mps, monitor.max_speed_mps) == (20.0, 45.0)
    assert monitor.flight_evidence  # the rest of the chain's monitor is kept
    windy = _write(tmp_path, "chain:\n  unmeasured_crab_deg: 25\nrecorder:\n  enabled: false\n")
    with open_station(load_settings(windy)) as parts:
        assert parts.runtime.chain.unmeasured_crab_rad == pytest.approx(math.radians(25.0))
    # The settings' default and bound are the chain's.
    field = ChainSettings.model_fields["unmeasured_crab_deg"]
    assert field.default == UNMEASURED_CRAB_DEG
    assert any(getattr(m, "le", None) == MAX_UNMEASURED_CRAB_DEG for m in field.metadata)
    for bad in ("-1", "50", "wide"):
        with pytest.raises(ConfigError, match="unmeasured_crab_deg"):
            load_settings(_write(tmp_path, f"chain:\n  unmeasured_crab_deg: {bad}\n"))
