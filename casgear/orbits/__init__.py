"""Periodic orbits, Floquet multipliers and continuation of any System.

The orbit layer sits below ``solve`` and ``dynamics`` in the data flow
(DESIGN.md): it imports them, never the gear layer or the planetary builder,
so a Duffing or Mathieu oscillator runs through the same code as the gearbox.

* :class:`PeriodicOrbit` -- an orbit, its monodromy and Floquet multipliers;
  conventions in :mod:`casgear.orbits.orbit` and docs/orbits.md.
* Method settings: :class:`Shooting`, :class:`MultipleShooting`,
  :class:`Collocation`.
* :func:`find_orbit` -- the verb (shooting, multiple shooting; collocation
  when :mod:`casgear.orbits.collocation` is there), seeds
  :func:`seed_from_solution`, :func:`seed_from_sweep`, :func:`seed_from_static`.
* :mod:`casgear.orbits.floquet` -- multipliers of a product of segment
  Jacobians without losing the small ones.
* :func:`continuation` -- pseudo-arclength continuation of an orbit in any
  parameter: :class:`Branch`, :class:`SpecialPoint` (kinds
  :data:`SPECIAL_KINDS`), :class:`ContinuationSettings`; branch switching at
  period doublings (:func:`switch_period_doubling`, :func:`pd_cascade`);
  :func:`period1_branches` for a sweep's range (docs/continuation.md).
* :func:`continuation_2p` -- two-parameter continuation of a fold or a
  period doubling (:class:`Curve2p`).
"""
from casgear import _lazy_attributes

# name -> module: imported on first use (PEP 562), so importing the package is cheap
__getattr__, __dir__ = _lazy_attributes(__name__, {
    "INSTABILITY_KINDS": "casgear.orbits.orbit",
    "METHODS": "casgear.orbits.orbit",
    "Collocation": "casgear.orbits.orbit",
    "MultipleShooting": "casgear.orbits.orbit",
    "PeriodicOrbit": "casgear.orbits.orbit",
    "Shooting": "casgear.orbits.orbit",
    "as_method": "casgear.orbits.orbit",
    "instability_kind": "casgear.orbits.orbit",
    "sort_multipliers": "casgear.orbits.orbit",
    "find_orbit": "casgear.orbits.find",
    "is_autonomous": "casgear.orbits.find",
    "seed_from_solution": "casgear.orbits.find",
    "seed_from_static": "casgear.orbits.find",
    "seed_from_sweep": "casgear.orbits.find",
    "CODIM2_KINDS": "casgear.orbits.codim2",
    "Curve2p": "casgear.orbits.codim2",
    "continuation_2p": "casgear.orbits.codim2",
    "SPECIAL_KINDS": "casgear.orbits.branches",
    "Branch": "casgear.orbits.branches",
    "ContinuationSettings": "casgear.orbits.branches",
    "SpecialPoint": "casgear.orbits.branches",
    "continuation": "casgear.orbits.branches",
    "pd_cascade": "casgear.orbits.branches",
    "period1_branches": "casgear.orbits.branches",
    "switch_period_doubling": "casgear.orbits.branches",
})

__all__ = [
    "find_orbit",
    "is_autonomous",
    "seed_from_solution",
    "seed_from_sweep",
    "seed_from_static",
    "PeriodicOrbit",
    "Shooting",
    "MultipleShooting",
    "Collocation",
    "METHODS",
    "INSTABILITY_KINDS",
    "as_method",
    "instability_kind",
    "sort_multipliers",
    "continuation",
    "Branch",
    "SpecialPoint",
    "ContinuationSettings",
    "SPECIAL_KINDS",
    "switch_period_doubling",
    "pd_cascade",
    "period1_branches",
    "continuation_2p",
    "Curve2p",
    "CODIM2_KINDS",
]
