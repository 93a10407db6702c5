"""Named simulator scenarios and the aircraft trajectory they fly.

Every parameter of a run lives in one frozen `Scenario`, so `scenario.json` records it all and
the same seed reproduces the same video. The trajectory is analytic in time: the wing-tip
midpoint's position in the runway frame (x along the landing direction, y left, z up, origin
at the threshold centre on the ground) and the aircraft's attitude (heading, pitch, bank).

Paper B's set-up (SEEDS.md, B): a 1280x720 camera with a 20 deg horizontal field of view
stands beside the runway; a light-sport aircraft (wingspan about 8.5 m) approaches from about
3 km on a 3 deg glide path, or departs and climbs away to about 1 km.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from service.errors import InputError

FloatArray = npt.NDArray[np.float64]

SCENARIO_NAMES = (
    "approach",
    "departure",
    "crab",
    "distractors",
    "low-contrast",
    "fhd-approach",
    "exposure",
)


@dataclass(frozen=True, slots=True)
class Lighting:
    """Sun and sky. Radiances are in output grey levels (0..255) before sensor effects."""

    sun_azimuth_deg: float = 135.0
    sun_elevation_deg: float = 40.0
    sun_irradiance: float = 190.0
    sky_irradiance: float = 120.0
    sky_zenith_bgr: tuple[float, float, float] = (205.0, 150.0, 95.0)
    sky_horizon_bgr: tuple[float, float, float] = (235.0, 215.0, 195.0)
    ground_bgr: tuple[float, float, float] = (70.0, 110.0, 95.0)
    tree_bgr: tuple[float, float, float] = (40.0, 65.0, 45.0)
    visibility_m: float = 20000.0
    cloud_cover: float = 0.35
    cloud_drift_px_s: float = 3.0
    drift_amplitude: float = 0.015
    drift_period_s: float = 60.0


@dataclass(frozen=True, slots=True)
class Sensor:
    """Camera sensor and optics effects (grey levels, pixels)."""

    read_noise_dn: float = 1.6
    shot_gain_dn: float = 0.025
    psf_sigma_px: float = 0.7
    vignetting: float = 0.25
    jitter_px: float = 0.12
    jitter_tau_s: float = 0.7
    # The camera's gain stepping (auto exposure, or the sun going behind a cloud for a
    # camera on fixed exposure): (t_s, gain) pairs in time order, the whole image scaled by
    # gain from t_s on (1.0 before the first); bright sky clips at 255.
    gain_steps: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True, slots=True)
class Scenario:
    """Every parameter of one simulated run (written to scenario.json)."""

    name: str
    seed: int
    fps: float = 30.0
    # camera
    width_px: int = 1280
    height_px: int = 720
    hfov_deg: float = 20.0
    dist_coeffs: tuple[float, ...] = (-0.05, 0.02, 0.0, 0.0, 0.0)
    cam_rwy_m: tuple[float, float, float] = (300.0, -12.0, 1.5)
    station_lat_deg: float = 35.1795
    station_lon_deg: float = 128.9382
    threshold_height_m: float = 5.0
    runway_heading_deg: float = 53.0
    runway_length_m: float = 900.0
    runway_width_m: float = 18.0
    geoid_separation_m: float = 26.0
    # aircraft
    wingspan_m: float = 8.5
    colour_bgr: tuple[float, float, float] = (225.0, 225.0, 228.0)
    gear: bool = True
    prop_disc: bool = True
    # trajectory
    kind: str = "approach"
    start_range_m: float = 3000.0
    end_range_m: float = 100.0
    speed_mps: float = 30.0
    glide_path_deg: float = 3.0
    threshold_crossing_height_m: float = 15.0
    climb_deg: float = 7.0
    crab_deg: float = 0.0
    pitch_deg: float = 1.0
    bank_deg: float = 0.0
    bank_amplitude_deg: float = 2.0
    lateral_wander_m: float = 3.0
    vertical_wander_m: float = 1.5
    lighting: Lighting = field(default_factory=Lighting)
    sensor: Sensor = field(default_factory=Sensor)
    birds: int = 0
    cloud_edge: bool = False
    # GPS receiver on the aircraft
    gps_rate_hz: float = 5.0
    gps_sigma_m: float = 1.5
    gps_clock_offset_s: float = 95.35
    gps_tau_s: float = 20.0

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @property
    def duration_s(self) -> float:
        return trajectory_length_m(self) / self.speed_mps

    @property
    def n_frames(self) -> int:
        return math.floor(self.duration_s * self.fps) + 1


def make_scenario(name: str, seed: int = 0, **overrides: Any) -> Scenario:
    """The named scenario with its defaults, then `overrides` (field=value)."""
    base: dict[str, Any]
    if name == "approach":
        base = {}
    elif name == "departure":
        base = {
            "kind": "departure",
            "start_range_m": 40.0,
            "end_range_m": 1000.0,
            "speed_mps": 28.0,
            "pitch_deg": 8.0,
            "gps_clock_offset_s": 42.8,
        }
    elif name == "crab":
        base = {"start_range_m": 1200.0, "crab_deg": 10.0}
    elif name == "distractors":
        base = {
            "birds": 6,
            "cloud_edge": True,
            "start_range_m": 2000.0,
            "lighting": Lighting(cloud_cover=0.55, cloud_drift_px_s=6.0),
        }
    elif name == "low-contrast":
        base = {
            "colour_bgr": (150.0, 150.0, 155.0),
            "lighting": Lighting(
                sun_azimuth_deg=250.0,
                sun_elevation_deg=4.0,
                sun_irradiance=70.0,
                sky_irradiance=75.0,
                sky_zenith_bgr=(130.0, 95.0, 80.0),
                sky_horizon_bgr=(120.0, 135.0, 165.0),
                ground_bgr=(35.0, 45.0, 45.0),
                tree_bgr=(25.0, 30.0, 28.0),
                visibility_m=5000.0,
                cloud_cover=0.2,
            ),
            "sensor": Sensor(read_noise_dn=2.5),
        }
    elif name == "exposure":
        # Issue 4's illumination steps: the camera's gain steps four times (x1.2, then by
        # -29 %, +29 % and -9 %) while the aircraft comes in from 1.2 km (at ~960, 780,
        # 600 and 420 m).
        base = {
            "start_range_m": 1200.0,
            "sensor": Sensor(gain_steps=((8.0, 1.2), (14.0, 0.85), (20.0, 1.1), (26.0, 1.0))),
        }
    elif name == "fhd-approach":
        base = {"width_px": 1920, "height_px": 1080}
    else:
        raise InputError(f"unknown scenario {name!r}: expected one of {', '.join(SCENARIO_NAMES)}")
    base.update(overrides)
    known = {f.name for f in dataclasses.fields(Scenario)}
    bad = sorted(set(base) - known)
    if bad:
        raise InputError(f"unknown scenario parameter(s) {bad}")
    sc = Scenario(name=name, seed=seed, **base)
    _validate(sc)
    return sc


def _validate(sc: Scenario) -> None:
    if not sc.wingspan_m > 0:
        raise InputError(f"wingspan must be a positive number of metres, got {sc.wingspan_m}")
    if not sc.fps > 0:
        raise InputError(f"fps must be > 0, got {sc.fps}")
    if not (sc.start_range_m > 0 and sc.end_range_m > 0):
        raise InputError(
            f"ranges must be > 0 m, got start {sc.start_range_m}, end {sc.end_range_m}"
        )
    if sc.kind == "approach" and not sc.start_range_m > sc.end_range_m + 50:
        raise InputError("an approach needs start_range_m > end_range_m + 50")
    if sc.kind not in ("approach", "departure"):
        raise InputError(f"kind must be approach or departure, got {sc.kind!r}")
    if abs(sc.bank_deg) > 60:
        raise InputError(f"bank must be within +-60 deg, got {sc.bank_deg}")
    if not all(0 <= c <= 255 for c in sc.colour_bgr) or len(sc.colour_bgr) != 3:
        raise InputError(f"colour must be three numbers 0..255 (B,G,R), got {sc.colour_bgr}")
    if abs(sc.crab_deg) > 45:
        raise InputError(f"crab angle must be within +-45 deg, got {sc.crab_deg}")
    steps = sc.sensor.gain_steps
    if not all(len(st) == 2 and math.isfinite(st[0]) and 0.05 <= st[1] <= 20.0 for st in steps):
        raise InputError(f"gain steps must be (t_s, gain) pairs, gain 0.05..20, got {steps}")
    if any(b[0] <= a[0] for a, b in itertools.pairwise(steps)):
        raise InputError(f"gain steps must be in increasing time, got {steps}")


@dataclass(frozen=True, slots=True)
class AircraftState:
    """Wing-tip midpoint in the runway frame (m) and attitude (deg; heading true, ENU)."""

    t_s: float
    pos_rwy_m: FloatArray  # (3,)
    vel_rwy_mps: FloatArray  # (3,)
    heading_deg: float
    pitch_deg: float
    bank_deg: float


def _wander(sc: Scenario, salt: int, t_s: float, amp: float, periods: tuple[float, ...]) -> float:
    """A smooth, seeded sum of sines (turbulence and pilot corrections)."""
    rng = np.random.default_rng([sc.seed, salt])
    phases = rng.uniform(0, 2 * math.pi, len(periods))
    return (
        amp
        * sum(math.sin(2 * math.pi * t_s / p + ph) for p, ph in zip(periods, phases, strict=True))
        / math.sqrt(len(periods))
    )


def _solve_range(sc: Scenario, r_m: float, lo: float, hi: float) -> float:
    """Runway-frame x in [lo, hi] where the nominal path is r_m from the camera (bisection;
    range is monotone along each half of the path)."""
    cam = np.asarray(sc.cam_rwy_m)

    def f(x: float) -> float:
        return float(np.linalg.norm(np.array([x, 0.0, _nominal_height(sc, x)]) - cam)) - r_m

    f_lo = f(lo)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        f_mid = f(mid)
        if (f_mid > 0) == (f_lo > 0):
            lo, f_lo = mid, f_mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _nominal_height(sc: Scenario, x_m: float) -> float:
    """Height above the threshold of the nominal path (3 deg glide path or climb-out)."""
    if sc.kind == "approach":
        return sc.threshold_crossing_height_m - x_m * math.tan(math.radians(sc.glide_path_deg))
    x0 = sc.cam_rwy_m[0] - sc.start_range_m
    return 8.0 + max(0.0, x_m - x0) * math.tan(math.radians(sc.climb_deg))


@functools.lru_cache(maxsize=64)
def _x_limits(sc: Scenario) -> tuple[float, float]:
    cx = sc.cam_rwy_m[0]
    if sc.kind == "approach":
        return (
            _solve_range(sc, sc.start_range_m, cx - 30000.0, cx),
            _solve_range(sc, sc.end_range_m, cx - 30000.0, cx),
        )
    return cx - sc.start_range_m, _solve_range(sc, sc.end_range_m, cx, cx + 30000.0)


def trajectory_length_m(sc: Scenario) -> float:
    x0, x1 = _x_limits(sc)
    slope = sc.glide_path_deg if sc.kind == "approach" else sc.climb_deg
    return abs(x1 - x0) / math.cos(math.radians(slope))


def state_at(sc: Scenario, t_s: float) -> AircraftState:
    """The aircraft at time t_s after the start of the run."""
    x0, _ = _x_limits(sc)
    slope = sc.glide_path_deg if sc.kind == "approach" else sc.climb_deg
    vx = sc.speed_mps * math.cos(math.radians(slope))
    x = x0 + vx * t_s
    z = _nominal_height(sc, x)
    y = _wander(sc, 1, t_s, sc.lateral_wander_m, (31.0, 17.0, 11.0))
    z += _wander(sc, 2, t_s, sc.vertical_wander_m, (23.0, 13.0))
    dt = 0.01
    y2 = _wander(sc, 1, t_s + dt, sc.lateral_wander_m, (31.0, 17.0, 11.0))
    z2 = _nominal_height(sc, x + vx * dt) + _wander(
        sc, 2, t_s + dt, sc.vertical_wander_m, (23.0, 13.0)
    )
    vel = np.array([vx, (y2 - y) / dt, (z2 - z) / dt])
    # heading from the runway axis (landing direction) plus crab; y is to the left
    track_deg = sc.runway_heading_deg - math.degrees(math.atan2(vel[1], vx))
    heading = (track_deg + sc.crab_deg) % 360.0
    bank = sc.bank_deg + _wander(sc, 3, t_s, sc.bank_amplitude_deg, (5.0, 3.1, 7.7))
    pitch = sc.pitch_deg + _wander(sc, 4, t_s, 0.5, (4.3, 6.1))
    return AircraftState(t_s, np.array([x, y, z]), vel, heading, pitch, bank)
