"""Paper Fig 10: bifurcation diagrams over Omega at several backlash values
b (health system).

The claims (Sec. 3.1): the amplitude of the chaotic motion grows with b,
and with a larger b the system enters chaos at a lower Omega.

Physics that decides the outcome in a dead-zone model: the force law
``f(d)`` depends on ``b`` only through the back flank (``d < -b``); an orbit
that never reaches a back flank obeys the same equations in ``d - b`` for
every ``b``, so its diagram is the same one shifted up by ``b``.  The study
measures where that holds (back-flank contact at the samples, and the
motion labels of the two largest b compared point by point).

Run alone: ``python studies/fig10_omega_backlash.py [--quick] --out DIR``.
"""
from __future__ import annotations

import numpy as np

from casgear.report import (VARIABLE, Claim, StudyContext, StudyResult, back_contact, chaotic_amplitude,
                            intervals_text, line_results, Study)

NAME = "fig10_omega_backlash"
TITLE = "Fig 10: Omega sweeps at b = 0.25, 0.5, 1, 2, 3 (health)"

OMEGA = (0.05, 2.0)
BACKLASHES = (0.25, 0.5, 1.0, 2.0, 3.0)


def first_chaos(res, param: str, *, run: int = 1) -> float:
    """First value of ``param`` that starts ``run`` consecutive chaotic points (NaN if none)."""
    P = res.points.sort_values(param)
    c = (P["motion"] == "chaotic").to_numpy()
    x = P[param].to_numpy()
    for k in range(len(c) - run + 1):
        if c[k:k + run].all():
            return float(x[k])
    return float("nan")


def monotone(values, increasing: bool = True) -> bool:
    v = np.asarray([a for a in values if np.isfinite(a)])
    if len(v) < 2:
        return False
    d = np.diff(v)
    return bool(np.all(d > 0) if increasing else np.all(d < 0))


def _distinct_lle_colours(ax) -> None:
    """plot_bifurcation cycles 4 colours over the LLE curves; 5 lines need 5."""
    import matplotlib as mpl

    cmap = mpl.colormaps["viridis"]
    curves = [ln for ln in ax.get_lines() if not ln.get_label().startswith("_")]
    for k, ln in enumerate(curves):
        ln.set_color(cmap(k / max(len(curves) - 1, 1) * 0.9))
    if curves:
        ax.legend(loc="upper left", fontsize=7, ncol=3, framealpha=0.8)


def compute(ctx: StudyContext) -> StudyResult:
    """One grid sweep (Omega x b lines), health, with LLE; Fig 10 and two claims."""
    from casgear.plots import plot_bifurcation

    m = ctx.mode
    om = np.linspace(*OMEGA, m.line_points)
    res = ctx.sweep("omega_by_b-health", "health", {"omega": om, "backlash": np.array(BACKLASHES)})
    lines = line_results(res, "backlash", name="health")
    fig = plot_bifurcation(lines, title="Health: Omega sweeps at several backlash values b", markersize=1.5)
    _distinct_lle_colours(fig.axes[2 * len(lines)])
    figs = [ctx.save(fig, "fig10_omega_backlashes",
                     f"Bifurcation diagrams of the health system over Omega (DTE of sun-planet mesh 1, every mesh "
                     f"period) at b = {', '.join(f'{b:g}' for b in BACKLASHES)}, top to bottom, motion bands "
                     f"(mesh section) and the LLE of every line at the bottom; {m.line_points} Omega values per line. "
                     f"Where no mesh reaches its back flank the panels are copies shifted by b.",
                     "10")]
    amp = [chaotic_amplitude(r) for r in lines]
    back = [float(back_contact(r).reindex(r.points["point"]).fillna(False).mean()) for r in lines]
    # shift invariance between the two largest b: same label, and at the points periodic in both with the
    # same period the same envelope [min, max] of DTE - b (every orbit point is among the samples)
    A, B = (r.points.sort_values("omega").reset_index(drop=True) for r in lines[-2:])
    same = float(np.mean(A["label"].to_numpy() == B["label"].to_numpy()))
    env = [(r.samples.groupby("point")[VARIABLE].min() - b, r.samples.groupby("point")[VARIABLE].max() - b)
           for r, b in zip(lines[-2:], BACKLASHES[-2:])]
    per = ((A["motion"] == "periodic") & (B["motion"] == "periodic") & (A["period"] == B["period"])).to_numpy()
    dlo = env[1][0].reindex(B["point"]).to_numpy() - env[0][0].reindex(A["point"]).to_numpy()
    dhi = env[1][1].reindex(B["point"]).to_numpy() - env[0][1].reindex(A["point"]).to_numpy()
    max_shift = float(np.nanmax(np.maximum(np.abs(dlo), np.abs(dhi))[per])) if per.any() else float("nan")
    first = [first_chaos(r, "omega") for r in lines]
    first3 = [first_chaos(r, "omega", run=3) for r in lines]
    table = [{"b": b, "first chaotic Omega": a, "first of 3 chaotic in a row": c,
              "chaotic points": int((r.points["motion"] == "chaotic").sum()),
              "mean DTE range of the chaotic points": g, "points with back-flank contact at a sample": bc,
              "intervals (>= 3 points)": intervals_text(r.points, "omega", min_points=3, limit=8)}
             for b, a, c, g, bc, r in zip(BACKLASHES, first, first3, amp, back, lines)]
    inv = (f"b = {BACKLASHES[-2]:g} and {BACKLASHES[-1]:g} give the same motion label at {100 * same:.0f} % of the "
           f"Omega values and, at the {int(per.sum())} points with the same period in both, the same envelope of "
           f"DTE - b to {max_shift:.1e}; back-flank "
           f"contact is seen at the samples of " + ", ".join(f"{100 * v:.0f} %" for v in back) +
           f" of the points (b = {', '.join(f'{b:g}' for b in BACKLASHES)})")
    claims = [
        Claim(where="Fig 10", paper="The amplitude of the chaotic motion grows as the backlash increases.",
              ours="mean peak-to-peak DTE over the chaotic points: " +
                   ", ".join(f"b = {b:g}: {a:.3g}" for b, a in zip(BACKLASHES, amp)) +
                   "; the diagram's level rises by b (the drive flank is at d = b). " + inv,
              agree="yes" if monotone(amp) else "partly" if np.isfinite(amp).sum() >= 2 and amp[-1] > amp[0] else "no",
              note="without back-flank contact the dynamics of d - b does not contain b: only the small b, "
                   "whose orbits reach the back flank, can differ"),
        Claim(where="Fig 10, concl. (3)", paper="With a larger backlash the system enters chaos earlier (at a lower "
                                                 "Omega) as the speed increases.",
              ours="first chaotic Omega: " + ", ".join(f"b = {b:g}: {a:.3g}" for b, a in zip(BACKLASHES, first)) +
                   "; first of 3 chaotic points in a row: " + ", ".join(f"{a:.3g}" for a in first3),
              agree="yes" if monotone(first3, increasing=False) else
              "partly" if np.isfinite(first3[0]) and np.isfinite(first3[-1]) and first3[-1] < first3[0] else "no"),
    ]
    notes = ["Dead-zone invariance: " + inv + "."]
    return StudyResult(NAME, TITLE, figs, claims, notes=notes, tables={"chaos onset and amplitude per backlash": table})


STUDY = Study(NAME, TITLE, compute)

if __name__ == "__main__":
    raise SystemExit(STUDY.main())
