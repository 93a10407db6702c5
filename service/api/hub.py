"""The bridge from the worker thread to asyncio: newest Snapshot + a wake-up for waiters.

The worker calls `publish_threadsafe(snap)` (non-blocking: `loop.call_soon_threadsafe`); on the
event loop `_publish` stores the snapshot and wakes every waiter. Waiters always get the
newest snapshot, so a slow client skips frames instead of queueing them.
The JPEG of a snapshot is encoded once (in a thread) and shared by every video client.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable

from service.runtime import Snapshot

log = logging.getLogger(__name__)


class Hub:
    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self.loop = loop
        self.latest: Snapshot | None = None
        self._event = asyncio.Event()
        self.clients = 0
        self.video_clients = 0
        self._jpeg_version = -1
        self._jpeg: bytes | None = None
        self._jpeg_lock = asyncio.Lock()
        self.closed = False

    def publish_threadsafe(self, snap: Snapshot) -> None:
        """Called on the worker thread."""
        if self.closed:
            return
        try:
            self.loop.call_soon_threadsafe(self._publish, snap)
        except RuntimeError:  # loop closed during shutdown
            self.closed = True

    def _publish(self, snap: Snapshot) -> None:
        self.latest = snap
        ev, self._event = self._event, asyncio.Event()
        ev.set()

    def close(self) -> None:
        self.closed = True
        self._event.set()

    async def wait_newer(self, version: int, timeout_s: float) -> Snapshot | None:
        """The newest snapshot with a version above `version`, or None after timeout_s."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while not self.closed:
            snap = self.latest
            if snap is not None and snap.version > version:
                return snap
            remaining = deadline - loop.time()
            if remaining <= 0:
                return None
            try:
                await asyncio.wait_for(self._event.wait(), remaining)
            except TimeoutError:
                return None
        return None

    async def jpeg(self, snap: Snapshot, render: Callable[[Snapshot], bytes]) -> bytes:
        """The JPEG of snap, encoded at most once whatever the number of clients."""
        async with self._jpeg_lock:
            if self._jpeg is None or self._jpeg_version != snap.version:
                self._jpeg = await asyncio.to_thread(render, snap)
                self._jpeg_version = snap.version
            return self._jpeg
