"""`POST /api/mark-range` in a small FastAPI app under real uvicorn on 127.0.0.1."""

from __future__ import annotations

import io
import math
import socket
import threading
import time
from collections.abc import Iterator

import cv2
import httpx
import numpy as np
import pytest
import uvicorn
from fastapi import FastAPI

from calibration.camera_file import CameraIntrinsics, save_opencv_camera, save_ros_camera
from service.mark.api import PNG_SIGNATURE, build_router, image_size_from_header
from service.mark.attitude import Attitude
from service.mark.render import MarkScene, render_mark

DEG = math.pi / 180.0
CAM = CameraIntrinsics.from_fov(640, 480, 50.0, np.array([-0.12, 0.03, 0.0, 0.0, 0.0]))
ATT = Attitude(2.0 * DEG, -4.0 * DEG, 3.0 * DEG, 27.0 * DEG)
SCENE = MarkScene(120.0 / math.tan(25.0 * DEG), 5.0 * DEG, 120.0)
MAX_UPLOAD = 250_000  # the rendered view is ~140 kB as PNG, pure noise ~310 kB
FIELDS = {
    "altitude_m": "120",
    "pitch_deg": "2",
    "roll_deg": "-4",
    "yaw_deg": "3",
    "camera_tilt_deg": "27",
}


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def base_url() -> Iterator[str]:
    app = FastAPI()
    app.include_router(build_router(max_upload_bytes=MAX_UPLOAD))
    port = _free_port()
    server = uvicorn.Server(
        uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning", lifespan="off")
    )
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    for _ in range(200):  # wait for the socket, not a fixed time
        if server.started:
            break
        time.sleep(0.05)
    assert server.started, "uvicorn did not start"
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(timeout=10)


@pytest.fixture(scope="module")
def client(base_url: str) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=base_url, timeout=30) as c:
        yield c


def _png(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return bytes(buf)


@pytest.fixture(scope="module")
def uploads(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    d = tmp_path_factory.mktemp("api")
    cam_yaml, ros_yaml, small = d / "cam.yaml", d / "ros.yaml", d / "small.yaml"
    save_opencv_camera(cam_yaml, CAM)
    save_ros_camera(ros_yaml, CAM)
    save_opencv_camera(small, CameraIntrinsics.from_fov(320, 240, 50.0))
    return {
        "image": _png(render_mark(CAM, SCENE, ATT, noise_sigma=2.0, seed=9)),
        "blank": _png(np.full((480, 640), 50, np.uint8)),
        "camera": cam_yaml.read_bytes(),
        "ros_camera": ros_yaml.read_bytes(),
        "small_camera": small.read_bytes(),
    }


def _post_image(client: httpx.Client, image: bytes, camera: bytes, **fields: str) -> httpx.Response:
    files = {
        "image": ("mark.png", io.BytesIO(image), "image/png"),
        "camera": ("camera.yaml", io.BytesIO(camera), "application/x-yaml"),
    }
    return client.post("/api/mark-range", data=FIELDS | fields, files=files)


def test_json_paper_example_5(client: httpx.Client) -> None:
    r = client.post(
        "/api/mark-range",
        json={
            "x": 1.0,
            "y": 0.5,
            "altitude_m": 300.0,
            "pitch_deg": 10.0,
            "roll_deg": 5.0,
            "yaw_deg": 5.0,
            "approach_angle_deg": 20.0,
            "diameter_m": 10.0,
        },
    )
    assert r.status_code == 200, r.text
    data = r.json()
    assert data["theta_deg"] == pytest.approx(26.22, rel=5e-4)
    assert data["gr_m"] == pytest.approx(609.26, rel=5e-4)
    assert data["sr_m"] == pytest.approx(679.01, rel=5e-4)
    assert data["d1_m"] == pytest.approx(206.67, rel=5e-4)
    assert data["measurement"] is None and data["exact"] is None


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ({"x": 1, "y": 0.5, "altitude_m": 0}, "altitude_m: Input should be greater than 0"),
        ({"x": 0, "y": 0.5, "altitude_m": 300}, "x: Input should be greater than 0"),
        ({"x": 1, "y": -1, "altitude_m": 300}, "y: Input should be greater than 0"),
        ({"x": 1, "y": 0.5, "altitude_m": 300, "pitch_deg": 90}, "pitch_deg: Input should be less"),
        ({"x": 1, "y": 0.5, "altitude_m": 300, "yaw_deg": -91}, "yaw_deg: Input should be greater"),
        (
            {"x": 1, "y": 0.5, "altitude_m": 300, "approach_angle_deg": 95},
            "approach_angle_deg: Input should be less",
        ),
        ({"x": 1, "y": 0.5}, "altitude_m: Field required"),
        ({"x": 1, "y": 0.5, "altitude_m": 300, "speed": 3}, "speed: Extra inputs"),
        ({"x": "one", "y": 0.5, "altitude_m": 300}, "x: Input should be a valid number"),
    ],
    ids=["h0", "x0", "y-neg", "pitch90", "yaw-91", "psi95", "no-h", "extra", "x-text"],
)
def test_json_bad_input_is_422(client: httpx.Client, body: dict[str, object], message: str) -> None:
    r = client.post("/api/mark-range", json=body)
    assert r.status_code == 422
    assert message in r.json()["detail"]


def test_json_malformed_and_wrong_type(client: httpx.Client) -> None:
    r = client.post(
        "/api/mark-range", content=b"{not json", headers={"Content-Type": "application/json"}
    )
    assert r.status_code == 422
    assert "Invalid JSON" in r.json()["detail"]
    r = client.post("/api/mark-range", content=b"x=1", headers={"Content-Type": "text/plain"})
    assert r.status_code == 415


def test_image_exact(client: httpx.Client, uploads: dict[str, bytes]) -> None:
    r = _post_image(client, uploads["image"], uploads["camera"], exact="true")
    assert r.status_code == 200, r.text
    data = r.json()
    assert data["measurement"]["quality"] > 0.8
    ex = data["exact"]
    assert ex["gr_m"] == pytest.approx(SCENE.gr_m, rel=0.01)
    assert ex["theta_deg"] == pytest.approx(25.0, abs=0.1)
    assert ex["altitude_from_diameter_m"] == pytest.approx(120.0, rel=0.02)
    assert {"theta_deg", "gr_m", "sr_m", "gr_prime_m", "d1_m", "d2_m"} <= set(data)


def test_image_without_exact_and_ros_camera(
    client: httpx.Client, uploads: dict[str, bytes]
) -> None:
    r = _post_image(client, uploads["image"], uploads["ros_camera"])
    assert r.status_code == 200, r.text
    assert r.json()["exact"] is None
    assert r.json()["measurement"]["x_px"] > 0


@pytest.mark.parametrize(
    ("image", "camera", "fields", "message"),
    [
        ("blank", "camera", {}, "no mark found"),
        ("image", "small_camera", {}, "camera file is for 320x240 images but the image is 640x480"),
        ("image", "camera", {"altitude_m": "-5"}, "altitude_m: Input should be greater than 0"),
        ("image", "camera", {"roll_deg": "120"}, "roll_deg: Input should be less than 90"),
        ("image", "camera", {"exact": "maybe"}, "exact: Input should be a valid boolean"),
        ("image", "camera", {"altitude_m": "nan"}, "altitude_m: Input should be"),
        ("image", "camera", {"camera_tilt_deg": "-91"}, "camera_tilt_deg: Input should be"),
    ],
    ids=["no-mark", "camera-size", "h-neg", "roll120", "exact-text", "h-nan", "tilt-91"],
)
def test_image_bad_input_is_422(
    client: httpx.Client,
    uploads: dict[str, bytes],
    image: str,
    camera: str,
    fields: dict[str, str],
    message: str,
) -> None:
    r = _post_image(client, uploads[image], uploads[camera], **fields)
    assert r.status_code == 422, r.text
    assert message in r.json()["detail"]


def test_image_broken_uploads_are_422(client: httpx.Client, uploads: dict[str, bytes]) -> None:
    r = _post_image(client, b"not an image at all", uploads["camera"])
    assert r.status_code == 422
    assert "image: expected a PNG or JPEG file" in r.json()["detail"]
    r = _post_image(client, uploads["image"][:200], uploads["camera"])  # header, no pixels
    assert r.status_code == 422
    assert "image: cannot decode" in r.json()["detail"]
    r = _post_image(client, uploads["image"], b"camera_matrix: nope")
    assert r.status_code == 422
    detail = r.json()["detail"]
    assert detail.startswith("camera:") and "/tmp" not in detail and "mark-camera-" not in detail
    r = client.post(
        "/api/mark-range",
        data=FIELDS,
        files={"image": ("mark.png", io.BytesIO(uploads["image"]), "image/png")},
    )
    assert r.status_code == 422
    assert "camera: a file part named 'camera' is required" in r.json()["detail"]


def test_upload_over_the_limit_is_413(client: httpx.Client, uploads: dict[str, bytes]) -> None:
    rng = np.random.default_rng(0)
    noise = rng.integers(0, 255, (480, 640), dtype=np.uint8)  # incompressible PNG
    big = _png(noise)
    assert len(big) > MAX_UPLOAD
    r = _post_image(client, big, uploads["camera"])
    assert r.status_code == 413
    assert f"larger than {MAX_UPLOAD} bytes" in r.json()["detail"]


def test_chunked_upload_over_the_limit_is_413(client: httpx.Client) -> None:
    def chunks() -> Iterator[bytes]:
        for _ in range(50):
            yield b"x" * 10_000

    r = client.post(
        "/api/mark-range",
        content=chunks(),
        headers={"Content-Type": "multipart/form-data; boundary=abc"},
    )
    assert r.status_code == 413


def test_openapi_lists_both_bodies(client: httpx.Client) -> None:
    spec = client.get("/openapi.json").json()
    content = spec["paths"]["/api/mark-range"]["post"]["requestBody"]["content"]
    assert {"application/json", "multipart/form-data"} <= set(content)


def test_image_header_size_checked_before_decoding(
    client: httpx.Client, uploads: dict[str, bytes]
) -> None:
    """A PNG header claiming 20000x20000 is refused without decoding; non-PNG/JPEG too."""
    fake = PNG_SIGNATURE + b"\x00\x00\x00\x0dIHDR" + (20000).to_bytes(4, "big") * 2 + b"\x08\x00"
    r = _post_image(client, fake, uploads["camera"])
    assert r.status_code == 422
    assert "the image is 20000x20000" in r.json()["detail"]
    ok, bmp = cv2.imencode(".bmp", np.zeros((48, 64), np.uint8))
    assert ok
    r = _post_image(client, bytes(bmp), uploads["camera"])
    assert r.status_code == 422
    assert "expected a PNG or JPEG file" in r.json()["detail"]


def test_jpeg_upload_and_header_parser(client: httpx.Client, uploads: dict[str, bytes]) -> None:
    img = render_mark(CAM, SCENE, ATT, noise_sigma=2.0, seed=9)
    ok, jpg = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 95])
    assert ok
    assert image_size_from_header(bytes(jpg)) == (640, 480)
    assert image_size_from_header(uploads["image"]) == (640, 480)
    assert image_size_from_header(b"\xff\xd8\xff") is None
    r = _post_image(client, bytes(jpg), uploads["camera"], exact="1")
    assert r.status_code == 200, r.text
    assert r.json()["exact"]["gr_m"] == pytest.approx(SCENE.gr_m, rel=0.01)


def test_json_extreme_extents_are_422(client: httpx.Client) -> None:
    r = client.post("/api/mark-range", json={"x": 1e308, "y": 1e-308, "altitude_m": 300})
    assert r.status_code == 422
    assert "axis ratio" in r.json()["detail"]
