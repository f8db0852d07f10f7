"""Gear geometry, mesh stiffness (potential energy method) and the tip chip.

Layer ``gears`` of DESIGN.md: imports only :mod:`casgear.spec`; knows
nothing about CasADi or the dynamics.

* :mod:`casgear.gears.geometry` -- involute geometry of external and internal
  spur gears and of the planetary set, contact ratios, mesh phasing;
* :mod:`casgear.gears.stiffness` -- single-pair stiffness and the TVMS of
  every mesh over the fault period (:class:`PlanetaryTVMS`), ISO 6336-1
  check;
* :mod:`casgear.gears.chip` -- exact geometry of the tip chip's fracture plane.

Conventions (mesh phase, tooth numbering, load angle, fillet foundation) are
in the module docstrings and in docs/stiffness.md.
"""
from casgear import _lazy_attributes

# name -> module: imported on first use (PEP 562), so importing the package is cheap
__getattr__, __dir__ = _lazy_attributes(__name__, {
    "ChipPlane": "casgear.gears.chip",
    "SectionProperties": "casgear.gears.chip",
    "healthy_sections": "casgear.gears.chip",
    "MeshGeometry": "casgear.gears.geometry",
    "PlanetarySet": "casgear.gears.geometry",
    "SpurGear": "casgear.gears.geometry",
    "external_gear": "casgear.gears.geometry",
    "internal_gear": "casgear.gears.geometry",
    "inv": "casgear.gears.geometry",
    "inv_inverse": "casgear.gears.geometry",
    "planetary_set": "casgear.gears.geometry",
    "TERMS": "casgear.gears.stiffness",
    "FitRangeWarning": "casgear.gears.stiffness",
    "Material": "casgear.gears.stiffness",
    "PairCurve": "casgear.gears.stiffness",
    "PlanetaryTVMS": "casgear.gears.stiffness",
    "ToothModel": "casgear.gears.stiffness",
    "chip_plane_for": "casgear.gears.stiffness",
    "healthy_tvms": "casgear.gears.stiffness",
    "iso6336_check": "casgear.gears.stiffness",
    "iso6336_stiffness": "casgear.gears.stiffness",
    "planetary_tvms": "casgear.gears.stiffness",
    "sainsot_coefficients": "casgear.gears.stiffness",
    "single_pair_stiffness": "casgear.gears.stiffness",
})

__all__ = [
    "ChipPlane",
    "SectionProperties",
    "healthy_sections",
    "MeshGeometry",
    "PlanetarySet",
    "SpurGear",
    "external_gear",
    "internal_gear",
    "inv",
    "inv_inverse",
    "planetary_set",
    "TERMS",
    "FitRangeWarning",
    "Material",
    "PairCurve",
    "PlanetaryTVMS",
    "ToothModel",
    "chip_plane_for",
    "healthy_tvms",
    "iso6336_check",
    "iso6336_stiffness",
    "planetary_tvms",
    "sainsot_coefficients",
    "single_pair_stiffness",
]
