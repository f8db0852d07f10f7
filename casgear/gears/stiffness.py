"""Time-varying mesh stiffness by the potential energy method (PEM): the public names, gathered.

The formulas, conventions, quadrature and references are in :mod:`casgear.gears.tooth`'s docstring
(and docs/stiffness.md); the TVMS representation (a mesh as a sum of single-pair curves) in
:mod:`casgear.gears.tvms` and :mod:`casgear.gears.pair`.

* :mod:`casgear.gears.tooth` -- one tooth (:class:`ToothModel`: the PEM
  integrals, Sainsot's foundation, the fit-range warning) and one tooth pair
  at given path positions (:func:`pair_compliances`);
* :mod:`casgear.gears.pair` -- one pair along its whole path of contact
  (:class:`PairCurve`), healthy or chipped (:func:`chip_plane_for`);
* :mod:`casgear.gears.tvms` -- every mesh of the planetary set over the
  fault period (:class:`PlanetaryTVMS`, :func:`planetary_tvms`) and the
  direct PEM evaluations (:func:`single_pair_stiffness`, :func:`healthy_tvms`);
* :mod:`casgear.gears.tvms_cache` -- the content-hashed on-disk cache of the
  pair curves (:func:`tvms_cache_key`);
* :mod:`casgear.gears.splines` -- piecewise cubics and Chebyshev series
  (how the curves are stored and evaluated);
* :mod:`casgear.gears.iso6336` -- the ISO 6336-1 method B check.
"""
from __future__ import annotations

from casgear.gears.iso6336 import ISO_C, iso6336_check, iso6336_stiffness
from casgear.gears.pair import PairCurve, chip_plane_for, chipped_curve
from casgear.gears.splines import (CHEBYSHEV_TOL, PiecewiseCubic, chebyshev_coefficients, chebyshev_eval,
                                   chebyshev_fit, chebyshev_truncate)
from casgear.gears.tooth import (RING_H_FI, SAINSOT, SAINSOT_RANGE, TERMS, FitRangeWarning, Material, ToothModel,
                                 fit_range_advice, pair_compliances, sainsot_coefficients, tooth_model)
from casgear.gears.tvms import PlanetaryTVMS, healthy_tvms, planetary_tvms, single_pair_stiffness
from casgear.gears.tvms_cache import TVMS_CACHE_VERSION, TVMS_SPEC_KEYS, _arrays_digest, tvms_cache_key

#: the former private name of :func:`casgear.gears.tooth.tooth_model` (benchmarks use it)
_tooth = tooth_model

__all__ = [
    "FitRangeWarning",
    "Material",
    "SAINSOT",
    "SAINSOT_RANGE",
    "RING_H_FI",
    "sainsot_coefficients",
    "fit_range_advice",
    "ToothModel",
    "tooth_model",
    "pair_compliances",
    "PairCurve",
    "PiecewiseCubic",
    "chipped_curve",
    "PlanetaryTVMS",
    "TERMS",
    "planetary_tvms",
    "single_pair_stiffness",
    "healthy_tvms",
    "iso6336_stiffness",
    "iso6336_check",
    "ISO_C",
    "chip_plane_for",
    "chebyshev_coefficients",
    "chebyshev_truncate",
    "chebyshev_fit",
    "chebyshev_eval",
    "CHEBYSHEV_TOL",
    "tvms_cache_key",
    "TVMS_SPEC_KEYS",
    "TVMS_CACHE_VERSION",
]
