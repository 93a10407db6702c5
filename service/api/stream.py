"""Live streams: the websocket /ws/track (one message per update) and the MJPEG /api/video."""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import AsyncIterator
from typing import Annotated

from fastapi import APIRouter, Depends, HTTPException, Request, Response, WebSocket, status
from fastapi.responses import StreamingResponse
from starlette.websockets import WebSocketDisconnect, WebSocketState

from service.api import schemas
from service.api.context import StationContext, get_ctx, ws_ctx
from service.api.overlay import draw_overlay, encode_jpeg, placeholder_image
from service.api.security import stream_refusal
from service.runtime import Snapshot

log = logging.getLogger(__name__)

BOUNDARY = "frame"
IDLE_RESEND_S = 1.0  # with no new snapshot, resend the current one (age grows; stays honest)
WS_POLICY_VIOLATION = 1008
WS_TRY_AGAIN_LATER = 1013

Ctx = Annotated[StationContext, Depends(get_ctx)]


def render_jpeg(ctx: StationContext, snap: Snapshot) -> bytes:
    srv = ctx.settings.server
    track = ctx.track(snap)
    if snap.frame is None:
        w, h = ctx.camera.image_size_wh
        image = placeholder_image(w, h)
    else:
        image = snap.frame.image
    return encode_jpeg(draw_overlay(image, track, srv.video_max_width_px), srv.video_jpeg_quality)


def build_router() -> APIRouter:
    r = APIRouter()

    @r.websocket("/ws/track")
    async def ws_track(ws: WebSocket) -> None:
        """Each track update as the JSON of GET /api/track."""
        ctx = ws_ctx(ws)
        if ctx is None:
            await ws.close(code=WS_TRY_AGAIN_LATER)
            return
        srv = ctx.settings.server
        refusal = stream_refusal(ws, ctx.token, srv.cors_origins, srv.protect_streams)
        if refusal is not None:
            log.info("websocket refused: %s", refusal)
            await ws.close(code=WS_POLICY_VIOLATION, reason=refusal)
            return
        hub = ctx.hub
        if hub.clients + hub.video_clients >= srv.max_clients:
            await ws.close(code=WS_TRY_AGAIN_LATER, reason="too many clients")
            return
        await ws.accept()
        hub.clients += 1
        reader = asyncio.create_task(_drain(ws))
        try:
            version = -1
            while not reader.done():
                snap = await hub.wait_newer(version, IDLE_RESEND_S)
                if snap is None:
                    snap = hub.latest
                    if snap is None:
                        snap = ctx.runtime.snapshot()
                version = snap.version
                await ws.send_text(ctx.track(snap).model_dump_json())
        except (WebSocketDisconnect, RuntimeError, OSError):
            pass
        finally:
            hub.clients -= 1
            reader.cancel()
            if ws.application_state == WebSocketState.CONNECTED:
                with contextlib.suppress(RuntimeError, OSError):
                    await ws.close()

    @r.get(
        "/api/video",
        response_class=StreamingResponse,
        responses={
            200: {
                "content": {f"multipart/x-mixed-replace; boundary={BOUNDARY}": {}},
                "description": "MJPEG: JPEG frames with the overlay (wing line, gate, range, "
                "status), at most server.video_fps per second",
            },
            403: {"model": schemas.ErrorBody, "description": "cross-origin or wrong token"},
            503: {"model": schemas.ErrorBody, "description": "too many clients"},
        },
        tags=["video"],
    )
    async def video(request: Request, ctx: Ctx) -> StreamingResponse:
        """The live camera with the overlay as an MJPEG stream (an <img> can show it)."""
        srv = ctx.settings.server
        refusal = stream_refusal(request, ctx.token, srv.cors_origins, srv.protect_streams)
        if refusal is not None:
            raise HTTPException(status.HTTP_403_FORBIDDEN, refusal)
        hub = ctx.hub
        if hub.clients + hub.video_clients >= srv.max_clients:
            raise HTTPException(status.HTTP_503_SERVICE_UNAVAILABLE, "too many clients")
        period = 1.0 / srv.video_fps
        hub.video_clients += 1

        async def frames() -> AsyncIterator[bytes]:
            loop = asyncio.get_running_loop()
            version = -1
            try:
                while not hub.closed:
                    t_next = loop.time() + period
                    snap = await hub.wait_newer(version, IDLE_RESEND_S)
                    if snap is None:
                        snap = hub.latest or ctx.runtime.snapshot()
                    version = snap.version
                    jpeg = await hub.jpeg(snap, lambda s: render_jpeg(ctx, s))
                    yield (
                        (
                            f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\n"
                            f"Content-Length: {len(jpeg)}\r\n\r\n"
                        ).encode("ascii")
                        + jpeg
                        + b"\r\n"
                    )
                    delay = t_next - loop.time()
                    if delay > 0:
                        await asyncio.sleep(delay)
            finally:
                hub.video_clients -= 1

        return StreamingResponse(
            frames(),
            media_type=f"multipart/x-mixed-replace; boundary={BOUNDARY}",
            headers={"Cache-Control": "no-store", "X-Content-Type-Options": "nosniff"},
        )

    @r.get(
        "/api/video/frame.jpg",
        response_class=Response,
        responses={
            200: {"content": {"image/jpeg": {}}, "description": "the newest frame, overlaid"},
            403: {"model": schemas.ErrorBody, "description": "cross-origin or wrong token"},
        },
        tags=["video"],
    )
    async def video_frame(request: Request, ctx: Ctx) -> Response:
        """The newest camera frame with the overlay, as one JPEG."""
        srv = ctx.settings.server
        refusal = stream_refusal(request, ctx.token, srv.cors_origins, srv.protect_streams)
        if refusal is not None:
            raise HTTPException(status.HTTP_403_FORBIDDEN, refusal)
        snap = ctx.hub.latest or ctx.runtime.snapshot()
        jpeg = await ctx.hub.jpeg(snap, lambda s: render_jpeg(ctx, s))
        return Response(jpeg, media_type="image/jpeg", headers={"Cache-Control": "no-store"})

    return r


async def _drain(ws: WebSocket) -> None:
    """Read (and ignore) client messages, so a close from the client ends the stream."""
    try:
        while True:
            msg = await ws.receive()
            if msg["type"] == "websocket.disconnect":
                return
    except (WebSocketDisconnect, RuntimeError, OSError):
        return
