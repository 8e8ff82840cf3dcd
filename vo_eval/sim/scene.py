"""The room: axis-aligned planes (floor, ceiling, four walls) and boxes, textured.

Every face is an axis-aligned rectangle. Its texture is a mosaic of patches cut from
real photographs, packed into one atlas so that a pixel's colour is a bilinear lookup
``atlas[map_y, map_x]`` with ``map_x = U / texel + off_x[face]``,
``map_y = V / texel + off_y[face]``, where ``(U, V)`` are the hit point's in-plane
world coordinates: ``(y, −z)`` on faces normal to x, ``(x, −z)`` normal to y and
``(x, y)`` normal to z (−z so that "up" on a wall is up in its texture).

Face ids: the room's faces are ``2·axis + side`` (side 0 = the low plane, 1 = the
high one: 0 wall x = 0, 1 wall x = size_x, 2 wall y = 0, 3 wall y = size_y, 4 floor,
5 ceiling); box ``b`` has ``6 + 6·b + 2·axis + side``.

For anti-aliased rendering each face texture also has a mip chain (level L is the 2×2
mean of level L−1, so one level-L texel covers 2^L × 2^L level-0 texels), packed with its
own replicated borders into a second atlas; the first atlas stays exactly as it was, so
renders without anti-aliasing are unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from vo_eval.errors import ConfigError, InputError
from vo_eval.sim.config import RoomConfig

_PAD = 2  # texels of replicated border around each face texture (bilinear, float error)
# Mip levels per face texture: level 6 averages 64 × 64 texels, more than any footprint
# within a 5 m depth range needs once it is shared by the renderer's probes.
MIP_LEVELS = 7
_ATLAS_WIDTH = 2048
_MAX_ATLAS = 32000  # cv2.remap addresses the source with 16-bit integers
# Colour gain (B, G, R) and contrast per surface kind: a warm floor, a pale ceiling.
_KIND_TINT = {
    "floor": ((0.70, 0.80, 0.95), 1.0),
    "ceiling": ((1.00, 1.00, 1.00), 0.45),
    "wall": ((0.95, 0.95, 0.90), 1.0),
    "box": ((0.80, 0.95, 1.05), 1.0),
}
# Lambert-like brightness per face orientation (fixed light from above, slightly +x +y).
_AXIS_SIDE_GAIN = {
    (0, 0): 0.95,
    (0, 1): 0.80,
    (1, 0): 0.90,
    (1, 1): 0.75,
    (2, 0): 0.85,
    (2, 1): 1.05,
}


@dataclass(frozen=True)
class Scene:
    """Geometry and texture atlas.

    Attributes:
        room_lo, room_hi: (3,) corners of the room box (m, world).
        box_lo, box_hi: (nb, 3) corners of the boxes.
        face_axis: (nf,) int normal axis of each face.
        off_x, off_y: (nf,) float32 atlas offsets (texels).
        block: (nf, 4) int ``x0, y0, width, height`` of each face's texture in the atlas
            (including its replicated border).
        texel_m: surface size of one texel.
        atlas: (h, w, 3) uint8 BGR.
        mip_atlas: (h', w, 3) uint8 BGR with every face's levels 0 … MIP_LEVELS − 1.
        mip_off_x, mip_off_y: (nf, MIP_LEVELS) float32: a point at level-0 coordinates
            ``(mx, my)`` of :attr:`atlas` is at ``(mx 2^−L + mip_off_x[f, L],
            my 2^−L + mip_off_y[f, L])`` in level L of :attr:`mip_atlas`.
    """

    room_lo: NDArray[np.float64]
    room_hi: NDArray[np.float64]
    box_lo: NDArray[np.float64]
    box_hi: NDArray[np.float64]
    face_axis: NDArray[np.int64]
    off_x: NDArray[np.float32]
    off_y: NDArray[np.float32]
    block: NDArray[np.int64]
    texel_m: float
    atlas: NDArray[np.uint8]
    mip_atlas: NDArray[np.uint8]
    mip_off_x: NDArray[np.float32]
    mip_off_y: NDArray[np.float32]

    def contains(self, points: NDArray[np.float64], margin_m: float = 0.0) -> NDArray[np.bool_]:
        """(k,) True where a point (k, 3) is inside the room and outside every box (± margin)."""
        p = np.asarray(points, dtype=np.float64)
        inside = np.all((p > self.room_lo + margin_m) & (p < self.room_hi - margin_m), axis=1)
        for lo, hi in zip(self.box_lo, self.box_hi, strict=True):
            inside &= ~np.all((p > lo - margin_m) & (p < hi + margin_m), axis=1)
        return np.asarray(inside, dtype=bool)


def _uv_extent(
    lo: NDArray[np.float64], hi: NDArray[np.float64], axis: int
) -> tuple[float, float, float, float]:
    """In-plane ``(U_min, U_max, V_min, V_max)`` of a face normal to ``axis``."""
    if axis == 0:
        return lo[1], hi[1], -hi[2], -lo[2]
    if axis == 1:
        return lo[0], hi[0], -hi[2], -lo[2]
    return lo[0], hi[0], lo[1], hi[1]


def load_photos(folder: Path) -> list[NDArray[np.uint8]]:
    """The colour images of ``folder`` (sorted by name), as BGR uint8, read as a trial's
    frames are (:func:`~vo_eval.io.tum.read_image`: sized from the header, a damaged
    one refused by name)."""
    from vo_eval.config import InputConfig
    from vo_eval.io.images import ImageLimit
    from vo_eval.io.tum import read_image

    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in {".png", ".jpg", ".jpeg"})
    if not files:
        raise InputError(f"{folder}: no .png/.jpg images to cut textures from")
    limit = ImageLimit.of(InputConfig())
    return [np.asarray(read_image(f, cv2.IMREAD_COLOR, limit), np.uint8) for f in files]


def _patches(
    photos: list[NDArray[np.uint8]], count: int, size: int, rng: np.random.Generator
) -> list[NDArray[np.uint8]]:
    out = []
    for _ in range(count):
        img = photos[int(rng.integers(len(photos)))]
        h, w = img.shape[:2]
        if h < size or w < size:
            raise ConfigError(f"room.tile_px = {size} is larger than a texture photo ({w}×{h})")
        y, x = int(rng.integers(h - size + 1)), int(rng.integers(w - size + 1))
        patch = img[y : y + size, x : x + size]
        patch = np.rot90(patch, int(rng.integers(4)))
        if rng.integers(2):
            patch = patch[:, ::-1]
        out.append(np.ascontiguousarray(patch))
    return out


def _mosaic(
    pool: list[NDArray[np.uint8]], w: int, h: int, kind: str, gain: float, rng: np.random.Generator
) -> NDArray[np.uint8]:
    size = pool[0].shape[0]
    nx, ny = -(-w // size), -(-h // size)
    rows = [
        np.concatenate([pool[int(rng.integers(len(pool)))] for _ in range(nx)], axis=1)
        for _ in range(ny)
    ]
    tex = np.concatenate(rows, axis=0)[:h, :w].astype(np.float32)
    tint, contrast = _KIND_TINT[kind]
    mean = tex.mean()
    tex = (mean + contrast * (tex - mean)) * np.asarray(tint, dtype=np.float32) * gain
    return np.asarray(np.clip(tex + 0.5, 0, 255), dtype=np.uint8)


def build_scene(room: RoomConfig) -> Scene:
    """Faces, boxes and the texture atlas of ``room`` (deterministic in ``room.texture_seed``)."""
    rng = np.random.default_rng(room.texture_seed)
    photos = load_photos(Path(room.texture_dir))
    pools = {
        kind: _patches(photos, room.tiles_per_surface_kind, room.tile_px, rng)
        for kind in _KIND_TINT
    }
    room_lo = np.zeros(3)
    room_hi = np.array([room.size_x_m, room.size_y_m, room.height_m])
    box_lo = np.array(
        [
            [b.center_xy_m[0] - b.size_m[0] / 2, b.center_xy_m[1] - b.size_m[1] / 2, 0.0]
            for b in room.boxes
        ]
    ).reshape(-1, 3)
    box_hi = np.array(
        [
            [b.center_xy_m[0] + b.size_m[0] / 2, b.center_xy_m[1] + b.size_m[1] / 2, b.size_m[2]]
            for b in room.boxes
        ]
    ).reshape(-1, 3)
    objects = [(room_lo, room_hi, True)] + [
        (lo, hi, False) for lo, hi in zip(box_lo, box_hi, strict=True)
    ]
    textures: list[NDArray[np.uint8]] = []
    chains: list[list[NDArray[np.uint8]]] = []
    extents: list[tuple[float, float, float, float]] = []
    axes: list[int] = []
    for lo, hi, is_room in objects:
        for axis in range(3):
            for side in range(2):
                kind = (
                    ("floor" if side == 0 else "ceiling")
                    if is_room and axis == 2
                    else ("wall" if is_room else "box")
                )
                ext = _uv_extent(lo, hi, axis)
                w = int(np.ceil((ext[1] - ext[0]) / room.texel_m))
                h = int(np.ceil((ext[3] - ext[2]) / room.texel_m))
                tex = _mosaic(
                    pools[kind], max(w, 1), max(h, 1), kind, _AXIS_SIDE_GAIN[(axis, side)], rng
                )
                textures.append(_padded(tex))
                chains.append(_mip_chain(tex))
                extents.append(ext)
                axes.append(axis)
    atlas, origins = _atlas(textures, room.texel_m)
    off_x = np.empty(len(textures), dtype=np.float32)
    off_y = np.empty(len(textures), dtype=np.float32)
    for i, ((ox, oy), ext) in enumerate(zip(origins, extents, strict=True)):
        # Texel centres sit at integer atlas coordinates (cv2.remap's convention).
        off_x[i] = ox + _PAD - 0.5 - ext[0] / room.texel_m
        off_y[i] = oy + _PAD - 0.5 - ext[2] / room.texel_m
    mip_atlas, mip_origins = _atlas([_padded(t) for c in chains for t in c], room.texel_m)
    # Level-L texel j spans level-0 texels [j 2^L, (j + 1) 2^L): a face coordinate s (texel
    # i spans [i, i + 1)) sits at s − 0.5 + origin + _PAD in any level's block.
    scale = 0.5 ** np.arange(MIP_LEVELS)
    ml = np.asarray(mip_origins, dtype=np.float64).reshape(len(chains), MIP_LEVELS, 2)
    o0 = np.asarray(origins, dtype=np.float64)
    mip_off = (0.5 - o0[:, None, :] - _PAD) * scale[None, :, None] - 0.5 + ml + _PAD
    return Scene(
        room_lo=room_lo,
        room_hi=room_hi,
        box_lo=box_lo,
        box_hi=box_hi,
        face_axis=np.asarray(axes, dtype=np.int64),
        off_x=off_x,
        off_y=off_y,
        block=np.array(
            [
                (ox, oy, t.shape[1], t.shape[0])
                for (ox, oy), t in zip(origins, textures, strict=True)
            ]
        ),
        texel_m=room.texel_m,
        atlas=atlas,
        mip_atlas=mip_atlas,
        mip_off_x=mip_off[:, :, 0].astype(np.float32),
        mip_off_y=mip_off[:, :, 1].astype(np.float32),
    )


def _padded(tex: NDArray[np.uint8]) -> NDArray[np.uint8]:
    return np.asarray(
        cv2.copyMakeBorder(tex, _PAD, _PAD, _PAD, _PAD, cv2.BORDER_REPLICATE), dtype=np.uint8
    )


def _mip_chain(tex: NDArray[np.uint8]) -> list[NDArray[np.uint8]]:
    """Levels 0 … MIP_LEVELS − 1 of a face texture: each the rounded 2×2 mean of the last
    (an odd size first repeats its last row or column, as the replicated border does)."""
    chain = [tex]
    for _ in range(MIP_LEVELS - 1):
        t = chain[-1]
        t = np.pad(t, ((0, t.shape[0] % 2), (0, t.shape[1] % 2), (0, 0)), mode="edge")
        t16 = t.astype(np.uint16)
        quad = t16[0::2, 0::2] + t16[1::2, 0::2] + t16[0::2, 1::2] + t16[1::2, 1::2]
        chain.append(((quad + 2) // 4).astype(np.uint8))
    return chain


def _atlas(
    blocks: list[NDArray[np.uint8]], texel_m: float
) -> tuple[NDArray[np.uint8], list[tuple[int, int]]]:
    """Pack texture blocks into one atlas: the atlas and each block's origin ``(x, y)``."""
    origins, atlas_h = _pack([t.shape[1] for t in blocks], [t.shape[0] for t in blocks])
    if atlas_h > _MAX_ATLAS:
        raise ConfigError(
            f"room.texel_m = {texel_m!r} makes a texture atlas {atlas_h} texels tall "
            f"(limit {_MAX_ATLAS}); use larger texels or a smaller room"
        )
    atlas = np.zeros((atlas_h, _ATLAS_WIDTH, 3), dtype=np.uint8)
    for tex, (ox, oy) in zip(blocks, origins, strict=True):
        atlas[oy : oy + tex.shape[0], ox : ox + tex.shape[1]] = tex
    return atlas, origins


def _pack(widths: list[int], heights: list[int]) -> tuple[list[tuple[int, int]], int]:
    """Shelf packing into a fixed-width atlas: origins ``(x, y)`` in input order, height."""
    order = sorted(range(len(widths)), key=lambda i: (-heights[i], i))
    origins: list[tuple[int, int]] = [(0, 0)] * len(widths)
    x = y = shelf = 0
    for i in order:
        if widths[i] > _ATLAS_WIDTH:
            raise ConfigError(
                f"a face {widths[i]} texels wide does not fit the {_ATLAS_WIDTH}-texel "
                "atlas; use a larger room.texel_m"
            )
        if x + widths[i] > _ATLAS_WIDTH:
            x, y, shelf = 0, y + shelf, 0
        origins[i] = (x, y)
        x += widths[i]
        shelf = max(shelf, heights[i])
    return origins, y + shelf
