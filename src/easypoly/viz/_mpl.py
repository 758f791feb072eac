"""Matplotlib on demand: a clear error without the ``viz`` extra, figures on the Agg canvas."""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import TYPE_CHECKING

from easypoly.errors import MissingExtraError

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def require() -> None:
    """Import matplotlib, or raise :class:`~easypoly.errors.MissingExtraError` naming the extra."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise MissingExtraError("viz", "drawing (easypoly viz)") from None


def new_figure(width: float, height: float, dpi: float = 100) -> Figure:
    """A figure drawn by the Agg canvas: no GUI backend and no pyplot state, so it works
    headless and beside any notebook backend (a notebook shows the returned figure)."""
    require()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def save_png(fig: Figure, path: str | os.PathLike[str], dpi: float | None = None) -> Path:
    """Write ``fig`` as a PNG, atomically, in a 256-colour palette (the pictures are flat
    colours: a tenth of the size, the same look)."""
    from PIL import Image

    from easypoly.io_utils import atomic_write_bytes

    raw = io.BytesIO()
    fig.savefig(raw, format="png", dpi=dpi or fig.dpi)
    raw.seek(0)
    with Image.open(raw) as image:
        small = image.convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT)
        out = io.BytesIO()
        small.save(out, format="png", optimize=True)
    return atomic_write_bytes(path, out.getvalue())
