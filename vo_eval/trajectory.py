"""Timestamped 3-D poses (ground truth, wheel odometry) as the readers return them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vo_eval.errors import InputError

# Positions farther out are refused: squares and products of them must stay finite in
# the metrics (a mocap room is metres across; UTM coordinates reach 1e7 m).
MAX_POSITION_M = 1e8


@dataclass(frozen=True)
class Trajectory3D:
    """Poses of a tracked body in a fixed world frame.

    Attributes:
        stamp_ns: (n,) int64, strictly increasing.
        position_m: (n, 3) float64 body origin in the world frame.
        quat_xyzw: (n, 4) float64 unit quaternion, body-to-world rotation.
        source: file or topic it came from, for messages.
    """

    stamp_ns: NDArray[np.int64]
    position_m: NDArray[np.float64]
    quat_xyzw: NDArray[np.float64]
    source: str = ""

    def __post_init__(self) -> None:
        n = self.stamp_ns.shape[0]
        if self.position_m.shape != (n, 3) or self.quat_xyzw.shape != (n, 4):
            raise InputError(
                f"{self.source}: pose arrays disagree in shape: stamps {self.stamp_ns.shape}, "
                f"positions {self.position_m.shape}, quaternions {self.quat_xyzw.shape}"
            )
        if n and not (np.all(np.isfinite(self.position_m)) and np.all(np.isfinite(self.quat_xyzw))):
            raise InputError(f"{self.source}: non-finite pose values")
        far = np.abs(self.position_m) > MAX_POSITION_M
        if np.any(far):
            i = int(np.argmax(far.any(axis=1)))
            raise InputError(
                f"{self.source}: sample {i} position {self.position_m[i].tolist()} m is beyond "
                f"{MAX_POSITION_M:g} m"
            )
        if n > 1 and np.any(np.diff(self.stamp_ns) <= 0):
            i = int(np.argmax(np.diff(self.stamp_ns) <= 0))
            raise InputError(
                f"{self.source}: timestamps not strictly increasing at sample {i + 1} "
                f"({int(self.stamp_ns[i])} ns then {int(self.stamp_ns[i + 1])} ns)"
            )
        norms = np.linalg.norm(self.quat_xyzw, axis=1)
        if n and np.any(np.abs(norms - 1.0) > 1e-3):
            i = int(np.argmax(np.abs(norms - 1.0) > 1e-3))
            raise InputError(f"{self.source}: quaternion {i} has norm {norms[i]:.6g}, not 1")

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])

    def shifted(self, offset_s: float) -> Trajectory3D:
        """The same poses stamped ``offset_s`` later (rounded to the ns).

        Raises:
            InputError: a shifted stamp would leave int64 ns (numpy would wrap it round
                silently).
        """
        if offset_s == 0.0:
            return self
        shift = round(offset_s * 1e9)
        lo, hi = int(self.stamp_ns.min()) + shift, int(self.stamp_ns.max()) + shift
        if lo < np.iinfo(np.int64).min or hi > np.iinfo(np.int64).max:
            raise InputError(
                f"{self.source}: shifted by {offset_s:+g} s its stamps would leave the "
                "int64 ns range (±292 years about 1970)"
            )
        return Trajectory3D(self.stamp_ns + np.int64(shift), self.position_m,
                            self.quat_xyzw, self.source)  # fmt: skip
