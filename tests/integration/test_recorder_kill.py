"""Durability: a recording process is SIGKILLed at random points, 60 times, on one database.

The child (forked from this process, running the real Recorder on the real file) reports each
row's (session, seq) on a pipe only after `record()` returned, i.e. after its commit. After
every kill the database must open, hold every reported row, and pass PRAGMA integrity_check.
A second test kills the real `runway-tracker serve` while it records an approach.
"""

from __future__ import annotations

import dataclasses
import json
import os
import select
import signal
import time
import urllib.request
from pathlib import Path

import numpy as np

from service.adapters.recorder import Recorder, RecordingReader, TrackRow, row_from
from service.guidance.compute import guidance_from_track
from service.settings import default_station
from service.tracking.output import TrackOutput, TrackStatus
from tests.e2e.station_server import free_port, serve_subprocess

KILLS = 60
STATION = default_station()


def _row(seq: int) -> TrackRow:
    out = TrackOutput(
        seq=seq,
        t_s=seq / 30.0,
        valid=True,
        status=TrackStatus.CONFIRMED,
        pos_cam_m=np.array([3.0, -10.0, 1500.0 - seq]),
        vel_cam_mps=np.array([0.0, 0.3, -45.0]),
        cov_cam_m2=np.diag([0.3, 0.3, 30.0]),
        protection_level_m=30.0,
    )
    return row_from(out, guidance_from_track(out, STATION), 1.7e9 + seq / 30.0)


def _child(db: Path, wfd: int, start_seq: int) -> None:
    """Record rows as fast as possible, reporting each after its commit. Never returns."""
    try:
        with Recorder(db) as rec:
            sid = rec.start_session("approach", "kill test", "{}")
            seq = start_seq
            rows = [_row(i) for i in range(64)]
            while True:
                r = rows[seq % 64]
                rec.record(dataclasses.replace(r, seq=seq))
                os.write(wfd, f"{sid} {seq}\n".encode())
                seq += 1
    finally:
        os._exit(0)


def test_sigkill_never_loses_a_committed_row(tmp_path: Path) -> None:
    db = tmp_path / "kill.sqlite"
    rng = np.random.default_rng(2024)
    reported: set[tuple[int, int]] = set()
    per_kill: list[int] = []
    for k in range(KILLS):
        rfd, wfd = os.pipe()
        pid = os.fork()
        if pid == 0:  # child
            os.close(rfd)
            _child(db, wfd, k * 1_000_000)
        os.close(wfd)
        buf = b""
        # wait for the first committed row, then kill at a random point after it
        while b"\n" not in buf:
            ready, _, _ = select.select([rfd], [], [], 30)
            assert ready, "child never committed a row"
            buf += os.read(rfd, 65536)
        time.sleep(float(rng.uniform(0.0, 0.12)))
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        while chunk := os.read(rfd, 65536):
            buf += chunk
        os.close(rfd)
        lines = buf.decode().splitlines()
        if not buf.endswith(b"\n"):
            lines = lines[:-1]  # a report cut by the kill: its row may or may not be there
        got = {(int(a), int(b)) for a, b in (ln.split() for ln in lines)}
        reported |= got
        per_kill.append(len(got))
        reader = RecordingReader(db)
        assert reader.integrity_ok(), f"integrity check failed after kill {k}"
        missing = reported - reader.committed_seqs()
        assert not missing, (
            f"after kill {k}: {len(missing)} committed rows lost: {sorted(missing)[:5]}"
        )
    print(
        f"{KILLS} SIGKILLs, {len(reported)} committed rows all present; rows per run "
        f"min {min(per_kill)} median {int(np.median(per_kill))} max {max(per_kill)}"
    )
    with Recorder(db):  # reopening closes the sessions the kills left open
        pass
    sessions = RecordingReader(db).sessions(limit=1000)
    assert len(sessions) == KILLS and all(s.stopped_utc is not None for s in sessions)


def test_sigkill_of_serve_while_recording(tmp_path: Path) -> None:
    """The real service records an approach (auto session); kill it, restart, kill again."""
    db = tmp_path / "serve.sqlite"
    cfg = tmp_path / "station.yaml"
    cfg.write_text(f"recorder:\n  path: {db}\n  auto_session: true\n", encoding="utf-8")
    rng = np.random.default_rng(7)
    for _ in range(2):
        port = free_port()
        with serve_subprocess(["--config", str(cfg)], port, tmp_path) as proc:
            time.sleep(float(rng.uniform(0.5, 2.0)))
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/sessions") as r:
                seen = {s["id"]: s["rows"] for s in json.loads(r.read())["sessions"]}
            proc.send_signal(signal.SIGKILL)
            proc.wait(10)
        reader = RecordingReader(db)
        assert reader.integrity_ok()
        after = {s.id: s.rows for s in reader.sessions()}
        for sid, rows in seen.items():
            assert after[sid] >= rows
