"""Paper Fig 20: bifurcation diagrams of the fault system over the backlash b
at several mesh frequencies Omega.

The claim (Sec. 3.2, concl. (4)): at a higher speed the amplitude of the
chaotic motion is larger.

Run alone: ``python studies/fig20_backlash_omega.py [--quick] --out DIR``.
"""
from __future__ import annotations

import numpy as np

from casgear.report import (Claim, StudyContext, StudyResult, chaotic_amplitude, intervals_text, line_results, Study)

NAME = "fig20_backlash_omega"
TITLE = "Fig 20: b sweeps of the fault system at Omega = 1.2, 1.6, 2.0"

BACKLASH = (0.0, 3.0)
OMEGAS = (1.2, 1.6, 2.0)


def compute(ctx: StudyContext) -> StudyResult:
    """One grid sweep (b x Omega lines) of the fault system, with LLE; Fig 20."""
    from casgear.plots import plot_bifurcation

    m = ctx.mode
    bb = np.linspace(*BACKLASH, m.line_points)
    res = ctx.sweep("b_by_omega-fault", "fault", {"backlash": bb, "omega": np.array(OMEGAS)})
    lines = line_results(res, "omega", name="fault")
    fs = [ctx.fault_section(r) for r in lines]
    fig = plot_bifurcation(lines, title="Fault: b sweeps at several Omega (one point per mesh period)",
                           markersize=1.5)
    pc = ctx.system("fault").period_cycles
    figs = [ctx.save(fig, "fig20_backlash_fault_omegas",
                     f"Bifurcation diagrams of the fault system over the backlash b at Omega = "
                     f"{', '.join(f'{w:g}' for w in OMEGAS)} (top to bottom): DTE of sun-planet mesh 1 every mesh "
                     f"period, motion bands (mesh section; 'period-1 (fault)' = a fault-periodic orbit of {pc} "
                     f"points) and the LLE; {m.line_points} b values per line.", "20")]
    amp = [chaotic_amplitude(r) for r in lines]
    inc = [a for a in amp if np.isfinite(a)]
    table = [{"Omega": w, "chaotic points": int((r.points["motion"] == "chaotic").sum()),
              "mean DTE range of the chaotic points": a,
              "intervals, fault section (>= 3 points)": intervals_text(f.points, "backlash", min_points=3, limit=8)}
             for w, a, r, f in zip(OMEGAS, amp, lines, fs)]
    agree = "yes" if len(inc) == len(amp) and np.all(np.diff(inc) > 0) else \
        "partly" if len(inc) >= 2 and inc[-1] > inc[0] else "no"
    claims = [Claim(where="Fig 20, concl. (4)",
                    paper="Fault system, b sweeps: when the speed increases, the amplitude of the chaotic motion "
                          "increases.",
                    ours="mean peak-to-peak DTE over the chaotic points: " +
                         ", ".join(f"Omega = {w:g}: {a:.3g}" for w, a in zip(OMEGAS, amp)),
                    agree=agree)]
    return StudyResult(NAME, TITLE, figs, claims, tables={"chaotic amplitude per Omega (fault)": table})


STUDY = Study(NAME, TITLE, compute)

if __name__ == "__main__":
    raise SystemExit(STUDY.main())
