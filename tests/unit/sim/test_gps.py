"""The simulated GPS receiver: its rate, clock offset and single-point error level."""

from __future__ import annotations

import numpy as np
import pytest

from calibration.station import geodetic_to_enu
from service.sim.gps import simulate_gps
from service.sim.scenario import make_scenario, state_at
from service.sim.site import build_station, runway_axes_enu


def test_rate_offset_and_error_level() -> None:
    sc = make_scenario("approach", seed=8, gps_tau_s=2.0)  # short correlation: good statistics
    st = build_station(sc)
    log = simulate_gps(sc, st, sc.duration_s)
    assert np.diff(log.t_rx_s) == pytest.approx(np.full(len(log.t_rx_s) - 1, 0.2))
    assert log.t_rx_s[0] >= sc.gps_clock_offset_s - 1.0
    # positions minus the truth at camera time t_rx - offset = the error that was added
    truth_enu = np.array(
        [state_at(sc, t - sc.gps_clock_offset_s).pos_rwy_m for t in log.t_rx_s]
    ) @ runway_axes_enu(st.runway.heading_deg)
    err = geodetic_to_enu(st.runway.threshold, log.lla) - truth_enu
    assert err == pytest.approx(log.err_enu_m, abs=1e-3)
    h_rms = float(np.sqrt(np.mean(np.sum(err[:, :2] ** 2, axis=1))))
    assert h_rms == pytest.approx(np.hypot(1.5, 0.15 * np.sqrt(2)), rel=0.15)
    assert abs(err[:, 2]).mean() > abs(err[:, 0]).mean()  # vertical is worse
