"""Paper A's equations (1)-(18), exactly as printed: angle, ground range and slant range to a
circular mark from the ellipse it makes in a forward camera image and the radio altitude.

Notation (paper A, section 2):
- x: ellipse extent across the image (horizontal); y: extent along the line of sight
  (vertical in the image). Any one image unit for both (the paper uses cm on the image; the
  measurement module gives pixels); only the ratio y / x matters.
- x', y', y'': the *measured* extents when roll (x'), pitch (y') and yaw (y'') are not zero;
  the paper corrects them back to x, y with cosines, eqs. (4), (8), (12).
- h: altitude above the mark (m). alpha pitch, beta roll, delta yaw, psi runway approach
  (entry) angle, all in radians here (degrees only at the CLI/API edge). D: mark diameter (m).

theta is the paper's angle between the aircraft and the ground (its model: tan(theta) = y/x),
GR the ground range, SR the slant range, GR' = GR - D/2, and d1, d2 the lateral and
along-track components of GR' for a non-zero approach angle.

The paper's relation tan(theta) = y/x is its own model; `service.mark.exact` solves the true
camera geometry. These functions are the reference and are not "fixed".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from service.errors import InputError

# Attitude angles must keep cos() > 0: the corrections divide by them.
MAX_ATTITUDE_RAD = math.pi / 2.0
DEFAULT_DIAMETER_M = 10.0  # paper A: "D ... about 10 m"


# ---- Case 1: pitch = roll = yaw = approach angle = 0 -------------------------------------


def eq1_theta_rad(y: float, x: float) -> float:
    """Eq. (1) of paper A: tan(theta) = y / x  =>  theta = atan(y / x)."""
    return math.atan(y / x)


def eq2_ground_range_m(altitude_m: float, x: float, y: float) -> float:
    """Eq. (2) of paper A: GR = h / tan(theta) = h x / y."""
    return altitude_m * x / y


def eq3_slant_range_m(altitude_m: float, theta_rad: float) -> float:
    """Eq. (3) of paper A: sin(theta) = h / SR  =>  SR = h / sin(theta)."""
    return altitude_m / math.sin(theta_rad)


def eq3_slant_range_from_gr_m(gr_m: float, theta_rad: float) -> float:
    """Eq. (3) of paper A, second form: SR = GR / cos(theta). Also the second form of
    eqs. (7), (11) and (15)."""
    return gr_m / math.cos(theta_rad)


# ---- Case 2: pitch alpha != 0 --------------------------------------------------------------


def eq4_y_from_pitch(y_prime: float, pitch_rad: float) -> float:
    """Eq. (4) of paper A: cos(alpha) = y / y'  =>  y = y' cos(alpha)."""
    return y_prime * math.cos(pitch_rad)


def eq5_theta_rad(y_prime: float, x: float, pitch_rad: float) -> float:
    """Eq. (5) of paper A: theta = atan(y' cos(alpha) / x)."""
    return math.atan(eq4_y_from_pitch(y_prime, pitch_rad) / x)


def eq6_ground_range_m(altitude_m: float, x: float, y_prime: float, pitch_rad: float) -> float:
    """Eq. (6) of paper A: GR = h x / (y' cos(alpha))."""
    return altitude_m * x / eq4_y_from_pitch(y_prime, pitch_rad)


def eq7_slant_range_m(altitude_m: float, y_prime: float, x: float, pitch_rad: float) -> float:
    """Eq. (7) of paper A: SR = h / sin(atan(y' cos(alpha) / x))."""
    return eq3_slant_range_m(altitude_m, eq5_theta_rad(y_prime, x, pitch_rad))


# ---- Case 3: pitch and roll beta != 0 ------------------------------------------------------


def eq8_x_from_roll(x_prime: float, roll_rad: float) -> float:
    """Eq. (8) of paper A: cos(beta) = x / x'  =>  x = x' cos(beta) (either roll sign)."""
    return x_prime * math.cos(roll_rad)


def eq9_theta_rad(y_prime: float, x_prime: float, pitch_rad: float, roll_rad: float) -> float:
    """Eq. (9) of paper A: theta = atan(y' cos(alpha) / (x' cos(beta)))."""
    return math.atan(eq4_y_from_pitch(y_prime, pitch_rad) / eq8_x_from_roll(x_prime, roll_rad))


def eq10_ground_range_m(
    altitude_m: float, x_prime: float, y_prime: float, *, pitch_rad: float, roll_rad: float
) -> float:
    """Eq. (10) of paper A: GR = h x' cos(beta) / (y' cos(alpha))."""
    return altitude_m * eq8_x_from_roll(x_prime, roll_rad) / eq4_y_from_pitch(y_prime, pitch_rad)


def eq11_slant_range_m(
    altitude_m: float, y_prime: float, x_prime: float, *, pitch_rad: float, roll_rad: float
) -> float:
    """Eq. (11) of paper A: SR = h / sin(atan(y' cos(alpha) / (x' cos(beta))))."""
    return eq3_slant_range_m(altitude_m, eq9_theta_rad(y_prime, x_prime, pitch_rad, roll_rad))


# ---- Case 4: pitch, roll and yaw delta != 0 ------------------------------------------------


def eq12_y_prime_from_yaw(y_double_prime: float, yaw_rad: float) -> float:
    """Eq. (12) of paper A: cos(delta) = y' / y''  =>  y' = y'' cos(delta)
    (so y = y'' cos(delta) cos(alpha) with eq. (4))."""
    return y_double_prime * math.cos(yaw_rad)


def eq13_theta_rad(
    y_double_prime: float, x_prime: float, *, pitch_rad: float, roll_rad: float, yaw_rad: float
) -> float:
    """Eq. (13) of paper A: theta = atan(y'' cos(delta) cos(alpha) / (x' cos(beta)))."""
    y_prime = eq12_y_prime_from_yaw(y_double_prime, yaw_rad)
    return eq9_theta_rad(y_prime, x_prime, pitch_rad, roll_rad)


def eq14_ground_range_m(
    altitude_m: float,
    x_prime: float,
    y_double_prime: float,
    *,
    pitch_rad: float,
    roll_rad: float,
    yaw_rad: float,
) -> float:
    """Eq. (14) of paper A: GR = h x' cos(beta) / (y'' cos(delta) cos(alpha))."""
    y_prime = eq12_y_prime_from_yaw(y_double_prime, yaw_rad)
    return eq10_ground_range_m(altitude_m, x_prime, y_prime, pitch_rad=pitch_rad, roll_rad=roll_rad)


def eq15_slant_range_m(
    altitude_m: float,
    y_double_prime: float,
    x_prime: float,
    *,
    pitch_rad: float,
    roll_rad: float,
    yaw_rad: float,
) -> float:
    """Eq. (15) of paper A: SR = h / sin(atan(y'' cos(delta) cos(alpha) / (x' cos(beta))))."""
    theta = eq13_theta_rad(
        y_double_prime, x_prime, pitch_rad=pitch_rad, roll_rad=roll_rad, yaw_rad=yaw_rad
    )
    return eq3_slant_range_m(altitude_m, theta)


# ---- Case 5: approach (entry) angle psi != 0 -----------------------------------------------


def eq16_gr_prime_m(gr_m: float, diameter_m: float) -> float:
    """Eq. (16) of paper A: GR' = GR - D/2."""
    return gr_m - diameter_m / 2.0


def eq17_d1_m(gr_m: float, diameter_m: float, approach_angle_rad: float) -> float:
    """Eq. (17) of paper A: d1 = GR' sin(psi) = (GR - D/2) sin(psi): the lateral offset to
    null (bring psi to 0) before the approach."""
    return eq16_gr_prime_m(gr_m, diameter_m) * math.sin(approach_angle_rad)


def eq18_d2_m(gr_m: float, diameter_m: float, approach_angle_rad: float) -> float:
    """Eq. (18) of paper A: d2 = GR' cos(psi) = (GR - D/2) cos(psi)."""
    return eq16_gr_prime_m(gr_m, diameter_m) * math.cos(approach_angle_rad)


# ---- The whole method -----------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class PaperSolution:
    """Paper A's answer: theta (rad), GR, SR, GR', d1, d2 (m)."""

    theta_rad: float
    gr_m: float
    sr_m: float
    gr_prime_m: float
    d1_m: float
    d2_m: float

    def as_edge_dict(self) -> dict[str, float]:
        """Degrees and metres, the keys the CLI and API print."""
        return {
            "theta_deg": math.degrees(self.theta_rad),
            "gr_m": self.gr_m,
            "sr_m": self.sr_m,
            "gr_prime_m": self.gr_prime_m,
            "d1_m": self.d1_m,
            "d2_m": self.d2_m,
        }


def _check_finite(name: str, value: float) -> None:
    if not math.isfinite(value):
        raise InputError(f"{name} must be a finite number, got {value}")


def validate_inputs(
    x: float,
    y: float,
    altitude_m: float,
    *,
    pitch_rad: float,
    roll_rad: float,
    yaw_rad: float,
    approach_angle_rad: float,
    diameter_m: float,
) -> None:
    """Raise InputError naming the first input the equations cannot use (expected vs got)."""
    for name, value in (
        ("x", x),
        ("y", y),
        ("altitude", altitude_m),
        ("pitch", pitch_rad),
        ("roll", roll_rad),
        ("yaw", yaw_rad),
        ("approach angle", approach_angle_rad),
        ("diameter", diameter_m),
    ):
        _check_finite(name, value)
    if altitude_m <= 0.0:
        raise InputError(f"altitude must be > 0 m above the mark, got {altitude_m:g}")
    if x <= 0.0:
        raise InputError(f"x (ellipse extent across the image) must be > 0, got {x:g}")
    if y <= 0.0:
        raise InputError(f"y (ellipse extent along the line of sight) must be > 0, got {y:g}")
    if diameter_m <= 0.0:
        raise InputError(f"mark diameter must be > 0 m, got {diameter_m:g}")
    for name, value in (
        ("pitch", pitch_rad),
        ("roll", roll_rad),
        ("yaw", yaw_rad),
        ("approach angle", approach_angle_rad),
    ):
        if not -MAX_ATTITUDE_RAD < value < MAX_ATTITUDE_RAD:
            raise InputError(
                f"{name} must be strictly between -90 and 90 degrees, got {math.degrees(value):g}"
            )


def solve_paper(
    x: float,
    y: float,
    altitude_m: float,
    *,
    pitch_rad: float = 0.0,
    roll_rad: float = 0.0,
    yaw_rad: float = 0.0,
    approach_angle_rad: float = 0.0,
    diameter_m: float = DEFAULT_DIAMETER_M,
) -> PaperSolution:
    """Paper A, case 5 (the general case): theta, GR, SR from eqs. (13)-(15), then GR', d1, d2
    from eqs. (16)-(18). Cases 1-4 are its special cases with the unused angles at 0.

    x is the measured across extent (x' in the paper), y the measured along extent (y'');
    equal units. Raises InputError for inputs the equations cannot use.
    """
    angles = {"pitch_rad": pitch_rad, "roll_rad": roll_rad, "yaw_rad": yaw_rad}
    validate_inputs(
        x, y, altitude_m, **angles, approach_angle_rad=approach_angle_rad, diameter_m=diameter_m
    )
    y_corr = eq4_y_from_pitch(eq12_y_prime_from_yaw(y, yaw_rad), pitch_rad)
    x_corr = eq8_x_from_roll(x, roll_rad)
    ratio = y_corr / x_corr if x_corr > 0.0 else math.inf
    if not (math.isfinite(ratio) and ratio > 0.0):
        raise InputError(f"x = {x:g} and y = {y:g} give no usable axis ratio y/x, got {ratio:g}")
    theta = eq13_theta_rad(y, x, **angles)
    gr = eq14_ground_range_m(altitude_m, x, y, **angles)
    sr = eq15_slant_range_m(altitude_m, y, x, **angles)
    sol = PaperSolution(
        theta_rad=theta,
        gr_m=gr,
        sr_m=sr,
        gr_prime_m=eq16_gr_prime_m(gr, diameter_m),
        d1_m=eq17_d1_m(gr, diameter_m, approach_angle_rad),
        d2_m=eq18_d2_m(gr, diameter_m, approach_angle_rad),
    )
    if not all(math.isfinite(v) for v in sol.as_edge_dict().values()):
        raise InputError(f"x = {x:g} and y = {y:g} give no finite range (y/x = {ratio:g})")
    return sol
