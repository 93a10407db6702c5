"""How much of the tip chord the measured span holds, tip by tip (the span model's c_seen).

    .venv/bin/python bench/bench_tip_chord.py [--scenarios approach,crab20] [--sun 135,315]
                                             [--ranges 120,200,280,400] [--noise 0]

Yawed by psi to the plane perpendicular to the line of sight, each wing tip's chord c
projects (c / 2) |sin psi| (f / R) pixels beyond its mid-chord point (where the wingspan is
defined; the simulator's truth tips): the corner. The far tip's outermost point is its
leading-edge corner, the near tip's its trailing-edge corner, and of the near tip the camera
also sees the side face (the tip's end cap, whose normal is the wing's direction). This
prints, per tip, the measured tip's offset beyond the mid-chord point over the corner
(f_far, f_near; 1 = the whole half chord shows) and the span model's c_seen / c =
(f_far + f_near) / 2.

The frames are the bench scenarios' (bench_tracking.py's seeds and settings), rendered
twice, with and without the aircraft and without sensor noise or jitter (`--noise` adds
white noise of that sigma, grey levels), so the difference is the aircraft's signal alone:
detection and service.vision.wingtips.measure_wingtips on it, no background model, no codec,
no track. `--sun` re-lights the same frames with the sun at other azimuths (degrees from
north, elevation 40 deg as in the scenarios).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from service.sim.render import Renderer  # noqa: E402
from service.sim.scenario import Lighting, make_scenario, state_at  # noqa: E402
from service.vision.foreground import foreground_mask  # noqa: E402
from service.vision.target import find_candidates, select_target  # noqa: E402
from service.vision.wingtips import measure_wingtips  # noqa: E402

# bench_tracking.py's scenarios (name: simulator scenario, seed, overrides)
SCENARIOS = {
    "approach": ("approach", 1, {}),
    "departure": ("departure", 2, {}),
    "crab0": ("crab", 3, {"crab_deg": 0.0, "start_range_m": 600.0}),
    "crab10": ("crab", 3, {"crab_deg": 10.0, "start_range_m": 600.0}),
    "crab20": ("crab", 3, {"crab_deg": 20.0, "start_range_m": 600.0}),
}
TIP_CHORD_M = 0.9  # the simulator's light aircraft (8.5 m span)


def _frame_at_range(r: Renderer, range_m: float) -> int:
    """The frame whose true range is nearest range_m (coarse scan, then a local one)."""
    n = r.n_frames
    coarse = range(0, n, 10)
    best = min(coarse, key=lambda f: abs(r.truth(f).range_m - range_m))
    local = range(max(0, best - 10), min(n, best + 11))
    return min(local, key=lambda f: abs(r.truth(f).range_m - range_m))


def _difference(r: Renderer, frame: int, noise: float) -> np.ndarray:
    """(H, W) float32 grey difference: the frame with the aircraft minus without it."""
    t_s = frame / r.sc.fps
    scene = r._scene(t_s, 0.0, 0.0)
    before = scene.copy()
    pos, rot = r._pose_cam(state_at(r.sc, t_s))
    r._draw_mesh(scene, r.mesh, rot, pos, (0.0, 0.0))
    grey = [cv2.cvtColor(x.astype(np.float32), cv2.COLOR_BGR2GRAY) for x in (scene, before)]
    d = (grey[0] - grey[1]).astype(np.float32)
    if noise > 0:
        d += np.random.default_rng(frame).normal(0.0, noise, d.shape).astype(np.float32)
    return d


def _near_tip(r: Renderer, frame: int) -> tuple[bool, float]:
    """(the image-left tip is the near one, the sun's cosine on the near tip's side face):
    the side face's normal points along the wing, out of the near tip."""
    pos, rot = r._pose_cam(state_at(r.sc, frame / r.sc.fps))
    tips_cam = r.mesh.tips_body_m @ rot.T + pos  # (2, 3) left, right wing tip
    near = int(np.argmin(np.linalg.norm(tips_cam, axis=1)))
    tr = r.truth(frame)
    out = tips_cam[near] - tips_cam[1 - near]
    sun_cos = float(out @ r._sun_cam) / float(np.linalg.norm(out))
    return bool(tr.tips_uv[near, 0] < tr.tips_uv[1 - near, 0]), sun_cos


def _elevation_deg(r: Renderer, frame: int) -> float:
    """The camera's elevation above the wing's plane seen from the aircraft (+ = the camera
    sees the underside): the angle the chord is tilted by in the view."""
    pos, rot = r._pose_cam(state_at(r.sc, frame / r.sc.fps))
    down = rot @ np.array([0.0, 0.0, 1.0])  # body z (down), camera frame
    to_cam = -pos / float(np.linalg.norm(pos))
    return math.degrees(math.asin(float(np.clip(to_cam @ down, -1.0, 1.0))))


def measure(r: Renderer, frame: int, noise: float) -> dict[str, float] | None:
    """f_near, f_far, corner (px), range, psi of one frame; None when nothing was measured."""
    d = _difference(r, frame, noise)
    sig = max(noise, 0.5)
    cand = select_target(find_candidates(foreground_mask(d, sig, 3.5, 3.0), 3, 9.0, 5),
                         (5.0, 3000.0), None)  # fmt: skip
    if cand is None:
        return None
    m = measure_wingtips(d, (0, 0), cand, sig, iterations=3)
    if m is None:
        return None
    tr = r.truth(frame)
    left, right = sorted(tr.tips_uv.tolist())
    lt, rt = np.asarray(left), np.asarray(right)
    span = float(np.linalg.norm(rt - lt))
    axis = (rt - lt) / span
    off_l = -float((m.tips_uv[0] - lt) @ axis)  # + = beyond the mid-chord point
    off_r = float((m.tips_uv[1] - rt) @ axis)
    psi = math.radians(tr.yaw_rel_los_deg)
    b = r.sc.wingspan_m
    corner = 0.5 * TIP_CHORD_M * b / 8.5 * abs(math.sin(psi)) * span / (b * abs(math.cos(psi)))
    near_left, sun_cos = _near_tip(r, frame)
    f_near = (off_l if near_left else off_r) / corner
    f_far = (off_r if near_left else off_l) / corner
    return {"range": tr.range_m, "psi": tr.yaw_rel_los_deg, "corner": corner,
            "f_near": f_near, "f_far": f_far, "sun_cos": sun_cos,
            "elev": _elevation_deg(r, frame)}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="approach,crab0,crab10,crab20,departure")
    ap.add_argument("--sun", default="135,315,45,225", help="sun azimuths, degrees")
    ap.add_argument("--ranges", default="120,200,280,400", help="ranges, metres")
    ap.add_argument("--noise", type=float, default=0.0, help="white noise sigma, grey levels")
    args = ap.parse_args()
    ranges = [float(x) for x in args.ranges.split(",")]
    print("scenario    sun  range   psi  elev  corner px  sun_cos   f_far  f_near  c_seen/c")
    for name in args.scenarios.split(","):
        scen, seed, over = SCENARIOS[name]
        base = make_scenario(scen, seed=seed, **over)
        frames = [_frame_at_range(Renderer(base), x) for x in ranges]
        for az in (float(x) for x in args.sun.split(",")):
            light = Lighting(sun_azimuth_deg=az, sun_elevation_deg=base.lighting.sun_elevation_deg)
            r = Renderer(make_scenario(scen, seed=seed, **{**over, "lighting": light}))
            rows = [m for f in frames if (m := measure(r, f, args.noise)) is not None]
            for m in rows:
                print(f"{name:10s} {az:4.0f} {m['range']:6.0f} {m['psi']:6.1f} {m['elev']:5.1f}"
                      f" {m['corner']:9.3f}"
                      f"  {m['sun_cos']:7.2f}  {m['f_far']:6.2f}  {m['f_near']:6.2f}  "
                      f"{0.5 * (m['f_far'] + m['f_near']):7.2f}")  # fmt: skip
            big = [m for m in rows if m["corner"] >= 0.3]
            if big:
                far = np.median([m["f_far"] for m in big])
                near = np.median([m["f_near"] for m in big])
                print(
                    f"{name:10s} {az:4.0f}  median (corner >= 0.3 px): f_far {far:.2f}, "
                    f"f_near {near:.2f}, c_seen/c {0.5 * (far + near):.2f}"
                )


if __name__ == "__main__":
    main()
