"""bench/bench_validity.py: the table of the confirmed track's error by band, valid or not."""

from __future__ import annotations

import pytest

from tests.unit.bench_module import load_bench


def _row(range_m: float, dr_frac: float | None, dz_m: float = 0.0) -> dict[str, object]:
    row: dict[str, object] = {"range": range_m, "span": 14.0, "visible": True}
    row["reason"] = "protection-level-exceeds-alert-limit"
    if dr_frac is not None:  # a confirmed frame
        row.update(c_dr_frac=dr_frac, c_dz_m=dz_m, c_pl_frac=0.4)
    return row


def test_confirmed_table_gives_the_far_track_error_of_invalid_frames() -> None:
    bv = load_bench("bench_validity")
    rows = [_row(1800.0, 0.03, 60.0), _row(2000.0, -0.04, -80.0), _row(2200.0, None)]
    table = bv._band_table(rows)
    line = next(s for s in table.splitlines() if s.startswith(" 1500-2500") and "/" in s)
    n, mean, _, rms, z_rmse, pl = line.split()[1:]
    assert int(n) == 2  # the frame without a confirmed track is not counted
    assert float(mean) == -0.50  # percent
    assert float(rms) == 3.54  # sqrt((3^2 + 4^2) / 2)
    assert float(z_rmse) == 70.7  # sqrt((60^2 + 80^2) / 2)
    assert float(pl) == 0.4
    assert not any(s.startswith("  300-800") and "/" in s for s in table.splitlines())


def test_hfov_what_if_is_checked() -> None:
    bv = load_bench("bench_validity")
    with pytest.raises(SystemExit):
        bv.main(["--hfov-deg", "0"])
