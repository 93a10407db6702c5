"""Plain-text reports for people (the CLI prints them; library code only logs)."""

from __future__ import annotations

from calibration.check import CheckResult
from calibration.fov import FieldOfView
from calibration.intrinsics import IntrinsicsResult
from calibration.pose import PoseResult
from calibration.station import Station, camera_angles_deg


def fov_lines(fov: FieldOfView) -> list[str]:
    return [
        f"image      {fov.width_px} x {fov.height_px} px",
        f"focal      fx = {fov.fx_px:.3f} px, fy = {fov.fy_px:.3f} px",
        f"FOV        horizontal {fov.hfov_deg:.4f} deg, vertical {fov.vfov_deg:.4f} deg, "
        f"diagonal {fov.dfov_deg:.4f} deg",
    ]


def intrinsics_report(res: IntrinsicsResult, missed: list[str]) -> str:
    cam = res.camera
    sfx, sfy, scx, scy = res.std_px
    lines = [
        f"calibrated from {len(res.views)} views"
        + (f" ({len(missed)} images without a board: {', '.join(missed[:8])})" if missed else ""),
        f"fx = {cam.fx:.3f} +/- {sfx:.3f} px   fy = {cam.fy:.3f} +/- {sfy:.3f} px",
        f"cx = {cam.cx:.3f} +/- {scx:.3f} px   cy = {cam.cy:.3f} +/- {scy:.3f} px",
        "distortion (k1 k2 p1 p2 k3 ...) = " + " ".join(f"{d:.6g}" for d in cam.dist_coeffs),
        *fov_lines(res.fov)[2:],
        f"RMS reprojection error {res.rms_px:.4f} px; corner coverage {res.coverage:.0%}",
        "",
        f"{'view':<28} {'corners':>7} {'rms px':>8} {'max px':>8} {'tilt deg':>8} {'dist m':>7}",
    ]
    for v in res.views:
        lines.append(
            f"{v.name[:28]:<28} {v.n_corners:>7d} {v.rms_px:>8.4f} {v.max_px:>8.4f} "
            f"{v.tilt_deg:>8.1f} {v.distance_m:>7.3f}"
        )
    lines += ["", *(f"WARNING: {w}" for w in res.warnings)]
    return "\n".join(lines).rstrip()


def check_report(res: CheckResult, missed: list[str]) -> str:
    lines = [f"{'view':<28} {'corners':>7} {'rms px':>8} {'max px':>8}"]
    for v in res.views:
        lines.append(f"{v.name[:28]:<28} {v.n_corners:>7d} {v.rms_px:>8.4f} {v.max_px:>8.4f}")
    if missed:
        lines.append(f"no board in: {', '.join(missed)}")
    verdict = "PASS" if res.passed else "FAIL"
    lines += [
        f"focal length from these views / camera file = {res.focal_ratio:.5f} "
        f"+/- {res.focal_ratio_std:.5f}",
        f"overall RMS {res.rms_px:.4f} px over {len(res.views)} views: {verdict}",
    ]
    lines += [f"WARNING: {w}" for w in res.warnings]
    return "\n".join(lines)


def pose_report(res: PoseResult, station: Station) -> str:
    p = res.pose.position
    az, el, roll = camera_angles_deg(res.pose.r_enu_cam)
    rw = station.runway
    lines = [
        f"camera     lat {p.lat_deg:.8f} deg, lon {p.lon_deg:.8f} deg, height {p.height_m:.3f} m "
        "(WGS84 ellipsoid)",
        f"pointing   azimuth {az:.4f} deg, elevation {el:.4f} deg, roll {roll:.4f} deg",
        f"runway     threshold {rw.threshold.lat_deg:.8f}, {rw.threshold.lon_deg:.8f}, "
        f"{rw.threshold.height_m:.2f} m; heading {rw.heading_deg:.3f} deg; glide path "
        f"{rw.glide_path_deg:g} deg; length {rw.length_m:.1f} m",
        f"RMS reprojection error {res.rms_px:.4f} px (inliers)",
        "",
        f"{'point':<20} {'du px':>8} {'dv px':>8} {'err px':>8} {'err m':>8} {'range m':>9} used",
    ]
    for r in res.residuals:
        lines.append(
            f"{r.name[:20]:<20} {r.du_px:>8.3f} {r.dv_px:>8.3f} {r.err_px:>8.3f} {r.err_m:>8.3f} "
            f"{r.range_m:>9.1f} {'yes' if r.inlier else 'NO'}"
        )
    lines += [f"WARNING: {w}" for w in res.warnings]
    return "\n".join(lines)
