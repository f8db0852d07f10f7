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
from casgear.orbits.orbit import (INSTABILITY_KINDS, METHODS, Collocation, MultipleShooting, PeriodicOrbit, Shooting,
                                  as_method, instability_kind, sort_multipliers)
from casgear.orbits.find import find_orbit, is_autonomous, seed_from_solution, seed_from_static, seed_from_sweep
from casgear.orbits.codim2 import CODIM2_KINDS, Curve2p, continuation_2p
from casgear.orbits.branches import (SPECIAL_KINDS, Branch, ContinuationSettings, SpecialPoint, continuation,
                                         pd_cascade, period1_branches, switch_period_doubling)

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
