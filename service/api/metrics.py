"""Prometheus metrics, read from the station at scrape time (no per-frame cost).

One CollectorRegistry per app (never the process-global default registry), so two apps in
one process do not collide.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from prometheus_client import CollectorRegistry, generate_latest
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily, Metric
from prometheus_client.registry import Collector

from service.api.context import StationContext, jsonable

CONTENT_TYPE = "text/plain; version=0.0.4; charset=utf-8"


class StationCollector(Collector):
    def __init__(self, ctx: StationContext) -> None:
        self.ctx = ctx

    def collect(self) -> Iterator[Metric]:
        h: dict[str, Any] = jsonable(self.ctx.runtime.health())
        cam = h.get("source") or {}
        pipe = h["pipeline"]
        yield _counter("runway_tracker_frames", "frames processed by the chain", pipe["frames"])
        yield _counter("runway_tracker_step_errors", "chain steps that failed", pipe["step_errors"])
        for key in ("opens", "open_failures", "disconnects", "dropped_frames", "corrupt_frames"):
            if isinstance(cam.get(key), int):
                yield _counter(f"runway_tracker_camera_{key}", f"camera {key}", cam[key])
        yield _gauge("runway_tracker_camera_fps", "frames arriving per second", cam.get("fps"))
        yield _gauge(
            "runway_tracker_camera_healthy", "1 while frames arrive", int(bool(cam.get("healthy")))
        )
        for name in ("lag_ms", "step_ms", "total_ms"):
            stats = pipe.get(name) or {}
            g = GaugeMetricFamily(
                f"runway_tracker_{name[:-3]}_milliseconds",
                f"per-frame {name[:-3]} over the last frames",
                labels=["quantile"],
            )
            for q in ("p50", "p99", "max"):
                v = stats.get(q)
                if isinstance(v, int | float):
                    g.add_metric([q], float(v))
            yield g
        track = self.ctx.track()
        yield _gauge("runway_tracker_track_valid", "1 while guidance is valid", int(track.valid))
        yield _gauge("runway_tracker_range_metres", "current range", track.range_m)
        yield _gauge(
            "runway_tracker_protection_level_metres", "integrity bound", track.protection_level_m
        )
        yield _gauge("runway_tracker_stream_clients", "websocket clients", self.ctx.hub.clients)
        yield _gauge("runway_tracker_video_clients", "MJPEG clients", self.ctx.hub.video_clients)
        yield _gauge("runway_tracker_uptime_seconds", "since start", h["uptime_s"])


def _counter(name: str, doc: str, value: Any) -> CounterMetricFamily:
    return CounterMetricFamily(name, doc, value=float(value) if value is not None else 0.0)


def _gauge(name: str, doc: str, value: Any) -> GaugeMetricFamily:
    g = GaugeMetricFamily(name, doc)
    if isinstance(value, int | float):
        g.add_metric([], float(value))
    return g


def make_registry(ctx: StationContext) -> CollectorRegistry:
    reg = CollectorRegistry(auto_describe=False)
    reg.register(StationCollector(ctx))
    return reg


def render(reg: CollectorRegistry) -> bytes:
    return bytes(generate_latest(reg))
