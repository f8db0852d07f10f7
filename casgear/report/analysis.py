"""The paper-specific analysis: motion complexity, fault sections, intervals,
amplitudes, the health-vs-fault comparison, and the phase-portrait figures
and claims."""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np
import pandas as pd

from casgear.errors import InputError
from casgear.report.modes import VARIABLE
from casgear.report.records import Claim, Figure

if TYPE_CHECKING:
    from casgear.report.context import Portrait, StudyContext

__all__ = ["complexity_rank", "coarse_kind", "intervals_text", "chaotic_amplitude",
           "back_contact", "amplitudes", "compare_motions", "complexity_summary", "line_results", "relabel",
           "matches", "portrait_figures", "pair_diagrams", "lle_figure", "true_runs"]


def true_runs(mask, start: int = 0) -> list[tuple[int, int]]:
    """Contiguous runs ``(i0, i1)`` (inclusive indices) of True in ``mask``,
    scanning from index ``start`` (a run crossing ``start`` begins there)."""
    out, k, n = [], int(start), len(mask)
    while k < n:
        if mask[k]:
            j = k
            while j + 1 < n and mask[j + 1]:
                j += 1
            out.append((k, j))
            k = j + 1
        else:
            k += 1
    return out


def complexity_rank(kind: str, period: int = 0) -> float:
    """Complexity of a motion for "is the fault system more complex here":
    period-n -> n (counted in the system's own excitation period),
    quasi-periodic -> 100, chaotic -> 1000; unresolved, diverged and failed
    points have no rank (NaN) and are left out of comparisons."""
    if kind == "periodic":
        return float(period)
    return {"quasi-periodic": 100.0, "chaotic": 1000.0}.get(kind, float("nan"))


def coarse_kind(kind: str, period: int = 0) -> str:
    """"period-1", "period-n" (n > 1), "quasi-periodic", "chaotic" or the kind."""
    if kind == "periodic":
        return "period-1" if int(period) == 1 else "period-n"
    return kind


def intervals_text(points: pd.DataFrame, param: str, label: str = "label", *, min_points: int = 1,
                   limit: int = 12, fmt: str = "{:.3g}") -> str:
    """Motion intervals along ``param`` as text: "0.05..0.53 period-1 (mesh); ...".

    Runs shorter than ``min_points`` are merged into a count "(+k short runs)".
    """
    from casgear.dynamics import motion_intervals

    if len(points) == 0:
        return "no points"
    iv = motion_intervals(points, param, label=label)
    parts, short = [], 0
    for _, r in iv.iterrows():
        if r["points"] < min_points:
            short += 1
            continue
        rng = fmt.format(r["start"]) if r["start"] == r["stop"] else f"{fmt.format(r['start'])}..{fmt.format(r['stop'])}"
        parts.append(f"{rng} {r['label']}")
    txt = "; ".join(parts[:limit]) + (f"; ... ({len(parts) - limit} more)" if len(parts) > limit else "")
    if short:
        txt += f" (+{short} run{'s' if short > 1 else ''} shorter than {min_points} points)"
    return txt


def chaotic_amplitude(result, variable: str = VARIABLE) -> float:
    """Mean peak-to-peak extent of ``variable`` over the Poincaré samples of
    the chaotic points (NaN if none): "the amplitude of chaotic motion"."""
    P, S = result.points, result.samples
    ids = P.loc[P["motion"] == "chaotic", "point"]
    if len(ids) == 0 or len(S) == 0:
        return float("nan")
    g = S[S["point"].isin(ids)].groupby("point")[variable]
    return float((g.max() - g.min()).mean())


def back_contact(result) -> pd.Series:
    """Per point (indexed by point id): whether any Poincaré sample has a
    mesh on its back flank (``contact_* == -1``, deflection below ``-b``).

    Why it matters: with the dead zone ``f(d)`` of half-width ``b``, an
    orbit that never reaches a back flank obeys equations in ``d - b`` that
    do not contain ``b`` at all (the static state is ``d = b + F/k``), so
    without back-flank contact the motion is the same for every ``b`` and the
    diagram just shifts by ``b``.  Samples see contacts only at the section
    times, so False is a lower bound.
    """
    S = result.samples
    cols = [c for c in S.columns if c.startswith("contact_")] if len(S) else []
    if not cols:
        return pd.Series(dtype=bool)
    return (S[cols] < 0).any(axis=1).groupby(S["point"]).any()


def amplitudes(result, variable: str = VARIABLE) -> pd.Series:
    """Peak-to-peak extent of ``variable`` over each point's Poincaré samples,
    indexed by point id."""
    S = result.samples
    if len(S) == 0:
        return pd.Series(dtype=float)
    g = S.groupby("point")[variable]
    return g.max() - g.min()


def compare_motions(health, fault, fault_fs, param: str, period_cycles: int) -> pd.DataFrame:
    """Point-by-point comparison of the health and fault sweeps over the same
    values of ``param`` (cold starts, so point ``i`` matches point ``i``).

    Returns
    -------
    DataFrame with ``param``; ``h_label``, ``h_kind``, ``h_period``,
    ``h_rank`` (health, mesh section); ``fm_label``, ``fm_period`` (fault,
    mesh section); ``f_label``, ``f_kind``, ``f_period``, ``f_rank`` (fault,
    fault section: its own excitation period); ``h_lle``, ``f_lle``;
    ``h_amp``, ``f_amp`` (peak-to-peak DTE over the samples), ``h_min``,
    ``h_max``, ``f_min``, ``f_max`` (its envelope); and
    ``more_complex`` / ``less_complex`` (fault rank above / below health
    rank; False where a rank is undefined).

    Notes
    -----
    Both ranks count periods in the same section, the fault period
    ``P = period_cycles`` mesh periods: the health system's period-n (mesh)
    orbit repeats after ``lcm(n, P) / P`` fault periods (``h_period_fault``),
    so a period-2 (mesh) health orbit and a period-1 (fault) fault orbit are
    equally complex (P = 18 is even), and the fault system counts as more
    complex only where it adds a subharmonic of its own or loses periodicity.
    """
    H, F, Ff = (r.points.sort_values("i").reset_index(drop=True) for r in (health, fault, fault_fs))
    ah, af = amplitudes(health), amplitudes(fault)
    df = pd.DataFrame({
        param: H[param].to_numpy(),
        "h_label": H["label"].to_numpy(), "h_kind": H["motion"].to_numpy(), "h_period": H["period"].to_numpy(),
        "fm_label": F["label"].to_numpy(), "fm_kind": F["motion"].to_numpy(), "fm_period": F["period"].to_numpy(),
        "f_label": Ff["label"].to_numpy(), "f_kind": Ff["motion"].to_numpy(), "f_period": Ff["period"].to_numpy(),
        "h_lle": H["lle"].to_numpy(), "f_lle": F["lle"].to_numpy(),
        "h_amp": ah.reindex(H["point"]).to_numpy(), "f_amp": af.reindex(F["point"]).to_numpy(),
    })
    for tag, r, T in (("h", health, H), ("f", fault, F)):
        g = r.samples.groupby("point")[VARIABLE] if len(r.samples) else None
        df[f"{tag}_min"] = g.min().reindex(T["point"]).to_numpy() if g is not None else np.nan
        df[f"{tag}_max"] = g.max().reindex(T["point"]).to_numpy() if g is not None else np.nan
    if not np.allclose(F[param].to_numpy(), df[param].to_numpy()):
        raise InputError(f"compare_motions: the health and fault sweeps have different {param} values")
    pc = int(period_cycles)
    df["h_period_fault"] = [math.lcm(int(n), pc) // pc if k == "periodic" and n > 0 else 0
                            for k, n in zip(df["h_kind"], df["h_period"])]
    df["h_rank"] = [complexity_rank(k, n) for k, n in zip(df["h_kind"], df["h_period_fault"])]
    df["f_rank"] = [complexity_rank(k, n) for k, n in zip(df["f_kind"], df["f_period"])]
    ok = np.isfinite(df["h_rank"]) & np.isfinite(df["f_rank"])
    df["more_complex"] = ok & (df["f_rank"] > df["h_rank"])
    df["less_complex"] = ok & (df["f_rank"] < df["h_rank"])
    df["ranked"] = ok
    return df


def complexity_summary(cmp: pd.DataFrame) -> dict[str, Any]:
    """Fractions for the claims table from :func:`compare_motions`.

    ``more``/``same``/``less``: fraction of ranked points where the fault's
    motion is more / equally / less complex than health's, periods counted
    in fault periods for both (see :func:`compare_motions`); ``mesh_more``:
    fraction of all points where the fault ranks above health with both
    ranked in the mesh section; ``mesh_more_on_health_periodic``: among the points where
    health is periodic, the fraction where the fault's *mesh-section* period
    is longer than health's (the paper's view, one sample per mesh period);
    ``fault_chaotic_on_health_periodic``: among the same points, the fraction
    where the fault is chaotic; ``kind_agree``: fraction of ranked points
    whose coarse kind (periodic / quasi-periodic / chaotic) is the same.
    """
    r = cmp[cmp["ranked"]]
    n = max(len(r), 1)
    hp = cmp[cmp["h_kind"] == "periodic"]
    nhp = max(len(hp), 1)
    fm_longer = (hp["fm_kind"] != "periodic") | (hp["fm_period"] > hp["h_period"])
    # the paper's view: both ranked in the mesh section (one sample per mesh period)
    rh = np.array([complexity_rank(k, n) for k, n in zip(cmp["h_kind"], cmp["h_period"])])
    rf = np.array([complexity_rank(k, n) for k, n in zip(cmp["fm_kind"], cmp["fm_period"])])
    all_longer = np.isfinite(rh) & np.isfinite(rf) & (rf > rh)
    kind = lambda k: np.where(k == "periodic", "periodic", k)  # noqa: E731
    return {
        "ranked": int(len(r)), "points": int(len(cmp)),
        "more": float(r["more_complex"].sum() / n), "less": float(r["less_complex"].sum() / n),
        "same": float(((~r["more_complex"]) & (~r["less_complex"])).sum() / n),
        "health_periodic_points": int(len(hp)),
        "mesh_more": float(all_longer.sum() / max(len(cmp), 1)),
        "mesh_more_on_health_periodic": float(fm_longer.sum() / nhp) if len(hp) else float("nan"),
        "fault_chaotic_on_health_periodic": float((hp["f_kind"] == "chaotic").sum() / nhp) if len(hp) else float("nan"),
        "fault_section_more_on_health_periodic": float(hp["more_complex"].sum() / nhp) if len(hp) else float("nan"),
        "kind_agree": float((kind(r["h_kind"].to_numpy()) == kind(r["f_kind"].to_numpy())).sum() / n),
    }


def line_results(result, line_param: str, *, name: str) -> list:
    """Split a grid sweep into one 1-D SweepResult per line of ``line_param``
    (the second swept parameter), labelled ``"<name>, <param> = <value>"`` in
    the ``model`` column (the panel label of the diagrams)."""
    from casgear.dynamics import SweepResult

    P, S = result.points, result.samples
    first = [p for p in result.params if p != line_param][0]
    meta = _sweep_meta(result)
    out = []
    sym = {"backlash": "b", "omega": "Ω"}.get(line_param, line_param)
    for j in sorted(P["j"].unique()):
        Pj = P[P["j"] == j].copy()
        Sj = S[S["j"] == j].copy() if len(S) else S
        v = float(Pj[line_param].iloc[0])
        lab = f"{name}, {sym} = {v:g}"
        Pj["model"] = lab
        if len(Sj):
            Sj["model"] = lab
        m = dict(meta)
        m["sweep"] = dict(m.get("sweep", {}), params=[first])
        out.append(SweepResult(Pj.reset_index(drop=True), Sj.reset_index(drop=True), m, result.path, result.complete))
    return out


def _sweep_meta(result) -> dict[str, Any]:
    m = dict(result.meta)
    if "runs" in m and "sweep" not in m:
        m = dict(next(iter(m["runs"].values())))
    return m


def relabel(result, label: str):
    """A copy of a SweepResult whose ``model`` column reads ``label`` (the
    panel label of :func:`casgear.plots.plot_bifurcation`)."""
    from casgear.dynamics import SweepResult

    P = result.points.copy()
    P["model"] = label
    S = result.samples.copy() if len(result.samples) else result.samples
    if len(S):
        S["model"] = label
    return SweepResult(P, S, dict(result.meta), result.path, result.complete)


#: The paper's words for a motion -> test on our (kind, period) in a section.
_EXPECT = {
    "period-1": lambda k, n: k == "periodic" and n == 1,
    "multi-period": lambda k, n: k == "periodic" and n > 1,
    "periodic": lambda k, n: k == "periodic",
    "quasi-periodic": lambda k, n: k == "quasi-periodic",
    "chaotic": lambda k, n: k == "chaotic",
    "multi-period or quasi-periodic": lambda k, n: (k == "periodic" and n > 1) or k == "quasi-periodic",
}


def matches(expect: str, motion: tuple[str, int]) -> bool:
    """Whether our motion ``(kind, period)`` is what the paper calls ``expect``
    (a key of the table above: "period-1", "multi-period", "chaotic", ...)."""
    if expect not in _EXPECT:
        raise InputError(f"expect = {expect!r}: must be one of {', '.join(_EXPECT)}")
    return bool(_EXPECT[expect](motion[0], int(motion[1])))


def portrait_figures(ctx: StudyContext, portraits: Mapping[str, Sequence[Portrait]], *, fig_numbers: Sequence[int],
                     tag: str, expect: Sequence[tuple[str, str]], where: str) -> tuple[list[Figure], list[Claim], list[dict]]:
    """Figures, claims and a table for a phase-portrait study.

    Per point: ``figNN_<tag>.png``, the phase portrait with its Poincaré
    points (top) and the Poincaré map (bottom), health left, fault right,
    one sample per mesh period (the layout of the paper's Figs 11-15 and
    21-24); and ``figNN_<tag>_fault_sections.png``, the fault system's
    Poincaré map in both sections (mesh: coloured by the mesh cycle within the
    fault period; fault: one point per fault period).

    Parameters
    ----------
    portraits : {"health": [...], "fault": [...]} from :meth:`StudyContext.portraits`
    fig_numbers : the paper's figure number of each point
    tag : "omega" or "b": the varying parameter in the file names
    expect : per point, the paper's (health, fault) motion words (keys of :func:`matches`)
    where : text for the claims' "paper" column
    """
    from casgear.plots import overview_figure, poincare_figure

    figs, claims, rows = [], [], []
    pc = ctx.system("fault").period_cycles
    for q, (hp, fp) in enumerate(zip(portraits["health"], portraits["fault"])):
        num = fig_numbers[q]
        val = hp.omega if tag == "omega" else hp.backlash
        at = f"Omega = {hp.omega:g}, b = {hp.backlash:g}"
        stem = f"fig{num:02d}_{tag}{val:g}"
        if hp.ok and fp.ok:
            fig = overview_figure([hp.traces["mesh"], fp.traces["mesh"]])
            fig.suptitle(f"Fig {num} equivalent: {at}; health (left), fault (right), one Poincaré point per mesh period",
                         fontsize=11)
            figs.append(ctx.save(fig, stem,
                                 f"{at}: phase portrait of the sun-planet DTE of planet 1 (trajectory over the last "
                                 f"{ctx.mode.dense_periods} mesh periods, Poincaré points every mesh period in red) "
                                 f"and the Poincaré map below, health left ({hp.labels['mesh']}, LLE {hp.lle:+.3f}), "
                                 f"fault right ({fp.labels['mesh']}, LLE {fp.lle:+.3f}).", str(num)))
            fig = poincare_figure([fp.traces["mesh"], fp.traces["fault"]])
            fig.suptitle(f"Fault system at {at}: Poincaré map per mesh period (left) and per fault period "
                         f"{pc} T (right)", fontsize=11)
            figs.append(ctx.save(fig, stem + "_fault_sections",
                                 f"Fault system at {at}: one Poincaré point per mesh period, coloured by the mesh "
                                 f"cycle within the fault period (left: {fp.labels['mesh']}), and one per fault "
                                 f"period {pc} T at fault phase 0 (right: {fp.labels['fault']}).", str(num)))
        eh, ef = expect[q]
        ok_h = matches(eh, hp.motions["mesh"])
        # the paper samples per mesh period; our fault-section label is given alongside
        ok_f = matches(ef, fp.motions["mesh"])
        ok_f_fs = matches(ef, fp.motions.get("fault", ("", 0)))
        agree = "yes" if ok_h and ok_f else "partly" if ok_h or ok_f else "no"
        note = ""
        if ef == "multi-period" and ok_f and not ok_f_fs:
            note = f"the fault's multiplicity is its own period: period-1 counted in fault periods ({pc} T)"
        claims.append(Claim(where=f"Fig {num}", paper=f"{at}: health {eh}, fault {ef}.",
                            ours=f"health {hp.labels['mesh']} (LLE {hp.lle:+.3f}); fault {fp.labels['mesh']} per mesh "
                                 f"period, {fp.labels.get('fault', '?')} per fault period (LLE {fp.lle:+.3f})",
                            agree=agree, note=note))
        rows.append({"paper fig": num, "Omega": hp.omega, "b": hp.backlash, "paper: health": eh,
                     "ours: health (mesh)": hp.labels["mesh"], "LLE health": hp.lle, "paper: fault": ef,
                     "ours: fault (mesh)": fp.labels["mesh"], "ours: fault (fault)": fp.labels.get("fault", ""),
                     "LLE fault": fp.lle, "DTE range health": hp.amplitude, "DTE range fault": fp.amplitude})
    return figs, claims, rows


def pair_diagrams(pair, *, health_title: str, fault_title: str, period_cycles: int):
    """The two diagrams of a health-vs-fault sweep pair (the paper's Figs 6-7
    and 16-17): health in the mesh section with its LLE, and the fault system
    in both sections (mesh above, fault below, no LLE).  Returns ``(fig_h, fig_f)``."""
    from casgear.plots import plot_bifurcation

    lh, lf, lff = ("health (mesh section, T)", "fault (mesh section, T)",
                   f"fault (fault section, {period_cycles} T)")
    fig_h = plot_bifurcation(relabel(pair.health, "health"), labels=[lh], title=health_title)
    fig_f = plot_bifurcation([relabel(pair.fault, lf), relabel(pair.fault_fs, lff)], lle=False, title=fault_title)
    return fig_h, fig_f


def lle_figure(pair, param: str, title: str):
    """The largest Lyapunov exponents of a sweep pair over ``param`` in one
    panel (the paper's Figs 8 and 18, with the fault system added)."""
    import matplotlib.pyplot as plt

    from casgear.plots import plot_lle

    fig, ax = plt.subplots(figsize=(8, 3.8 if param == "omega" else 3.0), constrained_layout=True)
    ax.margins(x=0)
    plot_lle([relabel(pair.health, "health"), relabel(pair.fault, "fault")], ax=ax, speeds=True)
    ax.set_title(title, fontsize=10)
    return fig
