"""The figure helpers shared by a grid's plots (:mod:`.report`'s Fig. 8 and Fig. 9, :mod:`.scaling`).

A figure is drawn on matplotlib's Agg canvas outside pyplot (:func:`agg_figure`): no global state
and no display, so plots can be drawn from any thread or process. :func:`save_figure` renders it as
PNG in memory and writes the file atomically (:func:`~sb3_pcdqn.experiments.folders.files.write_atomic`), so
a reader never sees half an image; the same figure gives the same bytes.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from sb3_pcdqn.experiments.folders.files import write_atomic

__all__ = ["FONT", "BAND_LABEL", "agg_figure", "style_axes", "save_figure"]

FONT = 8
"""Font size of tick labels and legends; titles and axis labels use ``FONT + 1``."""
BAND_LABEL = "mean over seeds, 95% t CI"
"""What a line and its band (or error bars) in the plots are: the mean over seeds and its t-based 95% CI."""


def agg_figure(figsize: tuple[float, float]) -> Figure:
    """A figure on the Agg canvas, outside pyplot: no global state, no display needed."""
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def style_axes(ax: Axes) -> None:
    """The common look of a panel: tick labels at :data:`FONT`, a faint grid."""
    ax.tick_params(labelsize=FONT)
    ax.grid(alpha=0.3, linewidth=0.5)


def save_figure(fig: Figure, path: str | os.PathLike[str], dpi: int = 150) -> Path:
    """Write ``fig`` to ``path`` as PNG at ``dpi`` dots per inch, atomically; returns ``path`` as a Path."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    write_atomic(path, buffer.getvalue())
    return Path(path)
