"""Bifurcation diagrams, LLE curves, motion bands and 2-D motion maps.

Works on :class:`casgear.dynamics.SweepResult` tables (``points`` and
``samples``), so a diagram can be redrawn from ``load_sweep(dir)`` without
recomputing anything.

* :func:`plot_bifurcation`: the Poincaré samples of one variable (default:
  the first sun-planet dynamic transmission error) over the swept
  parameter, one panel per model stacked (health above fault, as in the
  paper) or overlaid, a coloured band of the motion type under each panel,
  and the largest Lyapunov exponent under all of them.  Up and down
  sweeps (warm starts) are drawn in two colours and the parameter ranges
  where they reach different attractors (hysteresis) are shaded.
* :func:`plot_motion_map`: the motion type over a 2-D grid, e.g. (Omega, b).
* :func:`save_sweep_figures`: every figure a sweep directory calls for.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.colors import ListedColormap
from matplotlib.patches import Patch

from casgear.dynamics.hysteresis import hysteresis
from casgear.dynamics.results import SweepResult
from casgear.errors import InputError
from casgear.plots.base import new_axes, omega_label, save_figure, speed_axes

__all__ = ["MOTION_COLORS", "motion_category", "default_variable", "plot_bifurcation", "plot_motion_map",
           "plot_lle", "save_sweep_figures"]

#: Colour of each motion category (:func:`motion_category`).
MOTION_COLORS: dict[str, str] = {
    "period-1": "#4daf4a",
    "period-2": "#377eb8",
    "period-3": "#984ea3",
    "period-4": "#00bcd4",
    "period-5..16": "#a6761d",
    "period-17..64": "#f0c05a",
    "period-1 (fault)": "#1b7837",
    "period-2+ (fault)": "#80cdc1",
    "quasi-periodic": "#ff7f00",
    "chaotic": "#e41a1c",
    "unresolved": "#999999",
    "diverged": "#000000",
    "failed": "#dddddd",
}
_CATS = list(MOTION_COLORS)
_DIR_COLORS = {"cold": "#1f3b73", "up": "#1f77b4", "down": "#d62728"}
_MODEL_COLORS = ["#1f3b73", "#c0392b", "#2e7d32", "#6a1b9a"]


def motion_category(kind: str, period: int = 0, period_fault: int = 0) -> str:
    """Colour category of a motion: ``period-1`` .. ``period-4``, grouped
    longer periods, ``period-1 (fault)`` / ``period-2+ (fault)`` for a
    period that is a whole number of excitation periods of a faulty system
    (``period_fault > 0``), or the kind itself."""
    if kind == "periodic" and period_fault and int(period_fault) > 0:
        return "period-1 (fault)" if int(period_fault) == 1 else "period-2+ (fault)"
    if kind == "periodic":
        n = int(period)
        if n <= 4:
            return f"period-{n}"
        return "period-5..16" if n <= 16 else "period-17..64"
    return kind if kind in MOTION_COLORS else "unresolved"


def default_variable(result: SweepResult) -> str:
    """The variable a diagram shows by default: the first sun-planet dynamic
    transmission error output (``dte_sp*``), else the first output, else
    the first state."""
    outs = result.outputs
    for cand in outs:
        low = cand.lower()
        if low.startswith("dte_sp") or ("sp" in low and "dte" in low):
            return cand
    if outs:
        return outs[0]
    m = result.meta if "states" in result.meta else next(iter(result.meta.get("runs", {}).values()), {})
    states = m.get("states", [])
    if states:
        return states[0]
    raise InputError("the sweep has no outputs and no states to plot")


def _edges(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    if len(v) == 1:
        d = 0.5 * (abs(v[0]) or 1.0) * 0.02
        return np.array([v[0] - d, v[0] + d])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def _band(ax, x: np.ndarray, cats: Sequence[str], *, y0: float = 0.0, y1: float = 1.0) -> None:
    order = np.argsort(x)
    x = np.asarray(x)[order]
    cats = np.asarray(cats)[order]
    e = _edges(x)
    start = 0
    for i in range(1, len(x) + 1):
        if i == len(x) or cats[i] != cats[start]:
            ax.axvspan(e[start], e[i], ymin=y0, ymax=y1, color=MOTION_COLORS[cats[start]], lw=0)
            start = i


def _cats(points: pd.DataFrame) -> list[str]:
    pf = points["period_fault"] if "period_fault" in points else np.zeros(len(points), int)
    return [motion_category(k, n, f) for k, n, f in zip(points["motion"], points["period"], pf)]


def _label_model(name: str) -> str:
    return name


def plot_bifurcation(results: SweepResult | Sequence[SweepResult], variable: str | None = None, *,
                     layout: str = "stacked", lle: bool | None = None, bands: bool = True,
                     mark_hysteresis: bool = True, j: int | None = None, markersize: float = 2.0,
                     title: str | None = None, ylabel: str | None = None, figsize=None,
                     labels: Sequence[str] | None = None, ax=None):
    """Bifurcation diagram(s) of a 1-D sweep, motion bands and LLE curve.

    Parameters
    ----------
    results : SweepResult or sequence of them
        One per model (health, fault), or one holding several models
        (``load_sweep`` of a directory of sweeps).
    variable : str, optional
        Sample column on the vertical axis (default
        :func:`default_variable`).
    layout : {"stacked", "overlay"}
        One diagram panel per model (shared axes), or all in one panel.
    lle : bool, optional
        Draw the LLE panel (default: when any LLE was computed).
    bands : bool
        A strip under each diagram coloured by motion type (one strip per
        sweep direction).
    mark_hysteresis : bool
        Shade parameter ranges where the up and down sweeps reached
        different attractors.
    j : int, optional
        For a grid sweep: the line (index along the second parameter) to
        draw; default 0.
    labels : sequence of str, optional
        Panel labels per model (default: the model names).
    ax : matplotlib Axes, optional
        Draw only the diagram points into ``ax`` (every model and
        direction overlaid; no bands, LLE or hysteresis shading).

    Returns
    -------
    matplotlib.figure.Figure
    """
    if ax is not None:
        return _diagram_into(ax, results, variable, j=j, markersize=markersize, ylabel=ylabel)
    if layout not in ("stacked", "overlay"):
        raise InputError(f"layout = {layout!r}: must be 'stacked' or 'overlay'")
    res_list = [results] if isinstance(results, SweepResult) else list(results)
    if not res_list:
        raise InputError("results: nothing to plot")
    param = res_list[0].params[0]
    variable = variable or default_variable(res_list[0])
    runs = []  # (name, points, samples)
    for r in res_list:
        P, S = r.points, r.samples
        if len(r.params) > 1:
            jj = 0 if j is None else int(j)
            P = P[P["j"] == jj]
            S = S[S["j"] == jj] if len(S) else S
        for name in dict.fromkeys(P["model"]):
            runs.append((name, P[P["model"] == name], S[S["model"] == name] if len(S) else S))
    if lle is None:
        lle = any(np.isfinite(P["lle"]).any() for _, P, _ in runs if "lle" in P)
    n_diag = len(runs) if layout == "stacked" else 1
    names = list(labels) if labels is not None else [_display_name(res_list, n) for n, _, _ in runs]
    dirs_all = [list(dict.fromkeys(P["direction"])) for _, P, _ in runs]
    n_band_rows = max(len(d) for d in dirs_all)
    band_h = 0.07 * n_band_rows
    heights = []
    for _ in range(n_diag):
        heights += [1.0] + ([band_h] if bands else [])
    if lle:
        heights.append(0.55)
    # the engineer's units over the first diagram: mesh frequency (Hz) and input speed (rpm), when every
    # model shares one gear set's scale (what the sweep kept of its System, casgear.model.speeds)
    speeds = _shared_speeds(res_list) if param == "omega" else None
    if figsize is None:
        figsize = (8.0, 1.0 + 2.6 * n_diag + (1.5 if lle else 0) + (0.2 * n_band_rows * n_diag if bands else 0)
                   + (0.95 if speeds else 0))
    fig, axes = plt.subplots(len(heights), 1, sharex=True, figsize=figsize,
                             gridspec_kw={"height_ratios": heights, "hspace": 0.08})
    axes = np.atleast_1d(axes)
    k = 0
    diag_axes = []
    for r_i, (name, P, S) in enumerate(runs):
        if layout == "stacked" or r_i == 0:
            ax = axes[k]
            diag_axes.append(ax)
            bax = axes[k + 1] if bands else None
            k += 2 if bands else 1
        dirs = dirs_all[r_i]
        if len(S) and variable not in S.columns:
            raise InputError(f"variable = {variable!r}: not a column of the samples; "
                            f"choose one of {', '.join(c for c in S.columns if c not in ('model', 'direction'))}")
        for d in dirs:
            Sd = S[S["direction"] == d] if len(S) else S
            if len(Sd) == 0:
                continue
            if layout == "overlay" and len(runs) > 1:
                col = _MODEL_COLORS[r_i % len(_MODEL_COLORS)]
                lab = names[r_i] + ("" if d == "cold" else f" ({d})")
            else:
                col = _DIR_COLORS.get(d, "k")
                lab = {"cold": None, "up": "sweep up", "down": "sweep down"}[d]
            ax.plot(Sd[param], Sd[variable], ".", ms=markersize * (0.75 if d == "down" else 1.0), mew=0,
                    color=col, alpha=0.8 if d == "down" else 0.9, rasterized=True, label=None)
            if lab:
                ax.plot([], [], "o", ms=4, color=col, label=lab)
        if mark_hysteresis and {"up", "down"} <= set(dirs):
            H = hysteresis(SweepResult(P, S, {"sweep": {"params": [param]}}), model=name)
            if len(H):
                e = _edges(H[param].to_numpy())
                first = True
                for q, diff in enumerate(~H["same"].to_numpy()):
                    if diff:
                        ax.axvspan(e[q], e[q + 1], color="#ffe08a", alpha=0.5, lw=0,
                                   label="coexisting attractors" if first else None, zorder=0)
                        first = False
        if layout == "stacked":
            ax.set_ylabel(ylabel or variable)
            ax.text(0.01, 0.97, names[r_i], transform=ax.transAxes, va="top", ha="left", fontsize=9,
                    bbox=dict(fc="white", ec="none", alpha=0.8))
        if bands and bax is not None:
            nd = len(dirs)
            for q, d in enumerate(dirs):
                Pd = P[P["direction"] == d]
                if layout == "overlay" and len(runs) > 1:
                    # one strip per model and direction in overlay mode
                    pass
                _band(bax, Pd[param].to_numpy(), _cats(Pd), y0=1 - (q + 1) / nd, y1=1 - q / nd)
            bax.set_yticks([1 - (q + 0.5) / nd for q in range(nd)])
            bax.set_yticklabels([("motion" if d == "cold" else d) for d in dirs], fontsize=7)
            bax.set_ylim(0, 1)
            bax.tick_params(axis="y", length=0)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper right", fontsize=7, markerscale=1, framealpha=0.8)
    if layout == "overlay":
        diag_axes[0].set_ylabel(ylabel or variable)
    if lle:
        lax = axes[-1]
        plot_lle(res_list, ax=lax, j=j, labels=dict(zip([n for n, _, _ in runs], names)))
    # legend of the motion colours actually used
    used = []
    for _, P, _ in runs:
        used += _cats(P)
    used = [c for c in _CATS if c in set(used)]
    axes[-1].set_xlabel(omega_label(param))
    n_title = title.count("\n") + 1 if title else 0
    top_in = (0.3 * n_title + 0.22 * (bands and bool(used)) * (1 + (len(used) > 6))
              + 0.95 * bool(speeds))
    fig.subplots_adjust(left=0.1, right=0.97, bottom=0.55 / figsize[1], top=1 - (0.15 + top_in) / figsize[1])
    if speeds:
        speed_axes(diag_axes[0], speeds, fontsize=7.0)
    if title:
        fig.suptitle(title, y=1 - 0.08 / figsize[1], va="top")
    if bands and used:
        fig.legend([Patch(color=MOTION_COLORS[c]) for c in used], used, loc="upper center",
                   ncol=min(len(used), 6), fontsize=7, frameon=False,
                   bbox_to_anchor=(0.5, 1 - (0.05 + 0.3 * n_title) / figsize[1]))
    for ax in diag_axes:
        ax.margins(x=0)
    return fig


def _display_name(res_list, name: str) -> str:
    """The model's own name (``meta.name``, e.g. ``newgear-A``) for the System ``name``
    (``planetary_newgear_A_exact``) when the sweep recorded it, else ``name``."""
    for r in res_list:
        runs = r.meta.get("runs")
        for m in (list(runs.values()) if isinstance(runs, dict) else []) + [r.meta]:
            if isinstance(m, dict) and m.get("model") == name and m.get("model_name"):
                return str(m["model_name"])
    return name


def _shared_speeds(res_list):
    """``meta["speeds"]`` (:func:`casgear.model.speeds.speed_meta`) of the first result when every
    result has one with the same scale of the Hz and rpm axes (``f_n`` and ``z_r``: a healthy and a
    chipped model of one gearbox share it, though their gear-set records differ by the fault), else
    None (no common Hz axis)."""
    found = []
    for r in res_list:
        metas = [m for m in (r.meta.get("runs") or {}).values()] if isinstance(r.meta.get("runs"), dict) else []
        for m in metas or [r.meta]:
            found.append(m.get("speeds") if isinstance(m, dict) else None)

    def scale(f):
        try:
            return float(f["scales"]["f_n"]), int(f["gear_set"]["teeth_ring"])
        except (KeyError, TypeError, ValueError):
            return None

    if not found or any(scale(f) is None for f in found) or any(scale(f) != scale(found[0]) for f in found[1:]):
        return None
    return found[0]


def _diagram_into(ax, results, variable, *, j, markersize, ylabel):
    res_list = [results] if isinstance(results, SweepResult) else list(results)
    param = res_list[0].params[0]
    variable = variable or default_variable(res_list[0])
    ci = 0
    for r in res_list:
        S = r.samples
        if len(r.params) > 1 and len(S):
            S = S[S["j"] == (0 if j is None else int(j))]
        if not len(S):
            continue
        for (name, d), g in S.groupby(["model", "direction"], sort=False):
            ax.plot(g[param], g[variable], ".", ms=markersize, mew=0, rasterized=True,
                    color=_MODEL_COLORS[ci % len(_MODEL_COLORS)], label=name + ("" if d == "cold" else f" ({d})"))
            ci += 1
    ax.set_xlabel(param)
    ax.set_ylabel(ylabel or variable)
    if ci > 1:
        ax.legend(fontsize=7, markerscale=3)
    return ax.figure


def plot_lle(results: SweepResult | Sequence[SweepResult], *, ax=None, j: int | None = None,
             labels: dict[str, str] | None = None, speeds: bool | None = None):
    """The largest Lyapunov exponent over the first swept parameter, one
    curve per model and direction (per unit dimensionless time); ``labels``
    maps model names to legend names.  ``speeds``: Omega also in mesh Hz and
    input rpm (:func:`casgear.plots.base.speed_axes`, when the results share one
    gear set's scale); default True on a figure of its own (``ax`` None), False
    on a given axes (:func:`plot_bifurcation` labels its top diagram instead).
    Returns the figure."""
    res_list = [results] if isinstance(results, SweepResult) else list(results)
    own = ax is None
    param = res_list[0].params[0]
    sp = _shared_speeds(res_list) if param == "omega" and (own if speeds is None else speeds) else None
    fig, ax = new_axes(ax, figsize=(8, 3.1 if sp else 2.2))
    ci = 0
    for r in res_list:
        P = r.points
        if len(r.params) > 1:
            P = P[P["j"] == (0 if j is None else int(j))]
        for name in dict.fromkeys(P["model"]):
            for d in dict.fromkeys(P["direction"]):
                Q = P[(P["model"] == name) & (P["direction"] == d)].sort_values(param)
                if not np.isfinite(Q["lle"]).any():
                    continue
                lab = (labels or {}).get(name, name) + ("" if d == "cold" else f" ({d})")
                ls = "--" if d == "down" else "-"
                ax.plot(Q[param], Q["lle"], ls, lw=0.9, color=_MODEL_COLORS[ci % len(_MODEL_COLORS)], label=lab)
            ci += 1
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_ylabel("LLE")
    ax.set_xlabel(omega_label(param))
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize=7, ncol=2, framealpha=0.8)
    if sp:
        speed_axes(ax, sp, fontsize=7.0)
    return fig


def plot_motion_map(result: SweepResult, *, model: str | None = None, direction: str | None = None,
                    ax=None, title: str | None = None):
    """Motion type over a 2-D grid (first swept parameter on x, second on y).

    Parameters
    ----------
    result : SweepResult
        A grid sweep (two swept parameters).
    model, direction : str, optional
        Which model and sweep direction (default: the first ones).

    Returns
    -------
    matplotlib.figure.Figure
    """
    if len(result.params) != 2:
        raise InputError(f"plot_motion_map: the sweep has {len(result.params)} swept parameter(s), needs 2")
    p1, p2 = result.params
    P = result.points
    model = model or P["model"].iloc[0]
    direction = direction or P["direction"].iloc[0]
    P = P[(P["model"] == model) & (P["direction"] == direction)]
    v1 = np.sort(P[p1].unique())
    v2 = np.sort(P[p2].unique())
    cats = _cats(P)
    codes = np.full((len(v2), len(v1)), np.nan)
    i1 = np.searchsorted(v1, P[p1].to_numpy())
    i2 = np.searchsorted(v2, P[p2].to_numpy())
    codes[i2, i1] = [_CATS.index(c) for c in cats]
    if ax is None:
        fig, ax = plt.subplots(figsize=(7.5, 5.0))
    else:
        fig = ax.figure
    cmap = ListedColormap([MOTION_COLORS[c] for c in _CATS])
    ax.pcolormesh(_edges(v1), _edges(v2), codes, cmap=cmap, vmin=-0.5, vmax=len(_CATS) - 0.5, shading="flat",
                  rasterized=True)
    used = [c for c in _CATS if c in set(cats)]
    ax.legend([Patch(color=MOTION_COLORS[c]) for c in used], used, loc="upper left", bbox_to_anchor=(1.01, 1.0),
              fontsize=8, frameon=False)
    ax.set_xlabel(omega_label(p1))
    ax.set_ylabel(p2)
    ax.set_title(title or f"{_display_name([result], model)}: motion type"
                 + ("" if direction == "cold" else f" ({direction} sweep)"),
                 fontsize=10)
    if p1 == "omega":       # also in mesh Hz and input rpm (the sweep's gear set); the title goes above them
        speed_axes(ax, result.meta.get("speeds"), fontsize=7.0)
    fig.tight_layout()
    return fig


def save_sweep_figures(results: SweepResult | Sequence[SweepResult], out: str | Path, *,
                       variable: str | None = None, labels: Sequence[str] | None = None,
                       title: str | None = None, dpi: int = 150) -> list[Path]:
    """Write the figures of a sweep: ``bifurcation.png`` (1-D) or
    ``motion_map_<model>[_<direction>].png`` (grids).  ``labels`` name the
    models in the panels.  Returns the paths written."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    res_list = [results] if isinstance(results, SweepResult) else list(results)
    paths = []
    if len(res_list[0].params) == 1:
        fig = plot_bifurcation(res_list, variable, labels=labels, title=title)
        paths.append(save_figure(fig, out / "bifurcation.png", dpi=dpi))
    else:
        names = [n for r in res_list for n in dict.fromkeys(r.points["model"])]
        to_label = dict(zip(names, labels)) if labels is not None else {}
        for r in res_list:
            for name in dict.fromkeys(r.points["model"]):
                for d in dict.fromkeys(r.points["direction"]):
                    lab = None
                    if name in to_label:
                        lab = f"{to_label[name]}: motion type" + ("" if d == "cold" else f" ({d} sweep)")
                        if title:
                            lab = f"{title}\n{lab}"
                    fig = plot_motion_map(r, model=name, direction=d, title=lab)
                    stem = f"motion_map_{name}" + ("" if d == "cold" else f"_{d}")
                    paths.append(save_figure(fig, out / f"{stem}.png", dpi=dpi))
    return paths
