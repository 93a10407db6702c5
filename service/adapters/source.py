"""The frame-source Protocol every camera, file, replay and simulator source implements."""

from __future__ import annotations

from types import TracebackType
from typing import Protocol, Self

from service.frame import Frame


class FrameSource(Protocol):
    """A context manager yielding frames in order.

    `read()` returns the next Frame, or None at the end of a finite stream. A live source
    that has no frame within its deadline raises service.errors.SourceError; it never blocks
    forever. `size_wh` is (width, height) in pixels; `nominal_fps` is what the source claims
    (0.0 when unknown). `corrupt_frames` counts frames that could not be decoded and were
    skipped.
    """

    @property
    def size_wh(self) -> tuple[int, int]: ...

    @property
    def nominal_fps(self) -> float: ...

    @property
    def corrupt_frames(self) -> int: ...

    def read(self) -> Frame | None: ...

    def __enter__(self) -> Self: ...

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None: ...
