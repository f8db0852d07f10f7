"""The mesh stiffness of every mesh of a planetary set over its fault period
(:class:`PlanetaryTVMS`, built by :func:`planetary_tvms`), and the direct
PEM evaluations behind it (:func:`single_pair_stiffness`, :func:`healthy_tvms`).

A mesh is a sum of single-pair curves (:class:`casgear.gears.pair.PairCurve`)
shifted by its mesh phase (:mod:`casgear.gears.geometry`, "mesh phasing");
the chipped pair replaces the healthy one once per fault period.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from casgear.gears.chip import ChipPlane
from casgear.gears.geometry import PlanetarySet, planetary_set
from casgear.gears.pair import PairCurve, chip_plane_for, chipped_curve
from casgear.gears.splines import CHEBYSHEV_TOL, chebyshev_eval, chebyshev_fit
from casgear.gears.tooth import (TERMS, FitRangeWarning, Material, pair_compliances, tooth_model,
                                 warn_fit_ranges)
from casgear.gears import tvms_cache
from casgear.spec import ModelSpec, SpecError

__all__ = ["PlanetaryTVMS", "planetary_tvms", "single_pair_stiffness", "healthy_tvms"]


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
        after computing them (:func:`casgear.gears.tvms_cache.tvms_cache_key`; docs/stiffness.md,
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
    path = key = curves = None
    if cache:
        key = tvms_cache.tvms_cache_key(spec, nodes_per_segment=n_seg, quadrature_points=nq)
        path = tvms_cache.cache_path(key)
        if path is not None and path.exists():
            try:
                curves = tvms_cache.load(path, key)
            except tvms_cache.CacheFileError as err:
                warnings.warn(f"casgear: TVMS cache file {path} is unusable ({err}); recomputing and rewriting it",
                              RuntimeWarning, stacklevel=2)
    if curves is None:
        curves = _tvms_curves(spec, geo, mat, nq, n_seg)
        if path is not None:
            tvms_cache.save(path, key, curves)
    if warn:
        warn_fit_ranges(geo, spec)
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
        sun = tooth_model(geo.sun, spec, mat, nq, warn=False)
        planet = tooth_model(geo.planet, spec, mat, nq, warn=False)
        ring = tooth_model(geo.ring, spec, mat, nq, warn=False)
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
                    csun = tooth_model(geo.sun, spec, mat, nq, chip=plane, warn=False)
                    out["chip_sp"] = chipped_curve(sp, planet, csun, pair_sp, csun, nodes_per_segment)
                else:
                    cpl = tooth_model(geo.planet, spec, mat, nq, chip=plane, chip_side=+1, warn=False)
                    out["chip_sp"] = chipped_curve(sp, cpl, sun, pair_sp, cpl, nodes_per_segment)
                    cpr = tooth_model(geo.planet, spec, mat, nq, chip=plane, chip_side=-1, warn=False)
                    out["chip_rp"] = chipped_curve(rp, cpr, ring, pair_rp, cpr, nodes_per_segment)
    return out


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
        planet = tooth_model(geo.planet, spec, mat, nq, warn=False)
        mate = tooth_model(geo.sun if mesh == "sun_planet" else geo.ring, spec, mat, nq, warn=False)
        if chipped and spec.has_fault:
            f = spec.values["fault"]
            gear = geo.sun if f["gear"] == "sun" else geo.planet
            plane = chip_plane_for(gear, spec)
            if f["gear"] == "sun" and mesh == "sun_planet":
                mate = tooth_model(geo.sun, spec, mat, nq, chip=plane, warn=False)
            elif f["gear"] == "planet":
                planet = tooth_model(geo.planet, spec, mat, nq, chip=plane, chip_side=1 if mesh == "sun_planet" else -1,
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
