"""Time-varying mesh stiffness by the potential energy method (PEM).

Every tooth is a cantilever of variable section clamped at its root
(:mod:`casgear.gears.geometry` fixes the heights ``x``).  For a contact at
height ``d`` with half-thickness ``h`` and load angle ``alpha_1``::

    1/k_b = int_0^d [(d - x) cos a1 - (h - y_c(x)) sin a1]^2 / (E I_x) dx
    1/k_s = int_0^d 1.2 cos^2 a1 / (G A_x) dx
    1/k_a = int_0^d sin^2 a1 / (E A_x) dx
    k_h   = pi E L_c / (4 (1 - nu^2))
    1/k_f = cos^2 a1 / (E L_c) [L* (u_f/S_f)^2 + M* (u_f/S_f) + P* (1 + Q* tan^2 a1)]
    1/k_pair = 1/k_h + sum over both teeth (1/k_b + 1/k_s + 1/k_a + 1/k_f)

``A_x``, ``I_x`` and ``y_c`` are area, second moment about the centroid and
centroid offset (towards the loaded flank) of the section, ``2 h_x L``,
``(2 h_x)^3 L / 12`` and 0 for a healthy tooth; ``L_c`` is the length of the
contact line (``L`` when healthy).  Conventions decided here (docs/stiffness.md
gives the reasons):

* load angle ``a1 = alpha_c - psi(r_c)`` (external), ``alpha_c + psi(r_c)``
  (internal); ``alpha_c`` the profile pressure angle at the contact radius;
* the bending lever arm is taken about the centroid of what is left of the
  section: the radial load component acts at ``h - y_c(x)`` from the neutral
  axis (``y_c = 0`` healthy, so the healthy formula is Yang & Lin's/Tian's);
* ``E`` as given (no plane-strain ``E/(1 - nu^2)`` in the beam terms), shear
  coefficient 1.2, ``G = E / (2 (1 + nu))``;
* fillet foundation after Sainsot et al. (2004): ``u_f`` is the distance
  along the tooth centre line from the root circle to the point where the
  line of action crosses the centre line, ``u_f = d_root - h tan a1``;
  ``S_f = 2 r_f theta_f`` the root thickness, ``theta_f`` the half tooth
  angle where the generated fillet touches the root circle;
  ``h_fi = r_f / r_bore``.  A :class:`FitRangeWarning` is issued when
  ``h_fi`` or ``theta_f`` leave Sainsot's fitted range (1.4..7,
  0.01..0.12 rad);
* ring foundation: ``mesh.ring_foundation = 'none'`` (default) treats the rim
  as rigid (no foundation term); ``'sainsot'`` applies the external formula
  to the ring tooth with its own ``u_f``, ``S_f``, ``theta_f`` and ``h_fi =
  1.4``: the housing takes the place of the rigidly held bore, at the
  distance of the thinnest body of the fit (a rim of ``r_f (1 - 1/1.4) =
  0.29 r_f``).  No published formula exists for an internal gear and the rim
  is not part of the model; Sainsot's compliance grows with ``h_fi`` (the
  clamped bore moves away from the root), so this is the stiff end of what
  the formula can say;
* chipped tooth (:mod:`casgear.gears.chip`): exact clipped sections above
  the chip's lowest point, the contact line shortened in the Hertz and
  foundation terms (both proportional to ``L_c``), no load where no contact
  line is left (``k_pair = 0``).

Quadrature: Gauss-Legendre with ``numerics.quadrature_points`` nodes on each
smooth piece of the profile, in the profile's own parameter (the fillet's
generating angle, the involute's pressure angle), so the vertical tangent of
the fillet at the root and the square-root behaviour of the involute at the
base circle cost no accuracy.  The chip's contribution is added as a
separate integral over ``[x_a, d]``, so a zero-size chip gives the healthy
values bit for bit.

TVMS representation: a mesh is a sum of single-pair curves ``k_pair(u)``,
``u`` the path position in base pitches from the start of contact, each
supported exactly on ``[0, contact_ratio]`` and interpolated by cubic splines
on a fine grid (piecewise, with breakpoints where the chip enters or leaves
the contact), so ``k(phi)`` is exact at any phase and its jumps sit exactly
at the contact changes.

References
----------
Yang, D. C. H., Lin, J. Y. (1987). Hertzian damping, tooth friction and
bending elasticity in gear impact dynamics. J. Mech. Transm. Autom. Des. 109.
Tian, X. (2004). Dynamic simulation for system response of gearbox including
localized gear faults. MSc thesis, University of Alberta.
Sainsot, P., Velex, P., Duverger, O. (2004). Contribution of gear body to
tooth deflections - a new bidimensional analytical formula. J. Mech. Des.
126(4), 748-752.
ISO 6336-1:2006, section 9 (method B single and mesh stiffness).

Modules, one concept each (this module gathers their public names; import
from here or from :mod:`casgear.gears`):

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
