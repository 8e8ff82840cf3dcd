"""One synchronised RGB-D frame, as every reader yields it, and the reader interface."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Protocol, Self

import numpy as np
from numpy.typing import NDArray

from vo_eval.config import CameraConfig
from vo_eval.trajectory import Trajectory3D

if TYPE_CHECKING:  # not at run time: the readers need no OpenCV until they decode
    from vo_eval.vo.features import Detection


@dataclass(frozen=True)
class RGBDFrame:
    """A colour image and its registered depth image at one time.

    Attributes:
        stamp_ns: capture time of the colour image, int ns.
        bgr: (H, W, 3) uint8, OpenCV channel order.
        depth_m: (H, W) float32 depth in metres along the optical axis;
            0 or NaN where the sensor has no reading.
        source: where the frame came from (file or topic), for error messages.
        detection: its features' per-frame half, when detected where it was decoded
            (``vo_eval.app.executors``), else None (detected by the VO).
    """

    stamp_ns: int
    bgr: NDArray[np.uint8]
    depth_m: NDArray[np.float32]
    source: str = ""
    detection: Detection | None = None


# Reads or decodes one frame when called; safe to call from any thread, in any order.
FrameLoader = Callable[[], RGBDFrame]


def load_each(loaders: Iterable[FrameLoader]) -> Iterator[RGBDFrame]:
    """The frames of ``loaders``, each decoded when the caller reaches it."""
    for load in loaders:
        yield load()


class FrameSource(Protocol):
    """A trial as every reader gives it (docs/ARCHITECTURE.md, "Readers").

    A context manager: ``__enter__`` validates the input (and closes whatever it opened
    if a later check fails); the methods are used inside the ``with`` block.

    Attributes:
        path: the folder or log.
        notes: things the user should know (copied into the trial's notes).
        truncation: where a cut log's data stops ("" when the input is complete).
    """

    path: Path
    notes: list[str]
    truncation: str

    def __enter__(self) -> Self: ...

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None: ...

    def __len__(self) -> int:
        """Number of associated colour/depth frames."""
        ...

    def frames(self) -> Iterator[RGBDFrame]:
        """The frames, lazily (one decoded at a time), in time order."""
        ...

    def frame_loaders(self) -> Iterator[FrameLoader]:
        """The frames in time order as loaders: iterating reads the input in order (a
        log's container, sequentially); each loader decodes its frame's images, and the
        loaders may run on other threads (``app.executors.decode_in_order``). An error
        of a frame is raised by its loader, as ``frames()`` raises it."""
        ...

    def ground_truth(self) -> Trajectory3D | None:
        """The mocap trajectory, or None."""
        ...

    def odometry(self) -> Trajectory3D | None:
        """Wheel odometry (for the prior), or None."""
        ...

    def accelerometer(self) -> NDArray[np.float64] | None:
        """(n, 4) ``t_s, fx, fy, fz``: the specific force (m/s²) in the colour optical
        frame, or None."""
        ...

    def camera(self) -> CameraConfig | None:
        """Intrinsics from the input (a log's CameraInfo), else None (the config's)."""
        ...
