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
diagrams, two-parameter curves over motion maps), :mod:`~casgear.plots.basins`
(basins of attraction, basin fractions along a parameter).
"""
from casgear import _lazy_attributes

# name -> module: imported on first use (PEP 562), so importing the package is cheap
__getattr__, __dir__ = _lazy_attributes(__name__, {
    "new_axes": "casgear.plots.base",
    "save_figure": "casgear.plots.base",
    "signal_label": "casgear.plots.base",
    "orbit_signal": "casgear.plots.orbits",
    "plot_multipliers": "casgear.plots.orbits",
    "plot_orbit": "casgear.plots.orbits",
    "MOTION_COLORS": "casgear.plots.bifurcation",
    "default_variable": "casgear.plots.bifurcation",
    "motion_category": "casgear.plots.bifurcation",
    "plot_bifurcation": "casgear.plots.bifurcation",
    "plot_lle": "casgear.plots.bifurcation",
    "plot_motion_map": "casgear.plots.bifurcation",
    "save_sweep_figures": "casgear.plots.bifurcation",
    "FIGURES": "casgear.plots.response",
    "Trace": "casgear.plots.response",
    "overview_figure": "casgear.plots.response",
    "phase_portrait_figure": "casgear.plots.response",
    "poincare_figure": "casgear.plots.response",
    "spectrum_figure": "casgear.plots.response",
    "time_history_figure": "casgear.plots.response",
    "stiffness_figure": "casgear.plots.stiffness",
    "plot_phase_portrait": "casgear.plots.trajectory",
    "plot_poincare": "casgear.plots.trajectory",
    "plot_time_history": "casgear.plots.trajectory",
    "ATTRACTOR_COLORS": "casgear.plots.basins",
    "plot_basins": "casgear.plots.basins",
    "plot_fractions": "casgear.plots.basins",
    "SPECIAL_STYLE": "casgear.plots.branches",
    "plot_branches": "casgear.plots.branches",
    "plot_codim2": "casgear.plots.branches",
})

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
    # basins of attraction
    "plot_basins",
    "plot_fractions",
    "ATTRACTOR_COLORS",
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
