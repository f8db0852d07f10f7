"""What every figure shares: the one saver, axis labels of a signal, and the
``ax=None`` convention.

Every ``plot_*(result, ax=None, ...)`` draws into ``ax`` when given (and
returns its figure), or makes a new figure.  The backend is not chosen here:
the command line selects Agg (:func:`casgear.cli.main.use_agg_backend`); a
script or notebook keeps its own.
"""
from __future__ import annotations

import os
from pathlib import Path

import matplotlib.pyplot as plt

from casgear.io import atomic_write

__all__ = ["save_figure", "render_pickled_figure", "signal_label", "new_axes"]


def save_figure(fig, path: str | os.PathLike, *, dpi: int = 150) -> Path:
    """Save ``fig`` to ``path`` atomically (:func:`casgear.io.atomic_write`:
    a temporary file in the same directory, then ``os.replace``; mode 0644)
    and close it.  The format follows the suffix (``.png``, ``.pdf``, ...)."""
    fmt = Path(path).suffix.lstrip(".") or None
    try:
        if fmt == "png":
            return atomic_write(path, lambda tmp: _png(fig, tmp, dpi))
        return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format=fmt))
    finally:
        plt.close(fig)


def _png(fig, tmp: str, dpi: int) -> None:
    """The PNG of ``savefig(dpi=dpi)`` in one drawing pass: ``savefig`` draws a
    figure with a layout engine twice (the layout without rendering, then
    the rendering), ``canvas.draw`` lays it out and renders it at once
    (15-25 % of the time of a figure; tests/test_simulate_fast.py compares
    the pixels)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from PIL import Image

    canvas = FigureCanvasAgg(fig)
    fig.set_dpi(dpi)
    canvas.draw()
    w, h = canvas.get_width_height(physical=True)
    Image.frombuffer("RGBA", (w, h), canvas.buffer_rgba(), "raw", "RGBA", 0, 1).save(
        tmp, format="png", dpi=(dpi, dpi), pnginfo=_PNGINFO())


def _PNGINFO():
    from PIL.PngImagePlugin import PngInfo

    import matplotlib

    info = PngInfo()
    info.add_text("Software", f"Matplotlib version{matplotlib.__version__}, https://matplotlib.org/")
    return info


def render_pickled_figure(blob: bytes, path: str, dpi: int) -> str:
    """Draw a pickled figure and save it (:func:`save_figure`): the same
    file as saving the figure itself, drawn in another process (the worker
    pool renders a report's figures while the next sweep runs)."""
    import pickle

    import matplotlib

    matplotlib.use("Agg", force=True)
    fig = pickle.loads(blob)
    return str(save_figure(fig, path, dpi=dpi))


def signal_label(system, name: str) -> tuple[str, str]:
    """Axis label and unit of a state or output of ``system`` (a gearbox's
    ``dte_sp1`` reads "DTE sun-planet 1" in ``b_c``; anything else its name
    and the unit the System states)."""
    units = getattr(system, "output_units", {}) or {}
    if name.startswith("dte_") and units.get(name) == "-":
        mesh = name[4:]
        kind = {"sp": "sun-planet", "rp": "ring-planet"}.get(mesh[:2], mesh)
        return f"DTE {kind} {mesh[2:]}", "$b_c$"
    return name, units.get(name, "-")


def new_axes(ax=None, *, figsize=(6.4, 4.0)):
    """``(fig, ax)``: the given axes and their figure, or a new pair."""
    if ax is not None:
        return ax.figure, ax
    fig, ax = plt.subplots(figsize=figsize, constrained_layout=True)
    return fig, ax
