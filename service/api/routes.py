"""REST routes: track, history, health, station, sessions and exports, control."""

from __future__ import annotations

import asyncio
import concurrent.futures
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Header, HTTPException, Query, Response, status

from service.adapters.recorder import (
    RecordingReader,
    export_csv,
    export_geojson,
    export_json_text,
    export_kml,
)
from service.api import schemas
from service.api.context import StationContext, get_ctx, jsonable
from service.api.security import check_control_token
from service.api.view import history_point, station_view
from service.errors import InputError

Ctx = Annotated[StationContext, Depends(get_ctx)]
Auth = Annotated[
    str | None, Header(description="Bearer <token> (server.token / RUNWAY_TRACKER_TOKEN)")
]

ERRORS: dict[int | str, dict[str, Any]] = {
    413: {"model": schemas.ErrorBody, "description": "request body too large"},
    503: {"model": schemas.ErrorBody, "description": "station not running"},
}
CONTROL_ERRORS: dict[int | str, dict[str, Any]] = {
    **ERRORS,
    401: {"model": schemas.ErrorBody, "description": "no bearer token given"},
    403: {"model": schemas.ErrorBody, "description": "wrong token, or none configured"},
    409: {"model": schemas.ErrorBody, "description": "not possible in this configuration"},
}
NOT_FOUND: dict[int | str, dict[str, Any]] = {
    **ERRORS,
    404: {"model": schemas.ErrorBody, "description": "no such session"},
}
CONTROL_TIMEOUT_S = 5.0


def build_router() -> APIRouter:
    r = APIRouter()

    @r.get("/api/track", response_model=schemas.Track, responses=ERRORS, tags=["track"])
    def get_track(ctx: Ctx) -> schemas.Track:
        """The current track: position in camera, runway and geodetic frames, velocity, 1-sigma
        accuracy, protection level, validity and age. `valid` False means: do not use."""
        return ctx.track()

    @r.get("/api/track/history", response_model=schemas.History, responses=ERRORS, tags=["track"])
    def get_history(
        ctx: Ctx,
        since_s: Annotated[
            float | None,
            Query(
                ge=0,
                le=1e9,
                description="only points published after this station clock time (s)",
            ),
        ] = None,
        max_points: Annotated[
            int, Query(ge=1, le=20000, description="newest points at most (decimated)")
        ] = 2000,
    ) -> schemas.History:
        """The recent track (last `server.history_s` seconds), oldest first."""
        snaps = ctx.runtime.history(since_s)
        if len(snaps) > max_points:
            step = -(-len(snaps) // max_points)
            snaps = snaps[::-1][::step][::-1]
        pts = [p for p in (history_point(s) for s in snaps) if p is not None]
        return schemas.History(points=pts, span_s=ctx.settings.server.history_s)

    @r.get("/api/health", response_model=schemas.Health, responses=ERRORS, tags=["station"])
    def get_health(ctx: Ctx, response: Response) -> schemas.Health:
        """Camera frames arriving (fps, lag, reconnects), pipeline timings, link state.
        503 when the worker is not running."""
        h = jsonable(ctx.runtime.health())
        cam = h.get("source") or {}
        pipeline = h["pipeline"]
        lag = pipeline.get("lag_ms", {})
        camera = {**cam, "lag_ms": lag}
        if not h["worker_running"]:
            state = "down"
            response.status_code = status.HTTP_503_SERVICE_UNAVAILABLE
        elif cam and not cam.get("healthy", True):
            state = "degraded"
        else:
            state = "ok"
        return schemas.Health(
            status=state,
            camera=camera,
            pipeline=pipeline,
            link=h["uplink"],
            recording_session=h["recording_session"],
            worker_running=h["worker_running"],
            uptime_s=h["uptime_s"],
            last_error=h["last_error"],
            sun=h.get("sun"),
        )

    @r.get("/api/station", response_model=schemas.StationInfo, responses=ERRORS, tags=["station"])
    def get_station(ctx: Ctx) -> schemas.StationInfo:
        """The camera (intrinsics), its surveyed pose and the runway."""
        return station_view(
            ctx.station,
            ctx.camera,
            source_kind=ctx.source_kind,
            alert_limit_m=ctx.settings.chain.alert_limit_m,
            wingspan_m=ctx.settings.chain.wingspan_m,
        )

    def _reader(ctx: StationContext) -> RecordingReader:
        if ctx.reader is None:
            raise HTTPException(status.HTTP_404_NOT_FOUND, "the recorder is disabled")
        return ctx.reader

    @r.get("/api/sessions", response_model=schemas.Sessions, responses=NOT_FOUND, tags=["sessions"])
    def get_sessions(
        ctx: Ctx, limit: Annotated[int, Query(ge=1, le=10000)] = 200
    ) -> schemas.Sessions:
        """Recorded approaches, newest first."""
        if ctx.reader is None:
            return schemas.Sessions(sessions=[], recording_session=None)
        try:
            rows = ctx.reader.sessions(limit)
        except InputError as exc:
            raise HTTPException(status.HTTP_503_SERVICE_UNAVAILABLE, str(exc)) from exc
        return schemas.Sessions(
            sessions=[schemas.Session.model_validate(jsonable(s)) for s in rows],
            recording_session=ctx.runtime.snapshot().recording_session,
        )

    def _session(ctx: StationContext, session_id: int) -> tuple[Any, list[Any]]:
        reader = _reader(ctx)
        info = reader.session(session_id)
        if info is None:
            raise HTTPException(status.HTTP_404_NOT_FOUND, f"no session {session_id}")
        return info, reader.rows(session_id)

    @r.get(
        "/api/sessions/{session_id}/track.csv",
        response_class=Response,
        responses={**NOT_FOUND, 200: {"content": {"text/csv": {}}}},
        tags=["sessions"],
    )
    def export_session_csv(ctx: Ctx, session_id: int) -> Response:
        """One row per recorded frame (camera, runway, geodetic, accuracy columns)."""
        _, rows = _session(ctx, _check_id(session_id))
        return Response(
            export_csv(rows),
            media_type="text/csv",
            headers={"Content-Disposition": f'attachment; filename="session_{session_id}.csv"'},
        )

    @r.get(
        "/api/sessions/{session_id}/track.geojson",
        response_class=Response,
        responses={**NOT_FOUND, 200: {"content": {"application/geo+json": {}}}},
        tags=["sessions"],
    )
    def export_session_geojson(ctx: Ctx, session_id: int) -> Response:
        """RFC 7946 FeatureCollection: the valid track line and one point per fix."""
        info, rows = _session(ctx, _check_id(session_id))
        return Response(
            export_json_text(export_geojson(info, rows)), media_type="application/geo+json"
        )

    @r.get(
        "/api/sessions/{session_id}/track.kml",
        response_class=Response,
        responses={**NOT_FOUND, 200: {"content": {"application/vnd.google-earth.kml+xml": {}}}},
        tags=["sessions"],
    )
    def export_session_kml(ctx: Ctx, session_id: int) -> Response:
        """KML 2.2 LineString of the valid track (absolute altitude, MSL)."""
        info, rows = _session(ctx, _check_id(session_id))
        return Response(export_kml(info, rows), media_type="application/vnd.google-earth.kml+xml")

    async def _control(ctx: StationContext, authorization: str | None, cmd: str) -> Any:
        check_control_token(ctx.token, authorization)
        try:
            fut = ctx.runtime.request(cmd)
            result = await asyncio.wait_for(asyncio.wrap_future(fut), CONTROL_TIMEOUT_S)
        except (RuntimeError, concurrent.futures.CancelledError) as exc:
            raise HTTPException(status.HTTP_409_CONFLICT, str(exc)) from exc
        except TimeoutError as exc:
            raise HTTPException(
                status.HTTP_503_SERVICE_UNAVAILABLE, "station worker did not answer"
            ) from exc
        return schemas.ControlResult(ok=True, result=jsonable(result))

    control: list[tuple[str, str, str]] = [
        ("/api/recording/start", "recording_start", "Start a manual recording session."),
        ("/api/recording/stop", "recording_stop", "Close the open recording session."),
        ("/api/background/reset", "reset_background", "Rebuild the background model."),
        ("/api/uplink/arm", "uplink_arm", "Arm the MAVLink guidance uplink."),
        ("/api/uplink/disarm", "uplink_disarm", "Disarm the MAVLink guidance uplink."),
    ]
    for path, cmd, doc in control:

        def make(cmd: str = cmd) -> Any:
            async def route(ctx: Ctx, authorization: Auth = None) -> Any:
                return await _control(ctx, authorization, cmd)

            return route

        r.add_api_route(
            path,
            make(),
            methods=["POST"],
            response_model=schemas.ControlResult,
            responses=CONTROL_ERRORS,
            tags=["control"],
            summary=doc,
            description=doc + " Needs `Authorization: Bearer <token>`.",
            name=cmd,
        )
    return r


def _check_id(session_id: int) -> int:
    if not 1 <= session_id <= 2**62:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no session {session_id}")
    return session_id
