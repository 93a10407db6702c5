"""The FastAPI app factory. Nothing is built at import: `create_app(settings)` returns an app
whose lifespan opens the station (camera, chain, uplink, recorder), starts the worker thread
and closes everything on shutdown.
"""

from __future__ import annotations

import asyncio
import importlib
import importlib.util
import logging
from collections.abc import AsyncIterator, Callable
from contextlib import AbstractContextManager, asynccontextmanager
from pathlib import Path

from fastapi import FastAPI, Request, Response
from fastapi.middleware.cors import CORSMiddleware
from fastapi.responses import JSONResponse
from fastapi.staticfiles import StaticFiles

from service.api import routes, stream
from service.api.context import StationContext
from service.api.hub import Hub
from service.api.metrics import CONTENT_TYPE, make_registry, render
from service.api.security import BodyLimit
from service.api.wiring import StationParts, open_station
from service.errors import InputError
from service.settings import Settings

log = logging.getLogger(__name__)

OpenParts = Callable[[Settings], AbstractContextManager[StationParts]]
MARK_ROUTER_MODULE = "service.mark.api"
DESCRIPTION = """Runway-side ground station: one camera tracks an approaching aircraft by its
wingspan (paper B) and serves the track. Read routes are open on the bound interface (loopback
by default); control routes need `Authorization: Bearer <token>`. Frames: camera (x right,
y down, z forward), runway (x along the landing direction, y left, z up, origin at the threshold
centre), WGS84 (altitudes above mean sea level unless named ellipsoid). Live streams: websocket
`/ws/track` (each update as the JSON of `/api/track`) and MJPEG `/api/video`."""


def default_web_dir() -> Path:
    """web/ beside the installed packages (the repository root in an editable install)."""
    return Path(__file__).resolve().parents[2] / "web"


def create_app(settings: Settings, *, open_parts: OpenParts = open_station) -> FastAPI:
    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        loop = asyncio.get_running_loop()
        with open_parts(settings) as parts:
            hub = Hub(loop)
            ctx = StationContext(
                settings=settings,
                runtime=parts.runtime,
                station=parts.station,
                camera=parts.camera,
                source_kind=parts.source_kind,
                hub=hub,
                reader=parts.reader,
                clock=parts.runtime.clock,
            )
            ctx.extras["registry"] = make_registry(ctx)
            app.state.station = ctx
            parts.runtime.subscribe(hub.publish_threadsafe)
            parts.runtime.start()
            log.info("station running: %s", parts.source_kind)
            try:
                yield
            finally:
                hub.close()
                await asyncio.to_thread(parts.runtime.stop)
                app.state.station = None

    app = FastAPI(
        title="Runway Tracker station",
        version="0.1.0",
        description=DESCRIPTION,
        lifespan=lifespan,
    )
    srv = settings.server
    app.add_middleware(
        CORSMiddleware,
        allow_origins=list(srv.cors_origins),
        allow_methods=["GET", "POST"],
        allow_headers=["Authorization", "Content-Type"],
        allow_credentials=False,
        max_age=600,
    )
    app.add_middleware(
        BodyLimit, max_body_bytes=srv.max_body_bytes, max_upload_bytes=srv.max_upload_bytes
    )
    app.include_router(routes.build_router())
    app.include_router(stream.build_router())
    if importlib.util.find_spec(MARK_ROUTER_MODULE) is not None:
        app.include_router(importlib.import_module(MARK_ROUTER_MODULE).build_router())

    @app.get(
        "/metrics",
        response_class=Response,
        tags=["station"],
        responses={200: {"content": {CONTENT_TYPE: {}}}},
    )
    def metrics(request: Request) -> Response:
        """Prometheus metrics (frames, camera health, timings, track validity)."""
        ctx = getattr(request.app.state, "station", None)
        if not isinstance(ctx, StationContext):
            return JSONResponse({"detail": "station not started"}, status_code=503)
        return Response(render(ctx.extras["registry"]), media_type=CONTENT_TYPE)

    @app.exception_handler(InputError)
    async def input_error(request: Request, exc: InputError) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=422)

    web = srv.web_dir or default_web_dir()
    if web.is_dir():
        app.mount("/", StaticFiles(directory=web, html=True), name="web")
    else:
        log.warning("dashboard folder %s not found; serving the API only", web)
    return app
