"""The aircraft trajectory of paper C, Table 1.

Departure 36.0 N 127.0 E, 100 m -> climb (0-99 s) -> cruise at 10 000 m and 238 m/s
(100-265 s) -> descent (266-362 s) -> landing 36.5 N 127.5 E, 100 m.

The paper gives only these anchors. Chosen here (documented in docs/dme.md):
- ground track: the chord between the two end points at 100 m (ECEF straight line), whose
  geodetic latitude/longitude is kept and whose height follows the profile below;
- ground speed (along the chord at 100 m; 0.16 % more at 10 km): linear ramps in climb
  and descent between a common end speed v_end and 238 m/s, with v_end solved so that the
  track length is flown in exactly 362 s (v_end = 87.4 m/s);
- height: smoothstep 3s^2 - 2s^3 between 100 m and 10 000 m, so the vertical speed is
  continuous (zero at the phase boundaries).
Climb and descent are therefore accelerated; cruise is constant-velocity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from service.dme.geodesy import ecef_to_geodetic, geodetic_to_ecef

FloatArray = npt.NDArray[np.float64]

DEPARTURE_DEG = (36.0, 127.0)
LANDING_DEG = (36.5, 127.5)
GROUND_HEIGHT_M = 100.0
CRUISE_HEIGHT_M = 10_000.0
CRUISE_SPEED_M_S = 238.0
CLIMB_END_S = 100.0
DESCENT_START_S = 266.0
END_S = 362.0
_VEL_STEP_S = 1e-3  # central difference step for the velocity, s


def _smoothstep(s: FloatArray) -> FloatArray:
    s = np.clip(s, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


@dataclass(frozen=True, slots=True)
class PaperTrajectory:
    """Table 1 trajectory; all methods take times in seconds from departure (array-like)."""

    start_ecef_m: FloatArray  # (3,)
    end_ecef_m: FloatArray  # (3,)
    track_length_m: float
    end_speed_m_s: float

    @classmethod
    def build(cls) -> PaperTrajectory:
        a = geodetic_to_ecef(*DEPARTURE_DEG, GROUND_HEIGHT_M)
        b = geodetic_to_ecef(*LANDING_DEG, GROUND_HEIGHT_M)
        length = float(np.linalg.norm(b - a))
        t_climb = CLIMB_END_S
        t_desc = END_S - DESCENT_START_S
        cruise = CRUISE_SPEED_M_S * (DESCENT_START_S - CLIMB_END_S)
        # length = cruise + (v_end + V)/2 * (t_climb + t_desc)
        v_end = 2.0 * (length - cruise) / (t_climb + t_desc) - CRUISE_SPEED_M_S
        return cls(start_ecef_m=a, end_ecef_m=b, track_length_m=length, end_speed_m_s=v_end)

    def along_track_m(self, t_s: npt.ArrayLike) -> FloatArray:
        """Distance flown along the ground track at t, metres."""
        t = np.clip(np.asarray(t_s, dtype=np.float64), 0.0, END_S)
        v0, vc = self.end_speed_m_s, CRUISE_SPEED_M_S
        tc, td = CLIMB_END_S, DESCENT_START_S
        climb = v0 * np.minimum(t, tc) + 0.5 * (vc - v0) / tc * np.minimum(t, tc) ** 2
        cruise = vc * np.clip(t - tc, 0.0, td - tc)
        u = np.clip(t - td, 0.0, END_S - td)
        descent = vc * u - 0.5 * (vc - v0) / (END_S - td) * u**2
        return np.asarray(climb + cruise + descent)

    def height_m(self, t_s: npt.ArrayLike) -> FloatArray:
        """Ellipsoid height at t, metres."""
        t = np.asarray(t_s, dtype=np.float64)
        up = _smoothstep(t / CLIMB_END_S)
        down = _smoothstep((t - DESCENT_START_S) / (END_S - DESCENT_START_S))
        return np.asarray(GROUND_HEIGHT_M + (CRUISE_HEIGHT_M - GROUND_HEIGHT_M) * (up - down))

    def position_ecef_m(self, t_s: npt.ArrayLike) -> FloatArray:
        """(..., 3) ECEF position at t."""
        f = self.along_track_m(t_s) / self.track_length_m
        chord = self.start_ecef_m + f[..., None] * (self.end_ecef_m - self.start_ecef_m)
        lat, lon, _ = ecef_to_geodetic(chord)
        return geodetic_to_ecef(lat, lon, self.height_m(t_s))

    def velocity_ecef_m_s(self, t_s: npt.ArrayLike) -> FloatArray:
        """(..., 3) ECEF velocity at t (central difference of the position)."""
        t = np.asarray(t_s, dtype=np.float64)
        lo = np.maximum(t - _VEL_STEP_S, 0.0)  # one-sided at departure and landing
        hi = np.minimum(t + _VEL_STEP_S, END_S)
        dp = self.position_ecef_m(hi) - self.position_ecef_m(lo)
        return np.asarray(dp / (hi - lo)[..., None])
