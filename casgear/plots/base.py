"""What every figure shares: the one saver, axis labels of a signal, the
model's name, the engineer's units of an Omega axis, and the ``ax=None``
convention.

Every ``plot_*(result, ax=None, ...)`` draws into ``ax`` when given (and
returns its figure), or makes a new figure.  The backend is not chosen here:
the command line selects Agg (:func:`casgear.cli.main.use_agg_backend`); a
script or notebook keeps its own.

Figure files are never half-written: :func:`save_figure` renders the whole
file into memory first (the part that takes time) and only then writes it
through :func:`casgear.io.atomic_write` (a temporary name in the target's
directory, then ``os.replace``), so a process killed while drawing leaves no
file at all, not even an empty temporary one, and the previous figure stays.
"""
from __future__ import annotations

import io
import os
from pathlib import Path

import matplotlib.pyplot as plt

from casgear.io import atomic_write

__all__ = ["save_figure", "render_pickled_figure", "signal_label", "new_axes", "model_label", "omega_label",
           "speed_axes", "has_speed_axes", "SPEED_LABELS", "OMEGA_PARAM"]

#: The System parameter that is the dimensionless mesh frequency.
OMEGA_PARAM = "omega"


def save_figure(fig, path: str | os.PathLike, *, dpi: int = 150) -> Path:
    """Save ``fig`` to ``path`` atomically (:func:`casgear.io.atomic_write`:
    a temporary file in the same directory, then ``os.replace``; mode 0644)
    and close it.  The format follows the suffix (``.png``, ``.pdf``, ...)."""
    fmt = Path(path).suffix.lstrip(".") or None
    try:
        buf = io.BytesIO()
        if fmt == "png":
            _png(fig, buf, dpi)
        else:
            fig.savefig(buf, dpi=dpi, format=fmt)
        # drawn: only now does a file appear (written in one call, moved into place)
        return atomic_write(path, buf.getvalue())
    finally:
        plt.close(fig)


def _png(fig, tmp, dpi: int) -> None:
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


def model_label(system) -> str:
    """The name a figure gives a System: the model's own ``meta.name``
    (``newgear-A``) for a gearbox, not the identifier of its CasADi functions
    (``planetary_newgear_A_exact``); ``system.name`` otherwise."""
    label = getattr(system, "label", None)  # System.label; a duck-typed stand-in may only have a name
    return str(label if isinstance(label, str) else getattr(system, "name", "") or "")


def omega_label(param: str = OMEGA_PARAM) -> str:
    """Axis label of a swept or continued parameter: the mesh frequency gets
    its symbol and definition, others their name."""
    return r"$\Omega = \omega_m/\omega_n$" if param == OMEGA_PARAM else param


#: The labels :func:`speed_axes` gives its axes (how :func:`has_speed_axes` knows them).
SPEED_LABELS = ("mesh frequency [Hz]", "frequency [Hz]")


def has_speed_axes(ax) -> bool:
    """Whether :func:`speed_axes` has labelled ``ax`` already (a secondary axis of its labels)."""
    return any(a.get_xlabel() in SPEED_LABELS or a.get_ylabel() in SPEED_LABELS for a in ax.child_axes)


def speed_axes(ax, source, *, axis: str = "x", kind: str = "omega", rpm: bool = True, fontsize: float = 8.0):
    """The engineer's units of an Omega (or frequency) axis as secondary axes.

    Parameters
    ----------
    ax : matplotlib Axes
        Its ``axis`` is the dimensionless mesh frequency ``Omega`` (``kind =
        "omega"``) or a dimensionless angular frequency ``w / w_n`` (``kind =
        "frequency"``: a spectrum).
    source : System, mapping or None
        A planetary System, or what :func:`casgear.model.speeds.speed_meta`
        kept of it (a sweep's metadata); anything without gear-set metadata
        (a Duffing oscillator, None) draws nothing.
    axis : {"x", "y"}
    rpm : bool
        Also the input (carrier) speed in rpm (``kind = "omega"`` only),
        0.45 in outside the Hz axis (the offset is computed from the axes'
        size at the call: call this after the layout is set, or before a
        ``tight_layout`` / constrained layout, which then makes room for both
        axes at a slightly different offset).

    Returns
    -------
    list of secondary Axes
        Mesh frequency in Hz, then the input speed in rpm, both by
        :func:`casgear.model.speeds.operating_speeds` (``f_m = Omega f_n``,
        ``n_c = 60 f_m / z_r``): exact linear maps of the primary axis, so
        every tick is a true value.
    """
    from casgear.model.speeds import operating_speeds, speed_meta

    meta = source if isinstance(source, dict) else (speed_meta(source) if source is not None else None)
    if not meta or "gear_set" not in meta:
        return []
    one = operating_speeds(meta, 1.0)
    f_n, k = float(one.mesh_hz), float(one.carrier_rpm)
    out = []
    make = ax.secondary_xaxis if axis == "x" else ax.secondary_yaxis
    where = "top" if axis == "x" else "right"

    def label(a, text):
        (a.set_xlabel if axis == "x" else a.set_ylabel)(text, fontsize=fontsize)
        a.tick_params(labelsize=fontsize)

    a = make(where, functions=(lambda w: w * f_n, lambda f: f / f_n))
    label(a, SPEED_LABELS[0] if kind == "omega" else SPEED_LABELS[1])
    out.append(a)
    if rpm and kind == "omega":
        # 0.45 in beyond the Hz axis (its ticks and label), whatever the axes' size
        pos, (fw, fh) = ax.get_position(), ax.figure.get_size_inches()
        span = pos.height * fh if axis == "x" else pos.width * fw
        b = make(1.0 + 0.45 / max(span, 0.5), functions=(lambda w: w * k, lambda n: n / k))
        label(b, f"input (carrier) speed [rpm], z_r = {int(meta['gear_set']['teeth_ring'])}")
        out.append(b)
    return out
