"""pymap3d wrappers: round trips and the ENU rotation."""

import numpy as np

from service.dme.geodesy import (
    ecef_to_enu,
    ecef_to_geodetic,
    enu_to_ecef,
    geodetic_to_ecef,
    rotation_enu_from_ecef,
    up_ecef,
)


def test_geodetic_round_trip() -> None:
    p = geodetic_to_ecef([36.0, 36.5], [127.0, 127.5], [100.0, 10_000.0])
    lat, lon, h = ecef_to_geodetic(p)
    np.testing.assert_allclose(lat, [36.0, 36.5], atol=1e-10)
    np.testing.assert_allclose(lon, [127.0, 127.5], atol=1e-10)
    np.testing.assert_allclose(h, [100.0, 10_000.0], atol=1e-6)


def test_enu_round_trip_and_rotation_agree() -> None:
    enu = np.array([[1000.0, -2000.0, 300.0]])
    ecef = enu_to_ecef(enu, 36.0, 127.0, 50.0)
    np.testing.assert_allclose(ecef_to_enu(ecef, 36.0, 127.0, 50.0), enu, atol=1e-6)
    rot = rotation_enu_from_ecef(36.0, 127.0)
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
    origin = geodetic_to_ecef(36.0, 127.0, 50.0)
    np.testing.assert_allclose(rot @ (ecef[0] - origin), enu[0], atol=1e-6)


def test_up_is_the_ellipsoid_normal() -> None:
    a = geodetic_to_ecef(36.0, 127.0, 0.0)
    b = geodetic_to_ecef(36.0, 127.0, 1000.0)
    np.testing.assert_allclose(up_ecef(36.0, 127.0), (b - a) / 1000.0, atol=1e-9)
