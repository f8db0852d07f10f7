"""Paper Figs 16-19: bifurcation diagrams over the backlash b in 0..3 at
Omega = 1.6, health and fault, their largest Lyapunov exponents, and the two
diagrams overlaid.

Same protocol as ``fig06_09_omega`` (cold starts, mesh-period samples, the
fault system also per fault period).

Run alone: ``python studies/fig16_19_backlash.py [--quick] --out DIR``.
"""
from __future__ import annotations

import numpy as np

from casgear.report import (Claim, StudyContext, StudyResult, back_contact, compare_motions, complexity_summary,
                            intervals_text, lle_figure, pair_diagrams, relabel, Study, true_runs)
from casgear.report.branches import claim_text, continue_intervals, overlay_figure

NAME = "fig16_19_backlash"
TITLE = "Figs 16-19: backlash sweep 0..3 at Omega = 1.6, health and fault, LLE, overlay"

BACKLASH = (0.0, 3.0)
OMEGA = 1.6
PAPER = {"period1_end": 1.095, "chaos": (1.095, 1.29), "period1_again": (1.29, 1.53)}


def backlash_claims(cmp, param="backlash"):
    """Claims rows of Sec. 3.2 (Figs 16-19) from :func:`casgear.report.compare_motions`."""
    x = cmp[param].to_numpy()
    dx = float(np.median(np.diff(x))) if len(x) > 1 else float("nan")
    amp = cmp["h_amp"].to_numpy()
    bc = cmp["h_back"].to_numpy().astype(bool) if "h_back" in cmp else np.zeros(len(x), bool)
    claims = []
    n3 = max(len(x) // 3, 1)
    a_lo, a_hi = float(np.nanmedian(amp[:n3])), float(np.nanmedian(amp[-n3:]))
    rho = float(np.corrcoef(x[np.isfinite(amp)], amp[np.isfinite(amp)])[0, 1]) if np.isfinite(amp).sum() > 2 else float("nan")
    # the attractor's upper edge rises with b (the drive-flank contact sits at d = b)
    claims.append(Claim(where="Figs 16-17", paper="The amplitude of the motion grows with the backlash.",
                        ours=f"median DTE range (peak to peak over the samples) {a_lo:.3g} in the lowest third of "
                             f"b, {a_hi:.3g} in the highest; correlation of range with b {rho:+.2f}",
                        agree="yes" if a_hi > a_lo and rho > 0.3 else "partly" if a_hi > a_lo else "no"))

    p1 = cmp["h_label"].to_numpy() == "period-1 (mesh)"
    if p1[0]:
        i_end = int(np.argmin(p1)) - 1 if not p1.all() else len(x) - 1
        lle_max = float(np.nanmax(cmp["h_lle"].to_numpy()[:i_end + 1]))
        ours = f"period-1 (mesh) for b {x[0]:.3g}..{x[i_end]:.3g} (grid step {dx:.3g}), LLE <= {lle_max:+.3f}"
        agree = "yes" if abs(x[i_end] - PAPER["period1_end"]) <= max(0.05, 2 * dx) else "partly"
    else:
        i_end = -1
        ours, agree = f"not period-1 at b = {x[0]:.3g} ({cmp['h_label'].iloc[0]})", "no"
    claims.append(Claim(where="Figs 16, 18", paper="Health, Omega = 1.6: period-1 for b in 0..1.095, LLE < 0.",
                        ours=ours, agree=agree, note="our model's intervals, not the paper's (different parameters)"))

    # jumps of the attractor: the change of the [min, max] envelope of the DTE samples between neighbours,
    # at each change of the motion label, against the median change over the 5 steps before it
    lo_e, hi_e = cmp["h_min"].to_numpy(), cmp["h_max"].to_numpy()
    env = np.maximum(np.abs(np.diff(lo_e)), np.abs(np.diff(hi_e)))
    labs = cmp["h_label"].to_numpy()
    best = None
    for k in range(1, len(env)):
        if labs[k + 1] != labs[k] and cmp["h_kind"].iloc[k] == "periodic":
            typ = float(np.nanmedian(env[max(0, k - 5):k]))
            ratio = env[k] / typ if typ > 0 else float("inf")
            if best is None or ratio > best[0]:
                best = (ratio, k, typ)
    if best is not None:
        ratio, k, typ = best
        ours = (f"largest jump where a periodic motion ends: b = {x[k]:.3g} -> {x[k + 1]:.3g}, {labs[k]} -> "
                f"{labs[k + 1]}, the DTE envelope moves by {env[k]:.3g} ({ratio:.1f}x the median step {typ:.2g} "
                f"of the 5 steps before)")
        agree = "partly" if ratio > 5 else "no"
    else:
        ours, agree = "no periodic motion ends inside the sweep", "no"
    claims.append(Claim(where="Fig 16", paper="Health: a jump in the motion at b = 1.095.", ours=ours, agree=agree,
                        note="a jump at the end of the period-1 interval, at another b"))

    chaotic = cmp["h_kind"].to_numpy() == "chaotic"
    runs = true_runs(chaotic)
    if runs:
        i0, i1 = runs[0]
        n_first = min(i1 - i0 + 1, max(3, len(x) // 20))
        a_first = float(np.nanmedian(amp[i0:i0 + n_first]))
        a_all = float(np.nanmedian(amp[chaotic]))
        ours = (f"first chaotic run b {x[i0]:.3g}..{x[i1]:.3g} (LLE up to {np.nanmax(cmp['h_lle'].to_numpy()[i0:i1 + 1]):+.3f}); "
                f"median DTE range of its first {n_first} points {a_first:.3g} vs {a_all:.3g} over all chaotic points")
        agree = "partly" if a_first < 0.6 * a_all else "no"
    else:
        ours, agree, i1 = "no chaotic point", "no", len(x)
    claims.append(Claim(where="Figs 16, 18", paper="Health: small-amplitude chaos for b in 1.095..1.29, LLE > 0.",
                        ours=ours, agree=agree))

    per = cmp["h_kind"].to_numpy() == "periodic"
    first_c = runs[0][0] if runs else len(x)
    wins = [(a, b) for a, b in true_runs(per) if a > first_c and b - a + 1 >= 2]
    if wins:
        ours = "periodic windows (>= 2 points) after the first chaos: " + ", ".join(
            f"b {x[a]:.3g}..{x[b]:.3g} ({', '.join(dict.fromkeys(cmp['h_label'].iloc[a:b + 1]))})" for a, b in wins[:6])
        agree = "partly"
    else:
        ours, agree = "no periodic window of >= 2 points after the first chaos", "no"
    claims.append(Claim(where="Figs 16, 18", paper="Health: period-1 again for b in 1.29..1.53.", ours=ours,
                        agree=agree))

    top = x >= x[0] + 0.6 * (x[-1] - x[0])
    frac = float(np.mean(chaotic[top])) if top.any() else float("nan")
    b_last = float(x[bc].max()) if bc.any() else float("nan")
    claims.append(Claim(where="Figs 16, 18", paper="Health: chaotic for larger b (above 1.53).",
                        ours=f"{100 * frac:.0f} % of the points with b >= {x[top][0]:.3g} are chaotic; the largest b with "
                             f"back-flank contact at a sample is {b_last:.3g}: above it the motion of d - b does not "
                             f"depend on b and the diagram only shifts up",
                        agree="yes" if frac >= 0.7 else "partly" if frac >= 0.3 else "no"))

    cs = complexity_summary(cmp)
    hp = int(cs["health_periodic_points"])
    ours = (f"of the {hp} b values where health is periodic the fault system is chaotic at "
            f"{100 * cs['fault_chaotic_on_health_periodic']:.0f} %" if hp else
            "the health system is periodic at no b value of the sweep")
    claims.append(Claim(where="Fig 17", paper="Fault: small-amplitude chaos in the b intervals where the health "
                                              "system is periodic.", ours=ours,
                        agree="yes" if hp and cs["fault_chaotic_on_health_periodic"] > 0.5 else
                        "partly" if hp and cs["fault_chaotic_on_health_periodic"] > 0 else "no"))
    fc = cmp["f_kind"].to_numpy() == "chaotic"
    bh = float(x[np.argmax(chaotic)]) if chaotic.any() else float("nan")
    bf = float(x[np.argmax(fc)]) if fc.any() else float("nan")
    ours = (f"first chaotic b: health {bh:.3g}, fault {bf:.3g}; fault more complex than health at "
            f"{100 * cs['more']:.0f} %, as complex at {100 * cs['same']:.0f} %, less at {100 * cs['less']:.0f} % of "
            f"{cs['ranked']} ranked b values (periods in fault periods); per mesh period the fault ranks higher at "
            f"{100 * cs['mesh_more']:.0f} %")
    more = cs["more"] >= cs["less"] + 0.02 and cs["more"] >= 0.05  # beyond chaotic-point noise
    earlier = bf < bh - 1e-12
    agree = "yes" if (earlier and more) else "partly" if (earlier or more) else "no"
    claims.append(Claim(where="Fig 19, concl. (2)", paper="The fault system has more complex nonlinear characteristics "
                                                          "and enters chaos earlier (b sweep).", ours=ours, agree=agree))
    return claims, cs


def compute(ctx: StudyContext) -> StudyResult:
    """Sweeps b at Omega = 1.6 for both models (with LLE); draws Figs 16-19."""
    from casgear.plots import plot_bifurcation

    m, pc = ctx.mode, ctx.system("fault").period_cycles
    jobs = {}  # the continuation of the health diagram runs in a thread while the fault sweep runs
    h, f, ff = pair = ctx.sweep_pair("b_om1.6", {"backlash": np.linspace(*BACKLASH, m.points)}, fix={"omega": OMEGA},
                                     then=lambda hr: jobs.setdefault("16", ctx.background(
                                         continue_intervals, ctx, hr, "backlash", {"omega": OMEGA}, "16")))
    sizes = (f"{m.points} b values, {'at most ' if m.auto_transient else ''}{m.transient} transient mesh periods{' (adaptive)' if m.auto_transient else ''}, {ctx.samples_for('health')} sampled "
             f"(health) / {ctx.samples_for('fault')} = {m.fault_periods} fault periods (fault)")
    figs = []
    fig_h, fig_f = pair_diagrams(pair, health_title=f"Health, Omega = {OMEGA:g}: DTE sun-planet 1 over b",
                                 fault_title=f"Fault, Omega = {OMEGA:g}: both Poincaré sections", period_cycles=pc)
    figs.append(ctx.save(fig_h, "fig16_backlash_health",
                         f"Bifurcation diagram of the health system over the backlash b at Omega = {OMEGA:g} (DTE of "
                         f"sun-planet mesh 1 every mesh period), motion band and LLE. {sizes}.", "16"))
    figs.append(ctx.save(fig_f, "fig17_backlash_fault",
                         f"Bifurcation diagram of the fault system over b at Omega = {OMEGA:g}: every mesh period "
                         f"(top) and once per fault period {pc} T (bottom), with motion bands in each section. {sizes}.",
                         "17"))
    fig = lle_figure(pair, "backlash", f"Largest Lyapunov exponent over b, Omega = {OMEGA:g} (per unit tau)")
    figs.append(ctx.save(fig, "fig18_lle_backlash",
                         f"Largest Lyapunov exponent of the health system (the paper's Fig 18) and of the fault "
                         f"system (beyond the paper) over b at Omega = {OMEGA:g}.", "18"))
    # fault first (it has z_s times more points per b), health drawn on top; no bands: in overlay mode
    # plot_bifurcation draws one band for all models (the last one's), Figs 16-17 have both
    fig = plot_bifurcation([relabel(f, "fault"), relabel(h, "health")], layout="overlay", lle=False, bands=False,
                           markersize=1.6, title=f"Health and fault overlaid, Omega = {OMEGA:g} (one point per mesh period)")
    figs.append(ctx.save(fig, "fig19_backlash_overlay",
                         f"The two diagrams over b at Omega = {OMEGA:g} overlaid, as in the paper's Fig 19: fault "
                         f"(dark blue, every mesh period, drawn first) and health (red, on top). Motion bands: "
                         f"Figs 16 and 17.", "19"))
    # beyond the paper: the continued branches over Fig 16 (docs/continuation.md)
    bs = jobs["16"].result()
    v = [float(x) for b in bs.branches for c in b.all_branches() for x in c.values]
    span = (BACKLASH[0], min(BACKLASH[1], max(v) + 0.05 * (max(v) - BACKLASH[0]))) if v else BACKLASH
    figs.append(ctx.save(overlay_figure(bs, title=f"Health, Omega = {OMEGA:g}: continued branches over the "
                                                  f"brute-force diagram ({bs.method})", xlim=span),
                         "fig16_branches_health",
                         f"Fig 16 (zoomed on b {span[0]:.3g}..{span[1]:.3g}, where the periodic motions are) with the "
                         f"periodic orbits continued in b ({bs.method_text()}): stable solid, unstable dashed; F "
                         f"fold, PD period doubling, NS Neimark-Sacker, BP branch point, G grazing; the brute-force Poincaré samples are the small dots. Values in the section 'beyond the paper'.", "16"))
    cmp = compare_motions(h, f, ff, "backlash", pc)
    cmp["h_back"] = back_contact(h).reindex(h.points.sort_values("i")["point"]).fillna(False).to_numpy()
    claims, cs = backlash_claims(cmp)
    p1 = bs.end_of("period-1 (mesh)")
    if p1 is not None:
        claims[1].continuation = claim_text(p1, bs.method)
        claims[2].continuation = (f"period-1 ends at a {p1['end_kind'] or '?'} at b = {p1['end_value']:.6f} "
                                  f"({bs.method}): {p1['ends']}")
    wins = [r for r in bs.intervals if p1 is not None and r["lo"] > p1["hi"]]
    if wins:
        claims[4].continuation = "; ".join(claim_text(r, bs.method) for r in wins[:3])
    notes = [f"Measured intervals (health, mesh section): {intervals_text(cmp, 'backlash', 'h_label', min_points=2)}.",
             f"Measured intervals (fault, fault section): {intervals_text(cmp, 'backlash', 'f_label', min_points=2)}."]
    return StudyResult(NAME, TITLE, figs, claims, notes=notes, beyond=bs.records())


STUDY = Study(NAME, TITLE, compute)

if __name__ == "__main__":
    raise SystemExit(STUDY.main())
