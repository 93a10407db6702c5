"""Print the recovered-vs-true table for the rendered calibration and pose scenes.

    .venv/bin/python -m tests.unit.calibration.recovery_table

Uses the same renders and seeds as test_intrinsics.py and test_pose.py.
"""

from __future__ import annotations

import numpy as np

from calibration.fov import fov_from_focal
from calibration.pose import SurveyPoint, solve_camera_pose
from calibration.station import camera_angles_deg, geodetic_to_enu
from tests.unit.calibration import synth
from tests.unit.calibration.scene import make_scene, rotation_error_deg
from tests.unit.calibration.test_intrinsics import BOARDS, calibrated


def intrinsics_rows() -> list[str]:
    true = synth.true_camera()
    w, h = true.size_wh
    tf = fov_from_focal(w, h, true.k[0, 0], true.k[1, 1])
    truth = {
        "fx px": true.k[0, 0],
        "fy px": true.k[1, 1],
        "cx px": true.k[0, 2],
        "cy px": true.k[1, 2],
        "HFOV deg": tf.hfov_deg,
        "VFOV deg": tf.vfov_deg,
        "DFOV deg": tf.dfov_deg,
        "k1": true.dist[0],
        "k2": true.dist[1],
    }
    res = {kind: calibrated(kind) for kind in sorted(BOARDS)}
    rows = [
        "| quantity | true | checkerboard 9x6 | error | ChArUco 7x5 | error |",
        "|---|---|---|---|---|---|",
    ]
    for name, t in truth.items():
        cells = [f"| {name} | {t:.4f} "]
        for kind in ("checkerboard", "charuco"):
            r = res[kind]
            v = {
                "fx px": r.camera.fx,
                "fy px": r.camera.fy,
                "cx px": r.camera.cx,
                "cy px": r.camera.cy,
                "HFOV deg": r.fov.hfov_deg,
                "VFOV deg": r.fov.vfov_deg,
                "DFOV deg": r.fov.dfov_deg,
                "k1": r.camera.dist_coeffs[0],
                "k2": r.camera.dist_coeffs[1],
            }[name]
            rel = f" ({(v / t - 1) * 100:+.3f} %)" if name[:2] in ("fx", "fy") else ""
            cells.append(f"| {v:.4f} | {v - t:+.4f}{rel} ")
        rows.append("".join(cells) + "|")
    for kind in ("checkerboard", "charuco"):
        r = res[kind]
        rows.append(
            f"\n{kind}: {len(r.views)} views, RMS {r.rms_px:.4f} px, coverage "
            f"{r.coverage:.0%}, warnings: {list(r.warnings) or 'none'}"
        )
    return rows


def pose_rows() -> list[str]:
    s = make_scene(11)
    pts = [
        SurveyPoint(n, (float(g[0]), float(g[1]), float(g[2])), (float(u[0]), float(u[1])), "")
        for n, g, u in zip(s.names, s.lla, s.picked_uv, strict=True)
    ]
    res = solve_camera_pose(s.camera, pts)
    p = res.pose.position
    d = geodetic_to_enu(s.position, np.array([p.lat_deg, p.lon_deg, p.height_m]))
    ta, te, tr = camera_angles_deg(s.r_enu_cam)
    ea, ee, er = camera_angles_deg(res.pose.r_enu_cam)
    return [
        "| quantity | true | recovered | error |",
        "|---|---|---|---|",
        f"| east offset m | 0 | {d[0]:+.4f} | {d[0]:+.4f} |",
        f"| north offset m | 0 | {d[1]:+.4f} | {d[1]:+.4f} |",
        f"| up offset m | 0 | {d[2]:+.4f} | {d[2]:+.4f} |",
        f"| position error m | 0 | | {np.linalg.norm(d):.4f} |",
        f"| azimuth deg | {ta:.4f} | {ea:.4f} | {ea - ta:+.5f} |",
        f"| elevation deg | {te:.4f} | {ee:.4f} | {ee - te:+.5f} |",
        f"| roll deg | {tr:.4f} | {er:.4f} | {er - tr:+.5f} |",
        f"| rotation error deg | 0 | | {rotation_error_deg(res.pose.r_enu_cam, s.r_enu_cam):.5f} |",
        f"\n{len(pts)} landmarks, RMS {res.rms_px:.3f} px",
    ]


if __name__ == "__main__":
    print("\n".join(intrinsics_rows()))
    print()
    print("\n".join(pose_rows()))
