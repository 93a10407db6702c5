"""`runway-tracker mark-range`: paper A's range to a circular mark (service.mark).

From the paper's inputs (ellipse extents in any one image unit; degrees and metres):

    runway-tracker mark-range --x 1 --y 0.5 --altitude 300 [--pitch 10 --roll 5 --yaw 5
                              --approach-angle 20 --diameter 10] [--json]

From an image (measures the mark, then the paper's equations; --exact adds the full camera
model solution, --landing-target prints the MAVLink LANDING_TARGET bytes in hex):

    runway-tracker mark-range --image IMG --camera CAM --altitude 120 --pitch 2 --roll 0
                              --yaw 0 [--camera-tilt 25] [--exact] [--json]

Prints theta, GR, SR, GR', d1, d2; --json prints one object with keys theta_deg, gr_m, sr_m,
gr_prime_m, d1_m, d2_m (plus "measurement" and "exact" for an image). Bad input (altitude
<= 0, x or y <= 0, angles out of range, unreadable image, no mark in the image, a camera file
for another image size) raises InputError: a one-line message and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from calibration.camera_file import load_camera
from service.errors import InputError
from service.mark.attitude import Attitude
from service.mark.equations import DEFAULT_DIAMETER_M, solve_paper
from service.mark.image_ranging import range_from_image
from service.mark.landing_target import landing_target_message, pack_landing_target

ROWS = (
    ("theta", "theta_deg", "deg"),
    ("GR", "gr_m", "m"),
    ("SR", "sr_m", "m"),
    ("GR'", "gr_prime_m", "m"),
    ("d1", "d1_m", "m"),
    ("d2", "d2_m", "m"),
)


def register(subparsers: Any) -> None:
    p: argparse.ArgumentParser = subparsers.add_parser(
        "mark-range",
        help="paper A: angle, ground and slant range to a circular runway mark",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    src = p.add_argument_group("paper inputs (instead of --image)")
    src.add_argument("--x", type=float, help="ellipse extent across the image (x')")
    src.add_argument("--y", type=float, help="ellipse extent along the line of sight (y'')")
    img = p.add_argument_group("image inputs")
    img.add_argument("--image", type=Path, help="image file showing the mark")
    img.add_argument("--camera", type=Path, help="camera file (OpenCV or ROS YAML)")
    img.add_argument(
        "--camera-tilt", type=float, default=0.0, help="camera mount tilt below the nose, deg"
    )
    img.add_argument("--exact", action="store_true", help="also solve the full camera model")
    img.add_argument(
        "--landing-target",
        action="store_true",
        help="also print the MAVLink 2 LANDING_TARGET message as hex (time_usec 0)",
    )
    p.add_argument("--altitude", type=float, required=True, help="altitude above the mark, m")
    p.add_argument("--pitch", type=float, default=0.0, help="pitch alpha, deg (+ nose up)")
    p.add_argument("--roll", type=float, default=0.0, help="roll beta, deg (+ right wing down)")
    p.add_argument("--yaw", type=float, default=0.0, help="yaw delta from the runway axis, deg")
    p.add_argument("--approach-angle", type=float, default=0.0, help="approach angle psi, deg")
    p.add_argument("--diameter", type=float, default=DEFAULT_DIAMETER_M, help="mark diameter D, m")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def _read_image(path: Path) -> npt.NDArray[np.uint8]:
    if not path.is_file():
        raise InputError(f"image file not found: {path}")
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise InputError(f"cannot decode {path} as an image (expected PNG, JPEG, TIFF, ...)")
    return np.asarray(img, dtype=np.uint8)


def _attitude(args: argparse.Namespace) -> Attitude:
    return Attitude(
        math.radians(args.pitch),
        math.radians(args.roll),
        math.radians(args.yaw),
        math.radians(args.camera_tilt),
    )


def _check_mode(args: argparse.Namespace) -> bool:
    """True for the image mode; InputError for a mix or an incomplete set of inputs."""
    paper = args.x is not None or args.y is not None
    image = args.image is not None or args.camera is not None
    if paper and image:
        raise InputError("give either --x and --y, or --image and --camera, not both")
    if image:
        if args.image is None or args.camera is None:
            raise InputError("--image and --camera go together: give both")
        return True
    if args.x is None or args.y is None:
        raise InputError("give --x and --y (ellipse extents), or --image IMG --camera CAM")
    if args.exact or args.landing_target:
        raise InputError("--exact and --landing-target need --image and --camera")
    return False


def _print_rows(values: dict[str, Any], title: str) -> None:
    print(title)
    for label, key, unit in ROWS:
        print(f"  {label:<6} {values[key]:12.2f} {unit}")


def run(args: argparse.Namespace) -> int:
    image_mode = _check_mode(args)
    att = _attitude(args)
    approach = math.radians(args.approach_angle)
    if not image_mode:
        sol = solve_paper(
            args.x,
            args.y,
            args.altitude,
            pitch_rad=att.pitch_rad,
            roll_rad=att.roll_rad,
            yaw_rad=att.yaw_rad,
            approach_angle_rad=approach,
            diameter_m=args.diameter,
        )
        out = sol.as_edge_dict()
        if args.json:
            json.dump(out, sys.stdout)
            print()
        else:
            _print_rows(out, "paper A, eqs. (13)-(18)")
        return 0
    cam = load_camera(args.camera)
    image = _read_image(args.image)
    result = range_from_image(
        image,
        cam,
        att,
        args.altitude,
        approach_angle_rad=approach,
        diameter_m=args.diameter,
        exact=args.exact,
    )
    data = result.as_edge_dict()
    hex_msg = None
    if args.landing_target:
        msg = landing_target_message(result, cam, att, time_usec=0)
        hex_msg = pack_landing_target(msg).hex()
        data["landing_target_hex"] = hex_msg
    if args.json:
        json.dump(data, sys.stdout)
        print()
        return 0
    m = data["measurement"]
    print(
        f"mark: x {m['x_px']:.2f} px, y {m['y_px']:.2f} px, centre ({m['centre_u_px']:.1f}, "
        f"{m['centre_v_px']:.1f}), quality {m['quality']:.2f}"
    )
    _print_rows(data, "paper A, eqs. (13)-(18) on the measured extents")
    if data["exact"] is not None:
        ex = data["exact"]
        _print_rows(ex, "exact camera-model solution")
        print(f"  bearing {ex['bearing_deg']:10.2f} deg from the nose")
        print(f"  psi     {ex['approach_angle_deg']:10.2f} deg from the runway axis")
        print(f"  h from D {ex['altitude_from_diameter_m']:9.2f} m (altimeter {args.altitude:g})")
    if hex_msg is not None:
        print(f"LANDING_TARGET {hex_msg}")
    return 0
