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
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from casgear.gears.chip import ChipPlane, healthy_sections
from casgear.gears.geometry import MeshGeometry, PlanetarySet, SpurGear, planetary_set
from casgear.spec import ModelSpec, SpecError


# scipy.interpolate, scipy.optimize and pandas cost about two seconds of start-up
# together: imported on first use (a cached TVMS needs no root and no table).
def brentq(f, a, b, **kw):
    """:func:`scipy.optimize.brentq`, imported on first use."""
    from scipy.optimize import brentq as _brentq

    return _brentq(f, a, b, **kw)


def _cubic_spline():
    from scipy.interpolate import CubicSpline

    return CubicSpline


class PiecewiseCubic:
    """A cubic spline in scipy's piecewise-polynomial form, evaluated and
    integrated with numpy alone, bit for bit as :class:`scipy.interpolate.PPoly`
    does it (same interval search, same Horner order, same antiderivative
    sum; tested against scipy).

    Why: the pair curves are fitted once with :class:`scipy.interpolate.CubicSpline`
    and then only evaluated; loading them from the TVMS cache must not import
    scipy.interpolate (with scipy.optimize and scipy.special it costs about
    as much as the whole rest of a command's start-up).

    Parameters
    ----------
    c : ndarray (4, n, ...)
        Coefficients of ``(u - x_j)^3 .. (u - x_j)^0`` on piece ``j``.
    x : ndarray (n + 1,)
        Knots, increasing.
    axis : int
        Where the interpolation axis goes in the result (scipy's ``axis``).
    """

    __slots__ = ("c", "x", "axis")
    #: as scipy's ``extrapolate=True``: the end pieces continue beyond the knots
    extrapolate = True

    def __init__(self, c, x, axis: int = 0):
        self.c = np.asarray(c, dtype=float)
        self.x = np.asarray(x, dtype=float)
        self.axis = int(axis)

    @classmethod
    def from_spline(cls, sp) -> "PiecewiseCubic":
        """The same polynomial as a fitted scipy ``CubicSpline``/``PPoly``."""
        return cls(sp.c, sp.x, sp.axis)

    def __getstate__(self):
        return (self.c, self.x, self.axis)

    def __setstate__(self, state):
        self.c, self.x, self.axis = state

    def _interval(self, u: np.ndarray) -> np.ndarray:
        return np.clip(np.searchsorted(self.x, u, side="right") - 1, 0, self.x.size - 2)

    def __call__(self, u) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        shape = u.shape
        uf = u.ravel()
        i = self._interval(uf)
        s = uf - self.x[i]
        c = self.c[:, i]
        if c.ndim > 2:
            s = s.reshape(s.shape + (1,) * (c.ndim - 2))
        # scipy's evaluate_poly1: res = c3 + c2 s + c1 s^2 + c0 s^3, left to right, z = s, s s, (s s) s
        z = s
        res = c[3] + c[2] * z
        z = z * s
        res = res + c[1] * z
        z = z * s
        res = res + c[0] * z
        res = res.reshape(shape + self.c.shape[2:])
        if self.axis and self.c.ndim > 2 and len(shape):
            res = np.moveaxis(res, list(range(len(shape))), list(range(self.axis, self.axis + len(shape))))
        return res

    def _antiderivative(self, s: float, ip: int):
        res = 0.0
        z = s
        for kp in range(4):
            res = res + self.c[3 - kp, ip] * z * (1.0 / (kp + 1))
            if kp < 3:
                z = z * s
        return res

    def integrate(self, a: float, b: float):
        """``int_a^b`` of the spline (extrapolated beyond the knots), as
        ``PPoly.integrate``: the sum over the pieces of the local
        antiderivative's differences."""
        sign = 1.0
        if b < a:
            a, b, sign = b, a, -1.0
        x = self.x
        i0, i1 = (int(v) for v in self._interval(np.array([a, b], dtype=float)))
        tot = 0.0
        for ip in range(i0, i1 + 1):
            va = self._antiderivative(b - x[ip] if ip == i1 else x[ip + 1] - x[ip], ip)
            vb = self._antiderivative(a - x[ip] if ip == i0 else 0.0, ip)
            tot = tot + (va - vb)
        return sign * tot

__all__ = [
    "FitRangeWarning",
    "Material",
    "SAINSOT",
    "sainsot_coefficients",
    "ToothModel",
    "PairCurve",
    "PlanetaryTVMS",
    "TERMS",
    "planetary_tvms",
    "single_pair_stiffness",
    "healthy_tvms",
    "iso6336_stiffness",
    "iso6336_check",
    "chip_plane_for",
    "chebyshev_coefficients",
    "chebyshev_fit",
    "chebyshev_eval",
    "CHEBYSHEV_TOL",
    "tvms_cache_key",
    "TVMS_SPEC_KEYS",
]


class FitRangeWarning(UserWarning):
    """A fitted formula (Sainsot's fillet foundation) is used outside the
    range of its fit."""


@dataclass(frozen=True)
class Material:
    """Isotropic elastic material: Young's modulus E (Pa), Poisson's ratio nu."""

    E: float
    nu: float

    @property
    def G(self) -> float:
        """Shear modulus ``E / (2 (1 + nu))`` (Pa)."""
        return self.E / (2.0 * (1.0 + self.nu))

    def hertz(self, contact_length):
        """``pi E L_c / (4 (1 - nu^2))`` (N/m): Yang & Lin's line-contact
        stiffness for two equal materials."""
        return math.pi * self.E * np.asarray(contact_length, dtype=float) / (4.0 * (1.0 - self.nu ** 2))


#: Sainsot et al. (2004) coefficients (A, B, C, D, E, F) of
#: ``X* = A/theta_f^2 + B h_fi^2 + C h_fi/theta_f + D/theta_f + E h_fi + F``.
SAINSOT: dict[str, tuple[float, float, float, float, float, float]] = {
    "L": (-5.574e-5, -1.9986e-3, -2.3015e-4, 4.7702e-3, 0.0271, 6.8045),
    "M": (60.111e-5, 28.100e-3, -83.431e-4, -9.9256e-3, 0.1624, 0.9086),
    "P": (-50.952e-5, 185.50e-3, 0.0538e-4, 53.300e-3, 0.2895, 0.9236),
    "Q": (-6.2042e-5, 9.0889e-3, -4.0964e-4, 7.8297e-3, -0.1472, 0.6904),
}
SAINSOT_RANGE = {"h_fi": (1.4, 7.0), "theta_f": (0.01, 0.12)}
#: ``h_fi`` used for the ring with ``mesh.ring_foundation = 'sainsot'`` (see the module docstring).
RING_H_FI = 1.4

#: Names of the compliance terms of a pair (m/N), in the order of the tables.
TERMS = ("hertz", "bending_planet", "shear_planet", "axial_planet", "foundation_planet",
         "bending_mate", "shear_mate", "axial_mate", "foundation_mate")


def sainsot_coefficients(h_fi: float, theta_f: float) -> dict[str, float]:
    """L*, M*, P*, Q* of Sainsot's fillet-foundation formula.

    Parameters
    ----------
    h_fi : float
        ``r_f / r_int`` (root radius over bore radius) (-).
    theta_f : float
        Half tooth angle at the root circle (rad).
    """
    out = {}
    for k, (A, B, C, D, E, F) in SAINSOT.items():
        out[k] = A / theta_f ** 2 + B * h_fi ** 2 + C * h_fi / theta_f + D / theta_f + E * h_fi + F
    return out


# ---------------------------------------------------------------------------
# one tooth
# ---------------------------------------------------------------------------

class ToothModel:
    """Potential-energy compliances of one tooth of a gear.

    Parameters
    ----------
    gear : SpurGear
    material : Material
    face_width : float
        L (m).
    n_quad : int
        Gauss-Legendre nodes per smooth piece of the profile.
    foundation : {"sainsot", "none"}
        Fillet-foundation term.
    h_fi : float, optional
        Override of ``r_f / r_bore`` (the ring's 'sainsot' option uses
        :data:`RING_H_FI`).
    chip : ChipPlane or None
        Tip chip on this tooth (loaded flank at ``+y``).
    chip_side : {+1, -1}
        +1 when the loaded flank of this mesh is the chipped flank, -1 for
        the opposite flank (a chipped planet tooth in the ring mesh).
    warn : bool
        Issue :class:`FitRangeWarning` outside Sainsot's range.
    """

    def __init__(self, gear: SpurGear, material: Material, face_width: float, n_quad: int, *,
                 foundation: str = "sainsot", h_fi: float | None = None, chip: ChipPlane | None = None,
                 chip_side: int = 1, warn: bool = True):
        self.gear, self.material, self.L = gear, material, float(face_width)
        self.n_quad = int(n_quad)
        self.t, self.w = np.polynomial.legendre.leggauss(self.n_quad)
        self.chip, self.chip_side = chip, int(chip_side)
        self.foundation = foundation
        self.theta_f = gear.theta_f
        if foundation == "sainsot":
            self.h_fi = _sainsot_h_fi(gear, h_fi)
            self.coef = sainsot_coefficients(self.h_fi, self.theta_f)
            if warn:
                _warn_fit_range(gear, self.h_fi, self.theta_f, stacklevel=4)
        elif foundation == "none":
            self.h_fi, self.coef = None, None
        else:
            raise SpecError(f"foundation = {foundation!r}: must be 'sainsot' or 'none'")
        # Fixed fillet nodes (external gears): from the clamp x = 0 to the form point.
        if not gear.internal:
            p0, p1 = gear.phi_clamp, gear._phi_form
            self._fillet_nodes = self._fillet(p0, p1)
            self.a_form = math.acos(min(1.0, gear.r_b / gear.r_form))
        else:
            self._fillet_nodes = None
            self.a_root = math.acos(gear.r_b / gear.r_f)
        self.d_root_offset = (gear.r_f - gear.X_clamp) if gear.internal else 0.0

    # --- nodes ------------------------------------------------------------
    def _fillet(self, p0: float, p1: float):
        """Nodes (x, h, weight dx) on the fillet between generating angles
        p0 (lower, x smaller) and p1."""
        g = self.gear
        p = 0.5 * (p0 + p1) + 0.5 * (p1 - p0) * self.t
        X, Y, dX, _ = g.fillet(p)
        return g.height(X), Y, 0.5 * (p1 - p0) * self.w * dX

    def _involute(self, a0, a1):
        """Nodes on the involute between pressure angles a0 and a1 (arrays
        of shape (M,)), weights ``|dx|`` positive; shape (M, n)."""
        g = self.gear
        a0 = np.asarray(a0, dtype=float)[:, None]
        a1 = np.asarray(a1, dtype=float)[:, None]
        a = 0.5 * (a0 + a1) + 0.5 * (a1 - a0) * self.t[None, :]
        X, Y, dX, _ = g.involute(a)
        x = g.height(X)
        wdx = np.abs(0.5 * (a1 - a0) * self.w[None, :] * dX)
        return x, Y, wdx

    def nodes(self, alpha_c: np.ndarray):
        """Quadrature nodes covering the tooth from its clamp (x = 0) to the
        contacts at pressure angles ``alpha_c`` (M,): (x, h, w) of shape (M, K)."""
        M = alpha_c.size
        g = self.gear
        if g.internal:
            return self._involute(np.full(M, self.a_root), alpha_c)
        xf, hf, wf = self._fillet_nodes
        xi, hi, wi = self._involute(np.full(M, self.a_form), alpha_c)
        tile = lambda v: np.broadcast_to(v, (M, v.size))
        return (np.concatenate([tile(xf), xi], axis=1), np.concatenate([tile(hf), hi], axis=1),
                np.concatenate([tile(wf), wi], axis=1))

    def _alpha_at_height(self, x: float) -> float | None:
        """Pressure angle of the involute point at height x (None when x is
        on the fillet)."""
        g = self.gear
        f = lambda a: float(g.height(g.involute(a)[0])) - x
        if g.internal:
            lo, hi = math.acos(g.r_b / g.r_a), self.a_root  # x decreases with a
            return brentq(f, lo, hi, xtol=1e-15) if f(lo) * f(hi) < 0 else (lo if f(lo) <= 0 else hi)
        lo, hi = self.a_form, math.acos(g.r_b / g.r_a)
        if f(lo) >= 0:
            return None
        return brentq(f, lo, hi, xtol=1e-15) if f(hi) > 0 else hi

    def chip_nodes(self, alpha_c: np.ndarray, x_lo: float):
        """Nodes covering ``[x_lo, d]`` for contacts above x_lo."""
        M = alpha_c.size
        g = self.gear
        a_lo = self._alpha_at_height(x_lo)
        if a_lo is not None:
            return self._involute(np.full(M, a_lo), alpha_c)
        # x_lo on the fillet (external): fillet part from x_lo to the form point plus the involute
        f = lambda p: float(g.height(g.fillet(p)[0])) - x_lo
        p_lo = brentq(f, g._phi_form, g.phi_clamp, xtol=1e-15)
        xf, hf, wf = self._fillet(p_lo, g._phi_form)
        xi, hi, wi = self._involute(np.full(M, self.a_form), alpha_c)
        tile = lambda v: np.broadcast_to(v, (M, v.size))
        return (np.concatenate([tile(xf), xi], axis=1), np.concatenate([tile(hf), hi], axis=1),
                np.concatenate([tile(wf), wi], axis=1))

    # --- integrals ----------------------------------------------------------
    @staticmethod
    def _beam(x, h, w, area, y_c, inertia, d, hc, a1, E, G):
        ca, sa = np.cos(a1)[:, None], np.sin(a1)[:, None]
        arm = (d[:, None] - x) * ca - (hc[:, None] - y_c) * sa
        cb = np.sum(w * arm * arm / (E * inertia), axis=1)
        cs = np.sum(w * 1.2 * ca * ca / (G * area), axis=1)
        cax = np.sum(w * sa * sa / (E * area), axis=1)
        return cb, cs, cax

    def compliances(self, roll) -> dict[str, np.ndarray]:
        """Compliance terms (m/N) of this tooth for contacts at roll lengths
        ``roll`` (m) on its involute.

        Returns
        -------
        dict
            ``bending``, ``shear``, ``axial``, ``foundation`` (m/N) and
            ``contact_length`` (m); terms are ``inf`` where the contact
            length is zero.
        """
        g, L, E, G = self.gear, self.L, self.material.E, self.material.G
        roll = np.atleast_1d(np.asarray(roll, dtype=float))
        cp = g.contact_point(roll)
        d, hc, a1, ac = cp["d"], cp["h"], cp["alpha_1"], cp["alpha_c"]
        x, h, w = self.nodes(ac)
        area, y_c, inertia = healthy_sections(h, L)
        cb, cs, cax = self._beam(x, h, w, area, y_c, inertia, d, hc, a1, E, G)
        lc = np.full(roll.shape, L)
        if self.chip is not None:
            above = d > self.chip.x_min
            if np.any(above):
                xc, hcn, wc = self.chip_nodes(ac[above], self.chip.x_min)
                A0, y0, I0 = healthy_sections(hcn, L)
                A1, y1, I1 = self.chip.sections(xc, hcn, L)
                y1 = self.chip_side * y1
                args = (d[above], hc[above], a1[above], E, G)
                b1, s1, x1 = self._beam(xc, hcn, wc, A1, y1, I1, *args)
                b0, s0, x0 = self._beam(xc, hcn, wc, A0, y0, I0, *args)
                # the chip's own correction on its own nodes: exact zero for a healthy section
                cb[above] += b1 - b0
                cs[above] += s1 - s0
                cax[above] += x1 - x0
            if self.chip_side > 0:
                lc = self.chip.contact_length(d, hc, L)
        cf = self.foundation_compliance(d, hc, a1, lc)
        out = {"bending": cb, "shear": cs, "axial": cax, "foundation": cf, "contact_length": lc}
        dead = lc <= 0.0
        if np.any(dead):
            for k in ("bending", "shear", "axial", "foundation"):
                out[k] = np.where(dead, np.inf, out[k])
        return out

    def foundation_compliance(self, d, hc, a1, contact_length):
        """Sainsot's fillet-foundation compliance (m/N), 0 for 'none'."""
        if self.coef is None:
            return np.zeros_like(np.asarray(d, dtype=float))
        g = self.gear
        uf = d + self.d_root_offset - hc * np.tan(a1)
        Sf = 2.0 * g.r_f * self.theta_f
        q = uf / Sf
        c = self.coef
        lc = np.asarray(contact_length, dtype=float)
        with np.errstate(divide="ignore"):
            return np.cos(a1) ** 2 / (self.material.E * lc) * (c["L"] * q * q + c["M"] * q + c["P"] * (1.0 + c["Q"] * np.tan(a1) ** 2))


# ---------------------------------------------------------------------------
# one tooth pair along the path of contact
# ---------------------------------------------------------------------------

def pair_compliances(mesh: MeshGeometry, planet: ToothModel, mate: ToothModel, u) -> dict[str, np.ndarray]:
    """Compliance terms (m/N, keys :data:`TERMS`) and stiffness ``k`` (N/m)
    of one tooth pair at path positions ``u`` (base pitches from the start of
    contact)."""
    u = np.atleast_1d(np.asarray(u, dtype=float))
    rp, rm = mesh.rolls(u)
    cp, cm = planet.compliances(rp), mate.compliances(rm)
    lc = np.minimum(cp["contact_length"], cm["contact_length"])
    # Both teeth carry the load on the same (possibly shortened) contact line:
    # Sainsot's foundation compliance scales as 1/(E L_c) for the healthy mate
    # too, not only for the chipped tooth (scale is exactly 1 for healthy pairs).
    for c in (cp, cm):
        with np.errstate(divide="ignore", invalid="ignore"):
            scale = np.where(lc > 0.0, c["contact_length"] / np.where(lc > 0.0, lc, 1.0), 1.0)
        c["foundation"] = c["foundation"] * scale
    with np.errstate(divide="ignore"):
        ch = 1.0 / planet.material.hertz(lc)
    out = {"hertz": ch}
    for k in ("bending", "shear", "axial", "foundation"):
        out[f"{k}_planet"] = cp[k]
        out[f"{k}_mate"] = cm[k]
    total = sum(out[t] for t in TERMS)
    with np.errstate(divide="ignore"):
        out["k"] = np.where(np.isfinite(total), 1.0 / total, 0.0)
    out["contact_length"] = lc
    return out


def chebyshev_coefficients(values: np.ndarray) -> np.ndarray:
    """Chebyshev coefficients of the polynomial interpolating ``values`` at the
    Chebyshev-Lobatto points ``t_j = -cos(pi j / n)``, ``j = 0..n`` (increasing
    in ``[-1, 1]``): ``p(t) = sum_k c_k T_k(t)``, exact for degree ``<= n``.

    A discrete cosine transform of type I (O(n^2) here; ``n`` is a few hundred
    at most).
    """
    v = np.asarray(values, dtype=float)
    n = v.size - 1
    if n < 1:
        return v.copy()
    # t_j = -cos(pi j/n) = cos(pi (n - j)/n): reverse to the usual DCT-I order
    f = v[::-1]
    j = np.arange(n + 1)
    w = np.ones(n + 1)
    w[0] = w[-1] = 0.5
    c = (2.0 / n) * (np.cos(np.pi * np.outer(j, j) / n) @ (w * f))
    c[0] *= 0.5
    c[-1] *= 0.5
    return c


def chebyshev_truncate(c: np.ndarray, scale: float, tol: float) -> np.ndarray:
    """``c`` without its trailing coefficients below ``tol * scale`` (at least one kept)."""
    c = np.asarray(c, dtype=float)
    big = np.nonzero(np.abs(c) > tol * scale)[0]
    return c[:(int(big[-1]) + 1 if big.size else 1)].copy()


def chebyshev_fit(f, a: float, b: float, *, scale: float, tol: float = 1e-14, n0: int = 32,
                  n_max: int = 1024) -> np.ndarray:
    """Chebyshev series of ``f`` on ``[a, b]`` (in ``t = (2u - a - b)/(b - a)``),
    by interpolation at ``n + 1`` Chebyshev-Lobatto points, ``n`` doubled from
    ``n0`` until the last eighth of the coefficients is below ``tol * scale``;
    truncated at ``tol * scale``."""
    n = int(n0)
    while True:
        u = a + 0.5 * (b - a) * (1.0 - np.cos(np.pi * np.arange(n + 1) / n))
        c = chebyshev_coefficients(np.asarray(f(u), dtype=float))
        if np.max(np.abs(c[-(n // 8 + 1):])) <= tol * scale or 2 * n > n_max:
            return chebyshev_truncate(c, scale, tol)
        n *= 2


def chebyshev_eval(c: np.ndarray, a: float, b: float, u) -> np.ndarray:
    """Evaluate the Chebyshev series ``c`` on ``[a, b]`` at ``u`` (numpy)."""
    t = (2.0 * np.asarray(u, dtype=float) - (a + b)) / (b - a)
    return np.polynomial.chebyshev.chebval(t, c)


#: Truncation tolerance of the Chebyshev series of the pair curves, relative to
#: the curve's maximum: the series then agree with the PEM values they
#: interpolate to ~1e-14 of the maximum (docs/stiffness.md).
CHEBYSHEV_TOL = 1e-14


class PairCurve:
    """Stiffness of one tooth pair along its path of contact, exact support.

    ``k(u)`` (N/m) for ``u`` in base pitches from the start of contact:
    cubic splines on segments ``[b_j, b_{j+1}]`` of ``[0, contact_ratio]``
    (a segment may be identically zero: no contact line left), 0 outside.
    The fractions ``k c_t`` of the pair compliance due to each term of
    :data:`TERMS` are splined alongside (for tables).

    Parameters
    ----------
    breaks : sequence of float
        Segment edges, ``0 = b_0 < ... < b_n = contact_ratio``.
    segments : list
        Per segment ``None`` (zero) or ``(k_spline, terms_spline)``.
    """

    def __init__(self, breaks: Sequence[float], segments: list):
        self.breaks = np.asarray(breaks, dtype=float)
        self.segments = list(segments)
        self.support = float(self.breaks[-1])

    @classmethod
    def tabulate(cls, mesh: MeshGeometry, planet: ToothModel, mate: ToothModel, breaks: Sequence[float],
                 nodes_per_segment: int = 160, zero: Sequence[bool] | None = None,
                 reuse: "PairCurve | None" = None, reuse_from: float | None = None) -> "PairCurve":
        """Evaluate the PEM on each segment and spline it.

        Parameters
        ----------
        breaks : edges of the segments (base pitches).
        nodes_per_segment : spline nodes per segment (Chebyshev-Lobatto).
        zero : per segment, True where the pair carries no load.
        reuse, reuse_from : a healthy curve whose splines are used unchanged
            for ``u >= reuse_from`` (bitwise healthy there).
        """
        breaks = list(breaks)
        zero = [False] * (len(breaks) - 1) if zero is None else list(zero)
        segs = []
        for j in range(len(breaks) - 1):
            a, b = breaks[j], breaks[j + 1]
            if zero[j]:
                segs.append(None)
                continue
            if reuse is not None and reuse_from is not None and a >= reuse_from - 1e-15:
                segs.append(reuse.segments[0])
                continue
            n = nodes_per_segment
            s = 0.5 * (1 - np.cos(np.pi * np.arange(n + 1) / n))
            u = a + (b - a) * s
            c = pair_compliances(mesh, planet, mate, u)
            CubicSpline = _cubic_spline()
            ks = CubicSpline(u, c["k"])
            # fractions k c_t of the pair's compliance: bounded (they add up to 1), unlike c_t
            # itself, which grows without bound where the contact line vanishes
            with np.errstate(invalid="ignore"):
                fr = np.stack([np.where(c["k"] > 0, c["k"] * c[t], 0.0) for t in TERMS], axis=0)
            ts = CubicSpline(u, fr, axis=1)
            segs.append((PiecewiseCubic.from_spline(ks), PiecewiseCubic.from_spline(ts)))
        return cls(breaks, segs)

    def __call__(self, u) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        out = np.zeros(u.shape)
        b = self.breaks
        if len(self.segments) == 1:
            m = (u >= b[0]) & (u <= b[1])
            if np.any(m):
                out[m] = self.segments[0][0](u[m])
            return out
        for j, seg in enumerate(self.segments):
            m = (u >= b[j]) & ((u < b[j + 1]) if j < len(self.segments) - 1 else (u <= b[j + 1]))
            if seg is not None and np.any(m):
                out[m] = seg[0](u[m])
        return out

    def fractions(self, u) -> np.ndarray:
        """Fractions ``k c_t`` (len(TERMS), len(u)) of the pair compliance
        due to each term (they add up to 1); 0 outside the support and where
        the pair carries no load."""
        u = np.atleast_1d(np.asarray(u, dtype=float))
        out = np.zeros((len(TERMS), u.size))
        b = self.breaks
        for j, seg in enumerate(self.segments):
            m = (u >= b[j]) & ((u < b[j + 1]) if j < len(self.segments) - 1 else (u <= b[j + 1]))
            if seg is not None and np.any(m):
                out[:, m] = seg[1](u[m])
        return out

    def integral(self) -> float:
        """``int k(u) du`` over the support (N/m times cycles): the mean
        stiffness this pair adds to one mesh cycle."""
        total = 0.0
        for j, seg in enumerate(self.segments):
            if seg is not None:
                total += float(seg[0].integrate(self.breaks[j], self.breaks[j + 1]))
        return total

    def chebyshev(self, tol: float = CHEBYSHEV_TOL) -> list:
        """The smooth pieces of ``k(u)`` as Chebyshev series (for symbolic and
        compiled evaluation; ``__call__`` stays the spline).

        Each segment's spline was built on the Chebyshev-Lobatto points of
        its own domain (:meth:`tabulate`), so the polynomial interpolating
        the PEM values at exactly those points is the natural smooth
        representation: its coefficients fall to ~1e-15 of the maximum by
        degree ~30 (the PEM is analytic along a segment), and it is closer
        to the PEM than the cubic spline is (docs/stiffness.md, "Chebyshev
        form").

        Parameters
        ----------
        tol : float
            Trailing coefficients below ``tol`` times the curve's largest
            node value are dropped.

        Returns
        -------
        list
            Per segment ``j`` (on ``[breaks[j], breaks[j + 1]]``) ``None``
            (no load) or ``(a, b, c)``: the series ``sum_k c_k T_k(t)``,
            ``t = (2u - a - b)/(b - a)``, on the domain ``[a, b]`` of the
            segment's spline (wider than the segment where the chipped curve
            reuses the healthy spline).
        """
        key = float(tol)
        cache = self.__dict__.setdefault("_chebyshev_cache", {})
        if key in cache:
            return cache[key]
        out = []
        for seg in self.segments:
            if seg is None:
                out.append(None)
                continue
            cs = seg[0]
            a, b = float(cs.x[0]), float(cs.x[-1])
            n = cs.x.size - 1
            y = cs(cs.x)  # at its own knots: the PEM values the spline interpolates
            # truncation relative to the segment's own values, so that a segment shared with
            # the healthy curve gets exactly the healthy coefficients
            scale = float(np.max(np.abs(y))) or 1.0
            lobatto = a + 0.5 * (b - a) * (1.0 - np.cos(np.pi * np.arange(n + 1) / n))
            if n >= 1 and np.allclose(cs.x, lobatto, rtol=0.0, atol=1e-12 * (b - a)):
                c = chebyshev_truncate(chebyshev_coefficients(y), scale, tol)
            else:  # knots of some other layout: fit the spline itself
                c = chebyshev_fit(cs, a, b, scale=scale, tol=tol)
            out.append((a, b, c))
        cache[key] = out
        return out

    def __getstate__(self):
        # the Chebyshev cache is derived data: never pickled
        return {k: v for k, v in self.__dict__.items() if k != "_chebyshev_cache"}


# ---------------------------------------------------------------------------
# the planetary set
# ---------------------------------------------------------------------------

def chip_plane_for(gear: SpurGear, spec: ModelSpec) -> ChipPlane | None:
    """The chip plane of the model's [fault] on ``gear``'s tooth coordinates.

    Point A is on the loaded flank ``fault.depth_mm`` radially below the tip
    circle at the end face; the tip corner of the flank gives ``x_tip``,
    ``h_tip``.  None for a zero-size chip.
    """
    f = spec.values["fault"]
    L = spec.get("gears.face_width")
    depth = f["depth"]
    r_A = gear.r_a - depth
    if r_A <= gear.r_f:
        raise SpecError(f"fault.depth_mm = {depth * 1e3:g} (mm): the chip reaches the {gear.name}'s root circle "
                        f"(tip to root {(gear.r_a - gear.r_f) * 1e3:.4f} mm)")
    x_a, h_a = gear.point_at_radius(r_A)
    x_tip, h_tip = gear.tip_point
    if depth == 0.0:
        x_a, h_a = x_tip, h_tip
    width = f["width"]
    return ChipPlane.from_dimensions(x_a=x_a, h_a=h_a, x_tip=x_tip, h_tip=h_tip, length=f["length"],
                                     width=width, face_width=L)


@dataclass
class _Fault:
    gear: str            # "sun" | "planet"
    planet: int          # 0-based planet index (planet chip)
    tooth: int
    plane: ChipPlane | None


class PlanetaryTVMS:
    """Mesh stiffness of every mesh of the planetary set over the fault period.

    Build with :func:`planetary_tvms`.  Picklable (numpy arrays and scipy
    splines only).

    Attributes
    ----------
    n_planets : int
    period_cycles : int
        Excitation period in mesh cycles: 1 healthy, ``z_s`` with a chipped
        sun tooth, ``z_p`` with a chipped planet tooth.
    k_ref : float
        Healthy mean sun-planet mesh stiffness (N/m): defines ``w_n``.
    mean_sun_planet, mean_ring_planet : float
        Mean over the period and over the planets (N/m).
    contact_ratio_sun_planet, contact_ratio_ring_planet : float
    phase_sun_planet, phase_ring_planet : ndarray (N,)
        Mesh phases (cycles): ``k_sp_i(phi) = K_sp(phi + phase_sun_planet[i])``
        with ``K_sp`` the healthy reference mesh in which a pair starts
        contact at every integer ``phi``; the static transmission error of
        mesh i is phased the same way, ``e_i = e_a sin(2 pi (phi + phase_i) + phi_0)``.
    geometry : PlanetarySet
    pair_sun_planet, pair_ring_planet : PairCurve
        Healthy single-pair curves.
    chipped_sun_planet, chipped_ring_planet : PairCurve or None
        The chipped pair's curve on the mesh that carries it.
    """

    def __init__(self, geometry: PlanetarySet, pair_sp: PairCurve, pair_rp: PairCurve, *,
                 fault: _Fault | None = None, chip_sp: PairCurve | None = None, chip_rp: PairCurve | None = None,
                 points_per_cycle: int = 256, spec_hash: str = ""):
        self.geometry = geometry
        self.n_planets = geometry.n_planets
        self.pair_sun_planet, self.pair_ring_planet = pair_sp, pair_rp
        self.chipped_sun_planet, self.chipped_ring_planet = chip_sp, chip_rp
        self.fault = fault
        self.points_per_cycle = int(points_per_cycle)
        self.spec_hash = spec_hash
        if fault is None:
            self.period_cycles = 1
        else:
            self.period_cycles = geometry.sun.z if fault.gear == "sun" else geometry.planet.z
        self.phase_sun_planet = geometry.phase_sun_planet.copy()
        self.phase_ring_planet = geometry.phase_ring_planet.copy()
        self.contact_ratio_sun_planet = geometry.sun_planet.contact_ratio
        self.contact_ratio_ring_planet = geometry.ring_planet.contact_ratio
        self._eps = {"sun_planet": pair_sp.support, "ring_planet": pair_rp.support}
        i_sp, i_rp = pair_sp.integral(), pair_rp.integral()
        self.k_ref = i_sp
        self.healthy_mean_ring_planet = i_rp
        P, N = self.period_cycles, self.n_planets
        d_sp = (chip_sp.integral() - i_sp) if chip_sp is not None else 0.0
        d_rp = (chip_rp.integral() - i_rp) if chip_rp is not None else 0.0
        # planets seeing the chipped pair once per period
        n_sp = N if (fault is not None and fault.gear == "sun") else (1 if chip_sp is not None else 0)
        n_rp = 1 if chip_rp is not None else 0
        self.mean_sun_planet = i_sp + d_sp * n_sp / (N * P)
        self.mean_ring_planet = i_rp + d_rp * n_rp / (N * P)

    # --- evaluation ---------------------------------------------------------
    def _chip_rule(self, kind: str, i: int):
        """(curve, offset, modulus) such that pair J is chipped iff
        ``(J - offset) % modulus == 0``; None if this mesh has no chipped pair."""
        f = self.fault
        if f is None:
            return None
        geo = self.geometry
        if f.gear == "sun" and kind == "sun_planet" and self.chipped_sun_planet is not None:
            return self.chipped_sun_planet, geo.sun_tooth_offset(i) + f.tooth, geo.sun.z
        if f.gear == "planet" and i == f.planet:
            if kind == "sun_planet" and self.chipped_sun_planet is not None:
                return self.chipped_sun_planet, f.tooth, geo.planet.z
            if kind == "ring_planet" and self.chipped_ring_planet is not None:
                return self.chipped_ring_planet, f.tooth - geo.ring_tooth_offset(i), geo.planet.z
        return None

    def _pairs(self, kind: str, i: int, phi):
        """Yield (u, J) of every pair that may be in contact: u (path
        position) and J (integer pair index) arrays."""
        phase = (self.phase_sun_planet if kind == "sun_planet" else self.phase_ring_planet)[i]
        phi = np.asarray(phi, dtype=float)
        # the position in the pair depends on phi mod 1 only, computed the same way whatever the
        # period (a zero-size chip then gives the healthy values bit for bit); the pair index
        # J = floor(phi + phase) is assembled from integers
        n = np.floor(phi)
        v = (phi - n) + phase
        f = np.floor(v)
        u0 = v - f
        J0 = n.astype(np.int64) + f.astype(np.int64)
        for m in range(int(math.ceil(self._eps[kind])) + 1):
            yield u0 + m, J0 - m

    def _mesh(self, kind: str, i: int, phi, healthy: bool = False) -> np.ndarray:
        if not 0 <= int(i) < self.n_planets:
            raise SpecError(f"planet index {i}: must be 0..{self.n_planets - 1} (0-based)")
        i = int(i)
        pair = self.pair_sun_planet if kind == "sun_planet" else self.pair_ring_planet
        rule = None if healthy else self._chip_rule(kind, i)
        phi = np.asarray(phi, dtype=float)
        out = np.zeros(phi.shape)
        for u, J in self._pairs(kind, i, phi):
            k = pair(u)
            if rule is not None:
                curve, off, mod = rule
                hit = np.mod(J - off, mod) == 0
                if np.any(hit):
                    k = np.where(hit, curve(u), k)
            out = out + k
        return out

    def k_sun_planet(self, i: int, phi) -> np.ndarray:
        """Sun-planet mesh stiffness of planet ``i`` (0-based) at mesh phases
        ``phi`` (cycles, any real values; periodic over ``period_cycles``) (N/m)."""
        return self._mesh("sun_planet", i, phi)

    def k_ring_planet(self, i: int, phi) -> np.ndarray:
        """Ring-planet mesh stiffness of planet ``i`` (0-based) (N/m)."""
        return self._mesh("ring_planet", i, phi)

    def k_healthy(self, kind: str, i: int, phi) -> np.ndarray:
        """The same mesh without the fault (N/m): every pair healthy, same phases."""
        if kind not in ("sun_planet", "ring_planet"):
            raise SpecError(f"mesh = {kind!r}: must be 'sun_planet' or 'ring_planet'")
        return self._mesh(kind, i, phi, healthy=True)

    def chipped_pair_start(self, i: int, kind: str = "sun_planet") -> float | None:
        """Phase (cycles, in ``[0, period_cycles)``) at which the chipped
        tooth starts its contact in mesh ``kind`` of planet ``i``; None if
        that mesh never carries it."""
        rule = self._chip_rule(kind, int(i))
        if rule is None:
            return None
        _, off, mod = rule
        phase = (self.phase_sun_planet if kind == "sun_planet" else self.phase_ring_planet)[int(i)]
        # pair J starts at phi = J - phase; the chipped J are off + k mod
        return float(np.mod(off - phase, self.period_cycles))

    def jump_phases(self) -> np.ndarray:
        """Phases (cycles) in ``[0, period_cycles)`` where some mesh stiffness
        jumps or changes its spline piece, sorted and distinct.

        Every tooth pair starts and ends its contact at the edges of its
        curve's support, ``phi = J - phase + b`` for ``b`` in the curve's
        ``breaks`` (``0`` and the contact ratio for a healthy pair); the
        chipped pair adds its interior breaks (where the chip enters the
        contact or the contact line vanishes).  Between these phases every
        ``k`` is a sum of cubic splines, smooth (C2).
        """
        P = self.period_cycles
        out = []
        for kind in ("sun_planet", "ring_planet"):
            pair = self.pair_sun_planet if kind == "sun_planet" else self.pair_ring_planet
            phases = self.phase_sun_planet if kind == "sun_planet" else self.phase_ring_planet
            for i in range(self.n_planets):
                # healthy pairs: one start per mesh cycle, shifted by the breaks
                first = np.mod(pair.breaks - phases[i], 1.0)
                out.append((first[:, None] + np.arange(P)[None, :]).ravel())
                rule = self._chip_rule(kind, i)
                if rule is not None:
                    start = self.chipped_pair_start(i, kind)
                    # the chipped pair meets this mesh once per `mod` cycles
                    reps = start + rule[2] * np.arange(max(1, P // rule[2]))
                    out.append((rule[0].breaks[:, None] + reps[None, :]).ravel())
        b = np.unique(np.mod(np.concatenate(out), P))
        return b[b < P]  # mod can round up to P itself

    def chebyshev_data(self, tol: float = CHEBYSHEV_TOL) -> list[dict[str, Any]]:
        """Everything a symbolic (CasADi) evaluation of the meshes needs, as
        numbers: per mesh (order of :meth:`k_all`) a dict with

        * ``kind``, ``planet`` (0-based), ``phase`` (cycles);
        * ``pair``: the healthy pair curve's pieces, a list of
          ``(lo, hi, a, b, c)``: on ``lo <= u < hi`` the pair adds
          ``sum_k c_k T_k((2u - a - b)/(b - a))`` (N/m), from
          :meth:`PairCurve.chebyshev`; ``pairs``: how many pairs
          ``u = u0 + m``, ``m = 0..pairs-1``, can be in contact;
        * ``chip``: ``None`` or ``{"start", "modulus", "pieces"}``: the
          chipped pair starts its contact at ``phi = start`` (cycles, in
          ``[0, modulus)``) and every ``modulus`` cycles after; while it is at
          ``u = (phi - start) mod modulus`` in ``[lo, hi)`` the mesh gets
          ``chipped(u) - healthy(u)`` added, a Chebyshev series of its own
          (``(lo, hi, a, b, c)``); pieces where the chipped curve reuses the
          healthy spline contribute exactly nothing and are left out.

        Supports are half-open (``lo <= u < hi``): a symbolic evaluation built
        on this data is right-continuous at every jump, while :meth:`k_all`
        counts both pairs at the exact jump phase (closed supports).
        """
        out = []
        for kind in ("sun_planet", "ring_planet"):
            pair = self.pair_sun_planet if kind == "sun_planet" else self.pair_ring_planet
            phases = self.phase_sun_planet if kind == "sun_planet" else self.phase_ring_planet
            hser = pair.chebyshev(tol)
            pieces = [(float(pair.breaks[j]), float(pair.breaks[j + 1])) + tuple(sc)
                      for j, sc in enumerate(hser) if sc is not None]
            scale = max(float(np.max(np.abs(seg[0](seg[0].x)))) for seg in pair.segments if seg is not None)

            def healthy(u, pieces=pieces):
                v = np.zeros(np.shape(u))
                for lo, hi, a, b, c in pieces:
                    m = (u >= lo) & (u <= hi)
                    v = np.where(m, chebyshev_eval(c, a, b, u), v)
                return v

            for i in range(self.n_planets):
                chip = None
                rule = self._chip_rule(kind, i)
                if rule is not None:
                    curve, _, mod = rule
                    cser = curve.chebyshev(tol)
                    cp = []
                    for j, sc in enumerate(cser):
                        lo, hi = float(curve.breaks[j]), float(curve.breaks[j + 1])
                        if sc is None:
                            f = lambda u: -healthy(u)  # noqa: E731 - no load: remove the healthy pair
                        else:
                            f = lambda u, sc=sc: chebyshev_eval(sc[2], sc[0], sc[1], u) - healthy(u)  # noqa: E731
                        probe = lo + (hi - lo) * np.linspace(0.0, 1.0, 33)
                        if np.all(f(probe) == 0.0):
                            continue  # the healthy series itself: nothing to add
                        cp.append((lo, hi, lo, hi, chebyshev_fit(f, lo, hi, scale=scale, tol=tol)))
                    chip = {"start": float(self.chipped_pair_start(i, kind)), "modulus": int(mod), "pieces": cp}
                out.append({"kind": kind, "planet": i, "phase": float(phases[i]), "pair": pieces,
                            "pairs": int(math.ceil(pair.support)) + 1, "chip": chip})
        return out

    def k_all(self, phi) -> np.ndarray:
        """All meshes, shape (2N, len(phi)): sun-planet 0..N-1, then
        ring-planet 0..N-1 (N/m)."""
        phi = np.atleast_1d(np.asarray(phi, dtype=float))
        return np.stack([self.k_sun_planet(i, phi) for i in range(self.n_planets)]
                        + [self.k_ring_planet(i, phi) for i in range(self.n_planets)])

    def pairs_in_contact(self, kind: str, i: int, phi) -> np.ndarray:
        """Number of tooth pairs in contact (carrying load or not) at phi."""
        eps = self._eps[kind]
        n = np.zeros(np.shape(phi), dtype=int)
        for u, _ in self._pairs(kind, i, phi):
            n += (u <= eps)
        return n

    def terms(self, kind: str, i: int, phi) -> np.ndarray:
        """Load-weighted compliance decomposition of the mesh (len(TERMS), n) (m/N).

        With pairs j in parallel, each takes ``w_j = k_j / k`` of the load and
        ``1/k = sum_t C_t`` with ``C_t = sum_j w_j^2 c_{t,j} = sum_j k_j f_{t,j} / k^2``
        (``f = k_j c_{t,j}`` the pair's fractions): the terms add up exactly to
        the mesh compliance (up to the spline error of the fractions).
        """
        phi = np.atleast_1d(np.asarray(phi, dtype=float))
        pair = self.pair_sun_planet if kind == "sun_planet" else self.pair_ring_planet
        rule = self._chip_rule(kind, i)
        ks, cs = [], []
        for u, J in self._pairs(kind, i, phi):
            k, c = pair(u), pair.fractions(u)
            if rule is not None:
                curve, off, mod = rule
                hit = np.mod(J - off, mod) == 0
                if np.any(hit):
                    k = np.where(hit, curve(u), k)
                    c = np.where(hit[None, :], curve.fractions(u), c)
            ks.append(k)
            cs.append(c)
        K = np.sum(ks, axis=0)
        safe = np.where(K > 0, K, 1.0)
        return sum((k / safe ** 2)[None, :] * c for k, c in zip(ks, cs))

    # --- summaries and tables ----------------------------------------------
    def table(self, points_per_cycle: int | None = None) -> pd.DataFrame:
        """Tidy table over one period: one row per mesh, planet and phase.

        Columns: ``mesh`` ("sun_planet"/"ring_planet"), ``planet`` (1-based,
        as in model files), ``mesh_cycle`` (phi), ``k_N_per_m``, ``n_pairs``
        and ``c_<term>_m_per_N`` for every term of :data:`TERMS` ("mate" is the
        sun or the ring), the load-weighted decomposition of :meth:`terms`.
        """
        ppc = int(points_per_cycle or self.points_per_cycle)
        phi = np.arange(self.period_cycles * ppc) / ppc
        frames = []
        for kind in ("sun_planet", "ring_planet"):
            for i in range(self.n_planets):
                k = self._mesh(kind, i, phi)
                C = self.terms(kind, i, phi)
                d = {"mesh": kind, "planet": i + 1, "mesh_cycle": phi, "k_N_per_m": k,
                     "n_pairs": self.pairs_in_contact(kind, i, phi)}
                for t, row in zip(TERMS, C):
                    d[f"c_{t}_m_per_N"] = row
                frames.append(d)
        import pandas as pd

        return pd.concat([pd.DataFrame(d) for d in frames], ignore_index=True)

    def healthy_cycle(self, kind: str = "sun_planet", points_per_cycle: int | None = None):
        """The healthy reference TVMS ``K(phi)`` over one mesh cycle:
        ``(phi, k)`` arrays, a pair starting at phi = 0."""
        ppc = int(points_per_cycle or self.points_per_cycle)
        phi = np.arange(ppc + 1) / ppc
        pair = self.pair_sun_planet if kind == "sun_planet" else self.pair_ring_planet
        v = np.mod(phi, 1.0)
        k = sum(pair(v + m) for m in range(int(math.ceil(pair.support)) + 1))
        return phi, k

    def reduction_percent(self) -> dict[str, float]:
        """Largest reduction of each mesh's stiffness by the fault, in % of
        the healthy value at the same phase (0 when healthy)."""
        out = {"sun_planet": 0.0, "ring_planet": 0.0}
        if self.fault is None:
            return out
        for kind, curve, healthy in (("sun_planet", self.chipped_sun_planet, self.pair_sun_planet),
                                     ("ring_planet", self.chipped_ring_planet, self.pair_ring_planet)):
            if curve is None:
                continue
            eps = healthy.support
            u = np.linspace(0.0, eps, 20001)
            # the mesh at the moment the chipped pair is at u: the other pairs are healthy
            other = sum(healthy(np.mod(u, 1.0) + m) for m in range(int(math.ceil(eps)) + 1)) - healthy(u)
            kh, kc = other + healthy(u), other + curve(u)
            out[kind] = float(np.max(100.0 * (kh - kc) / kh))
        return out

    def summary(self) -> dict[str, Any]:
        """Numbers for reports (flat keys, SI)."""
        out: dict[str, Any] = {}
        P, ppc = self.period_cycles, 64
        phi = np.arange(P * ppc * 4) / (ppc * 4)
        for kind, eps in (("sun_planet", self.contact_ratio_sun_planet), ("ring_planet", self.contact_ratio_ring_planet)):
            ks = np.stack([self._mesh(kind, i, phi) for i in range(self.n_planets)])
            # the healthy reference on the same samples, so that min/max compare like with like
            pair = self.pair_sun_planet if kind == "sun_planet" else self.pair_ring_planet
            hk = np.stack([sum(pair(np.mod(phi + ph, 1.0) + m) for m in range(int(math.ceil(pair.support)) + 1))
                           for ph in (self.phase_sun_planet if kind == "sun_planet" else self.phase_ring_planet)])
            out[f"{kind}.contact_ratio"] = eps
            out[f"{kind}.mean_N_per_m"] = self.mean_sun_planet if kind == "sun_planet" else self.mean_ring_planet
            out[f"{kind}.healthy_mean_N_per_m"] = self.k_ref if kind == "sun_planet" else self.healthy_mean_ring_planet
            out[f"{kind}.min_N_per_m"] = float(ks.min())
            out[f"{kind}.max_N_per_m"] = float(ks.max())
            out[f"{kind}.healthy_min_N_per_m"] = float(hk.min())
            out[f"{kind}.healthy_max_N_per_m"] = float(hk.max())
        red = self.reduction_percent()
        out["fault.type"] = "none" if self.fault is None else "tip_chip"
        out["fault.mean_reduction_sun_planet_percent"] = 100.0 * (1.0 - self.mean_sun_planet / self.k_ref)
        out["fault.mean_reduction_ring_planet_percent"] = 100.0 * (1.0 - self.mean_ring_planet / self.healthy_mean_ring_planet)
        out["fault.period_cycles"] = P
        out["fault.max_reduction_percent"] = max(red.values())
        out["fault.max_reduction_sun_planet_percent"] = red["sun_planet"]
        out["fault.max_reduction_ring_planet_percent"] = red["ring_planet"]
        return out


def _sainsot_h_fi(gear: SpurGear, h_fi: float | None) -> float:
    """``h_fi = r_f / r_bore`` of Sainsot's fit (or the given override)."""
    if h_fi is None:
        if gear.bore is None:
            raise SpecError(f"{gear.name}: no bore radius for the fillet-foundation term")
        h_fi = gear.r_f / gear.bore
    return float(h_fi)


def _warn_fit_range(gear: SpurGear, h_fi: float, theta_f: float, *, stacklevel: int = 3) -> None:
    """:class:`FitRangeWarning` when ``(h_fi, theta_f)`` leave Sainsot's fitted range."""
    lo, hi = SAINSOT_RANGE["h_fi"]
    tlo, thi = SAINSOT_RANGE["theta_f"]
    if not (lo <= h_fi <= hi and tlo <= theta_f <= thi):
        warnings.warn(
            f"{gear.name}: Sainsot's fillet-foundation fit used outside its range: h_fi = r_f/r_bore = "
            f"{h_fi:.3f} (fitted {lo:g}..{hi:g}), theta_f = {theta_f:.4f} rad (fitted "
            f"{tlo:g}..{thi:g})", FitRangeWarning, stacklevel=stacklevel)


def _warn_fit_ranges(geo: PlanetarySet, spec: ModelSpec) -> None:
    """The fit-range warnings of the tooth models :func:`planetary_tvms` uses,
    without building them (a cached TVMS needs no tooth model)."""
    if spec.get("mesh.ring_foundation") == "sainsot":
        gears = ((geo.sun, None), (geo.planet, None), (geo.ring, RING_H_FI))
    else:
        gears = ((geo.sun, None), (geo.planet, None))
    for g, h in gears:
        _warn_fit_range(g, _sainsot_h_fi(g, h), g.theta_f, stacklevel=4)


def _tooth(gear: SpurGear, spec: ModelSpec, material: Material, n_quad: int, *, chip=None, chip_side=1,
           warn=True) -> ToothModel:
    L = spec.get("gears.face_width")
    if gear.internal:
        rf = spec.get("mesh.ring_foundation")
        return ToothModel(gear, material, L, n_quad, foundation=rf, h_fi=RING_H_FI if rf == "sainsot" else None,
                          warn=warn)
    return ToothModel(gear, material, L, n_quad, foundation="sainsot", chip=chip, chip_side=chip_side, warn=warn)


def _chipped_curve(mesh: MeshGeometry, planet: ToothModel, mate: ToothModel, healthy: PairCurve,
                   chipped: ToothModel, nodes: int) -> PairCurve:
    """The chipped pair: zero where no contact line is left, the chipped PEM
    while the contact is above the chip's lowest point, the healthy curve
    below it."""
    eps = healthy.support
    plane = chipped.chip
    gear = chipped.gear
    # path position where the contact on the chipped tooth is at the chip's lowest height
    if plane.x_min >= gear.tip_point[0]:
        return healthy
    # the roll on the chipped tooth at height x_min (involute point at that height)
    a_lo = chipped._alpha_at_height(plane.x_min)
    roll_lo = gear.r_b * math.tan(a_lo) if a_lo is not None else 0.0
    is_mate = chipped is mate
    u_star = mesh.u_at_mate_roll(roll_lo) if is_mate else mesh.u_at_planet_roll(roll_lo)
    # the chipped tooth's tip end of the path: u = 0 for the sun (sun-planet) and for the planet (ring-planet),
    # u = eps for the planet in the sun-planet mesh
    tip_at_start = (mesh.kind == "sun_planet" and is_mate) or (mesh.kind == "ring_planet" and not is_mate)
    u_star = min(max(u_star, 0.0), eps)

    def lc(u):
        rp, rm = mesh.rolls(np.atleast_1d(u))
        cp = (mate if is_mate else planet).gear.contact_point(rm if is_mate else rp)
        if chipped.chip_side < 0:
            return np.full(np.shape(cp["d"]), chipped.L)
        return plane.contact_length(cp["d"], cp["h"], chipped.L)

    if tip_at_start:
        chip_lo, chip_hi = 0.0, u_star
    else:
        chip_lo, chip_hi = u_star, eps
    if chip_hi - chip_lo <= 1e-12:
        return healthy
    # where the contact line vanishes (it shrinks towards the tip)
    tip_u = chip_lo if tip_at_start else chip_hi
    far_u = chip_hi if tip_at_start else chip_lo
    breaks, zero = [], []
    if float(lc(tip_u)[0]) <= 0.0:
        if float(lc(far_u)[0]) <= 0.0:
            u0 = far_u
        else:
            u0 = brentq(lambda s: float(lc(s)[0]) - 1e-12 * chipped.L, tip_u, far_u, xtol=1e-14)
        if tip_at_start:
            segs = [(0.0, u0, True), (u0, u_star, False), (u_star, eps, False)]
        else:
            segs = [(0.0, u_star, False), (u_star, u0, False), (u0, eps, True)]
    else:
        segs = [(0.0, u_star, False), (u_star, eps, False)]
    # drop slivers (a vanishing contact line right at the tip) and keep the support exactly [0, eps]
    segs = [s for s in segs if s[1] - s[0] > 1e-9] or [(0.0, eps, False)]
    segs[0] = (0.0,) + segs[0][1:]
    segs[-1] = (segs[-1][0], eps, segs[-1][2])
    breaks = [segs[0][0]] + [s[1] for s in segs]
    zero = [s[2] for s in segs]
    # segments outside [chip_lo, chip_hi] are healthy: reuse the healthy spline there
    curve = PairCurve.tabulate(mesh, planet, mate, breaks, nodes, zero=zero)
    for j, (a, b, z) in enumerate(segs):
        if not z and (b <= chip_lo + 1e-12 or a >= chip_hi - 1e-12):
            curve.segments[j] = healthy.segments[0]
    return curve


def planetary_tvms(spec: ModelSpec, *, nodes_per_segment: int = 160, warn: bool = True,
                   quadrature_points: int | None = None, cache: bool = True) -> PlanetaryTVMS:
    """The mesh stiffness of every mesh of the model over its fault period.

    Parameters
    ----------
    spec : ModelSpec
    nodes_per_segment : int
        Spline nodes per smooth piece of a pair curve.
    warn : bool
        Issue :class:`FitRangeWarning` when Sainsot's fit is extrapolated
        (also on a cache hit).
    quadrature_points : int, optional
        Override of ``numerics.quadrature_points``.
    cache : bool
        Look the pair curves up in the on-disk cache and store them there
        after computing them (:func:`tvms_cache_key`; docs/stiffness.md,
        "TVMS cache").  A loaded TVMS is bit-identical to a computed one.
        An unwritable cache directory silently means computing; a corrupt
        or truncated file is rebuilt with one ``RuntimeWarning``.

    Returns
    -------
    PlanetaryTVMS

    Raises
    ------
    SpecError
        Impossible geometry or chip (one line naming the key).
    """
    geo = planetary_set(spec)
    mat = Material(spec.get("material.youngs_modulus"), spec.get("material.poisson_ratio"))
    nq = int(quadrature_points or spec.get("numerics.quadrature_points"))
    n_seg = int(nodes_per_segment)
    path = None
    curves = None
    if cache:
        key = tvms_cache_key(spec, nodes_per_segment=n_seg, quadrature_points=nq)
        try:
            path = _cache_dir() / f"casgear_tvms_{key[:24]}.npz"
        except OSError:  # no cache directory to be had: just compute
            path = None
        if path is not None and path.exists():
            try:
                curves = _tvms_load(path, key)
            except _CacheFileError as err:
                warnings.warn(f"casgear: TVMS cache file {path} is unusable ({err}); recomputing and rewriting it",
                              RuntimeWarning, stacklevel=2)
    if curves is None:
        curves = _tvms_curves(spec, geo, mat, nq, n_seg)
        if path is not None:
            try:
                _tvms_save(path, key, curves)
            except OSError:  # read-only or full cache directory: the result stands without it
                pass
    if warn:
        _warn_fit_ranges(geo, spec)
    fault = None
    if spec.has_fault:
        f = spec.values["fault"]
        gear = geo.sun if f["gear"] == "sun" else geo.planet
        fault = _Fault(gear=f["gear"], planet=int(f["planet"]) - 1, tooth=int(f["tooth"]),
                       plane=chip_plane_for(gear, spec))
    return PlanetaryTVMS(geo, curves["pair_sp"], curves["pair_rp"], fault=fault, chip_sp=curves.get("chip_sp"),
                         chip_rp=curves.get("chip_rp"), points_per_cycle=spec.get("numerics.points_per_cycle"),
                         spec_hash=spec.model_hash())


def _tvms_curves(spec: ModelSpec, geo: PlanetarySet, mat: Material, nq: int, nodes_per_segment: int) -> dict:
    """The PEM pair curves of the model (the expensive part of :func:`planetary_tvms`)."""
    with warnings.catch_warnings():
        # the same gear appears in several tooth models: warn once per gear (planetary_tvms)
        warnings.simplefilter("ignore", FitRangeWarning)
        sun = _tooth(geo.sun, spec, mat, nq, warn=False)
        planet = _tooth(geo.planet, spec, mat, nq, warn=False)
        ring = _tooth(geo.ring, spec, mat, nq, warn=False)
    sp, rp = geo.sun_planet, geo.ring_planet
    out = {"pair_sp": PairCurve.tabulate(sp, planet, sun, [0.0, sp.contact_ratio], nodes_per_segment),
           "pair_rp": PairCurve.tabulate(rp, planet, ring, [0.0, rp.contact_ratio], nodes_per_segment)}
    if spec.has_fault:
        f = spec.values["fault"]
        gear = geo.sun if f["gear"] == "sun" else geo.planet
        plane = chip_plane_for(gear, spec)
        if plane is not None:
            pair_sp, pair_rp = out["pair_sp"], out["pair_rp"]
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", FitRangeWarning)
                if f["gear"] == "sun":
                    csun = _tooth(geo.sun, spec, mat, nq, chip=plane, warn=False)
                    out["chip_sp"] = _chipped_curve(sp, planet, csun, pair_sp, csun, nodes_per_segment)
                else:
                    cpl = _tooth(geo.planet, spec, mat, nq, chip=plane, chip_side=+1, warn=False)
                    out["chip_sp"] = _chipped_curve(sp, cpl, sun, pair_sp, cpl, nodes_per_segment)
                    cpr = _tooth(geo.planet, spec, mat, nq, chip=plane, chip_side=-1, warn=False)
                    out["chip_rp"] = _chipped_curve(rp, cpr, ring, pair_rp, cpr, nodes_per_segment)
    return out


# ---------------------------------------------------------------------------
# TVMS cache (content hash, .npz, never pickle)
# ---------------------------------------------------------------------------

#: The model-file values the pair curves depend on, per section (``"*"``: the
#: whole section): what :func:`tvms_cache_key` hashes.  A test records every
#: value :func:`planetary_tvms` reads and checks it is here (except
#: ``numerics.points_per_cycle``, read on every call, never cached).
TVMS_SPEC_KEYS = {
    "gears": "*",
    "planets": "*",
    "fault": "*",
    "material": ("youngs_modulus_GPa", "poisson_ratio"),
    "mesh": ("ring_foundation",),
    "numerics": ("quadrature_points",),
}

#: Format of the cache files; part of the key.
TVMS_CACHE_VERSION = 1

#: healthy curve of the mesh each chipped curve may share its spline with
_SHARES = {"chip_sp": "pair_sp", "chip_rp": "pair_rp"}

_SOURCES_DIGEST: str | None = None


class _CacheFileError(Exception):
    """A cache file that cannot be used (truncated, corrupt, another key)."""


def _cache_dir() -> Path:
    from casgear.cachedir import cache_dir
    return cache_dir()


def _sources_digest() -> str:
    """SHA-256 of the code the pair curves come from: every module of
    ``casgear/gears`` plus ``casgear/spec.py`` (units) and ``casgear/cachedir.py``."""
    global _SOURCES_DIGEST
    if _SOURCES_DIGEST is None:
        import casgear.cachedir
        import casgear.spec
        here = Path(__file__).resolve().parent
        h = hashlib.sha256()
        for f in sorted(here.glob("*.py")) + [Path(casgear.spec.__file__), Path(casgear.cachedir.__file__)]:
            h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
        _SOURCES_DIGEST = h.hexdigest()
    return _SOURCES_DIGEST


def tvms_cache_key(spec: ModelSpec, *, nodes_per_segment: int = 160, quadrature_points: int | None = None) -> str:
    """SHA-256 (hex) of everything the pair curves of :func:`planetary_tvms` depend on.

    The file-unit values of :data:`TVMS_SPEC_KEYS` (not the model name,
    bodies, loads, damping, STE or dynamics), the keyword arguments (``quadrature_points``
    resolved), the source of ``casgear/gears/*.py``, ``casgear/spec.py`` and
    ``casgear/cachedir.py``, the numpy and scipy versions (full version
    strings: a spline solve that changes in a minor release would otherwise
    serve stale bits) and :data:`TVMS_CACHE_VERSION`.
    """
    import scipy
    nq = int(quadrature_points or spec.get("numerics.quadrature_points"))
    blob = {
        "version": TVMS_CACHE_VERSION,
        "spec": {sec: {k: v for k, v in spec.raw[sec].items() if keys == "*" or k in keys}
                 for sec, keys in TVMS_SPEC_KEYS.items() if sec in spec.raw},
        "nodes_per_segment": int(nodes_per_segment),
        "quadrature_points": nq,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "sources": _sources_digest(),
    }
    return hashlib.sha256(json.dumps(blob, sort_keys=True, default=repr).encode()).hexdigest()


def _arrays_digest(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _tvms_save(path: Path, key: str, curves: dict) -> None:
    """Write the pair curves (breaks, spline knots and coefficients) as .npz:
    a temporary file in the cache directory, then ``os.replace``."""
    arrays: dict[str, np.ndarray] = {}
    layout = {}
    for name, curve in curves.items():
        shared = curves.get(_SHARES.get(name, ""), None)
        arrays[f"{name}.breaks"] = np.asarray(curve.breaks, dtype=float)
        kinds = []
        for j, seg in enumerate(curve.segments):
            if seg is None:
                kinds.append("zero")
            elif shared is not None and seg is shared.segments[0]:
                kinds.append("shared")  # the healthy spline itself (bitwise healthy there)
            else:
                kinds.append("own")
                ks, ts = seg
                arrays[f"{name}.{j}.x"] = ks.x
                arrays[f"{name}.{j}.k"] = ks.c
                arrays[f"{name}.{j}.terms"] = ts.c
                if not (ks.extrapolate is True and ts.extrapolate is True and ks.axis == 0 and ts.axis == 1
                        and np.array_equal(ts.x, ks.x)):
                    raise ValueError("pair curve splines of an unexpected form (not from PairCurve.tabulate)")
        layout[name] = kinds
    meta = {"version": TVMS_CACHE_VERSION, "key": key, "layout": layout, "digest": _arrays_digest(arrays)}
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, __meta__=np.array(json.dumps(meta)), **arrays)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _tvms_load(path: Path, key: str) -> dict:
    """Read and verify a cache file (format, key, layout, shapes, digest of
    every array); :class:`_CacheFileError` when anything is off."""
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {name: z[name] for name in z.files}
    except Exception as err:  # noqa: BLE001 - zip, npy or OS errors of a damaged file all mean: rebuild
        raise _CacheFileError(f"unreadable: {type(err).__name__}: {str(err)[:120]}") from None
    try:
        meta = json.loads(str(arrays.pop("__meta__")))
        if meta.get("version") != TVMS_CACHE_VERSION or meta.get("key") != key:
            raise _CacheFileError("written for another key or format")
        if meta.get("digest") != _arrays_digest(arrays):
            raise _CacheFileError("array digest mismatch")
        curves = {}
        for name in ("pair_sp", "pair_rp", "chip_sp", "chip_rp"):  # healthy curves first (shared splines)
            if name not in meta["layout"]:
                continue
            breaks = arrays[f"{name}.breaks"]
            kinds = meta["layout"][name]
            if breaks.ndim != 1 or breaks.size != len(kinds) + 1 or not np.all(np.diff(breaks) > 0):
                raise _CacheFileError(f"{name}: bad breaks")
            segs = []
            for j, kind in enumerate(kinds):
                if kind == "zero":
                    segs.append(None)
                elif kind == "shared":
                    segs.append(curves[_SHARES[name]].segments[0])
                elif kind == "own":
                    x, kc, tc = arrays[f"{name}.{j}.x"], arrays[f"{name}.{j}.k"], arrays[f"{name}.{j}.terms"]
                    n = x.size - 1
                    if (x.ndim != 1 or n < 1 or kc.shape != (4, n) or tc.shape != (4, n, len(TERMS))
                            or not (np.all(np.isfinite(kc)) and np.all(np.isfinite(tc)) and np.all(np.diff(x) > 0))):
                        raise _CacheFileError(f"{name}: segment {j} has bad shapes or values")
                    segs.append((PiecewiseCubic(kc, x, 0), PiecewiseCubic(tc, x, 1)))
                else:
                    raise _CacheFileError(f"{name}: unknown segment kind {kind!r}")
            curves[name] = PairCurve(breaks, segs)
        if "pair_sp" not in curves or "pair_rp" not in curves:
            raise _CacheFileError("healthy curves missing")
    except _CacheFileError:
        raise
    except (KeyError, ValueError, TypeError, IndexError) as err:
        raise _CacheFileError(f"inconsistent: {type(err).__name__}: {str(err)[:120]}") from None
    return curves


def single_pair_stiffness(spec: ModelSpec, mesh: str = "sun_planet", u=None, *, points: int = 201,
                          chipped: bool = False, quadrature_points: int | None = None) -> pd.DataFrame:
    """Stiffness of one tooth pair along its path of contact, evaluated
    directly by the PEM (no interpolation).

    Parameters
    ----------
    spec : ModelSpec
    mesh : {"sun_planet", "ring_planet"}
    u : array_like, optional
        Path positions (base pitches from the start of contact); default
        ``points`` values over ``[0, contact_ratio]``.
    chipped : bool
        Use the model's chipped tooth (on the mesh that carries it).
    quadrature_points : int, optional
        Override of ``numerics.quadrature_points``.

    Returns
    -------
    DataFrame
        Columns ``u``, ``roll_planet_m``, ``roll_mate_m``, ``k_N_per_m``,
        ``contact_length_m`` and ``c_<term>_m_per_N``.
    """
    if mesh not in ("sun_planet", "ring_planet"):
        raise SpecError(f"mesh = {mesh!r}: must be 'sun_planet' or 'ring_planet'")
    geo = planetary_set(spec)
    mat = Material(spec.get("material.youngs_modulus"), spec.get("material.poisson_ratio"))
    nq = int(quadrature_points or spec.get("numerics.quadrature_points"))
    mg = geo.sun_planet if mesh == "sun_planet" else geo.ring_planet
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FitRangeWarning)
        planet = _tooth(geo.planet, spec, mat, nq, warn=False)
        mate = _tooth(geo.sun if mesh == "sun_planet" else geo.ring, spec, mat, nq, warn=False)
        if chipped and spec.has_fault:
            f = spec.values["fault"]
            gear = geo.sun if f["gear"] == "sun" else geo.planet
            plane = chip_plane_for(gear, spec)
            if f["gear"] == "sun" and mesh == "sun_planet":
                mate = _tooth(geo.sun, spec, mat, nq, chip=plane, warn=False)
            elif f["gear"] == "planet":
                planet = _tooth(geo.planet, spec, mat, nq, chip=plane, chip_side=1 if mesh == "sun_planet" else -1,
                                warn=False)
    u = np.linspace(0.0, mg.contact_ratio, points) if u is None else np.atleast_1d(np.asarray(u, dtype=float))
    c = pair_compliances(mg, planet, mate, u)
    rp, rm = mg.rolls(u)
    d = {"u": u, "roll_planet_m": rp, "roll_mate_m": rm, "k_N_per_m": c["k"], "contact_length_m": c["contact_length"]}
    for t in TERMS:
        d[f"c_{t}_m_per_N"] = c[t]
    import pandas as pd

    return pd.DataFrame(d)


def healthy_tvms(spec: ModelSpec, mesh: str = "sun_planet", points_per_cycle: int | None = None):
    """The healthy TVMS of one mesh over one mesh cycle, a pair starting at
    phi = 0: ``(phi, k)`` (cycles, N/m), ``points_per_cycle + 1`` samples."""
    if mesh not in ("sun_planet", "ring_planet"):
        raise SpecError(f"mesh = {mesh!r}: must be 'sun_planet' or 'ring_planet'")
    healthy = spec.with_overrides({"fault.type": "none"}) if spec.has_fault else spec
    return planetary_tvms(healthy, warn=False).healthy_cycle(mesh, points_per_cycle)


# ---------------------------------------------------------------------------
# ISO 6336-1 method B
# ---------------------------------------------------------------------------

#: ISO 6336-1:2006 Table 8: q' = C1 + C2/z_n1 + C3/z_n2 + C4 x1 + C5 x1/z_n1 + C6 x2 + C7 x2/z_n2 + C8 x1^2 + C9 x2^2.
ISO_C = (0.04723, 0.15551, 0.25791, -0.00635, -0.11654, -0.00193, -0.24188, 0.00529, 0.00182)


def iso6336_stiffness(z1: int, z2: int | None, x1: float, x2: float, contact_ratio: float, face_width: float,
                      *, rack_dedendum: float = 1.25, pressure_angle: float = math.radians(20.0),
                      C_M: float = 0.8, C_R: float = 1.0) -> dict[str, float]:
    """Single and mesh stiffness of a spur pair after ISO 6336-1 method B.

    Parameters
    ----------
    z1, z2 : int
        Teeth; ``z2 = None`` for an internal gear (``z_n2 = inf``).
    x1, x2 : float
        Profile shifts.
    contact_ratio : float
        Transverse contact ratio eps_alpha.
    face_width : float
        b (m).
    rack_dedendum : float
        h_fP / m of the basic rack (ha* + c*).
    pressure_angle : float
        alpha_n (rad).
    C_M, C_R : float
        Correction factor (0.8) and gear blank factor (1, solid).

    Returns
    -------
    dict
        ``q_prime`` (mm um/N), ``c_th`` and ``c_prime`` (N/(mm um)),
        ``C_B``, ``c_gamma_alpha`` (N/(mm um)), ``k_mesh_N_per_m``
        (``c_gamma_alpha b``) and ``k_single_N_per_m`` (``c' b``).

    Notes
    -----
    ``c' = c_th C_M C_R C_B``, ``C_B = [1 + 0.5 (1.2 - h_fP/m)][1 - 0.02 (20 -
    alpha_n/deg)]`` (0.975 for the 1.25 m dedendum of DESIGN.md), and
    ``c_gamma_alpha = c' (0.75 eps_alpha + 0.25)``.  ISO's low-load factor
    ``(F_t K_A / b / 100 N/mm)^0.25`` is *not* applied (DESIGN.md's check).
    """
    C1, C2, C3, C4, C5, C6, C7, C8, C9 = ISO_C
    inv_z2 = 0.0 if z2 is None else 1.0 / z2
    q = C1 + C2 / z1 + C3 * inv_z2 + C4 * x1 + C5 * x1 / z1 + C6 * x2 + C7 * x2 * inv_z2 + C8 * x1 ** 2 + C9 * x2 ** 2
    c_th = 1.0 / q
    C_B = (1 + 0.5 * (1.2 - rack_dedendum)) * (1 - 0.02 * (20.0 - math.degrees(pressure_angle)))
    c_p = c_th * C_M * C_R * C_B
    c_ga = c_p * (0.75 * contact_ratio + 0.25)
    b_mm = face_width * 1e3
    return {"q_prime": q, "c_th": c_th, "C_B": C_B, "c_prime": c_p, "c_gamma_alpha": c_ga,
            "k_mesh_N_per_m": c_ga * b_mm * 1e6, "k_single_N_per_m": c_p * b_mm * 1e6}


def iso6336_check(tvms: PlanetaryTVMS, spec: ModelSpec) -> dict[str, float]:
    """PEM mean (healthy) over ISO's ``c_gamma_alpha b`` for both meshes.

    Returns flat keys ``iso6336.<mesh>.*`` and ``iso6336.ratio_<mesh>``.
    The ring-planet value uses ``z_n2 = inf`` (the ring as a rack), outside
    what ISO 6336-1 was fitted for: informative only.
    """
    g = spec.values["gears"]
    geo = tvms.geometry
    out = {}
    for kind, z2, x2, eps, mean in (
            ("sun_planet", g["teeth_sun"], g["shift_sun"], geo.sun_planet.contact_ratio, tvms.k_ref),
            ("ring_planet", None, g["shift_ring"], geo.ring_planet.contact_ratio, tvms.healthy_mean_ring_planet)):
        iso = iso6336_stiffness(g["teeth_planet"], z2, g["shift_planet"], x2, eps, g["face_width"],
                                rack_dedendum=g["addendum_coeff"] + g["clearance_coeff"],
                                pressure_angle=g["pressure_angle"])
        for k, v in iso.items():
            out[f"iso6336.{kind}.{k}"] = v
        out[f"iso6336.ratio_{kind}"] = mean / iso["k_mesh_N_per_m"]
    return out
