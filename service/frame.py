"""The unit of work that every frame source produces and the core consumes."""

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True, slots=True)
class Frame:
    """One decoded camera frame.

    image: (H, W) uint8 grey or (H, W, 3) uint8 BGR.
    t_capture_s: capture time in seconds (container timestamp for files, monotonic clock at
        grab for live sources).
    seq: 0-based index in decode order.
    signature: the frozen-frame guard's signature of this very image
        (service.tracking.integrity.frame_signature), when the source took it with the
        image (a read-ahead thread, where the image is still in cache); None: the chain takes
        it. A frame made from another with a new image must not keep the old signature.
    """

    image: npt.NDArray[np.uint8]
    t_capture_s: float
    seq: int
    signature: bytes | None = None

    @property
    def size_wh(self) -> tuple[int, int]:
        return int(self.image.shape[1]), int(self.image.shape[0])
