"""The renderer draws the aircraft where truth says, at the span truth says."""

from __future__ import annotations

import numpy as np
import pytest

from service.geometry.pinhole import project_points
from service.sim.render import Renderer
from service.sim.scenario import Sensor, make_scenario, state_at

QUIET = Sensor(read_noise_dn=0.0, shot_gain_dn=0.0, jitter_px=0.0)


@pytest.fixture(scope="module")
def quiet() -> Renderer:
    # a small frame with the full 720p focal length would not fit the path; keep 720p but a
    # short approach so the set-up stays quick
    return Renderer(
        make_scenario(
            "approach", seed=2, start_range_m=700.0, end_range_m=250.0, sensor=QUIET, birds=0
        )
    )


def _silhouette_extent(r: Renderer, frame: int) -> tuple[float, float]:
    """Left and right extent of the aircraft from the difference to an aircraft-free
    rendering, with sub-pixel edges from the coverage profile of the extreme columns."""
    img, _ = r.render(frame)
    mesh = r.mesh
    r.mesh = type(mesh)(
        mesh.vertices + 1e6,
        mesh.faces,
        mesh.albedo_bgr,
        mesh.alpha,
        mesh.two_sided,
        mesh.tips_body_m,
    )  # behind the camera: not drawn
    try:
        bg, _ = r.render(frame)
    finally:
        r.mesh = mesh
    d = np.abs(img.astype(float) - bg.astype(float)).sum(axis=2).sum(axis=0)
    cols = np.flatnonzero(d > 6.0)  # noise-free: only the aircraft (and its blur) differs
    return float(cols[0]), float(cols[-1])


def test_truth_span_is_the_projected_tip_distance(quiet: Renderer) -> None:
    tr = quiet.truth(100)
    pos_cam, r_cam_body = quiet._pose_cam(state_at(quiet.sc, tr.t_s))
    assert pos_cam == pytest.approx(tr.pos_cam_m)
    uv = project_points(quiet.cam, quiet.mesh.tips_body_m @ r_cam_body.T + pos_cam)
    assert tr.span_px == pytest.approx(float(np.linalg.norm(uv[1] - uv[0])), rel=1e-9)
    assert tr.span_px == pytest.approx(quiet.cam.fx * 8.5 / tr.pos_cam_m[2], rel=0.03)


@pytest.mark.parametrize("frame", [0, 200, 400])
def test_aircraft_is_drawn_between_the_true_tips(quiet: Renderer, frame: int) -> None:
    tr = quiet.truth(frame)
    lo, hi = _silhouette_extent(quiet, frame)
    left, right = sorted(tr.tips_uv[:, 0])
    # the blurred silhouette extends up to ~2 px beyond the tips (PSF sigma 0.7 px)
    assert lo == pytest.approx(left, abs=2.0)
    assert hi == pytest.approx(right, abs=2.0)


def test_frames_are_deterministic(quiet: Renderer) -> None:
    a, _ = quiet.render(50)
    b, _ = quiet.render(50)
    assert np.array_equal(a, b)


def test_noise_has_the_configured_level() -> None:
    r = Renderer(
        make_scenario(
            "approach", seed=2, start_range_m=700.0, end_range_m=250.0, sensor=Sensor(jitter_px=0.0)
        )
    )
    a, _ = r.render(10)
    b, _ = r.render(11)
    patch = (a[20:80, 600:700].astype(float) - b[20:80, 600:700].astype(float)) / np.sqrt(2)
    level = float(a[20:80, 600:700].mean())
    want = np.sqrt(r.sc.sensor.read_noise_dn**2 + r.sc.sensor.shot_gain_dn * level)
    assert patch.std() == pytest.approx(want, rel=0.15)


def test_birds_are_drawn_where_reported() -> None:
    r = Renderer(make_scenario("distractors", seed=2, sensor=QUIET))
    t0 = min(p[0] for p in r._birds)
    frame = round((t0 + 1.5) * r.sc.fps)
    seen = r.birds_in_view(frame)
    assert seen, "a bird should be crossing 1.5 s after it enters"
    img, _ = r.render(frame)
    grey = img.astype(float).mean(axis=2)
    checked = 0
    for _, pos, (u, v) in seen:
        iu, iv = round(u), round(v)
        if 10 <= iu < grey.shape[1] - 10 and 10 <= iv < grey.shape[0] - 10:
            bird = grey[iv - 1 : iv + 2, iu - 1 : iu + 2].min()
            around = np.median(grey[iv - 10 : iv - 6, iu - 3 : iu + 4])
            assert around - bird > 20, (pos, u, v)
            checked += 1
    assert checked >= 1
