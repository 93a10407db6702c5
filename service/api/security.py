"""Access control of the station API.

- Control routes need `Authorization: Bearer <token>`; the token comes from the config
  (`server.token`) or RUNWAY_TRACKER_TOKEN. With no token configured they answer 403: control
  is never open by default. A missing or malformed header is 401, a wrong token 403.
- The websocket and the MJPEG stream check Origin at the handshake: no Origin (a non-browser
  client), the same origin as the Host, or one in `server.cors_origins` is accepted; anything
  else is refused (403). A token sent with the handshake (`?token=` or the Authorization
  header) must be right; `server.protect_streams` makes it mandatory.
- Request bodies are capped (413) by `BodyLimit`, an ASGI middleware that checks
  Content-Length and reads and counts a chunked body before the route runs, so a streamed
  upload cannot slip past it.
"""

from __future__ import annotations

import hmac
import json
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any
from urllib.parse import urlsplit

from fastapi import HTTPException, Request, WebSocket, status

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]


def _bearer(header: str | None) -> str | None:
    if not header:
        return None
    scheme, _, value = header.partition(" ")
    if scheme.lower() != "bearer" or not value.strip():
        return None
    return value.strip()


def token_matches(expected: str, given: str) -> bool:
    return hmac.compare_digest(expected.encode("utf-8"), given.encode("utf-8"))


def check_control_token(expected: str | None, authorization: str | None) -> None:
    """Raise 403 (no token configured / wrong token) or 401 (none given)."""
    if expected is None:
        raise HTTPException(
            status.HTTP_403_FORBIDDEN,
            "control routes are disabled: no token configured (set server.token or "
            "RUNWAY_TRACKER_TOKEN)",
        )
    given = _bearer(authorization)
    if given is None:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "control routes need 'Authorization: Bearer <token>'",
            headers={"WWW-Authenticate": "Bearer"},
        )
    if not token_matches(expected, given):
        raise HTTPException(status.HTTP_403_FORBIDDEN, "wrong token")


def origin_allowed(origin: str | None, host: str | None, allowlist: list[str]) -> bool:
    """Same-origin (Origin's host:port == Host header), allowlisted, or no Origin at all."""
    if origin is None:
        return True
    if origin in allowlist:
        return True
    parts = urlsplit(origin)
    if parts.scheme not in ("http", "https") or not parts.netloc or host is None:
        return False
    return parts.netloc.lower() == host.lower()


def stream_refusal(
    conn: WebSocket | Request, expected: str | None, allowlist: list[str], protect: bool
) -> str | None:
    """Why a websocket / video handshake is refused, or None to accept."""
    if not origin_allowed(conn.headers.get("origin"), conn.headers.get("host"), allowlist):
        return "cross-origin request refused"
    given = _bearer(conn.headers.get("authorization")) or conn.query_params.get("token")
    if given is not None and (expected is None or not token_matches(expected, given)):
        return "wrong token"
    if protect and given is None:
        return "token required"
    return None


class BodyLimit:
    """ASGI middleware: 413 for request bodies above the limit (multipart gets its own)."""

    def __init__(self, app: ASGIApp, max_body_bytes: int, max_upload_bytes: int) -> None:
        self.app = app
        self.max_body = max_body_bytes
        self.max_upload = max_upload_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        multipart = headers.get("content-type", "").startswith("multipart/form-data")
        limit = self.max_upload if multipart else self.max_body
        declared = headers.get("content-length")
        if declared is not None:
            try:
                too_big = int(declared) > limit
            except ValueError:
                await _reject(send, 400, "Content-Length is not a number")
                return
            if too_big:
                await _reject(send, 413, f"request body larger than {limit} bytes")
                return
        if declared is None and scope.get("method") in ("POST", "PUT", "PATCH"):
            # A streamed (chunked) body is read and counted before the route runs, so a route
            # that ignores its body still cannot be sent an unbounded one.
            buffered: list[Message] = []
            seen = 0
            while True:
                msg = await receive()
                if msg["type"] != "http.request":
                    buffered.append(msg)
                    break
                seen += len(msg.get("body", b""))
                if seen > limit:
                    await _reject(send, 413, f"request body larger than {limit} bytes")
                    return
                buffered.append(msg)
                if not msg.get("more_body", False):
                    break

            async def replay() -> Message:
                return buffered.pop(0) if buffered else await receive()

            await self.app(scope, replay, send)
            return
        await self.app(scope, receive, send)


async def _reject(send: Send, code: int, detail: str) -> None:
    body = json.dumps({"detail": detail}).encode("utf-8")
    await send(
        {
            "type": "http.response.start",
            "status": code,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode("ascii")),
                (b"connection", b"close"),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})
