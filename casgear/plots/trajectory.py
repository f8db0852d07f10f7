"""Time histories, phase portraits and Poincaré maps of any System's result.

Each function takes a result of an analysis verb -- a
:class:`casgear.solve.Solution` (dense output drawn when it was kept) or a
:class:`casgear.dynamics.Attractor` -- and the names of what to draw:
states, or outputs (then pass the ``system`` that produced the result, for
dense outputs).  Defaults: the first state, and the first two states for a
phase plane, so a Duffing oscillator and the gearbox draw alike.
"""
from __future__ import annotations

import numpy as np

from casgear.errors import InputError
from casgear.plots.base import new_axes

__all__ = ["plot_time_history", "plot_phase_portrait", "plot_poincare"]

_LINE = "#1f4e79"
_POINT = "#d62728"


def _values(result, name: str, tau, X, system, outputs=None) -> np.ndarray:
    states = list(result.states)
    if name in states:
        return np.asarray(X, dtype=float)[:, states.index(name)]
    if outputs is not None and name in outputs:
        return np.asarray(outputs[name])
    if system is None or name not in system.output_names:
        raise InputError(f"variable {name!r}: not a state of the result ({', '.join(states)}); for an output "
                         f"pass the System that produced it (system=...)")
    return np.asarray(system.output(tau, X, result.p)[name]) if len(tau) else np.zeros(0)


def _samples(result, name, system):
    outs = getattr(result, "outputs", None)
    return _values(result, name, result.tau_samples, result.samples, system, outs if isinstance(outs, dict) else None)


def _dense(result):
    tau, X = getattr(result, "tau", None), getattr(result, "X", None)
    if tau is None or X is None or len(tau) == 0:
        return None
    ok = np.all(np.isfinite(X), axis=1)
    return np.asarray(tau)[ok], np.asarray(X)[ok]


def plot_time_history(result, variable: str | None = None, *, system=None, ax=None):
    """``variable`` (default the first state) against ``tau``: the dense
    trajectory when kept, with the Poincaré samples marked.  Returns the figure."""
    variable = variable or result.states[0]
    fig, ax = new_axes(ax)
    d = _dense(result)
    if d is not None:
        ax.plot(d[0], _values(result, variable, d[0], d[1], system), color=_LINE, lw=0.8)
    ax.plot(result.tau_samples, _samples(result, variable, system), "o", ms=3, color=_POINT,
            label="Poincaré samples")
    ax.set_xlabel(r"$\tau$")
    ax.set_ylabel(variable)
    ax.legend(fontsize=8, loc="upper right")
    return fig


def plot_phase_portrait(result, x: str | None = None, y: str | None = None, *, system=None, ax=None):
    """Phase plane ``(x, y)`` (default the first two states): the dense
    trajectory when kept, and the Poincaré samples on it.  Returns the figure."""
    x = x or result.states[0]
    y = y or result.states[min(1, len(result.states) - 1)]
    fig, ax = new_axes(ax)
    d = _dense(result)
    if d is not None:
        ax.plot(_values(result, x, *d, system), _values(result, y, *d, system), color=_LINE, lw=0.5, alpha=0.75,
                label="trajectory")
    ax.plot(_samples(result, x, system), _samples(result, y, system), "o", ms=3.5, color=_POINT,
            label=f"Poincaré points ({len(result.samples)})", zorder=3)
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    ax.legend(fontsize=8, loc="upper right")
    return fig


def plot_poincare(result, x: str | None = None, y: str | None = None, *, system=None, ax=None):
    """The Poincaré samples alone in the plane ``(x, y)`` (default the first
    two states), titled with the motion when the result has one.  Returns the figure."""
    x = x or result.states[0]
    y = y or result.states[min(1, len(result.states) - 1)]
    fig, ax = new_axes(ax)
    ax.plot(_samples(result, x, system), _samples(result, y, system), "o", ms=3, color=_POINT)
    motion = getattr(result, "motion", None)
    ax.set_title(f"Poincaré map: {motion.label}" if motion is not None else "Poincaré map", fontsize=10)
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    ax.ticklabel_format(useOffset=False)
    return fig
