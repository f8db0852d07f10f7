"""Figure of the mesh stiffness (the paper's Figs 4-5): health and fault.

Plots layer: imports :mod:`casgear.gears` only (no model or solver).
"""
from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from casgear.gears.stiffness import PlanetaryTVMS

__all__ = ["stiffness_figure"]

_HEALTHY = "#9a9a9a"
_COLORS = ["#1f5fa8", "#c0392b", "#2e8b57", "#8e44ad", "#d35400", "#16a085"]



def _k(v):
    return np.asarray(v) / 1e8


def stiffness_figure(tvms: PlanetaryTVMS, *, title: str = "", points_per_cycle: int = 256):
    """Mesh stiffness figure.

    Top: the sun-planet TVMS of every planet over the fault period (healthy
    in grey, with the fault in colour; the chipped pair's passage shaded).
    Bottom left: one mesh cycle around the chipped pair's entry, the chipped
    and healthy single-pair curves and the mesh total.  Bottom right: the
    ring-planet TVMS of every planet over three mesh cycles (mesh phasing).

    Parameters
    ----------
    tvms : PlanetaryTVMS
    title : str
    points_per_cycle : int
        Samples per mesh cycle of the long traces (the zoom uses 4x more).

    Returns
    -------
    matplotlib.figure.Figure
    """
    N, P = tvms.n_planets, tvms.period_cycles
    stacked = N <= 6
    n_top = N if stacked else 1
    fig = plt.figure(figsize=(11.5, 1.55 * n_top + 4.2), constrained_layout=True)
    gs = fig.add_gridspec(n_top + 1, 2, height_ratios=[1.0] * n_top + [2.3])
    phi = np.arange(max(P, 3) * points_per_cycle + 1) / points_per_cycle
    eps_sp = tvms.contact_ratio_sun_planet
    faulty = tvms.fault is not None and (tvms.chipped_sun_planet is not None or tvms.chipped_ring_planet is not None)
    top_axes = []
    ylo = min(float(np.min(tvms.k_sun_planet(i, phi))) for i in range(N))
    yhi = max(float(np.max(tvms.k_healthy("sun_planet", i, phi))) for i in range(N))
    pad = 0.08 * (yhi - ylo)
    for row in range(n_top):
        ax = fig.add_subplot(gs[row, :], sharex=top_axes[0] if top_axes else None)
        top_axes.append(ax)
        planets = [row] if stacked else list(range(N))
        for i in planets:
            c = _COLORS[i % len(_COLORS)]
            kh = tvms.k_healthy("sun_planet", i, phi)
            ax.plot(phi, _k(kh), color=_HEALTHY if faulty else c, lw=2.2 if faulty else 1.3,
                    label=("healthy" if faulty else f"planet {i + 1}, healthy") if i == planets[0] or not faulty else None)
            if faulty:
                ax.plot(phi, _k(tvms.k_sun_planet(i, phi)), color=c, lw=1.0,
                        label=f"with the fault, planet {i + 1}" if stacked else f"planet {i + 1}")
                start = tvms.chipped_pair_start(i)
                if start is not None:
                    for s0 in (start, start - P, start + P):
                        if s0 < phi[-1] and s0 + eps_sp > 0:
                            ax.axvspan(max(s0, 0), min(s0 + eps_sp, phi[-1]), color=c, alpha=0.10, lw=0)
        ax.set_ylim(_k(ylo - pad), _k(yhi + pad))
        ax.set_xlim(0, phi[-1])
        ax.grid(alpha=0.3)
        ax.set_ylabel(r"$k_{sp}$ [$10^8$ N/m]" if not stacked else f"$k_{{sp{row + 1}}}$ [$10^8$ N/m]", fontsize=9)
        ax.legend(loc="lower right", fontsize=8, ncol=2, framealpha=0.9)
        if row < n_top - 1:
            ax.tick_params(labelbottom=False)
    if P > 1:
        g = tvms.fault.gear
        who = f"planet {tvms.fault.planet + 1}" if g == "planet" else "sun"
        what = f"fault period {'z_p' if g == 'planet' else 'z_s'} = {P} mesh cycles (chipped {who} tooth)"
    else:
        what = "healthy, one mesh cycle repeats"
    top_axes[0].set_title(f"Sun-planet mesh stiffness, {what}" + (" (chipped pair shaded)" if faulty else ""),
                          fontsize=10)
    top_axes[-1].set_xlabel("mesh cycle $\\varphi$ (sun teeth passing a planet)")

    # --- zoom on the chipped pair -------------------------------------------
    ax = fig.add_subplot(gs[n_top, 0])
    i0 = 0
    start = tvms.chipped_pair_start(i0) if faulty else None
    if start is None and tvms.fault is not None and tvms.fault.gear == "planet":
        i0 = tvms.fault.planet
        start = tvms.chipped_pair_start(i0)
    s0 = 0.0 if start is None else start
    z = np.linspace(s0 - 0.5, s0 + eps_sp + 0.5, 4 * points_per_cycle * 3)
    u = z - s0
    ax.plot(z, _k(tvms.k_healthy("sun_planet", i0, z)), color=_HEALTHY, lw=2.4, label="mesh, healthy")
    pair = tvms.pair_sun_planet
    ax.plot(z, _k(pair(u)), color=_HEALTHY, lw=1.4, ls="--", label="one pair, healthy")
    if start is not None:
        c = _COLORS[i0 % len(_COLORS)]
        ax.plot(z, _k(tvms.k_sun_planet(i0, z)), color=c, lw=1.2, label="mesh, chipped")
        ax.plot(z, _k(tvms.chipped_sun_planet(u)), color=c, lw=1.2, ls="--", label="chipped pair")
        ax.axvspan(s0, s0 + eps_sp, color=c, alpha=0.08, lw=0)
    ax.set_xlim(z[0], z[-1])
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.set_xlabel("mesh cycle $\\varphi$")
    ax.set_ylabel(r"$k$ [$10^8$ N/m]")
    ax.set_title(f"Sun-planet mesh, planet {i0 + 1} ($\\varepsilon_\\alpha$ = {eps_sp:.3f})\n"
                 f"contact of the {'chipped ' if start is not None else ''}pair", fontsize=10)
    ax.legend(fontsize=8, loc="lower center", ncol=2, framealpha=0.9)

    # --- ring-planet ----------------------------------------------------------
    ax = fig.add_subplot(gs[n_top, 1])
    ring_chip = [(i, tvms.chipped_pair_start(i, "ring_planet")) for i in range(N)]
    ring_chip = [(i, s) for i, s in ring_chip if s is not None]
    r0 = (ring_chip[0][1] - 0.5) if ring_chip else 0.0
    zr = np.linspace(r0, r0 + 3, 3 * 4 * points_per_cycle + 1)
    for i, _ in ring_chip:
        ax.plot(zr, _k(tvms.k_healthy("ring_planet", i, zr)), color=_HEALTHY, lw=2.4, label="healthy")
    for i in range(min(N, len(_COLORS))):
        kr = tvms.k_ring_planet(i, zr)
        ax.plot(zr, _k(kr), color=_COLORS[i % len(_COLORS)], lw=1.3 if i == 0 else 1.0,
                ls=["-", "--", ":", "-.", "-", "--"][i % 6],
                label=f"planet {i + 1} (phase {tvms.phase_ring_planet[i]:.3f})")
    ax.set_xlim(zr[0], zr[-1])
    ax.set_ylim(0, _k(max(float(np.max(tvms.k_healthy("ring_planet", i, zr))) for i in range(N)) * 1.18))
    ax.grid(alpha=0.3)
    ax.set_xlabel("mesh cycle $\\varphi$")
    ax.set_ylabel(r"$k_{rp}$ [$10^8$ N/m]")
    if ring_chip:
        red = tvms.reduction_percent()["ring_planet"]
        state = f"planet {ring_chip[0][0] + 1} chipped: largest reduction {red:.2f} %"
    else:
        state = "healthy"
    # two lines: a half-width panel holds ~60 characters at this size (one line was clipped)
    ax.set_title(f"Ring-planet mesh stiffness ($\\varepsilon_\\alpha$ = {tvms.contact_ratio_ring_planet:.3f})\n"
                 f"{state}", fontsize=10)
    ax.legend(fontsize=8, loc="lower center", ncol=1 if N <= 3 else 2, framealpha=0.9)
    if title:
        fig.suptitle(title, fontsize=11)
    return fig
