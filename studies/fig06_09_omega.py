"""Paper Figs 6-9: bifurcation diagrams over the mesh frequency Omega at
b = 2, health and fault, their largest Lyapunov exponents, and a zoom where
the fault system is multi-periodic while the health system is periodic.

Protocol (the paper's): cold start from the static deflection at every
point, 500 transient mesh periods discarded (fewer with ``--quick``), RK4
with 256 steps per mesh period in compiled C; the diagram shows the
sun-planet dynamic transmission error of planet 1 at every mesh period.  The
fault system is sampled every mesh period over whole fault periods, and
classified in both sections: per mesh period (the paper's diagrams) and per
fault period (its own excitation period, 18 T).

Run alone: ``python studies/fig06_09_omega.py [--quick] --out DIR``.
"""
from __future__ import annotations

import numpy as np

from casgear.report import (Claim, StudyContext, StudyResult, coarse_kind, compare_motions, complexity_summary,
                            intervals_text, lle_figure, pair_diagrams, relabel, Study, true_runs)
from casgear.report.branches import BranchStudy, claim_text, continue_intervals, overlay_figure

NAME = "fig06_09_omega"
TITLE = "Figs 6-9: Omega sweep at b = 2, health and fault, largest Lyapunov exponents, zoom"

#: Omega range of the main diagrams and of the zoom (Fig 9), b.
OMEGA = (0.05, 2.0)
ZOOM = (0.40, 0.80)
BACKLASH = 2.0

# The paper's numbers (Sec. 3.1).
PAPER = {"period1_end": 0.69, "chaos": (0.69, 1.28), "window": (1.28, 1.48)}


def _first_run(cmp, col, value):
    """(start, stop) of the first contiguous run of ``cmp[col] == value`` from the first point, or None."""
    v = cmp[col].to_numpy() == value
    if not v[0]:
        return None
    stop = np.argmin(v) - 1 if not v.all() else len(v) - 1
    x = cmp.iloc[:, 0].to_numpy()
    return float(x[0]), float(x[stop]), int(stop)


def _windows(x, periodic, start_idx, min_points=2):
    """Periodic windows (start, stop, n) of at least ``min_points`` points after index ``start_idx``."""
    return [(float(x[a]), float(x[b]), b - a + 1) for a, b in true_runs(periodic, start_idx) if b - a + 1 >= min_points]


def omega_claims(cmp, param="omega"):
    """Claims rows of Sec. 3.1 (Figs 6-9) from :func:`casgear.report.compare_motions`."""
    x = cmp[param].to_numpy()
    dx = float(np.median(np.diff(x))) if len(x) > 1 else float("nan")
    claims = []
    p1 = _first_run(cmp, "h_label", "period-1 (mesh)")
    if p1 is None:
        ours, agree = f"not period-1 at the first point (Omega = {x[0]:.3g}: {cmp['h_label'].iloc[0]})", "no"
        p1_end_idx = -1
    else:
        lle_max = float(np.nanmax(cmp["h_lle"].to_numpy()[:p1[2] + 1]))
        ours = (f"period-1 (mesh) for Omega {p1[0]:.3g}..{p1[1]:.3g} (grid step {dx:.3g}), LLE <= {lle_max:+.3f} "
                f"there")
        agree = "yes" if abs(p1[1] - PAPER["period1_end"]) <= max(0.05, 2 * dx) else "partly"
        p1_end_idx = p1[2]
    claims.append(Claim(where="Figs 6, 8", paper="Health, b = 2: period-1 for Omega in 0..0.69, LLE < 0.",
                        ours=ours, agree=agree,
                        note="our model is DESIGN.md's default, not the paper's lost table: positions differ"))

    chaotic = cmp["h_kind"].to_numpy() == "chaotic"
    if chaotic.any():
        ic = int(np.argmax(chaotic))
        route = [lab for lab in dict.fromkeys(cmp["h_label"].to_numpy()[max(p1_end_idx, 0):ic + 1])]
        direct = len(route) == 2 and route[0] == "period-1 (mesh)"
        amp_first = float(np.nanmedian(cmp["h_amp"].to_numpy()[ic:ic + max(3, int(0.1 * len(x)))]))
        amp_all = float(np.nanmedian(cmp["h_amp"].to_numpy()[chaotic]))
        ours = (f"first chaos at Omega = {x[ic]:.3g} (LLE {cmp['h_lle'].iloc[ic]:+.3f}), reached from period-1 via "
                f"{' -> '.join(route)}; median DTE range (peak to peak) of the first chaotic points {amp_first:.3g} "
                f"vs {amp_all:.3g} over all chaotic points")
        agree = "yes" if direct else "partly"
        note = "route from period-1 into chaos " + ("direct" if direct else "through period doubling/windows, not direct")
    else:
        ours, agree, note, ic = "no chaotic point in the sweep", "no", "", len(x)
    claims.append(Claim(where="Figs 6, 8", paper="Health: between Omega 0.69 and 1.28 the period-1 motion evolves "
                                                 "into small-amplitude chaos.", ours=ours, agree=agree, note=note))

    per = cmp["h_kind"].to_numpy() == "periodic"
    wins = _windows(x, per, ic, min_points=2)
    if wins:
        big = max(wins, key=lambda w: w[2])
        ours = (f"{len(wins)} periodic windows of >= 2 points after the first chaos; largest Omega "
                f"{big[0]:.3g}..{big[1]:.3g} ({big[2]} pts, "
                f"{', '.join(dict.fromkeys(cmp['h_label'][(x >= big[0]) & (x <= big[1])]))}); all: "
                + ", ".join(f"{a:.3g}..{b:.3g}" for a, b, _ in wins[:8]) + (" ..." if len(wins) > 8 else ""))
        agree = "partly"
    else:
        ours, agree = "no periodic window of >= 2 points after the first chaos", "no"
    claims.append(Claim(where="Figs 6, 8", paper="Health: periodic again for Omega 1.28..1.48 (LLE < 0).",
                        ours=ours, agree=agree, note="periodic windows exist, at other Omega"))

    top = x >= x[0] + 0.75 * (x[-1] - x[0])
    frac = float(np.mean(chaotic[top])) if top.any() else float("nan")
    ours = f"{100 * frac:.0f} % of the points in the top quarter of the range (Omega >= {x[top][0]:.3g}) are chaotic"
    claims.append(Claim(where="Figs 6, 8", paper="Health: chaotic again above Omega = 1.48, eventually.",
                        ours=ours, agree="yes" if frac >= 0.7 else "partly" if frac >= 0.3 else "no"))

    cs = complexity_summary(cmp)
    ours = (f"coarse motion kind (periodic / quasi-periodic / chaotic, fault in its fault section) the same at "
            f"{100 * cs['kind_agree']:.0f} % of the points; LLE curves differ by {np.nanmedian(np.abs(cmp['h_lle'] - cmp['f_lle'])):.3g} "
            f"(median |difference|)")
    claims.append(Claim(where="Figs 7, 8", paper="Fault: similar states of motion to the health system.",
                        ours=ours, agree="yes" if cs["kind_agree"] >= 0.8 else "partly"))

    ours = (f"where health is periodic ({cs['health_periodic_points']} points): sampled per mesh period the fault "
            f"system has a longer period (multi-period, mostly period-18 (mesh) = period-1 (fault)) at "
            f"{100 * cs['mesh_more_on_health_periodic']:.0f} % of them; counted in its own fault period it is more "
            f"complex than health at {100 * cs['fault_section_more_on_health_periodic']:.0f} %")
    agree = "partly" if cs["mesh_more_on_health_periodic"] > 0.5 else "no"
    claims.append(Claim(where="Figs 7, 9", paper="Fault: where the health system is periodic, the fault system shows "
                                                 "obvious multiple-period motion.", ours=ours, agree=agree,
                        note="yes in the paper's mesh-period section (the chipped tooth repeats every 18 mesh periods, "
                             "so a fault-periodic orbit has 18 points); in the fault section the same orbits are "
                             "period-1: the multiplicity is the fault's period, not a subharmonic"))
    ours = (f"fault motion more complex than health's at {100 * cs['more']:.0f} %, as complex at "
            f"{100 * cs['same']:.0f} %, less at {100 * cs['less']:.0f} % of {cs['ranked']} ranked Omega points "
            f"(both counted in fault periods); sampled per mesh period (the paper's view) the fault's period is "
            f"longer at {100 * cs['mesh_more']:.0f} % of all points")
    claims.append(Claim(where="Sec. 3.1, concl. (2)", paper="The fault system has more complex nonlinear "
                                                             "characteristics (Omega sweep).", ours=ours,
                        # a few % either way is chaotic points landing on other attractors: no verdict
                        agree="yes" if cs["more"] > 2 * cs["less"] and cs["more"] > 0.1 else
                        "partly" if cs["more"] >= cs["less"] + 0.02 and cs["more"] >= 0.05 else "no",
                        note="rank: period-n (n in fault periods, health's period-n (mesh) as lcm(n, 18)/18) "
                             "< quasi-periodic < chaotic; 'more complex' then means a subharmonic or chaos the "
                             "health system does not have"))
    return claims, cs


def compute(ctx: StudyContext) -> StudyResult:
    """Sweeps Omega at b = 2 for both models (with LLE) and the zoom; draws Figs 6-9."""
    from casgear.plots import plot_bifurcation

    m = ctx.mode
    jobs = {}  # the continuation of the health diagram runs in a thread while the next sweeps run
    h, f, ff = pair = ctx.sweep_pair("omega_b2", {"omega": np.linspace(*OMEGA, m.points)}, fix={"backlash": BACKLASH},
                                     then=lambda hr: jobs.setdefault("6", ctx.background(
                                         continue_intervals, ctx, hr, "omega", {"backlash": BACKLASH}, "6")))
    hz, fz, fzf = ctx.sweep_pair("omega_zoom", {"omega": np.linspace(*ZOOM, m.zoom_points)},
                                 fix={"backlash": BACKLASH})
    pc = ctx.system("fault").period_cycles

    sizes = (f"{m.points} Omega values, {'at most ' if m.auto_transient else ''}{m.transient} transient mesh periods{' (adaptive)' if m.auto_transient else ''}, {ctx.samples_for('health')} sampled "
             f"(health) / {ctx.samples_for('fault')} = {m.fault_periods} fault periods (fault)")
    figs = []
    lh, lf, lff = "health (mesh section, T)", "fault (mesh section, T)", f"fault (fault section, {pc} T)"
    fig_h, fig_f = pair_diagrams(pair, health_title=f"Health, b = {BACKLASH:g}: DTE sun-planet 1 over Omega",
                                 fault_title=f"Fault (chipped sun tooth), b = {BACKLASH:g}: both Poincaré sections",
                                 period_cycles=pc)
    figs.append(ctx.save(fig_h, "fig06_omega_health",
                         f"Bifurcation diagram of the health system over Omega at b = {BACKLASH:g}: the DTE of "
                         f"sun-planet mesh 1 (over b_c) at every mesh period after the transient, the motion type "
                         f"band under it (mesh section) and the LLE (per unit tau). {sizes}.", "6"))
    figs.append(ctx.save(fig_f, "fig07_omega_fault",
                         f"Bifurcation diagram of the fault system at b = {BACKLASH:g}. Top: sampled every mesh "
                         f"period (the paper's diagram; a fault-periodic orbit has {pc} points, banded "
                         f"'period-1 (fault)'). Bottom: sampled once per fault period ({pc} T, at fault phase 0); "
                         f"the band counts periods in fault periods. {sizes}.", "7"))
    fig = lle_figure(pair, "omega", f"Largest Lyapunov exponent over Omega, b = {BACKLASH:g} (per unit tau)")
    figs.append(ctx.save(fig, "fig08_lle_omega",
                         "Largest Lyapunov exponent (Benettin, exact tangent map of the RK4 step, per unit "
                         "dimensionless time) of the health system (the paper's Fig 8) and of the fault system "
                         "(beyond the paper) over Omega at b = 2; > 0 chaotic, about 0 quasi-periodic, < 0 periodic.",
                         "8"))
    fig = plot_bifurcation([relabel(hz, "health"), relabel(fz, "fault"), relabel(ctx.no_lle(fzf), "fault-fs")],
                           labels=[lh, lf, lff],
                           title=f"Zoom Omega {ZOOM[0]:g}..{ZOOM[1]:g}, b = {BACKLASH:g}: health vs fault")
    figs.append(ctx.save(fig, "fig09_omega_zoom",
                         f"Zoom on Omega {ZOOM[0]:g}..{ZOOM[1]:g} ({m.zoom_points} values), where the health "
                         f"system is periodic (period-1, then period-doubled) before chaos: health (mesh section), "
                         f"fault sampled every mesh period (multi-period: {pc} points per fault-periodic orbit) and "
                         f"once per fault period; LLE of both at the bottom.", "9"))

    # beyond the paper: the continued branches over Figs 6 and 9 (docs/continuation.md)
    bs6, bs9 = _branches(ctx, jobs["6"].result(), hz)
    figs.append(ctx.save(overlay_figure(bs6, title=f"Health, b = {BACKLASH:g}: continued branches over the "
                                                   f"brute-force diagram ({bs6.method})", xlim=_span(bs6, OMEGA)),
                         "fig06_branches_health",
                         f"Fig 6 with the periodic orbits continued in Omega ({bs6.method_text()}): every periodic "
                         f"interval of the diagram is followed from the orbit the sweep sits on; stable orbits "
                         f"solid, unstable dashed, one curve per Poincaré point (a period-n orbit has n); special "
                         f"points: F fold, PD period doubling, NS Neimark-Sacker, BP branch point, G grazing. "
                         f"The brute-force Poincaré samples are the small dots, the motion band under the diagram is the sweep's. Values in the section 'beyond the paper'.",
                         "6"))
    figs.append(ctx.save(overlay_figure(bs9, branches=bs6.branches + bs9.branches,
                                        title=f"Zoom Omega {ZOOM[0]:g}..{ZOOM[1]:g}, health: branches, the "
                                              f"period-doubling cascade and the period-3 window ({bs9.method})",
                                        xlim=ZOOM),
                         "fig09_branches_zoom",
                         "Fig 9's health diagram with the continued branches: the period-1 branch with its "
                         "folds (coexisting period-1 orbits) and grazings, the period-doubled branches switched "
                         "at each period doubling (P1>P2>P4...: the cascade into chaos) and the periodic windows. "
                         "Line styles and labels as in fig06_branches_health.", "9"))

    cmp = compare_motions(h, f, ff, "omega", pc)
    claims, cs = omega_claims(cmp)
    _continuation_claims(claims, bs6)
    czoom = compare_motions(hz, fz, fzf, "omega", pc)
    csz = complexity_summary(czoom)
    claims.append(Claim(where="Fig 9", paper="Zoom: the fault system is multi-periodic where the health system "
                                             "is periodic.",
                        ours=(f"zoom Omega {ZOOM[0]:g}..{ZOOM[1]:g}: health {intervals_text(czoom, 'omega', 'h_label', min_points=2, limit=6)}; "
                              f"fault (fault section) {intervals_text(czoom, 'omega', 'f_label', min_points=2, limit=6)}; "
                              f"health-periodic points where the fault is multi-period per mesh period: "
                              f"{100 * csz['mesh_more_on_health_periodic']:.0f} %"),
                        agree="partly" if csz["mesh_more_on_health_periodic"] > 0.5 else "no",
                        note="multi-period per mesh period = the fault's own period; per fault period the "
                             "sequence of motions follows health's"))
    notes = [
        f"Measured intervals (health, mesh section): {intervals_text(cmp, 'omega', 'h_label', min_points=2)}.",
        f"Measured intervals (fault, fault section): {intervals_text(cmp, 'omega', 'f_label', min_points=2)}.",
        f"Measured intervals (fault, mesh section): {intervals_text(cmp, 'omega', 'fm_label', min_points=2)}.",
    ]
    table = []
    for k in ("period-1", "period-n", "quasi-periodic", "chaotic", "unresolved"):
        hk = sum(coarse_kind(a, n) == k for a, n in zip(cmp["h_kind"], cmp["h_period"]))
        fk = sum(coarse_kind(a, n) == k for a, n in zip(cmp["f_kind"], cmp["f_period"]))
        table.append({"motion (own excitation period)": k, "health points": int(hk), "fault points": int(fk)})
    bz = bs9.end_of("period-1 (mesh)")
    if bz is not None:
        claims[-1].continuation = "; ".join(claim_text(r, bs9.method) for r in bs9.intervals[:4])
    return StudyResult(NAME, TITLE, figs, claims, notes=notes, tables={"motion counts over the Omega sweep, b = 2": table},
                       beyond=bs6.records() + bs9.records())


def _branches(ctx: StudyContext, bs6, hz):
    """Fig 6's continued periodic intervals (with the period-doubling
    cascade, ``bs6``: :func:`continue_intervals` of the health sweep) and the
    zoom's (Fig 9; Fig 6's branches matched first)."""
    fix = {"backlash": BACKLASH}
    bs9 = BranchStudy(ctx, hz, "omega", fix, "9")
    bs9.pool = list(bs6.branches)
    bs9.run(cascade=False)
    return bs6, bs9


def _span(bs, full):
    """The Omega range of the overlay: the continued branches' (the periodic part of the diagram)."""
    v = [float(x) for b in bs.branches for c in b.all_branches() for x in c.values]
    if not v:
        return full
    pad = 0.03 * (full[1] - full[0])
    return max(full[0], min(v) - pad), min(full[1], max(v) + pad)


def _continuation_claims(claims, bs):
    """The continuation's bifurcation values next to the brute-force intervals of the claims."""
    p1 = bs.end_of("period-1 (mesh)")
    if p1 is not None:
        claims[0].continuation = claim_text(p1, bs.method)
    if bs.cascade:
        casc = "; ".join(r["text"] for r in bs.cascade)
        rt = [f"{r['ratio']:.3g}" for r in bs.cascade if r["ratio"] == r["ratio"]]
        claims[1].continuation = (f"period-doubling cascade ({bs.method}): {casc}"
                                  + (f"; ratios of successive intervals {', '.join(rt)}" if rt else ""))
    # the windows after the first chaos: beyond the cascade
    last = max([r["value"] for r in bs.cascade] + [p1["hi"] if p1 else -1.0])
    wins = [r for r in bs.intervals if r["lo"] > last]
    if wins:
        big = max(wins, key=lambda r: r["hi"] - r["lo"])
        claims[2].continuation = claim_text(big, bs.method)


STUDY = Study(NAME, TITLE, compute)

if __name__ == "__main__":
    raise SystemExit(STUDY.main())
