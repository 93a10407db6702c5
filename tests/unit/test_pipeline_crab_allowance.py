"""Without the aircraft model the protection level carries an unmeasured crab's range error
(pipeline._range_bias_frac, session 16)."""

import dataclasses
import math

import numpy as np
import pytest

from calibration.camera_file import CameraIntrinsics
from service.pipeline import ChainConfig, _range_bias_frac, initial_state
from service.tracking.output import TrackStatus
from service.tracking.tracker import TrackState

CAM = CameraIntrinsics.from_fov(1280, 720, 20.0)
TRACK = TrackState(np.array([0.0, 0.0, 400.0, 0.0, 0.0, -30.0]), np.eye(6), 0.0,
                   TrackStatus.CONFIRMED, 9, 0, 0.0)  # fmt: skip


def test_the_bias_bound_adds_the_unmeasured_crab_only_without_the_fin_cue() -> None:
    plain = ChainConfig(wingspan_m=8.5)
    span_px = math.sqrt(CAM.fx * CAM.fy) * 8.5 / 400.0
    one_px = plain.pl_span_bias_px / span_px
    crab = 1.0 / math.cos(plain.unmeasured_crab_rad) - 1.0
    assert crab == pytest.approx(0.0353, abs=1e-4)  # 15 deg: the span 3.4 % short
    got = _range_bias_frac(initial_state(CAM, plain), TRACK)
    assert got == pytest.approx(one_px + crab, rel=1e-12)
    with_fin = dataclasses.replace(plain, fin_arm_m=3.83)  # the crab is measured
    assert _range_bias_frac(initial_state(CAM, with_fin), TRACK) == pytest.approx(one_px)
    none = dataclasses.replace(plain, unmeasured_crab_rad=0.0)
    assert _range_bias_frac(initial_state(CAM, none), TRACK) == pytest.approx(one_px)
    assert _range_bias_frac(initial_state(CAM, plain), None) == 0.0


@pytest.mark.parametrize("bad", [-0.1, 1.2, math.nan])
def test_an_unmeasured_crab_outside_0_1_rad_is_refused(bad: float) -> None:
    with pytest.raises(ValueError, match="unmeasured_crab_rad"):
        ChainConfig(wingspan_m=8.5, unmeasured_crab_rad=bad)
