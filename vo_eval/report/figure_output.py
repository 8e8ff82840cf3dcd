"""How the report layer lays out and writes its figures: one layout pass, one render.

A figure made by :func:`new_figure` carries :class:`FitLayout`, so whoever saves it gets
it laid out. :func:`save_figure` and :func:`figure_bytes` render a PNG once with Agg and
encode the pixels themselves (``savefig`` would first draw the figure without output to
lay it out, then draw it again, then compress the pixels slowly); SVG and PDF go
through ``savefig``.
"""

from __future__ import annotations

import io
import struct
import zlib
from pathlib import Path
from typing import Any, BinaryIO, cast

import matplotlib as mpl
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.layout_engine import TightLayoutEngine
from matplotlib.mathtext import MathTextParser

from vo_eval.errors import ReportError
from vo_eval.io.files import atomic_write
from vo_eval.report.formats import FORMATS

DPI = 150

# Figure metadata that would otherwise embed the creation time (SVG/PDF), so
# re-rendering an unchanged folder gives the same file (a PNG of png_bytes has none).
_METADATA: dict[str, dict[str, Any]] = {
    "svg": {"Date": None, "Creator": None},
    "pdf": {"CreationDate": None, "Creator": None, "Producer": None},
}

# The constrained layout's pads: 3 pt at the figure's edges, and between neighbouring
# panels' labels 2 × 3 pt plus 2 % of the figure.
_EDGE_PT = 3.0
_GAP_FRACTION = 0.02


class FitLayout(TightLayoutEngine):
    """Every label, title and legend of the axes fits, at the constrained layout's pads,
    measured once (matplotlib's tight layout; the constrained one measures twice, and
    ``savefig`` draws once more to run it); a legend of the figure itself sits at the
    bottom (``loc="lower center"``), below the axes."""

    def __init__(self) -> None:
        super().__init__(rect=cast(Any, None))  # as Figure.tight_layout: a rect costs a second pass

    def execute(self, fig: Any) -> None:
        width_pt, height_pt = (72.0 * float(s) for s in fig.get_size_inches())
        size = float(mpl.rcParams["font.size"])  # the tight layout's unit of padding
        self.set(
            pad=_EDGE_PT / size,
            w_pad=(2.0 * _EDGE_PT + _GAP_FRACTION * width_pt) / size,
            h_pad=(2.0 * _EDGE_PT + _GAP_FRACTION * height_pt) / size,
        )
        tops = [lg.get_window_extent().y1 / fig.bbox.height for lg in fig.legends]
        if tops:
            self.set(rect=(0.0, max(tops) + _EDGE_PT / height_pt, 1.0, 1.0))
        super().execute(fig)
        for ax in fig.axes:
            _pin_title(ax)


def _pin_title(ax: Any) -> None:
    """An Axes title left where the layout found it, at the top (y = 1), when nothing can
    push it up (a y offset text such as ``1e-5``; ticks on top), so that the draw does not
    measure the y axis again to find that out."""
    title = ax.title
    if (title.get_text() and title.get_position()[1] == 1.0
            and not ax.yaxis.get_offset_text().get_text()
            and ax.xaxis.get_ticks_position() == "bottom"
            and ax.xaxis.get_label_position() == "bottom"):
        ax.set_title(title.get_text(), y=1.0, fontproperties=title.get_fontproperties(),
                     color=title.get_color())


def new_figure(width_in: float, height_in: float) -> Figure:
    """An empty figure of that size at :data:`DPI`, with :class:`FitLayout`, on Agg."""
    fig = Figure(figsize=(width_in, height_in), dpi=DPI, layout=FitLayout())
    FigureCanvasAgg(fig)
    return fig


def suptitle_y(fig: Figure) -> float:
    """Where a figure's title goes (``fig.suptitle(..., y=)``): the edge pad below the top,
    as the constrained layout puts it (the default, 2 % below, leaves a gap)."""
    return 1.0 - _EDGE_PT / (72.0 * float(fig.get_figheight()))


def save_figure(fig: Figure, path: Path, fmt: str) -> Path:
    """Render ``fig`` atomically to ``path`` in ``fmt`` (png, svg, pdf) with Agg."""
    if fmt not in FORMATS:
        raise ReportError(f"unknown figure format {fmt!r} (known: {', '.join(FORMATS)})")
    atomic_write(path, lambda fh: _print(fig, fh, fmt))
    return path


def figure_bytes(fig: Figure, fmt: str = "png") -> bytes:
    """``fig`` rendered in ``fmt``: the bytes :func:`save_figure` writes."""
    buffer = io.BytesIO()
    _print(fig, buffer, fmt)
    return buffer.getvalue()


def _print(fig: Figure, fh: BinaryIO, fmt: str) -> None:
    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)  # no pyplot, no backend switching; svg and pdf print from it too
    if fmt != "png":
        fig.savefig(fh, format=fmt, dpi=DPI, metadata=_METADATA[fmt])
        return
    dpi = fig.dpi  # a figure of new_figure is at DPI already; another gets it back after
    fig.set_dpi(DPI)
    try:
        canvas: Any = fig.canvas  # FigureCanvasAgg, whose methods the stubs leave untyped
        # One mathtext parser for every figure: a renderer's own forgets what it parsed
        # when the renderer goes, with its figure.
        canvas.get_renderer().mathtext_parser = _MATHTEXT
        canvas.draw()  # lays the figure out (its layout engine) and renders it
        data = png_bytes(np.asarray(canvas.buffer_rgba()))
    finally:
        fig.set_dpi(dpi)
    fh.write(data)


_MATHTEXT = MathTextParser("path")  # what RendererAgg makes its own


def png_bytes(rgba: np.ndarray[Any, np.dtype[np.uint8]]) -> bytes:
    """A PNG of an ``(h, w, 4)`` RGBA image (RGB when it is opaque, as every figure of ours
    is) with the resolution :data:`DPI` recorded, as ``savefig`` writes it."""
    import cv2

    opaque = bool((rgba[..., 3] == 255).all())
    code = cv2.COLOR_RGBA2BGR if opaque else cv2.COLOR_RGBA2BGRA
    # Without the row filters (plots are mostly flat colour) zlib at level 3 gives about
    # the file of matplotlib's level 6 in a quarter of the time.
    params = [cv2.IMWRITE_PNG_COMPRESSION, 3, cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE]
    ok, encoded = cv2.imencode(".png", cv2.cvtColor(rgba, code), params)
    if not ok:  # only on a broken OpenCV build: nothing half-written
        raise ReportError(f"cannot encode a {rgba.shape[1]}×{rgba.shape[0]} PNG")
    data = encoded.tobytes()
    ppm = int(DPI / 0.0254 + 0.5)  # pixels per metre, like PIL
    body = b"pHYs" + struct.pack(">IIB", ppm, ppm, 1)
    chunk = struct.pack(">I", 9) + body + struct.pack(">I", zlib.crc32(body))
    return data[:33] + chunk + data[33:]  # after the signature (8) and IHDR (25)
