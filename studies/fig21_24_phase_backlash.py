"""Paper Figs 21-24: phase portraits and Poincaré maps of the health and the
fault system at b = 0.5, 1, 1.2, 1.4 (Omega = 1.6).

Same protocol as ``fig11_15_phase_omega``.

Run alone: ``python studies/fig21_24_phase_backlash.py [--quick] --out DIR``.
"""
from __future__ import annotations

from casgear.report import StudyContext, StudyResult, portrait_figures, Study

NAME = "fig21_24_phase_backlash"
TITLE = "Figs 21-24: phase portraits and Poincaré maps at b = 0.5, 1, 1.2, 1.4 (Omega = 1.6)"

OMEGA = 1.6
BACKLASHES = (0.5, 1.0, 1.2, 1.4)
FIGS = (21, 22, 23, 24)
# Sec. 3.2: health period-1 at 0.5, 1, 1.4, small chaos at 1.2; the fault system "directly enters" chaos.
EXPECT = (("period-1", "chaotic"), ("period-1", "chaotic"), ("chaotic", "chaotic"), ("period-1", "chaotic"))


def compute(ctx: StudyContext) -> StudyResult:
    """Attractors, LLE and figures at the four backlash values of the paper."""
    pts = [{"omega": OMEGA, "backlash": b} for b in BACKLASHES]
    por = ctx.portraits("phase_backlash", pts)
    figs, claims, rows = portrait_figures(ctx, por, fig_numbers=FIGS, tag="b", expect=EXPECT, where="Figs 21-24")
    return StudyResult(NAME, TITLE, figs, claims, tables={"motion at the portrait points": rows})


STUDY = Study(NAME, TITLE, compute)

if __name__ == "__main__":
    raise SystemExit(STUDY.main())
