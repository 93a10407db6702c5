"""The procedural aircraft: tips where truth says, proportions scale with the span."""

from __future__ import annotations

import numpy as np
import pytest

from service.sim.aircraft import bird, light_sport_aircraft


@pytest.mark.parametrize("span", [6.0, 8.5, 10.9])
def test_wing_tips_are_the_extreme_points(span: float) -> None:
    m = light_sport_aircraft(wingspan_m=span)
    assert m.tips_body_m == pytest.approx(np.array([[0, -span / 2, 0], [0, span / 2, 0]]))
    assert m.vertices[:, 1].min() == pytest.approx(-span / 2)
    assert m.vertices[:, 1].max() == pytest.approx(span / 2)
    length = np.ptp(m.vertices[:, 0])
    assert length == pytest.approx(6.35 / 8.5 * span, rel=0.05)  # light-sport proportions


def test_parts_and_options() -> None:
    full = light_sport_aircraft()
    bare = light_sport_aircraft(gear=False, prop_disc=False)
    assert len(full.faces) > len(bare.faces)
    assert np.any(full.alpha < 1) and np.all(bare.alpha == 1)
    assert full.albedo_bgr.shape == (len(full.faces), 3)
    # dihedral: the wing root sits lower (body z down) than the tips
    assert full.vertices[:, 2].max() > 0.3


def test_closed_parts_face_outward() -> None:
    m = light_sport_aircraft(gear=False, prop_disc=False)
    closed = ~m.two_sided
    tri = m.vertices[m.faces[closed]]
    # divergence theorem: signed volume of outward-wound closed surfaces is positive
    vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6
    assert vol > 0.5


def test_bird_flaps() -> None:
    up = bird(0.9, 0.5, (40.0, 40.0, 40.0))
    flat = bird(0.9, 0.0, (40.0, 40.0, 40.0))
    assert up.vertices[:, 2].min() < flat.vertices[:, 2].min()
