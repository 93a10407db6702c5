"""The background's local edge map (with_local_edge), kept between refreshes for a track's
window: edge_in reads the same values as the whole frame's map, from the kept map while the
window lies inside it."""

import numpy as np

from service.vision.background import (
    BackgroundModel,
    edge_in,
    gradient_magnitude,
    with_local_edge,
)


def _bg(h: int = 120, w: int = 160) -> BackgroundModel:
    rng = np.random.default_rng(5)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    mean = (120.0 + 30.0 * np.tanh((yy - 0.6 * h) / 3.0) + 5.0 * np.sin(xx / 9.0)).astype(
        np.float32
    )
    return BackgroundModel(mean + rng.random((h, w)).astype(np.float32), 2.0)


def test_local_map_holds_the_whole_frames_values_and_is_reused_inside() -> None:
    bg = _bg()
    whole = gradient_magnitude(bg.mean)
    box = (30, 40, 90, 100)
    kept = with_local_edge(bg, box, 8)
    assert kept.local_edge_box == (22, 32, 98, 108)
    assert np.array_equal(edge_in(kept, box), whole[40:100, 30:90])
    # A window moved by a few pixels: inside the kept map, read from it (the same object).
    moved = (34, 37, 95, 104)
    assert with_local_edge(kept, moved, 8) is kept
    assert np.array_equal(edge_in(kept, moved), whole[37:104, 34:95])
    # The kept map is read, not recomputed: poisoning it shows in edge_in.
    assert kept.local_edge is not None
    poisoned = BackgroundModel(
        kept.mean, 2.0, 0, None, np.full_like(kept.local_edge, -1.0), kept.local_edge_box
    )
    assert np.all(edge_in(poisoned, moved) == -1.0)


def test_a_window_outside_the_kept_map_gets_a_new_one_at_the_frame_border() -> None:
    bg = _bg()
    whole = gradient_magnitude(bg.mean)
    kept = with_local_edge(bg, (30, 40, 90, 100), 8)
    corner = (140, 0, 160, 30)  # touches the frame's border: clipped, same values
    again = with_local_edge(kept, corner, 8)
    assert again.local_edge_box == (132, 0, 160, 38)
    assert np.array_equal(edge_in(again, corner), whole[0:30, 140:160])
    # Outside the kept map and without one, edge_in still computes the window's values.
    assert np.array_equal(edge_in(kept, corner), whole[0:30, 140:160])


def test_a_whole_frame_map_takes_precedence() -> None:
    bg = _bg()
    whole = gradient_magnitude(bg.mean)
    full = BackgroundModel(bg.mean, 2.0, 0, whole)
    assert with_local_edge(full, (10, 10, 50, 50), 8) is full
