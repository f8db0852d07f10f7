"""One tooth pair's stiffness along its path of contact (:class:`PairCurve`),
healthy or chipped, with its exact support.

``k_pair(u)``, ``u`` the path position in base pitches from the start of
contact, is supported exactly on ``[0, contact_ratio]`` and interpolated by
cubic splines on a fine grid (piecewise, with breakpoints where the chip
enters or leaves the contact), so a mesh's ``k(phi)`` is exact at any phase
and its jumps sit exactly at the contact changes.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from casgear.gears.chip import ChipPlane
from casgear.gears.geometry import MeshGeometry, SpurGear
from casgear.gears.splines import (CHEBYSHEV_TOL, PiecewiseCubic, _cubic_spline, brentq, chebyshev_coefficients,
                                   chebyshev_fit, chebyshev_truncate)
from casgear.gears.tooth import TERMS, ToothModel, pair_compliances
from casgear.spec import ModelSpec, SpecError

__all__ = ["PairCurve", "chip_plane_for", "chipped_curve"]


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


def chipped_curve(mesh: MeshGeometry, planet: ToothModel, mate: ToothModel, healthy: PairCurve,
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
