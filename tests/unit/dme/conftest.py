"""Fixtures for the paper-C unit tests."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pytest

from service.dme.geodesy import geodetic_to_ecef
from tests.unit.dme.scene import enu_stations

FloatArray = npt.NDArray[np.float64]


@pytest.fixture
def ring_stations() -> FloatArray:
    return enu_stations([(0, 120), (110, 30), (70, -100), (-80, -90), (-115, 20)])


@pytest.fixture
def aircraft() -> FloatArray:
    return geodetic_to_ecef(36.3, 127.2, 9000.0)
