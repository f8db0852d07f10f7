"""Figures of a simulated response: time history, phase portrait with its
Poincaré points, Poincaré map and amplitude spectrum with mesh/fault markers
and labelled sidebands.

Every figure takes one or two :class:`Trace` objects and draws them side by
side (health left, fault right, as in the paper's Figs 11-15 and 21-24), with
the same axis limits where that helps comparing.  :meth:`Trace.from_solution`
reduces any System's :class:`casgear.solve.Solution` (dense output kept) to a
Trace, so these figures draw a Duffing oscillator as well as the gearbox.
Files are written with :func:`casgear.plots.save_figure` (atomic).

Units: time is the dimensionless ``tau = w_n t``; the signal is in the unit
the System states for it (the dynamic transmission error is a length over
``b_c``); spectra are drawn against the dimensionless angular frequency
``w / w_n`` (and, for a gearbox, in Hz on a secondary axis), on which the
mesh line sits at ``Omega`` and the fault lines at ``Omega / P``, ``P`` the
fault period in mesh periods: the chipped gear's tooth count (``z_s`` for a
chipped sun tooth, ``z_p`` for a chipped planet tooth).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import matplotlib.pyplot as plt
import numpy as np

from casgear.dynamics.signals import signal, signal_rate
from casgear.dynamics.spectrum import Sideband, Spectrum
from casgear.plots.base import model_label, signal_label, speed_axes

__all__ = [
    "Trace",
    "time_history_figure",
    "phase_portrait_figure",
    "poincare_figure",
    "spectrum_figure",
    "overview_figure",
    "FIGURES",
]

_LINE = "#1f4e79"
_POINT = "#d62728"
_MESH = "#2ca02c"
_FAULT = "#9467bd"


@dataclass
class Trace:
    """One simulated run, reduced to what the figures draw.

    Parameters
    ----------
    label : str
        Model name (figure titles).
    omega, backlash : float or None
        Dimensionless mesh frequency ``Omega`` and backlash ``b`` of a
        gearbox (titles, the ``+-b`` contact limits); None for a System
        without them.
    section : {"mesh", "fault"}
        Which stroboscopic section the Poincaré points belong to.
    period_cycles : int
        Mesh periods per excitation period: the chipped gear's tooth count
        (``z_s`` or ``z_p``), 1 when healthy.
    T : float
        Mesh period in ``tau`` (``2 pi / Omega``).
    signal, signal_label, signal_unit : str
        Output name, axis label and unit of the plotted signal.
    tau, y, ydot : ndarray
        Dense kept trajectory of the signal and of its ``tau`` derivative.
    tau_p, y_p, ydot_p : ndarray
        The same at the Poincaré samples.
    spectrum : Spectrum or None
    sidebands : list of Sideband
    f_mesh, f_fault : float, float or None
        In cycles per ``tau``.
    period_guess : str
        Short text, e.g. "period-1 (mesh)", shown on the Poincaré map.
    fault_symbol : str or None
        The tooth count that sets the fault period (``"z_s"``, ``"z_p"``);
        None when unknown (the legend then gives the number).
    speed : dict or None
        What :func:`casgear.model.speeds.speed_meta` keeps of the System
        (a secondary axis in Hz on the spectrum); None for a System without
        gear-set metadata.
    """

    label: str
    omega: float | None
    backlash: float | None
    section: str
    period_cycles: int
    T: float
    signal: str
    signal_label: str
    signal_unit: str
    tau: np.ndarray
    y: np.ndarray
    ydot: np.ndarray
    tau_p: np.ndarray
    y_p: np.ndarray
    ydot_p: np.ndarray
    spectrum: Spectrum | None = None
    sidebands: list[Sideband] = field(default_factory=list)
    f_mesh: float = 0.0
    f_fault: float | None = None
    period_guess: str = ""
    fault_symbol: str | None = None
    speed: object = None

    @classmethod
    def from_solution(cls, system, sol, signal_name: str | None = None, *, label: str | None = None,
                      period_guess: str = "", spectrum: Spectrum | None = None,
                      sidebands: Sequence[Sideband] = ()) -> "Trace":
        """The Trace of a :class:`casgear.solve.Solution` of any ``system``
        (run with ``dense=True``): ``signal_name`` a state or output (default
        the first output, else the first state); its rate by the chain rule
        (:func:`casgear.dynamics.signal_rate`)."""
        name = signal_name or (system.output_names[0] if system.output_names else system.states[0])
        if sol.tau is None:
            raise ValueError("Trace.from_solution: the Solution has no dense output (simulate(..., dense=True))")
        ok = np.all(np.isfinite(sol.X), axis=1)
        tau, X = sol.tau[ok], sol.X[ok]
        okp = np.all(np.isfinite(sol.samples), axis=1)
        tp, Xp = sol.tau_samples[okp], sol.samples[okp]
        lab, unit = signal_label(system, name)
        par = dict(zip(system.params, sol.p))
        from casgear.model.speeds import speed_meta

        return cls(label=label or model_label(system), omega=par.get("omega"), backlash=par.get("backlash"),
                   section=str(sol.section), period_cycles=system.period_cycles, T=float(sol.period),
                   signal=name, signal_label=lab, signal_unit=unit, tau=tau, y=signal(system, name, tau, X, sol.p),
                   ydot=signal_rate(system, name, tau, X, sol.p), tau_p=tp, y_p=signal(system, name, tp, Xp, sol.p),
                   ydot_p=signal_rate(system, name, tp, Xp, sol.p), spectrum=spectrum, sidebands=list(sidebands),
                   period_guess=period_guess, fault_symbol=fault_symbol(system), speed=speed_meta(system))

    def title(self) -> str:
        sec = "mesh" if self.section == "mesh" or self.period_cycles == 1 else f"fault ({self.period_cycles} T)"
        point = ", ".join(t for t in (f"$\\Omega$ = {self.omega:g}" if self.omega is not None else "",
                                      f"b = {self.backlash:g}" if self.backlash is not None else "") if t)
        return f"{self.label}: " + (f"{point}, " if point else "") + f"{sec} section"

    def ylabel(self) -> str:
        return f"{self.signal_label} [{self.signal_unit}]" if self.signal_unit else self.signal_label

    def ydotlabel(self) -> str:
        unit = f"{self.signal_unit} per unit $\\tau$" if self.signal_unit and self.signal_unit != "-" else "-"
        return f"d({self.signal_label})/d$\\tau$ [{unit}]"


def fault_symbol(system) -> str | None:
    """``"z_s"`` / ``"z_p"``: the tooth count that sets ``system``'s fault
    period (from ``system.meta["gear_set"]``), None when healthy or unknown."""
    from casgear.model.speeds import fault_period, speed_meta

    return fault_period(system).symbol if speed_meta(system) is not None else None


def _grid(traces: Sequence[Trace], rows: int = 1, *, height: float = 3.6, sharey: bool = False):
    n = len(traces)
    if n not in (1, 2):
        raise ValueError(f"{n} traces: the figures draw one run or two side by side")
    fig, axes = plt.subplots(rows, n, figsize=(5.6 * n + 0.4, height * rows + 0.5), squeeze=False,
                             sharey="row" if sharey else False, constrained_layout=True)
    return fig, axes


def _style(ax):
    ax.grid(True, lw=0.4, alpha=0.4)
    ax.tick_params(labelsize=8.5)


def _common_limits(traces, xs, ys, pad=0.06):
    xlo = min(float(np.nanmin(x)) for x in xs)
    xhi = max(float(np.nanmax(x)) for x in xs)
    ylo = min(float(np.nanmin(y)) for y in ys)
    yhi = max(float(np.nanmax(y)) for y in ys)
    dx, dy = (xhi - xlo) or 1.0, (yhi - ylo) or 1.0
    return (xlo - pad * dx, xhi + pad * dx), (ylo - pad * dy, yhi + pad * dy)


def _poincare_limits(tr, pad: float = 0.15, min_frac: float = 0.04):
    """Limits around the Poincaré points, at least ``min_frac`` of the
    trajectory's own span wide: a period-1 point is then a dot in a
    readable window instead of rounding noise magnified to fill the axes."""
    out = []
    for pts, full in ((tr.y_p, tr.y), (tr.ydot_p, tr.ydot)):
        lo, hi = float(np.nanmin(pts)), float(np.nanmax(pts))
        span = max(hi - lo, min_frac * float(np.nanmax(full) - np.nanmin(full)), 1e-12)
        mid = 0.5 * (lo + hi)
        half = 0.5 * span * (1 + 2 * pad)
        out.append((mid - half, mid + half))
    return tuple(out)


def time_history_figure(traces: Sequence[Trace], *, periods: float | None = None):
    """Signal against ``tau`` over the last ``periods`` mesh periods (default:
    two excitation periods of the slowest run, at least 20 mesh periods), with
    the Poincaré sample times marked."""
    fig, axes = _grid(traces, sharey=True)
    pc = max(t.period_cycles for t in traces)
    span = periods if periods is not None else max(20, 2 * pc)
    ylo = min(float(np.nanmin(t.y[t.tau >= t.tau[-1] - span * t.T - 1e-12])) for t in traces)
    yhi = max(float(np.nanmax(t.y[t.tau >= t.tau[-1] - span * t.T - 1e-12])) for t in traces)
    pad = 0.08 * ((yhi - ylo) or 1.0)
    ylim = (ylo - pad, yhi + 2.5 * pad)  # headroom for the legend
    for ax, tr in zip(axes[0], traces):
        t_end = tr.tau[-1]
        t0 = max(tr.tau[0], t_end - span * tr.T)
        m = tr.tau >= t0 - 1e-12
        ax.plot(tr.tau[m], tr.y[m], color=_LINE, lw=0.9)
        mp = tr.tau_p >= t0 - 1e-12
        ax.plot(tr.tau_p[mp], tr.y_p[mp], "o", ms=3.5, color=_POINT, label="Poincaré samples", zorder=3)
        if tr.period_cycles > 1:
            # boundaries of the fault (excitation) period, where the chipped tooth's cycle restarts
            Tf = tr.period_cycles * tr.T
            for k in range(int(np.ceil(t0 / Tf - 1e-9)), int(np.floor(t_end / Tf + 1e-9)) + 1):
                ax.axvline(k * Tf, color=_FAULT, lw=0.7, ls="--", zorder=0,
                           label=f"fault period {tr.period_cycles}T" if k == int(np.ceil(t0 / Tf - 1e-9)) else None)
        for sgn in (1, -1):
            if tr.backlash is not None and tr.backlash > 0 and ylim[0] < sgn * tr.backlash < ylim[1]:
                ax.axhline(sgn * tr.backlash, color="0.45", lw=0.7, ls=":", zorder=0,
                           label="$\\pm b$ (contact limits)" if sgn == 1 or not ylim[0] < tr.backlash < ylim[1] else None)
        ax.set_ylim(ylim)
        ax.set_title(tr.title(), fontsize=10)
        ax.set_xlabel(r"dimensionless time $\tau = \omega_n t$", fontsize=9)
        ax.set_ylabel(tr.ylabel(), fontsize=9)
        ax.set_xlim(t0, t_end)
        ax.legend(fontsize=7.5, loc="upper right", framealpha=0.9, ncol=3)
        _style(ax)
    fig.suptitle(f"Time history (last {span:g} mesh periods)", fontsize=11)
    return fig


#: Vertex budget of a phase-portrait line: longer records are drawn by :func:`_phase` as
#: their last ``PHASE_VERTICES`` points (a line) over the whole record's occupancy (shaded).
PHASE_VERTICES = 60_000
#: Bins of the occupancy raster (about 1.5 figure pixels each at 150 dpi).
OCCUPANCY_BINS = (480, 360)


def occupancy(x: np.ndarray, y: np.ndarray, bins=OCCUPANCY_BINS):
    """Which cells of a ``bins`` grid over the finite points' range any point
    falls in: ``(mask (ny, nx) bool, (x0, x1, y0, y1))``.  Every point counts,
    so the envelope of the record is exact to one cell."""
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    x0, x1, y0, y1 = float(x.min()), float(x.max()), float(y.min()), float(y.max())
    x1, y1 = (x1 if x1 > x0 else x0 + 1.0), (y1 if y1 > y0 else y0 + 1.0)
    nx, ny = bins
    i = np.minimum(((x - x0) / (x1 - x0) * nx).astype(np.intp), nx - 1)
    j = np.minimum(((y - y0) / (y1 - y0) * ny).astype(np.intp), ny - 1)
    mask = np.zeros(ny * nx, dtype=bool)
    mask[j * nx + i] = True
    return mask.reshape(ny, nx), (x0, x1, y0, y1)


def _phase_line(ax, tr) -> None:
    """The trajectory in the phase plane: all of it as a line up to
    ``PHASE_VERTICES`` points; beyond, the last ``PHASE_VERTICES`` as a line
    over the occupancy of the whole record (a phase portrait of 2000 periods
    does not need a million vertices, and its envelope stays exact)."""
    x, y = tr.y, tr.ydot
    if x.size <= PHASE_VERTICES:
        ax.plot(x, y, color=_LINE, lw=0.5, alpha=0.75, label="trajectory")
        return
    from matplotlib.colors import to_rgba

    # the segments' points at 1/4, 1/2, 3/4 too: the shade of fast stretches stays continuous
    fx, fy = np.diff(x), np.diff(y)
    mask, ext = occupancy(np.concatenate([x, *(x[:-1] + f * fx for f in (0.25, 0.5, 0.75))]),
                          np.concatenate([y, *(y[:-1] + f * fy for f in (0.25, 0.5, 0.75))]))
    img = np.zeros(mask.shape + (4,))
    img[mask] = to_rgba(_LINE, 0.3)
    span = (tr.tau[-1] - tr.tau[0]) / tr.T
    last = (tr.tau[-1] - tr.tau[-PHASE_VERTICES]) / tr.T
    ax.imshow(img, extent=ext, origin="lower", aspect="auto", interpolation="nearest", zorder=1)
    ax.plot([], [], color=to_rgba(_LINE, 0.3), lw=5, label=f"all {span:.0f} periods (shaded)")
    ax.plot(x[-PHASE_VERTICES:], y[-PHASE_VERTICES:], color=_LINE, lw=0.5, alpha=0.75, zorder=2,
            label=f"trajectory, last {last:.0f} periods")


def _phase(ax, tr, *, line=True):
    if line:
        _phase_line(ax, tr)
    ax.plot(tr.y_p, tr.ydot_p, "o", ms=4 if line else 3, color=_POINT, mec="white" if line else _POINT,
            mew=0.5 if line else 0, label=f"Poincaré points ({tr.y_p.size})", zorder=3)


def _phase_panel(ax, tr, xlim, ylim, *, legend_size: float) -> None:
    """The phase portrait of one trace in common limits, titled and labelled."""
    _phase(ax, tr)
    ax.set_xlim(xlim)
    ax.set_ylim(ylim)
    ax.set_title(tr.title(), fontsize=10)
    ax.set_xlabel(tr.ylabel(), fontsize=9)
    ax.set_ylabel(tr.ydotlabel(), fontsize=9)
    ax.legend(fontsize=legend_size, loc="upper right", framealpha=0.85)
    _style(ax)


def phase_portrait_figure(traces: Sequence[Trace]):
    """Phase portrait (signal, its ``tau`` derivative) of the kept trajectory
    with the Poincaré points on it."""
    fig, axes = _grid(traces, height=4.2)
    xlim, ylim = _common_limits(traces, [t.y for t in traces], [t.ydot for t in traces])
    for ax, tr in zip(axes[0], traces):
        _phase_panel(ax, tr, xlim, ylim, legend_size=8)
    fig.suptitle("Phase portrait with Poincaré points", fontsize=11)
    return fig


def poincare_figure(traces: Sequence[Trace]):
    """Poincaré map: the stroboscopic samples alone, in the phase plane; each
    panel zooms on its own points (they may span very different ranges)."""
    fig, axes = _grid(traces, height=4.2)
    for ax, tr in zip(axes[0], traces):
        if tr.section == "mesh" and tr.period_cycles > 1:
            # colour by the phase within the fault period: a fault-periodic
            # response then shows period_cycles coloured clusters.
            ph = np.round(tr.tau_p / tr.T).astype(int) % tr.period_cycles
            sc = ax.scatter(tr.y_p, tr.ydot_p, c=ph, cmap="viridis", s=10, vmin=0, vmax=tr.period_cycles - 1)
            cb = fig.colorbar(sc, ax=ax, pad=0.01)
            cb.set_label("mesh cycle within fault period", fontsize=8)
            cb.ax.tick_params(labelsize=7)
        else:
            ax.plot(tr.y_p, tr.ydot_p, "o", ms=3, color=_POINT)
        xlim, ylim = _poincare_limits(tr)
        ax.set_xlim(xlim)
        ax.set_ylim(ylim)
        ax.set_title(tr.title(), fontsize=10)
        ax.set_xlabel(tr.ylabel(), fontsize=9)
        ax.set_ylabel(tr.ydotlabel(), fontsize=9)
        txt = f"{tr.y_p.size} points"
        if tr.period_guess:
            txt += f"\n{tr.period_guess}"
        ax.text(0.02, 0.98, txt, transform=ax.transAxes, va="top", ha="left", fontsize=8,
                bbox=dict(boxstyle="round", fc="white", ec="0.7", alpha=0.9))
        ax.ticklabel_format(useOffset=False)
        _style(ax)
    fig.suptitle("Poincaré map", fontsize=11)
    return fig


def spectrum_figure(traces: Sequence[Trace], *, harmonics: int = 3, orders: int = 4):
    """Amplitude spectrum against ``w / w_n``: the full range up to
    ``harmonics + 0.5`` mesh harmonics with mesh (green) and fault-sideband
    (violet) markers, and a zoom on the mesh frequency with every identified
    sideband ``f_m +- k f_f`` labelled."""
    fig, axes = _grid(traces, rows=2, height=3.3)
    wmax = (harmonics + 0.5) * max(2 * np.pi / t.T for t in traces)
    top = max(float(t.spectrum.amplitude[1:].max()) for t in traces if t.spectrum is not None) * 1.15
    for col, tr in enumerate(traces):
        ax, az = axes[0][col], axes[1][col]
        if tr.spectrum is None:
            ax.text(0.5, 0.5, "no spectrum (run diverged)", transform=ax.transAxes, ha="center")
            continue
        sp = tr.spectrum
        w = 2 * np.pi * sp.freq
        m = w <= wmax
        ax.plot(w[m], sp.amplitude[m], color=_LINE, lw=0.8)
        wm, wf = 2 * np.pi * tr.f_mesh, (2 * np.pi * tr.f_fault if tr.f_fault else None)
        for n in range(1, harmonics + 1):
            ax.axvline(n * wm, color=_MESH, lw=0.8, ls="--", zorder=0,
                       label=r"mesh harmonics $n\Omega$" if n == 1 else None)
        ax.set_xlim(0, wmax)
        ax.set_ylim(0, top)
        ax.set_title(tr.title(), fontsize=10)
        ax.set_xlabel(r"dimensionless frequency $\omega/\omega_n$", fontsize=9)
        ax.set_ylabel(f"amplitude of {tr.signal_label} [{tr.signal_unit}]", fontsize=9)
        speed_axes(ax, tr.speed, kind="frequency", fontsize=7.5)
        _style(ax)

        # zoom on the mesh line: +-(orders + 1/2) fault spacings, or +-Omega/2 if healthy
        half = (orders + 0.5) * wf if wf else 0.5 * wm
        mz = (w >= wm - half) & (w <= wm + half)
        az.plot(w[mz], sp.amplitude[mz], color=_LINE, lw=0.9)
        az.axvline(wm, color=_MESH, lw=0.8, ls="--", zorder=0)
        if wf:
            for k in range(-orders, orders + 1):
                if k:
                    az.axvline(wm + k * wf, color=_FAULT, lw=0.6, ls=":", zorder=0)
            den = tr.fault_symbol or str(tr.period_cycles)
            az.plot([], [], color=_FAULT, lw=0.6, ls=":",
                    label=rf"$\Omega \pm k\Omega_f$, $\Omega_f = \Omega/{den}$"
                    + (rf" (${den}$ = {tr.period_cycles})" if tr.fault_symbol else ""))
        ax.legend(fontsize=7.5, loc="upper right", framealpha=0.85)
        zt = float(sp.amplitude[mz].max()) if mz.any() else 1.0
        found = [s for s in tr.sidebands if s.harmonic == 1 and s.found and abs(2 * np.pi * s.freq - wm) <= half]
        for s in found:
            x = 2 * np.pi * s.freq
            az.plot(x, s.amplitude, "v", ms=5, color=_FAULT if s.order else _MESH, zorder=3)
            lab = s.label.replace("f_m", r"$\Omega$").replace("f_f", r"$\Omega_f$") if s.order else r"$\Omega$"
            az.annotate(lab, (x, s.amplitude), xytext=(0, 6), textcoords="offset points", ha="center",
                        va="bottom", fontsize=7, rotation=90 if s.order else 0)
        if wf:
            az.legend(fontsize=7.5, loc="upper right", framealpha=0.85)
        az.set_xlim(wm - half, wm + half)
        # log scale: sidebands are often 1-10 % of the mesh line
        az.set_yscale("log")
        az.set_ylim(zt * 1e-4, zt * 6)
        az.set_xlabel(r"$\omega/\omega_n$ (zoom on the mesh frequency)", fontsize=9)
        az.set_ylabel(f"amplitude [{tr.signal_unit}] (log)", fontsize=9)
        note = (f"$\\Omega_f = \\Omega/{tr.period_cycles}$ = {wf:.4g}; {sum(1 for s in found if s.order)} sidebands found"
                if wf else "healthy: no fault sidebands expected")
        az.text(0.02, 0.97, note + f"\n{sp.window} window, {sp.n} samples", transform=az.transAxes,
                va="top", ha="left", fontsize=7.5, bbox=dict(boxstyle="round", fc="white", ec="0.7", alpha=0.9))
        _style(az)
    fig.suptitle("Amplitude spectrum", fontsize=11)
    return fig


def overview_figure(traces: Sequence[Trace]):
    """Phase portrait (top) and Poincaré map (bottom) in one figure, the
    layout of the paper's Figs 11-15 and 21-24."""
    fig, axes = _grid(traces, rows=2, height=3.6)
    xlim, ylim = _common_limits(traces, [t.y for t in traces], [t.ydot for t in traces])
    for col, tr in enumerate(traces):
        ax, ap = axes[0][col], axes[1][col]
        _phase_panel(ax, tr, xlim, ylim, legend_size=7.5)
        _phase(ap, tr, line=False)
        pxl, pyl = _poincare_limits(tr)
        ap.set_xlim(pxl)
        ap.set_ylim(pyl)
        ap.set_title("Poincaré map" + (f": {tr.period_guess}" if tr.period_guess else ""), fontsize=9.5)
        ap.set_xlabel(tr.ylabel(), fontsize=9)
        ap.set_ylabel(tr.ydotlabel(), fontsize=9)
        ap.ticklabel_format(useOffset=False)
        _style(ap)
    return fig


#: file stem -> figure function, in the order ``casgear simulate`` writes them.
FIGURES = {
    "time_history": time_history_figure,
    "phase_portrait": phase_portrait_figure,
    "poincare_map": poincare_figure,
    "spectrum": spectrum_figure,
    "overview": overview_figure,
}
