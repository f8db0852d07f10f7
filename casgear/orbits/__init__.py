"""Periodic orbits, Floquet multipliers and continuation of any System.

The orbit layer sits below ``solve`` and ``dynamics`` in the data flow
(DESIGN.md): it imports them, never the gear layer or the planetary builder,
so a Duffing or Mathieu oscillator runs through the same code as the gearbox.

* :class:`PeriodicOrbit` -- an orbit, its monodromy and Floquet multipliers;
  conventions in :mod:`casgear.orbits.orbit` and docs/orbits.md.
* Method settings: :class:`Shooting`, :class:`MultipleShooting`,
  :class:`Collocation`.
"""
from casgear.orbits.orbit import (INSTABILITY_KINDS, METHODS, Collocation, MultipleShooting, PeriodicOrbit, Shooting,
                                  as_method, instability_kind, sort_multipliers)

__all__ = [
    "PeriodicOrbit",
    "Shooting",
    "MultipleShooting",
    "Collocation",
    "METHODS",
    "INSTABILITY_KINDS",
    "as_method",
    "instability_kind",
    "sort_multipliers",
]
