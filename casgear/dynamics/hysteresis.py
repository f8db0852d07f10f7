"""Hysteresis: where the up and down sweeps of a warm ``"both"`` sweep reach
different attractors (coexistence)."""
from __future__ import annotations

import pandas as pd

from casgear.dynamics.classify import same_attractor
from casgear.dynamics.results import POINTS, SweepResult

__all__ = ["hysteresis"]


def hysteresis(result: SweepResult, *, model: str | None = None, rtol: float = 1e-2) -> pd.DataFrame:
    """Compare the up and down sweeps of a warm ``"both"`` sweep point by point.

    Parameters
    ----------
    result : SweepResult
        With directions "up" and "down".
    model : str, optional
        Restrict to one model.
    rtol : float
        Tolerance of :func:`casgear.dynamics.same_attractor` (relative to
        the attractor size), on the full state samples.  Different labels
        always mean different attractors; chaotic and quasi-periodic sets
        with one label are compared by their quantiles (25 % of the size:
        two 200-sample clouds of one chaotic set differ by up to ~10 %).

    Returns
    -------
    DataFrame with columns ``model, i, j``, the swept values, ``label_up``,
    ``label_down``, ``lle_up``, ``lle_down`` and ``same`` (False where the
    two sweeps reached different attractors: coexistence, hysteresis).
    """
    P, S = result.points, result.samples
    if model is not None:
        P = P[P["model"] == model]
        S = S[S["model"] == model] if len(S) else S
    states = POINTS.states(P)
    params = [c for c in (result.params or []) if c in P.columns] or POINTS.params(P)
    up, dn = P[P["direction"] == "up"], P[P["direction"] == "down"]
    if up.empty or dn.empty:
        return pd.DataFrame(columns=["model", "i", "j", *params, "label_up", "label_down", "lle_up", "lle_down",
                                     "same"])
    m = up.merge(dn, on=["model", "i", "j"], suffixes=("_up", "_down"))
    groups = {k: g[states].to_numpy() for k, g in S.groupby(["model", "point"])} if len(S) else {}
    rows = []
    for _, r in m.iterrows():
        A, B = groups.get((r["model"], r["point_up"])), groups.get((r["model"], r["point_down"]))
        if r["label_up"] != r["label_down"]:
            same = False
        elif A is None or B is None or len(A) == 0 or len(B) == 0:
            same = True
        else:
            same = same_attractor(A, B, rtol=rtol, cloud=r["motion_up"] != "periodic")
        rows.append({"model": r["model"], "i": r["i"], "j": r["j"],
                     **{n: r[f"{n}_up"] for n in params}, "label_up": r["label_up"],
                     "label_down": r["label_down"], "lle_up": r["lle_up"], "lle_down": r["lle_down"],
                     "same": bool(same)})
    return pd.DataFrame(rows).sort_values(["model", "j", "i"]).reset_index(drop=True)
