"""Paper Figs 11-15: phase portraits and Poincaré maps of the health and the
fault system at Omega = 0.5, 1, 1.34, 1.4, 1.47 (b = 2).

Each point: cold start from the static deflection, the transient discarded,
then Poincaré samples every mesh period (the fault system: over whole fault
periods, also shown once per fault period) with the largest Lyapunov
exponent; the drawn trajectory continues from the last sample.

Run alone: ``python studies/fig11_15_phase_omega.py [--quick] --out DIR``.
"""
from __future__ import annotations

from casgear.report import StudyContext, StudyResult, portrait_figures, Study

NAME = "fig11_15_phase_omega"
TITLE = "Figs 11-15: phase portraits and Poincaré maps at Omega = 0.5, 1, 1.34, 1.4, 1.47 (b = 2)"

BACKLASH = 2.0
OMEGAS = (0.5, 1.0, 1.34, 1.4, 1.47)
FIGS = (11, 12, 13, 14, 15)
# The paper's words (Sec. 3.1; the text's "Omega is 4" for Fig 14 is 1.4 lost in extraction).
EXPECT = (("period-1", "multi-period"), ("chaotic", "chaotic"), ("period-1", "multi-period"),
          ("quasi-periodic", "chaotic"), ("period-1", "chaotic"))


def compute(ctx: StudyContext) -> StudyResult:
    """Attractors, LLE and figures at the five Omega values of the paper."""
    pts = [{"omega": w, "backlash": BACKLASH} for w in OMEGAS]
    por = ctx.portraits("phase_omega", pts)
    figs, claims, rows = portrait_figures(ctx, por, fig_numbers=FIGS, tag="omega", expect=EXPECT,
                                          where="Figs 11-15")
    notes = ["The paper's text gives Fig 14 at 'Omega = 4'; between 1.34 and 1.47 this is 1.4 with the decimal "
             "point lost in the text extraction, and the figure list of DESIGN.md says 1.4."]
    return StudyResult(NAME, TITLE, figs, claims, notes=notes, tables={"motion at the portrait points": rows})


STUDY = Study(NAME, TITLE, compute)

if __name__ == "__main__":
    raise SystemExit(STUDY.main())
