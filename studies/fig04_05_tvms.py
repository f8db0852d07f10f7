"""Paper Figs 4-5: the sun-planet mesh stiffness with the chipped sun tooth
over the fault period, and the healthy ring-planet mesh stiffness.

Run alone: ``python studies/fig04_05_tvms.py [--quick] --out DIR``.
No dynamics: the quick and full runs draw the same figure.
"""
from __future__ import annotations

from casgear.report import Claim, StudyContext, StudyResult, Study

NAME = "fig04_05_tvms"
TITLE = "Figs 4-5: time-varying mesh stiffness, chipped sun tooth (sun-planet) and healthy ring-planet"


def compute(ctx: StudyContext) -> StudyResult:
    """Draw the stiffness figure of the fault model and summarise the chip's effect.

    Returns
    -------
    StudyResult
    """
    from casgear.plots import stiffness_figure

    tv = ctx.tvms("fault")
    s = tv.summary()
    fig = stiffness_figure(tv, title="paper-fault: PEM mesh stiffness (tip chip 1.5 mm deep, whole face, on sun tooth 0)")
    f = ctx.save(fig, "fig04_05_tvms",
                 f"Top: sun-planet TVMS of each planet over the fault period ({tv.period_cycles} mesh cycles), healthy "
                 f"(grey) and with the chipped sun tooth (colour); the chipped pair's passage is shaded, each planet "
                 f"meets it at its own phase. Bottom left: one contact of the chipped pair (single-pair and mesh "
                 f"curves). Bottom right: the healthy ring-planet TVMS of the three planets (Parker-Lin phasing). "
                 f"Contact ratios {tv.contact_ratio_sun_planet:.3f} (sun-planet), "
                 f"{tv.contact_ratio_ring_planet:.3f} (ring-planet).", paper="4, 5")
    red = s["fault.max_reduction_sun_planet_percent"]
    mean_red = s["fault.mean_reduction_sun_planet_percent"]
    claims = [
        Claim(where="Figs 4-5, Sec. 2.1",
              paper="The tip chip removes material from the tooth tip, which lowers the sun-planet mesh stiffness "
                    "while the chipped tooth is in contact; the ring-planet mesh is healthy.",
              ours=f"The chipped pair lowers the sun-planet mesh stiffness by up to {red:.1f} % of the healthy value "
                   f"at the same phase, once per fault period ({tv.period_cycles} mesh cycles) per planet; mean over "
                   f"the fault period {mean_red:.2f} % lower; ring-planet unchanged "
                   f"({s['fault.max_reduction_ring_planet_percent']:.1f} %). Mean stiffness: sun-planet "
                   f"{s['sun_planet.healthy_mean_N_per_m'] / 1e8:.3f}e8 N/m, ring-planet "
                   f"{s['ring_planet.mean_N_per_m'] / 1e8:.3f}e8 N/m.",
              agree="yes", note="qualitative: the paper's figure values are lost with its tables"),
    ]
    tables = {"stiffness summary (N/m, %)": [{"quantity": k, "value": v} for k, v in s.items()
                                              if not isinstance(v, str)]}
    return StudyResult(NAME, TITLE, [f], claims, tables=tables)


STUDY = Study(NAME, TITLE, compute)

if __name__ == "__main__":
    raise SystemExit(STUDY.main())
