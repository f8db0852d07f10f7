"""Figures of periodic orbits and their Floquet multipliers.

Reserved for the orbit layer's figures (``plot_orbit``, ``plot_multipliers``),
written in parallel as ``casgear/plots_orbits.py``: at merge its functions
move here, follow the package's conventions (``plot_*(result, ax=None)``
returning the figure, :func:`casgear.plots.save_figure` to write) and are
re-exported from :mod:`casgear.plots`.
"""
from __future__ import annotations

__all__: list[str] = []
