"""Figures of casgear results (the plots layer: imports the layers above, is
imported by the report and the command line only).

Conventions
-----------
* ``plot_*(result, ..., ax=None)`` draws one result into ``ax`` (or a new
  figure) and returns the figure; it works for any System (a Duffing
  oscillator's Solution as well as the gearbox's).
* ``*_figure(...)`` builds a composite, multi-panel figure (the paper's
  layouts) and returns it.
* :func:`save_figure` is the one way to write a figure (atomic, via
  :mod:`casgear.io`); the backend is the caller's choice (the command line
  uses Agg).

Modules: :mod:`~casgear.plots.trajectory` (time history, phase portrait,
Poincaré map of a Solution or Attractor), :mod:`~casgear.plots.response`
(the ``casgear simulate`` figures of :class:`Trace` objects: spectra,
side-by-side health/fault), :mod:`~casgear.plots.bifurcation` (diagrams,
LLE curves, motion maps of sweeps), :mod:`~casgear.plots.stiffness` (TVMS),
:mod:`~casgear.plots.orbits` (periodic orbits and Floquet multipliers),
:mod:`~casgear.plots.branches` (continuation branches over brute-force
diagrams, two-parameter curves over motion maps).
"""
from casgear.plots.base import new_axes, save_figure, signal_label
from casgear.plots.orbits import orbit_signal, plot_multipliers, plot_orbit
from casgear.plots.branches import SPECIAL_STYLE, plot_branches, plot_codim2
from casgear.plots.bifurcation import (MOTION_COLORS, default_variable, motion_category, plot_bifurcation,
                                       plot_lle, plot_motion_map, save_sweep_figures)
from casgear.plots.response import (FIGURES, Trace, overview_figure, phase_portrait_figure, poincare_figure,
                                    spectrum_figure, time_history_figure)
from casgear.plots.stiffness import stiffness_figure
from casgear.plots.trajectory import plot_phase_portrait, plot_poincare, plot_time_history

__all__ = [
    "save_figure",
    "signal_label",
    "new_axes",
    # any System's Solution / Attractor
    "plot_time_history",
    "plot_phase_portrait",
    "plot_poincare",
    # periodic orbits
    "plot_orbit",
    "plot_multipliers",
    "orbit_signal",
    # continuation branches and two-parameter curves
    "plot_branches",
    "plot_codim2",
    "SPECIAL_STYLE",
    # sweeps
    "plot_bifurcation",
    "plot_lle",
    "plot_motion_map",
    "save_sweep_figures",
    "MOTION_COLORS",
    "motion_category",
    "default_variable",
    # casgear simulate's figures
    "Trace",
    "FIGURES",
    "time_history_figure",
    "phase_portrait_figure",
    "poincare_figure",
    "spectrum_figure",
    "overview_figure",
    # stiffness
    "stiffness_figure",
]
