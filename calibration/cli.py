"""`runway-tracker calibrate board|intrinsics|fov|pose|check`: see docs/calibration.md."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from calibration.board import SPEC_HELP, BoardSpec, parse_board_spec
from calibration.camera_file import (
    CameraIntrinsics,
    load_camera,
    read_camera_note,
    save_opencv_camera_with_notes,
    save_ros_camera,
)
from calibration.check import check_views
from calibration.coverage import draw_coverage, write_coverage_png
from calibration.detect import BoardDetector
from calibration.errors import CalibrationError
from calibration.fov import FieldOfView, focal_from_fov, focal_px_from_mm, fov_from_focal
from calibration.images import LiveProgress, capture_views, detect_in_folder
from calibration.intrinsics import calibrate_intrinsics, require_views
from calibration.pose import (
    RunwayOptions,
    SurveyPoint,
    build_station,
    load_survey,
    runway_from_survey,
    solve_camera_pose,
)
from calibration.printable import PAPER_MM, write_printable_board
from calibration.report import check_report, fov_lines, intrinsics_report, pose_report
from calibration.station import save_station
from calibration.survey_focal import refine_focal_from_survey

DEFAULT_SPECS = {"checkerboard": "checkerboard:9x6:30", "charuco": "charuco:7x5:30:22:DICT_5X5_100"}


def register(subparsers: Any) -> None:
    """Add `calibrate` and its sub-subcommands to the runway-tracker parser."""
    p = subparsers.add_parser(
        "calibrate",
        help="camera calibration: board, intrinsics, fov, pose, check",
        description="Measure the camera: focal length, FOV, distortion and its surveyed pose.",
    )
    sub = p.add_subparsers(dest="calibrate_command", metavar="STEP", required=True)
    _add_board(sub)
    _add_intrinsics(sub)
    _add_fov(sub)
    _add_pose(sub)
    _add_check(sub)


def _add_board(sub: Any) -> None:
    b = sub.add_parser("board", help="write a printable calibration board (PNG or PDF)")
    b.add_argument("--type", choices=sorted(DEFAULT_SPECS), help="board type with its default")
    b.add_argument("--board", metavar="SPEC", help=SPEC_HELP)
    b.add_argument("--paper", default="fit", choices=[*PAPER_MM, "fit"], help="page size")
    b.add_argument("--dpi", type=int, default=300, help="PNG resolution (default 300)")
    b.add_argument("--out", required=True, type=Path, help="board.png or board.pdf")
    b.set_defaults(func=run_board)


def _add_intrinsics(sub: Any) -> None:
    i = sub.add_parser("intrinsics", help="focal length, principal point, distortion, FOV")
    src = i.add_mutually_exclusive_group(required=True)
    src.add_argument("--images", type=Path, metavar="DIR", help="folder of board images")
    src.add_argument("--source", metavar="CAMERA", help="camera index, device, file or URL")
    i.add_argument("--board", required=True, metavar="SPEC", help=SPEC_HELP)
    i.add_argument("--out", required=True, type=Path, help="OpenCV FileStorage camera.yaml")
    i.add_argument("--ros", type=Path, metavar="FILE", help="also write ROS camera_info YAML")
    i.add_argument(
        "--coverage",
        type=Path,
        metavar="PNG",
        help="coverage picture (default: <out stem>_coverage.png)",
    )
    i.add_argument(
        "--model",
        default="plumb_bob",
        choices=["plumb_bob", "radial2", "none", "rational"],
        help="distortion model (radial2: k3 fixed at 0; long lenses)",
    )
    i.add_argument(
        "--fix-hfov",
        type=float,
        metavar="DEG",
        help="long-lens fallback: hold f from a measured horizontal FOV",
    )
    i.add_argument("--fix-aspect", action="store_true", help="solve one focal length (fx = fy)")
    i.add_argument("--views", type=int, default=20, help="--source: views to keep (20)")
    i.add_argument("--max-frames", type=int, default=3000, help="--source: frames to read")
    i.set_defaults(func=run_intrinsics)


def _add_fov(sub: Any) -> None:
    f = sub.add_parser("fov", help="focal length in pixels <-> field of view")
    f.add_argument("--width", type=int, required=True, help="image width, px")
    f.add_argument("--height", type=int, required=True, help="image height, px")
    g = f.add_mutually_exclusive_group(required=True)
    g.add_argument("--hfov", type=float, metavar="DEG", help="horizontal FOV")
    g.add_argument("--vfov", type=float, metavar="DEG", help="vertical FOV")
    g.add_argument("--dfov", type=float, metavar="DEG", help="diagonal FOV")
    g.add_argument("--focal-px", type=float, metavar="F", help="focal length in pixels")
    g.add_argument("--focal-mm", type=float, metavar="MM", help="lens focal length (+ --pixel-um)")
    f.add_argument("--pixel-um", type=float, help="sensor pixel pitch, micrometres")
    f.add_argument("--out", type=Path, help="also write an OpenCV camera file (no distortion)")
    f.set_defaults(func=run_fov)


def _add_pose(sub: Any) -> None:
    s = sub.add_parser("pose", help="camera position and orientation from surveyed points")
    s.add_argument("--camera", required=True, type=Path, help="camera file (intrinsics)")
    s.add_argument("--points", required=True, type=Path, help="survey CSV, see the docs")
    s.add_argument("--out", required=True, type=Path, help="station.yaml to write")
    s.add_argument("--threshold-lat", type=float, help="runway threshold latitude, deg")
    s.add_argument("--threshold-lon", type=float, help="runway threshold longitude, deg")
    s.add_argument("--threshold-height", type=float, help="threshold ellipsoid height, m")
    s.add_argument("--runway-heading", type=float, help="true heading of landing direction")
    s.add_argument("--glide-path", type=float, default=3.0, help="glide-path angle, deg")
    s.add_argument("--tch", type=float, default=15.0, help="threshold crossing height, m")
    s.add_argument("--runway-length", type=float, help="m (default: from runway_end or 800)")
    s.add_argument("--runway-width", type=float, default=20.0, help="m")
    s.add_argument("--name", default="station", help="station name")
    s.add_argument("--geoid-separation", type=float, default=0.0, help="geoid height N, m")
    s.add_argument("--ransac-px", type=float, default=4.0, help="RANSAC inlier threshold")
    s.add_argument(
        "--refine-focal",
        action="store_true",
        help="long-lens fallback: also solve f from the landmarks (>= 6, near and far)",
    )
    s.add_argument(
        "--camera-out",
        type=Path,
        help="with --refine-focal: camera file to write (default: <camera stem>_survey.yaml)",
    )
    s.set_defaults(func=run_pose)


def _add_check(sub: Any) -> None:
    c = sub.add_parser("check", help="reprojection check of a camera file on new views")
    c.add_argument("--camera", required=True, type=Path, help="camera file")
    c.add_argument("--images", required=True, type=Path, metavar="DIR", help="new views")
    c.add_argument("--board", metavar="SPEC", help="default: the SPEC in the camera file")
    c.set_defaults(func=run_check)


def _say(text: str) -> None:
    print(text, flush=True)


def run_board(args: argparse.Namespace) -> int:
    if args.board and args.type:
        spec = parse_board_spec(args.board)
        if spec.kind != args.type:
            raise CalibrationError(f"--type {args.type} contradicts --board {args.board}")
    text = args.board or DEFAULT_SPECS.get(args.type or "", "")
    if not text:
        raise CalibrationError(f"give --type or --board SPEC ({SPEC_HELP})")
    spec = parse_board_spec(text)
    page_w, page_h = write_printable_board(spec, args.out, paper=args.paper, dpi=args.dpi)
    bw, bh = spec.size_mm
    _say(
        f"wrote {args.out}: {spec}, squares area {bw:g} x {bh:g} mm on a {page_w:.1f} x "
        f"{page_h:.1f} mm page; print at 100 % and check the scale bar"
    )
    return 0


def _progress(p: LiveProgress) -> None:
    print(
        f"\rframes {p.frames}  boards {p.detected}  kept {p.kept}  coverage {p.coverage:.0%}",
        end="",
        file=sys.stderr,
        flush=True,
    )


def run_intrinsics(args: argparse.Namespace) -> int:
    spec = parse_board_spec(args.board)
    detector = BoardDetector(spec)
    missed: list[str] = []
    if args.images is not None:
        views, size, n_images, missed = detect_in_folder(args.images, detector)
    else:
        if args.views < 1 or args.max_frames < 1:
            raise CalibrationError("--views and --max-frames must be >= 1")
        views, size, n_images = capture_views(
            args.source, detector, args.views, args.max_frames, _progress
        )
        print(file=sys.stderr)
    require_views(len(views), n_images, spec)
    res = calibrate_intrinsics(
        views,
        size,
        spec,
        model=args.model,
        fix_hfov_deg=args.fix_hfov,
        fix_aspect=args.fix_aspect,
    )
    notes: dict[str, str | float | int] = {
        "calibration_board": str(spec),
        "calibration_rms_px": res.rms_px,
        "calibration_views": len(res.views),
        "hfov_deg": res.fov.hfov_deg,
        "vfov_deg": res.fov.vfov_deg,
        "dfov_deg": res.fov.dfov_deg,
    }
    save_opencv_camera_with_notes(args.out, res.camera, notes)
    if args.ros is not None:
        save_ros_camera(args.ros, res.camera)
    cov = args.coverage or args.out.with_name(args.out.stem + "_coverage.png")
    title = (
        f"{spec}  fx {res.camera.fx:.1f}  HFOV {res.fov.hfov_deg:.2f} deg  RMS {res.rms_px:.3f} px"
    )
    write_coverage_png(cov, draw_coverage(size, res.corners_uv, res.residuals_uv, title))
    _say(intrinsics_report(res, missed))
    _say(f"wrote {args.out}" + (f", {args.ros}" if args.ros else "") + f", coverage picture {cov}")
    return 0


def run_fov(args: argparse.Namespace) -> int:
    fov: FieldOfView
    if args.focal_px is not None:
        fov = fov_from_focal(args.width, args.height, args.focal_px)
    elif args.focal_mm is not None:
        if args.pixel_um is None:
            raise CalibrationError("--focal-mm needs --pixel-um (the sensor's pixel pitch)")
        f_px = focal_px_from_mm(args.focal_mm, args.pixel_um)
        fov = fov_from_focal(args.width, args.height, f_px)
    else:
        fov = focal_from_fov(args.width, args.height, args.hfov, args.vfov, args.dfov)
    for line in fov_lines(fov):
        _say(line)
    if args.out is not None:
        cam = CameraIntrinsics.from_fov(args.width, args.height, fov.hfov_deg)
        save_opencv_camera_with_notes(
            args.out, cam, {"hfov_deg": fov.hfov_deg, "calibration_method": "fov"}
        )
        _say(f"wrote {args.out} (principal point at the centre, no distortion)")
    return 0


def run_pose(args: argparse.Namespace) -> int:
    cam = load_camera(args.camera)
    points = load_survey(args.points)
    thr = (args.threshold_lat, args.threshold_lon, args.threshold_height)
    if any(v is not None for v in thr) and not all(v is not None for v in thr):
        raise CalibrationError(
            "give all of --threshold-lat, --threshold-lon and --threshold-height, or none"
        )
    opts = RunwayOptions(
        threshold_lla=(thr[0], thr[1], thr[2]) if thr[0] is not None else None,
        heading_deg=args.runway_heading,
        glide_path_deg=args.glide_path,
        threshold_crossing_height_m=args.tch,
        length_m=args.runway_length,
        width_m=args.runway_width,
    )
    runway = runway_from_survey(points, opts)
    if args.refine_focal:
        cam = _refine_focal(cam, points, args)
    elif args.camera_out is not None:
        raise CalibrationError("--camera-out needs --refine-focal")
    res = solve_camera_pose(cam, points, ransac_px=args.ransac_px)
    station = build_station(res.pose, runway, args.name, args.geoid_separation)
    save_station(args.out, station)
    _say(pose_report(res, station))
    _say(f"wrote {args.out}")
    return 0


def _refine_focal(
    cam: CameraIntrinsics, points: list[SurveyPoint], args: argparse.Namespace
) -> CameraIntrinsics:
    refit = refine_focal_from_survey(cam, points, ransac_px=args.ransac_px)
    new = refit.camera
    out = args.camera_out or args.camera.with_name(args.camera.stem + "_survey.yaml")
    fov = fov_from_focal(new.image_size_wh[0], new.image_size_wh[1], new.fx, new.fy)
    notes: dict[str, str | float | int] = {
        "calibration_method": f"focal from {refit.n_points} surveyed landmarks",
        "hfov_deg": fov.hfov_deg,
        "vfov_deg": fov.vfov_deg,
        "dfov_deg": fov.dfov_deg,
    }
    board = read_camera_note(args.camera, "calibration_board")
    if board:
        notes["calibration_board"] = board
    save_opencv_camera_with_notes(out, new, notes)
    _say(
        f"focal length from {refit.n_points} landmarks: fx {cam.fx:.3f} -> {new.fx:.3f} px "
        f"({refit.ratio - 1:+.3%} +/- {refit.ratio_std:.3%}), HFOV {fov.hfov_deg:.4f} deg, "
        f"RMS {refit.rms_px:.3f} px; wrote {out}"
    )
    return new


def run_check(args: argparse.Namespace) -> int:
    cam = load_camera(args.camera)
    text = args.board or read_camera_note(args.camera, "calibration_board")
    if not text:
        raise CalibrationError(
            f"camera file {args.camera} does not name its board: pass --board SPEC ({SPEC_HELP})"
        )
    spec: BoardSpec = parse_board_spec(text)
    views, size, _, missed = detect_in_folder(args.images, BoardDetector(spec))
    res = check_views(cam, views, size)
    _say(check_report(res, missed))
    return 0 if res.passed else 1
