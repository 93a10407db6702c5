"""Paper A's equations (1)-(18): the five worked examples, the cases' consistency, bad input."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from service.errors import InputError
from service.mark import equations as eq

DEG = math.pi / 180.0
REL_TOL = 5e-4  # "about 0.05 %": the paper rounds intermediate values

# (id, pitch, roll, yaw, psi, x (measured across), y (measured along), theta_deg, GR, SR, d1)
EXAMPLES = [
    ("ex1", 0.0, 0.0, 0.0, 0.0, 1.0, 0.5, 26.57, 600.0, 670.70, None),
    ("ex2", 10.0, 0.0, 0.0, 0.0, 1.0, 0.5, 26.22, 609.26, 679.01, None),
    ("ex3", 10.0, 5.0, 0.0, 0.0, 1.0, 0.5, 26.30, 606.92, 677.09, None),
    ("ex4", 10.0, 5.0, 5.0, 0.0, 1.0, 0.5, 26.22, 609.26, 679.01, None),
    ("ex5", 10.0, 5.0, 5.0, 20.0, 1.0, 0.5, 26.22, 609.26, 679.01, 206.67),
]
H_M = 300.0
D_M = 10.0


@pytest.mark.parametrize(
    ("pitch", "roll", "yaw", "psi", "x", "y", "theta_deg", "gr_m", "sr_m", "d1_m"),
    [e[1:] for e in EXAMPLES],
    ids=[e[0] for e in EXAMPLES],
)
def test_worked_examples(
    pitch: float,
    roll: float,
    yaw: float,
    psi: float,
    x: float,
    y: float,
    theta_deg: float,
    gr_m: float,
    sr_m: float,
    d1_m: float | None,
) -> None:
    sol = eq.solve_paper(
        x,
        y,
        H_M,
        pitch_rad=pitch * DEG,
        roll_rad=roll * DEG,
        yaw_rad=yaw * DEG,
        approach_angle_rad=psi * DEG,
        diameter_m=D_M,
    )
    assert math.degrees(sol.theta_rad) == pytest.approx(theta_deg, rel=REL_TOL)
    assert sol.gr_m == pytest.approx(gr_m, rel=REL_TOL)
    assert sol.sr_m == pytest.approx(sr_m, rel=REL_TOL)
    assert sol.gr_prime_m == pytest.approx(sol.gr_m - D_M / 2.0)
    if d1_m is not None:
        assert sol.d1_m == pytest.approx(d1_m, rel=REL_TOL)


def test_example_intermediates() -> None:
    """The corrected extents the paper prints: y = 0.4924, x = 0.9962, y/x = 0.4943."""
    assert eq.eq4_y_from_pitch(0.5, 10 * DEG) == pytest.approx(0.4924, abs=5e-5)
    assert eq.eq8_x_from_roll(1.0, 5 * DEG) == pytest.approx(0.9962, abs=5e-5)
    y = eq.eq4_y_from_pitch(eq.eq12_y_prime_from_yaw(0.5, 5 * DEG), 10 * DEG)
    assert y == pytest.approx(0.4905, abs=5e-5)
    assert eq.eq4_y_from_pitch(0.5, 10 * DEG) / eq.eq8_x_from_roll(1.0, 5 * DEG) == (
        pytest.approx(0.4943, abs=5e-5)
    )


@pytest.mark.parametrize(
    ("ratio", "theta_deg"), [(1.0, 45.0), (0.5, 26.565), (0.268, 15.0)], ids=["1", "0.5", "0.268"]
)
def test_case1_ratio_table(ratio: float, theta_deg: float) -> None:
    """Section 2.2.1's list: y/x = 1 -> 45 deg, 0.5 -> 26.56 deg, 0.268 -> 15 deg."""
    assert math.degrees(eq.eq1_theta_rad(ratio, 1.0)) == pytest.approx(theta_deg, abs=0.01)


def test_eq2_and_eq3_are_consistent() -> None:
    theta = eq.eq1_theta_rad(0.5, 1.0)
    gr = eq.eq2_ground_range_m(300.0, 1.0, 0.5)
    assert gr == pytest.approx(300.0 / math.tan(theta))
    assert eq.eq3_slant_range_m(300.0, theta) == pytest.approx(
        eq.eq3_slant_range_from_gr_m(gr, theta)
    )
    assert eq.eq3_slant_range_m(300.0, theta) == pytest.approx(300.0 * math.sqrt(5.0))


angle = st.floats(min_value=-80.0, max_value=80.0)
extent = st.floats(min_value=0.01, max_value=100.0)


@given(x=extent, y=extent, a=angle, b=angle, d=angle)
def test_cases_reduce_to_each_other(x: float, y: float, a: float, b: float, d: float) -> None:
    """Case 4 with yaw 0 is case 3; case 3 with roll 0 is case 2; case 2 with pitch 0 is case 1."""
    h = 123.0
    a, b, d = a * DEG, b * DEG, d * DEG
    assert eq.eq13_theta_rad(y, x, pitch_rad=a, roll_rad=b, yaw_rad=0.0) == pytest.approx(
        eq.eq9_theta_rad(y, x, a, b)
    )
    assert eq.eq9_theta_rad(y, x, a, 0.0) == pytest.approx(eq.eq5_theta_rad(y, x, a))
    assert eq.eq5_theta_rad(y, x, 0.0) == pytest.approx(eq.eq1_theta_rad(y, x))
    assert eq.eq14_ground_range_m(h, x, y, pitch_rad=a, roll_rad=b, yaw_rad=0.0) == pytest.approx(
        eq.eq10_ground_range_m(h, x, y, pitch_rad=a, roll_rad=b)
    )
    assert eq.eq10_ground_range_m(h, x, y, pitch_rad=a, roll_rad=0.0) == pytest.approx(
        eq.eq6_ground_range_m(h, x, y, a)
    )
    assert eq.eq6_ground_range_m(h, x, y, 0.0) == pytest.approx(eq.eq2_ground_range_m(h, x, y))
    assert eq.eq15_slant_range_m(h, y, x, pitch_rad=a, roll_rad=b, yaw_rad=0.0) == pytest.approx(
        eq.eq11_slant_range_m(h, y, x, pitch_rad=a, roll_rad=b)
    )
    assert eq.eq11_slant_range_m(h, y, x, pitch_rad=a, roll_rad=0.0) == pytest.approx(
        eq.eq7_slant_range_m(h, y, x, a)
    )
    # eq. (15) both forms agree: h / sin(theta) = GR / cos(theta)
    theta = eq.eq13_theta_rad(y, x, pitch_rad=a, roll_rad=b, yaw_rad=d)
    gr = eq.eq14_ground_range_m(h, x, y, pitch_rad=a, roll_rad=b, yaw_rad=d)
    assert eq.eq15_slant_range_m(h, y, x, pitch_rad=a, roll_rad=b, yaw_rad=d) == pytest.approx(
        eq.eq3_slant_range_from_gr_m(gr, theta)
    )


def test_eq16_to_18_decompose_gr_prime() -> None:
    gr, d, psi = 609.26, 10.0, 20 * DEG
    d1, d2 = eq.eq17_d1_m(gr, d, psi), eq.eq18_d2_m(gr, d, psi)
    assert math.hypot(d1, d2) == pytest.approx(eq.eq16_gr_prime_m(gr, d))
    assert eq.eq17_d1_m(gr, d, -psi) == pytest.approx(-d1)


def test_edge_dict_keys_and_degrees() -> None:
    sol = eq.solve_paper(1.0, 0.5, 300.0)
    out = sol.as_edge_dict()
    assert set(out) == {"theta_deg", "gr_m", "sr_m", "gr_prime_m", "d1_m", "d2_m"}
    assert out["theta_deg"] == pytest.approx(26.565, abs=1e-3)
    assert out["d1_m"] == 0.0
    assert out["d2_m"] == pytest.approx(595.0)


BAD = [
    ("altitude0", {"altitude_m": 0.0}, "altitude must be > 0"),
    ("altitude-neg", {"altitude_m": -5.0}, "altitude must be > 0"),
    ("x0", {"x": 0.0}, "x (ellipse extent across"),
    ("y-neg", {"y": -1.0}, "y (ellipse extent along"),
    ("pitch90", {"pitch_rad": 90 * DEG}, "pitch must be strictly between -90 and 90"),
    ("roll-95", {"roll_rad": -95 * DEG}, "roll must be strictly between"),
    ("yaw90", {"yaw_rad": 90 * DEG}, "yaw must be strictly between"),
    ("psi120", {"approach_angle_rad": 120 * DEG}, "approach angle must be strictly between"),
    ("diameter0", {"diameter_m": 0.0}, "diameter must be > 0"),
    ("x-nan", {"x": math.nan}, "x must be a finite number"),
    ("h-inf", {"altitude_m": math.inf}, "altitude must be a finite number"),
]


@pytest.mark.parametrize(("override", "message"), [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_input_raises_input_error(override: dict[str, float], message: str) -> None:
    args: dict[str, float] = {"x": 1.0, "y": 0.5, "altitude_m": 300.0} | override
    x, y, h = args.pop("x"), args.pop("y"), args.pop("altitude_m")
    with pytest.raises(InputError, match=message.replace("(", r"\(")):
        eq.solve_paper(x, y, h, **args)


@pytest.mark.parametrize(
    ("x", "y", "message"),
    [
        (1e308, 1e-308, "no usable axis ratio"),
        (5e-324, 1.0, "no usable axis ratio"),
        (1e10, 1e-300, "no finite range"),
    ],
    ids=["ratio-underflow", "x-subnormal", "gr-overflow"],
)
def test_extreme_extents_raise_input_error(x: float, y: float, message: str) -> None:
    with pytest.raises(InputError, match=message):
        eq.solve_paper(x, y, 300.0)
