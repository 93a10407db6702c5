"""The station serves from its first frame while the chain's compiled kernels still load.

The first run on a machine compiles them (20-30 s on this 2-core machine): the station must
not wait for that (the chain's OpenCV path gives the same values meanwhile)."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest

from service.vision import kernels
from tests.e2e.station_server import make_settings, running_station, wait_until


def test_station_serves_frames_while_the_kernels_are_still_loading(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    release = threading.Event()
    loaders: list[str] = []

    def slow_load() -> bool:  # a first compile that takes longer than this test
        loaders.append(threading.current_thread().name)
        release.wait(60)
        return False

    monkeypatch.setattr(kernels, "load", slow_load)
    monkeypatch.setitem(kernels._status, "state", "unloaded")
    settings = make_settings(
        tmp_path, recorder={"enabled": False},
        camera={"sim_seed": 1, "sim_start_range_m": 800},
    )  # fmt: skip
    try:
        # running_station returns once /api/track holds a processed frame.
        with running_station(settings) as st:
            wait_until(lambda: loaders, 10, "the kernels' load to start")
            assert loaders == ["kernels"]  # in a thread of its own, not the chain's
            assert not kernels.enabled()  # still loading: the chain runs its OpenCV path
            first = st.get_json("/api/track")["seq"]
            wait_until(lambda: st.get_json("/api/track")["seq"] > first, 20, "more frames")
    finally:
        release.set()
