"""One tooth and one tooth pair by the potential energy method (PEM).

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

References
----------
Yang, D. C. H., Lin, J. Y. (1987). Hertzian damping, tooth friction and
bending elasticity in gear impact dynamics. J. Mech. Transm. Autom. Des. 109.
Tian, X. (2004). Dynamic simulation for system response of gearbox including
localized gear faults. MSc thesis, University of Alberta.
Sainsot, P., Velex, P., Duverger, O. (2004). Contribution of gear body to
tooth deflections - a new bidimensional analytical formula. J. Mech. Des.
126(4), 748-752.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from casgear.gears.chip import ChipPlane, healthy_sections
from casgear.gears.geometry import MeshGeometry, PlanetarySet, SpurGear
from casgear.gears.splines import brentq
from casgear.spec import ModelSpec, SpecError

__all__ = ["FitRangeWarning", "Material", "SAINSOT", "SAINSOT_RANGE", "RING_H_FI", "TERMS", "sainsot_coefficients",
           "ToothModel", "pair_compliances", "tooth_model"]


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


def _sainsot_h_fi(gear: SpurGear, h_fi: float | None) -> float:
    """``h_fi = r_f / r_bore`` of Sainsot's fit (or the given override)."""
    if h_fi is None:
        if gear.bore is None:
            raise SpecError(f"{gear.name}: no bore radius for the fillet-foundation term")
        h_fi = gear.r_f / gear.bore
    return float(h_fi)


def fit_range_advice(gears) -> str | None:
    """What leaves Sainsot's fitted range (``h_fi`` 1.4..7, ``theta_f``
    0.01..0.12 rad) and what changes it, in one line; None when every gear
    is inside.

    Parameters
    ----------
    gears : sequence of (SpurGear, h_fi, theta_f)

    Notes
    -----
    ``h_fi = r_f / r_bore`` follows the bore: the line names the bore radii
    (model key, mm) that bring it inside.  ``theta_f``, the half tooth angle
    at the root, is fixed by the tooth count and the rack alone: for an
    external gear ``theta_f = (pi - 2 u_c / m) / z`` (``u_c`` the centre of
    the rack's tip rounding, :mod:`casgear.gears.geometry`), so no bore
    radius changes it; the line says which tooth counts the fit covers with
    this rack.
    """
    lo, hi = SAINSOT_RANGE["h_fi"]
    tlo, thi = SAINSOT_RANGE["theta_f"]
    theta, hfi, rack = [], [], set()
    for gear, h_fi, theta_f in gears:
        who = f"{gear.name}, z = {gear.z}"
        if not tlo <= theta_f <= thi:
            theta.append(f"{theta_f:.4f} rad ({who})")
            if not gear.internal:
                rack.add(round(theta_f * gear.z, 3))  # theta_f = c / z for this rack
        if not lo <= h_fi <= hi:
            txt = f"h_fi = r_f/r_bore = {h_fi:.3g} ({who}) outside the fitted {lo:g}..{hi:g}"
            if not gear.internal and gear.bore is not None:
                txt += (f": gears.bore_radius_{gear.name}_mm = {gear.r_f / hi * 1e3:.3g}..{gear.r_f / lo * 1e3:.3g}"
                        " mm brings it inside")
            hfi.append(txt)
    parts = []
    if theta:
        txt = "theta_f = " + " and ".join(theta) + f" outside the fitted {tlo:g}..{thi:g} rad"
        if len(rack) == 1:
            c = rack.pop()
            txt += (f"; theta_f = {c:.3f}/z is set by the tooth count and the rack alone (inside for "
                    f"{math.ceil(c / thi - 1e-9)} <= z <= {math.floor(c / tlo + 1e-9)}), no bore radius changes it")
        elif rack:
            txt += "; theta_f is set by the tooth count and the rack alone, no bore radius changes it"
        parts.append(txt)
    parts += hfi
    if not parts:
        return None
    return "Sainsot's fillet-foundation fit is extrapolated: " + "; ".join(parts) + " (docs/stiffness.md)"


def _warn_fit_range(gear: SpurGear, h_fi: float, theta_f: float, *, stacklevel: int = 3) -> None:
    """:class:`FitRangeWarning` when ``(h_fi, theta_f)`` leave Sainsot's fitted range."""
    advice = fit_range_advice([(gear, h_fi, theta_f)])
    if advice is not None:
        warnings.warn(advice, FitRangeWarning, stacklevel=stacklevel)


def warn_fit_ranges(geo: PlanetarySet, spec: ModelSpec) -> None:
    """One :class:`FitRangeWarning` for the gears of the set whose fillet
    foundation is extrapolated (:func:`fit_range_advice`), without building
    the tooth models (a cached TVMS needs none)."""
    if spec.get("mesh.ring_foundation") == "sainsot":
        gears = ((geo.sun, None), (geo.planet, None), (geo.ring, RING_H_FI))
    else:
        gears = ((geo.sun, None), (geo.planet, None))
    advice = fit_range_advice([(g, _sainsot_h_fi(g, h), g.theta_f) for g, h in gears])
    if advice is not None:
        warnings.warn(advice, FitRangeWarning, stacklevel=4)


def tooth_model(gear: SpurGear, spec: ModelSpec, material: Material, n_quad: int, *, chip=None, chip_side=1,
                warn=True) -> ToothModel:
    """The :class:`ToothModel` of ``gear`` as the model's ``[mesh]`` and ``[gears]`` make it (Sainsot's
    foundation on external gears, ``mesh.ring_foundation`` on the ring)."""
    L = spec.get("gears.face_width")
    if gear.internal:
        rf = spec.get("mesh.ring_foundation")
        return ToothModel(gear, material, L, n_quad, foundation=rf, h_fi=RING_H_FI if rf == "sainsot" else None,
                          warn=warn)
    return ToothModel(gear, material, L, n_quad, foundation="sainsot", chip=chip, chip_side=chip_side, warn=warn)
