"""Special points as a reader should see them: symmetric crossings grouped, folds checked.

Identical, equally spaced planets make the planet-mode Floquet multipliers
degenerate: with in-phase meshes (``z_s / N`` an integer) the equations are
invariant under every permutation of the planets, so each planet-mode
multiplier is ``N - 1``-fold and ``N - 1`` multipliers cross the unit circle at
one parameter value (the engine reports one :class:`~casgear.orbits.SpecialPoint`
with ``multiplicity = N - 1``).  With sequential phasing the planets are
equivalent only up to a shift in time, the degeneracy is split, and the
``N - 1`` crossings land close together (issue 23: Neimark-Sacker triplets
within 0.002 in Omega on a 4-planet set).  :func:`special_groups` merges such
clusters into one entry with its multiplicity and says whether the critical
eigenvectors are planet modes (sun and carrier at rest, the planets' motions
summing to zero).

A fold of a smooth map has a multiplier exactly 1 where the branch turns; the
localised fold's ``|mu - 1|`` is its check (:func:`fold_check`): a value far
from 0 means a non-smooth turn (a contact change or a grazing at the fold, or
the plain RK4 grid's jumps), not a saddle-node.

No plotting here (the CLI prints these tables without matplotlib).
"""
from __future__ import annotations

import re
from typing import Any

import numpy as np

__all__ = ["special_groups", "fold_check", "planet_mode_share", "FOLD_MU_TOL", "GROUP_GAP", "GROUP_MU_TOL"]

#: A fold whose critical multiplier is farther than this from 1 is not a smooth saddle-node.  The
#: localisation brackets the turn to ``loc_tol`` (1e-12 relative); near a smooth fold |mu - 1| grows
#: like the arclength distance to it, so a located fold has |mu - 1| of the order of the map's own
#: error in its multipliers (1e-6-ish at 256 RK4 steps; measured 1e-7..1e-5 on the Duffing folds).
FOLD_MU_TOL = 1e-3
#: Largest gap in the parameter (relative to max(1, |value|)) between consecutive points of one kind
#: merged into one group.
GROUP_GAP = 5e-3
#: Largest distance between the critical multiplier of a point and a multiplier of the group's first
#: orbit for that point to count as one of its near-degenerate copies.
GROUP_MU_TOL = 0.05

_PLANET = re.compile(r"^y(\d+)(_dot)?$")


def planet_mode_share(system, vectors) -> float | None:
    """The share (0..1, by norm) of ``vectors`` (columns, complex) in the planet-mode subspace.

    Planet coordinates are the states ``y1 .. yN`` and their rates ``y1_dot
    ..`` (the gearbox's and the test systems' naming); the planet-mode
    subspace is every other state zero and the planets' values summing to
    zero, separately for positions and rates.  None when the system has no
    such states (or one planet).
    """
    names = list(getattr(system, "states", ()))
    groups: dict[bool, list[int]] = {False: [], True: []}
    for i, n in enumerate(names):
        m = _PLANET.match(n)
        if m:
            groups[bool(m.group(2))].append(i)
    if len(groups[False]) < 2:
        return None
    V = np.atleast_2d(np.asarray(vectors, dtype=complex))
    if V.shape[0] != len(names):
        V = V.T
    P = V.copy()
    planet = set(groups[False]) | set(groups[True])
    for i in range(len(names)):
        if i not in planet:
            P[i] = 0.0
    for idx in groups.values():
        if idx:
            P[idx] -= P[idx].mean(axis=0)
    tot = np.linalg.norm(V)
    return float(np.linalg.norm(P) / tot) if tot > 0 else None


def _near(orbit, mu: complex, tol: float) -> tuple[int, np.ndarray]:
    """How many multipliers of ``orbit`` lie within ``tol`` of ``mu`` (a conjugate pair counted once),
    and their eigenvectors."""
    M = getattr(orbit, "monodromy", None)
    if M is None or not np.all(np.isfinite(M)):
        return 0, np.zeros((0, 0))
    w, v = np.linalg.eig(np.asarray(M, dtype=float))
    c = mu if mu.imag >= 0 else np.conj(mu)
    sel = (np.abs(w - c) <= tol) & (w.imag >= 0)
    return int(sel.sum()), v[:, sel]


def fold_check(sp) -> dict[str, Any]:
    """``mu_minus_1`` (|mu - 1| of the fold's critical multiplier) and ``smooth``
    (``<= FOLD_MU_TOL``) of a fold; the text names what a non-smooth turn means."""
    d = float(abs(complex(sp.multiplier) - 1.0))
    ok = bool(np.isfinite(d) and d <= FOLD_MU_TOL)
    text = (f"|mu - 1| = {d:.1e}" if ok else
            f"|mu - 1| = {d:.3g}: no multiplier at 1 where the branch turns (a non-smooth turn: a contact change "
            f"or grazing at the fold, or the RK4 grid's jumps), not a smooth saddle-node")
    return {"mu_minus_1": d, "smooth": ok, "text": text}


def special_groups(branch, *, gap: float = GROUP_GAP, mu_tol: float = GROUP_MU_TOL) -> list[dict[str, Any]]:
    """The branch's special points with symmetric (near-)coincident crossings merged.

    Consecutive points (in the parameter) of one kind, other than grazings,
    are one group when each lies within ``gap * max(1, |value|)`` of the
    previous and the group's first orbit has at least as many multipliers
    within ``mu_tol`` of its critical multiplier as the group counts
    crossings (so two unrelated crossings that happen to be close stay
    apart).

    Returns
    -------
    list of dict
        In order of the parameter: ``kind``, ``value`` (the first point),
        ``values`` (all), ``spread`` (max - min), ``multiplicity`` (crossings:
        the sum of the points' multiplicities), ``expected`` (``N - 1`` for a
        gear set of N planets, else None), ``planet_mode`` (share of the
        critical eigenvectors in the planet-mode subspace, None when not a
        gearbox-like system), ``fold`` (:func:`fold_check`, folds only),
        ``points`` (the SpecialPoints), ``text`` (one line).
    """
    sys_ = branch.system
    meta = getattr(sys_, "meta", None) or {}
    gs = meta.get("gear_set") or {}
    n_pl = gs.get("n_planets")
    expected = int(n_pl) - 1 if n_pl else None
    sps = sorted(branch.special_points, key=lambda q: q.value)
    groups: list[list] = []
    for sp in sps:
        g = groups[-1] if groups else None
        if (g is not None and sp.kind != "grazing" and g[0].kind == sp.kind and
                abs(sp.value - g[-1].value) <= gap * max(1.0, abs(g[-1].value))):
            n_first, _ = _near(g[0].orbit, complex(g[0].multiplier), mu_tol)
            want = sum(q.multiplicity for q in g) + sp.multiplicity
            if n_first >= want:
                g.append(sp)
                continue
        groups.append([sp])
    out = []
    param = branch.param
    for g in groups:
        sp0 = g[0]
        mult = int(sum(q.multiplicity for q in g))
        share = None
        if sp0.kind != "grazing" and np.isfinite(complex(sp0.multiplier)):
            _, vecs = _near(sp0.orbit, complex(sp0.multiplier), mu_tol if len(g) > 1 else 1e-6 * (
                1 + abs(sp0.multiplier)))
            if vecs.size:
                share = planet_mode_share(sys_, vecs)
        vals = [float(q.value) for q in g]
        d = {"kind": str(sp0.kind), "value": vals[0], "values": vals, "spread": max(vals) - min(vals),
             "multiplicity": mult, "expected": expected, "planet_mode": share, "points": g}
        if sp0.kind == "fold":
            d["fold"] = fold_check(sp0)
        text = sp0.describe(param) if len(g) == 1 else (
            f"{sp0.kind} x{len(g)} at {param} = {vals[0]:.6g} .. {vals[-1]:.6g} (spread {d['spread']:.2g}): one "
            f"group of {mult} nearly equal multipliers crossing")
        if mult > 1 and share is not None:
            text += (f"; planet modes (share {share:.2f})" if share >= 0.9 else f"; planet-mode share {share:.2f}")
            if expected is not None:
                text += (f" = N - 1 = {expected} for {n_pl} identical planets" if mult == expected else
                         f" (N - 1 = {expected} for {n_pl} planets)")
        if "fold" in d:
            text += f"; fold check {d['fold']['text']}"
        d["text"] = text
        out.append(d)
    return out
