"""One synchronised RGB-D frame, as every reader yields it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class RGBDFrame:
    """A colour image and its registered depth image at one time.

    Attributes:
        stamp_ns: capture time of the colour image, int ns.
        bgr: (H, W, 3) uint8, OpenCV channel order.
        depth_m: (H, W) float32 depth in metres along the optical axis;
            0 or NaN where the sensor has no reading.
        source: where the frame came from (file or topic), for error messages.
    """

    stamp_ns: int
    bgr: NDArray[np.uint8]
    depth_m: NDArray[np.float32]
    source: str = ""
