"""The paper-reproduction report: study settings, study results, the claims
table and ``index.html``.

``casgear reproduce`` (:mod:`casgear.cli.reproduce`) runs the scripts in
``studies/`` one after the other; each returns a :class:`StudyResult` (its
figures with captions, its rows of the claims table, its wall time) and this
module writes them into one page, ``OUT/index.html``, with the run's
provenance (casgear version, git revision, model hashes, solver settings).

Layout of ``OUT``::

    index.html            every figure with its caption, the claims table, metadata
    reproduce.json        the same content, machine readable
    claims.md             the claims table in Markdown
    figures/*.png         one file per figure, named after the paper's figure numbers
    sweeps/<name>/        the sweep tables (casgear.dynamics.load_sweep) and, while
                          a sweep runs, its per-chunk checkpoints (resume)
    studies/<study>.json  one finished study's result (``--resume`` skips it)

What the studies share lives here: the run sizes (:data:`MODES`), the two
default models built once per process (:class:`StudyContext`), sweeps that
checkpoint into ``OUT/sweeps`` and resume, the fault system's second
Poincaré section (one sample per fault period, :func:`fault_section`), the
"more complex" comparison of two motions (:func:`complexity_rank`) and the
figure/claim records.

Conventions
-----------
* Everything is dimensionless (DESIGN.md): ``omega`` = Omega = w_m / w_n,
  ``backlash`` = b / b_c; the diagram variable is ``dte_sp1``, the
  sun-planet dynamic transmission error of planet 1 over ``b_c``.
* Every "period-n" says the section it counts in: "(mesh)" = samples every
  mesh period T, "(fault)" = samples every fault period ``z_s T`` (18 T for
  the default model's chipped sun tooth).  The fault system is swept with a
  sample every mesh period over a whole number of fault periods; its
  fault-section samples are the mesh samples at base cycles that are
  multiples of ``z_s`` (fault phase 0), classified again with the same LLE.
* Motion complexity (:func:`complexity_rank`, :func:`compare_motions`):
  period-n counts ``n`` in fault periods for both systems (a health orbit of
  period n (mesh) repeats after ``lcm(n, z_s) / z_s`` fault periods),
  quasi-periodic 100, chaotic 1000.  Sampled per mesh period instead, every
  fault-periodic orbit is "multi-period" (18 points), which is the paper's
  view and is reported too.
"""
from __future__ import annotations

import html
import json
import math
import os
import platform
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from casgear.io import jsonable as _jsonable
from casgear.io import write_text
from casgear.spec import SpecError

__all__ = [
    "Mode",
    "MODES",
    "mode_for",
    "Figure",
    "Claim",
    "StudyResult",
    "StudyContext",
    "Portrait",
    "fault_section",
    "complexity_rank",
    "coarse_kind",
    "intervals_text",
    "line_results",
    "chaotic_amplitude",
    "amplitudes",
    "back_contact",
    "compare_motions",
    "complexity_summary",
    "relabel",
    "write_index",
    "claims_markdown",
    "study_main",
    "studies_dir",
]

#: Health and fault model files of the studies (bundled names, DESIGN.md's default model).
MODELS = {"health": "paper-health", "fault": "paper-fault"}
#: The diagram variable: sun-planet dynamic transmission error of planet 1 (over b_c).
VARIABLE = "dte_sp1"


# --------------------------------------------------------------------------
# run sizes
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class Mode:
    """Sizes of one reproduce run.

    Attributes
    ----------
    name : {"full", "quick", "smoke"}
    points : int
        Values per main 1-D sweep (Figs 6-7, 16-17).
    zoom_points, line_points : int
        Values of the zoom sweep (Fig 9) and per line of the several-b /
        several-Omega sweeps (Figs 10, 20).
    transient : int
        Mesh periods discarded at every point (the paper: 500).
    samples_health : int
        Mesh periods sampled per point for the health system (>= 2 x 64 to
        resolve every period up to 64).
    fault_periods : int
        Fault periods sampled per point for the fault system (a sample every
        mesh period: ``fault_periods * z_s`` samples; the fault section gets
        ``fault_periods`` of them, periods up to ``fault_periods // 2``).
    portrait_health, portrait_fault_periods : int
        Poincaré samples of the phase-portrait points: mesh periods (health),
        fault periods (fault).
    dense_periods : int
        Mesh periods of trajectory drawn in the phase portraits.
    steps_per_period : int
        RK4 steps per mesh period.
    rtol : float
        Point-identity tolerance of the motion classification, relative to
        the attractor size.  1e-5, not the classifier's 1e-3: the chipped
        tooth modulates the mesh-section samples of a fault-periodic orbit by
        ~3e-4 of its size, and 1e-3 would report a period-18 (mesh) orbit as
        period-6.
    workers : int or None
        Local processes per sweep (None: every core).
    dpi : int
    """

    name: str
    points: int
    zoom_points: int
    line_points: int
    transient: int
    samples_health: int
    fault_periods: int
    portrait_health: int
    portrait_fault_periods: int
    dense_periods: int
    steps_per_period: int = 256
    rtol: float = 1e-5
    workers: int | None = None
    dpi: int = 130

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


MODES: dict[str, Mode] = {
    "full": Mode("full", points=1000, zoom_points=400, line_points=400, transient=500, samples_health=200,
                 fault_periods=36, portrait_health=1000, portrait_fault_periods=300, dense_periods=72),
    "quick": Mode("quick", points=200, zoom_points=150, line_points=120, transient=300, samples_health=144,
                  fault_periods=12, portrait_health=400, portrait_fault_periods=100, dense_periods=36),
    # tests: a few points and periods, in-process (no worker start-up)
    "smoke": Mode("smoke", points=5, zoom_points=4, line_points=3, transient=20, samples_health=24,
                  fault_periods=2, portrait_health=24, portrait_fault_periods=2, dense_periods=4,
                  workers=1, dpi=60),
}


def mode_for(quick: bool = False, smoke: bool = False) -> Mode:
    """``smoke`` > ``quick`` > full."""
    return MODES["smoke" if smoke else "quick" if quick else "full"]


# --------------------------------------------------------------------------
# records
# --------------------------------------------------------------------------
@dataclass
class Figure:
    """One figure of the report: ``file`` relative to ``OUT`` (``figures/x.png``)."""

    file: str
    caption: str
    paper: str = ""  # the paper's figure number(s), e.g. "6"

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class Claim:
    """One row of the claims table.

    ``agree`` is "yes", "partly", "no" or "n/a" (nothing to compare: the
    paper's claim concerns its own lost parameters only).
    """

    paper: str      # the paper's claim, in its words (shortened)
    ours: str       # what we measured
    agree: str      # yes | partly | no | n/a
    where: str = ""  # paper figure / section
    note: str = ""  # why the verdict

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class StudyResult:
    """What one study hands to the report."""

    name: str
    title: str
    figures: list[Figure] = field(default_factory=list)
    claims: list[Claim] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    wall_s: float = float("nan")
    sweeps: dict[str, dict[str, Any]] = field(default_factory=dict)  # name -> {wall_s, points, dir}
    mode: str = ""
    tables: dict[str, list[dict[str, Any]]] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        return _jsonable(d)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "StudyResult":
        d = dict(d)
        d["figures"] = [Figure(**f) for f in d.get("figures", [])]
        d["claims"] = [Claim(**c) for c in d.get("claims", [])]
        return cls(**d)


# --------------------------------------------------------------------------
# motion helpers
# --------------------------------------------------------------------------
def complexity_rank(kind: str, period: int = 0) -> float:
    """Complexity of a motion for "is the fault system more complex here":
    period-n -> n (counted in the system's own excitation period),
    quasi-periodic -> 100, chaotic -> 1000; unresolved, diverged and failed
    points have no rank (NaN) and are left out of comparisons."""
    if kind == "periodic":
        return float(period)
    return {"quasi-periodic": 100.0, "chaotic": 1000.0}.get(kind, float("nan"))


def coarse_kind(kind: str, period: int = 0) -> str:
    """"period-1", "period-n" (n > 1), "quasi-periodic", "chaotic" or the kind."""
    if kind == "periodic":
        return "period-1" if int(period) == 1 else "period-n"
    return kind


def fault_section(result, period_cycles: int, *, rtol: float = 1e-5, max_period: int = 64):
    """The fault section of a fault system's mesh-section sweep.

    Keeps the samples at base cycles that are multiples of ``period_cycles``
    (fault phase 0, one per fault period) and classifies each point again from
    them, with the same LLE (an exponent does not depend on the section).

    Parameters
    ----------
    result : casgear.dynamics.SweepResult
        A sweep with ``section="mesh"`` whose samples cover whole fault periods.
    period_cycles : int
        Mesh periods per fault period (``system.period_cycles``).
    rtol, max_period : see :func:`casgear.dynamics.classify_motion`.

    Returns
    -------
    SweepResult
        Same points (``section`` "fault"; ``motion``, ``period``,
        ``period_fault``, ``label``, ``n_distinct`` from the fault-section
        samples) and the fault-section samples only.
    """
    from casgear.dynamics import SweepResult, classify_motion
    from casgear.dynamics.results import POINTS

    pc = int(period_cycles)
    P, S = result.points.copy(), result.samples
    S = S[(S["cycle"] % pc) == 0].reset_index(drop=True) if len(S) else S
    states = POINTS.states(P)
    groups = {k: g for k, g in S.groupby("point")} if len(S) else {}
    kinds, periods, labels, nd = [], [], [], []
    for _, r in P.iterrows():
        g = groups.get(r["point"])
        if r["status"] != "ok" or g is None or len(g) == 0:
            kinds.append(r["motion"] if r["status"] != "ok" else "failed")
            periods.append(0)
            labels.append(kinds[-1])
            nd.append(0)
            continue
        lle = r["lle"] if np.isfinite(r["lle"]) else None
        m = classify_motion(g[states].to_numpy(), lle=lle, section="fault", rtol=rtol,
                            max_period=max(1, min(max_period, len(g) // 2)))
        kinds.append(m.kind)
        periods.append(m.period)
        labels.append(m.label)
        nd.append(m.n_distinct)
    P["motion"], P["period"], P["label"], P["n_distinct"] = kinds, periods, labels, nd
    P["section"] = "fault"
    P["period_fault"] = [n if k == "periodic" else 0 for k, n in zip(kinds, periods)]
    meta = dict(result.meta)
    return SweepResult(P, S, meta, result.path, result.complete)


def intervals_text(points: pd.DataFrame, param: str, label: str = "label", *, min_points: int = 1,
                   limit: int = 12, fmt: str = "{:.3g}") -> str:
    """Motion intervals along ``param`` as text: "0.05..0.53 period-1 (mesh); ...".

    Runs shorter than ``min_points`` are merged into a count "(+k short runs)".
    """
    from casgear.dynamics import motion_intervals

    if len(points) == 0:
        return "no points"
    iv = motion_intervals(points, param, label=label)
    parts, short = [], 0
    for _, r in iv.iterrows():
        if r["points"] < min_points:
            short += 1
            continue
        rng = fmt.format(r["start"]) if r["start"] == r["stop"] else f"{fmt.format(r['start'])}..{fmt.format(r['stop'])}"
        parts.append(f"{rng} {r['label']}")
    txt = "; ".join(parts[:limit]) + (f"; ... ({len(parts) - limit} more)" if len(parts) > limit else "")
    if short:
        txt += f" (+{short} run{'s' if short > 1 else ''} shorter than {min_points} points)"
    return txt


def chaotic_amplitude(result, variable: str = VARIABLE) -> float:
    """Mean peak-to-peak extent of ``variable`` over the Poincaré samples of
    the chaotic points (NaN if none): "the amplitude of chaotic motion"."""
    P, S = result.points, result.samples
    ids = P.loc[P["motion"] == "chaotic", "point"]
    if len(ids) == 0 or len(S) == 0:
        return float("nan")
    g = S[S["point"].isin(ids)].groupby("point")[variable]
    return float((g.max() - g.min()).mean())


def back_contact(result) -> pd.Series:
    """Per point (indexed by point id): whether any Poincaré sample has a
    mesh on its back flank (``contact_* == -1``, deflection below ``-b``).

    Why it matters: with the dead zone ``f(d)`` of half-width ``b``, an
    orbit that never reaches a back flank obeys equations in ``d - b`` that
    do not contain ``b`` at all (the static state is ``d = b + F/k``), so
    without back-flank contact the motion is the same for every ``b`` and the
    diagram just shifts by ``b``.  Samples see contacts only at the section
    times, so False is a lower bound.
    """
    S = result.samples
    cols = [c for c in S.columns if c.startswith("contact_")] if len(S) else []
    if not cols:
        return pd.Series(dtype=bool)
    return (S[cols] < 0).any(axis=1).groupby(S["point"]).any()


def amplitudes(result, variable: str = VARIABLE) -> pd.Series:
    """Peak-to-peak extent of ``variable`` over each point's Poincaré samples,
    indexed by point id."""
    S = result.samples
    if len(S) == 0:
        return pd.Series(dtype=float)
    g = S.groupby("point")[variable]
    return g.max() - g.min()


def compare_motions(health, fault, fault_fs, param: str, period_cycles: int) -> pd.DataFrame:
    """Point-by-point comparison of the health and fault sweeps over the same
    values of ``param`` (cold starts, so point ``i`` matches point ``i``).

    Returns
    -------
    DataFrame with ``param``; ``h_label``, ``h_kind``, ``h_period``,
    ``h_rank`` (health, mesh section); ``fm_label``, ``fm_period`` (fault,
    mesh section); ``f_label``, ``f_kind``, ``f_period``, ``f_rank`` (fault,
    fault section: its own excitation period); ``h_lle``, ``f_lle``;
    ``h_amp``, ``f_amp`` (peak-to-peak DTE over the samples), ``h_min``,
    ``h_max``, ``f_min``, ``f_max`` (its envelope); and
    ``more_complex`` / ``less_complex`` (fault rank above / below health
    rank; False where a rank is undefined).

    Notes
    -----
    Both ranks count periods in the same section, the fault period
    ``P = period_cycles`` mesh periods: the health system's period-n (mesh)
    orbit repeats after ``lcm(n, P) / P`` fault periods (``h_period_fault``),
    so a period-2 (mesh) health orbit and a period-1 (fault) fault orbit are
    equally complex (P = 18 is even), and the fault system counts as more
    complex only where it adds a subharmonic of its own or loses periodicity.
    """
    H, F, Ff = (r.points.sort_values("i").reset_index(drop=True) for r in (health, fault, fault_fs))
    ah, af = amplitudes(health), amplitudes(fault)
    df = pd.DataFrame({
        param: H[param].to_numpy(),
        "h_label": H["label"].to_numpy(), "h_kind": H["motion"].to_numpy(), "h_period": H["period"].to_numpy(),
        "fm_label": F["label"].to_numpy(), "fm_kind": F["motion"].to_numpy(), "fm_period": F["period"].to_numpy(),
        "f_label": Ff["label"].to_numpy(), "f_kind": Ff["motion"].to_numpy(), "f_period": Ff["period"].to_numpy(),
        "h_lle": H["lle"].to_numpy(), "f_lle": F["lle"].to_numpy(),
        "h_amp": ah.reindex(H["point"]).to_numpy(), "f_amp": af.reindex(F["point"]).to_numpy(),
    })
    for tag, r, T in (("h", health, H), ("f", fault, F)):
        g = r.samples.groupby("point")[VARIABLE] if len(r.samples) else None
        df[f"{tag}_min"] = g.min().reindex(T["point"]).to_numpy() if g is not None else np.nan
        df[f"{tag}_max"] = g.max().reindex(T["point"]).to_numpy() if g is not None else np.nan
    if not np.allclose(F[param].to_numpy(), df[param].to_numpy()):
        raise SpecError(f"compare_motions: the health and fault sweeps have different {param} values")
    pc = int(period_cycles)
    df["h_period_fault"] = [math.lcm(int(n), pc) // pc if k == "periodic" and n > 0 else 0
                            for k, n in zip(df["h_kind"], df["h_period"])]
    df["h_rank"] = [complexity_rank(k, n) for k, n in zip(df["h_kind"], df["h_period_fault"])]
    df["f_rank"] = [complexity_rank(k, n) for k, n in zip(df["f_kind"], df["f_period"])]
    ok = np.isfinite(df["h_rank"]) & np.isfinite(df["f_rank"])
    df["more_complex"] = ok & (df["f_rank"] > df["h_rank"])
    df["less_complex"] = ok & (df["f_rank"] < df["h_rank"])
    df["ranked"] = ok
    return df


def complexity_summary(cmp: pd.DataFrame) -> dict[str, Any]:
    """Fractions for the claims table from :func:`compare_motions`.

    ``more``/``same``/``less``: fraction of ranked points where the fault's
    motion is more / equally / less complex than health's, periods counted
    in fault periods for both (see :func:`compare_motions`); ``mesh_more``:
    fraction of all points where the fault ranks above health with both
    ranked in the mesh section; ``mesh_more_on_health_periodic``: among the points where
    health is periodic, the fraction where the fault's *mesh-section* period
    is longer than health's (the paper's view, one sample per mesh period);
    ``fault_chaotic_on_health_periodic``: among the same points, the fraction
    where the fault is chaotic; ``kind_agree``: fraction of ranked points
    whose coarse kind (periodic / quasi-periodic / chaotic) is the same.
    """
    r = cmp[cmp["ranked"]]
    n = max(len(r), 1)
    hp = cmp[cmp["h_kind"] == "periodic"]
    nhp = max(len(hp), 1)
    fm_longer = (hp["fm_kind"] != "periodic") | (hp["fm_period"] > hp["h_period"])
    # the paper's view: both ranked in the mesh section (one sample per mesh period)
    rh = np.array([complexity_rank(k, n) for k, n in zip(cmp["h_kind"], cmp["h_period"])])
    rf = np.array([complexity_rank(k, n) for k, n in zip(cmp["fm_kind"], cmp["fm_period"])])
    all_longer = np.isfinite(rh) & np.isfinite(rf) & (rf > rh)
    kind = lambda k: np.where(k == "periodic", "periodic", k)  # noqa: E731
    return {
        "ranked": int(len(r)), "points": int(len(cmp)),
        "more": float(r["more_complex"].sum() / n), "less": float(r["less_complex"].sum() / n),
        "same": float(((~r["more_complex"]) & (~r["less_complex"])).sum() / n),
        "health_periodic_points": int(len(hp)),
        "mesh_more": float(all_longer.sum() / max(len(cmp), 1)),
        "mesh_more_on_health_periodic": float(fm_longer.sum() / nhp) if len(hp) else float("nan"),
        "fault_chaotic_on_health_periodic": float((hp["f_kind"] == "chaotic").sum() / nhp) if len(hp) else float("nan"),
        "fault_section_more_on_health_periodic": float(hp["more_complex"].sum() / nhp) if len(hp) else float("nan"),
        "kind_agree": float((kind(r["h_kind"].to_numpy()) == kind(r["f_kind"].to_numpy())).sum() / n),
    }


def line_results(result, line_param: str, *, name: str) -> list:
    """Split a grid sweep into one 1-D SweepResult per line of ``line_param``
    (the second swept parameter), labelled ``"<name>, <param> = <value>"`` in
    the ``model`` column (the panel label of the diagrams)."""
    from casgear.dynamics import SweepResult

    P, S = result.points, result.samples
    first = [p for p in result.params if p != line_param][0]
    meta = _sweep_meta(result)
    out = []
    sym = {"backlash": "b", "omega": "Ω"}.get(line_param, line_param)
    for j in sorted(P["j"].unique()):
        Pj = P[P["j"] == j].copy()
        Sj = S[S["j"] == j].copy() if len(S) else S
        v = float(Pj[line_param].iloc[0])
        lab = f"{name}, {sym} = {v:g}"
        Pj["model"] = lab
        if len(Sj):
            Sj["model"] = lab
        m = dict(meta)
        m["sweep"] = dict(m.get("sweep", {}), params=[first])
        out.append(SweepResult(Pj.reset_index(drop=True), Sj.reset_index(drop=True), m, result.path, result.complete))
    return out


def _sweep_meta(result) -> dict[str, Any]:
    m = dict(result.meta)
    if "runs" in m and "sweep" not in m:
        m = dict(next(iter(m["runs"].values())))
    return m


def relabel(result, label: str):
    """A copy of a SweepResult whose ``model`` column reads ``label`` (the
    panel label of :func:`casgear.plots.plot_bifurcation`)."""
    from casgear.dynamics import SweepResult

    P = result.points.copy()
    P["model"] = label
    S = result.samples.copy() if len(result.samples) else result.samples
    if len(S):
        S["model"] = label
    return SweepResult(P, S, dict(result.meta), result.path, result.complete)


# --------------------------------------------------------------------------
# the context the studies run in
# --------------------------------------------------------------------------
_BUILT: dict[str, tuple[Any, Any, Any]] = {}


def _build(kind: str):
    """(spec, tvms, System) of the health or fault default model, built once
    per process (the TVMS over the fault period takes ~1 s)."""
    hit = _BUILT.get(kind)
    if hit is None:
        import warnings

        from casgear.model import build_planetary, default_tvms
        from casgear.spec import load_model

        spec = load_model(MODELS[kind])
        with warnings.catch_warnings():
            # Sainsot's fit range warning: documented in docs/stiffness.md, said once per run in the report
            warnings.simplefilter("ignore")
            tvms = default_tvms(spec)
            system = build_planetary(spec, tvms=tvms)
        hit = _BUILT[kind] = (spec, tvms, system)
    return hit


@dataclass
class Portrait:
    """One operating point of a phase-portrait study, for one model.

    ``traces`` maps the section ("mesh", and "fault" for the fault system) to
    a :class:`casgear.plots.Trace`; ``labels`` to the motion label in that
    section; ``lle`` is the largest Lyapunov exponent (per unit tau).
    """

    kind: str
    omega: float
    backlash: float
    traces: dict[str, Any]
    labels: dict[str, str]
    motions: dict[str, tuple[str, int]]
    lle: float
    amplitude: float
    status: str


def study_context(context: "StudyContext | None", out_dir, quick: bool = False, smoke: bool = False, *,
                  resume: bool = False, workers=None, show_progress: bool = True) -> "StudyContext":
    """The context a study's ``run`` works in: the one it was given (by
    ``casgear reproduce``), or a new one for a stand-alone run."""
    if context is not None:
        return context
    return StudyContext(out_dir, mode_for(quick, smoke), resume=resume, workers=workers,
                        show_progress=show_progress)


class StudyContext:
    """Where a study runs: output directory, run sizes, resume flag, models.

    Parameters
    ----------
    out : path
        The reproduce output directory (figures go to ``out/figures``,
        sweeps to ``out/sweeps``).
    mode : Mode
    resume : bool
        Continue interrupted sweeps (and reuse finished ones) found in
        ``out/sweeps``.
    workers : int, optional
        Override the mode's worker count.
    show_progress : bool
    """

    def __init__(self, out: str | Path, mode: Mode, *, resume: bool = False, workers: int | None = None,
                 show_progress: bool = True):
        self.out = Path(out)
        self.mode = mode
        self.resume = bool(resume)
        self.workers = workers if workers is not None else mode.workers
        self.show_progress = show_progress
        self.fig_dir = self.out / "figures"
        self.sweep_dir = self.out / "sweeps"
        self.fig_dir.mkdir(parents=True, exist_ok=True)
        self.sweep_dir.mkdir(parents=True, exist_ok=True)
        self.sweeps: dict[str, dict[str, Any]] = {}
        self._pms: dict[str, Any] = {}

    # models -------------------------------------------------------------
    def spec(self, kind: str):
        return _build(kind)[0]

    def tvms(self, kind: str):
        return _build(kind)[1]

    def system(self, kind: str):
        return _build(kind)[2]

    def period_map(self, kind: str):
        pm = self._pms.get(kind)
        if pm is None:
            import warnings

            from casgear.solve import period_map

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                pm = self._pms[kind] = period_map(self.system(kind), steps_per_period=self.mode.steps_per_period)
        return pm

    def samples_for(self, kind: str) -> int:
        """Mesh-period samples per point: ``samples_health``, or whole fault
        periods for the fault system."""
        if kind == "fault":
            return self.mode.fault_periods * self.system("fault").period_cycles
        return self.mode.samples_health

    # sweeps -------------------------------------------------------------
    def sweep(self, name: str, kind: str, params, *, fix: Mapping[str, float] | None = None,
              lyapunov: bool = True, samples: int | None = None, transient: int | None = None,
              chunk_size: int | None = None):
        """A checkpointed sweep of the health or fault model into
        ``out/sweeps/<name>`` (mesh section, cold starts: the paper's
        protocol), resumed when the context resumes.

        Returns the SweepResult; its wall time is recorded in :attr:`sweeps`.
        """
        from casgear.dynamics import sweep

        system = self.system(kind)
        n_samp = samples if samples is not None else self.samples_for(kind)
        axes = dict(params) if isinstance(params, Mapping) else dict([params])
        t0 = time.perf_counter()
        res = sweep(system, axes, fix=fix, transient=self.mode.transient if transient is None else transient,
                    samples=n_samp, integrator=self.period_map(kind), section="mesh",
                    lyapunov=lyapunov, keep_samples=n_samp, workers=self.workers,
                    chunk_size=chunk_size, out=self.sweep_dir / name, resume=self.resume,
                    show_progress=self.show_progress, classify={"rtol": self.mode.rtol},
                    meta={"study_sweep": name, "model_file": MODELS[kind], "reproduce_mode": self.mode.name})
        wall = time.perf_counter() - t0
        ex = res.meta.get("execution", {})
        # compute_s: the sweep's own execution time when it ran (a resumed or reloaded sweep keeps it)
        self.sweeps[name] = {"model": MODELS[kind], "points": int(len(res.points)), "wall_s": round(wall, 2),
                             "compute_s": round(float(ex.get("wall_s", wall)), 2),
                             "backend": ex.get("backend"), "workers": ex.get("workers"),
                             "resumed_chunks": ex.get("resumed_chunks"),
                             "dir": str(Path("sweeps") / name)}
        return res

    def fault_section(self, result):
        return fault_section(result, self.system("fault").period_cycles, rtol=self.mode.rtol)

    @staticmethod
    def no_lle(result):
        """A copy without the LLE column's values (figures drawing it once)."""
        from casgear.dynamics import SweepResult

        P = result.points.copy()
        P["lle"] = np.nan
        return SweepResult(P, result.samples, dict(result.meta), result.path, result.complete)

    # figures ------------------------------------------------------------
    def save(self, fig, stem: str, caption: str, paper: str = "") -> Figure:
        """Save a matplotlib figure as ``figures/<stem>.png`` (atomic) and
        return its record."""
        from casgear.plots import save_figure

        path = save_figure(fig, self.fig_dir / f"{stem}.png", dpi=self.mode.dpi)
        return Figure(str(path.relative_to(self.out)), caption, paper)

    # phase portraits ----------------------------------------------------
    def portraits(self, name: str, points: Sequence[Mapping[str, float]]) -> dict[str, list[Portrait]]:
        """Phase portraits and Poincaré maps of both models at a few points.

        The attractor of each point (transient, Poincaré samples, LLE) comes
        from a checkpointed "sweep" over the listed points (one per chunk, so
        they run in parallel and resume); the drawn trajectory is a dense
        continuation of ``dense_periods`` mesh periods from each point's
        final state (RK4 steps of the same compiled map).

        Parameters
        ----------
        name : str
            Sweep directory stem (``<name>-health``, ``<name>-fault``).
        points : sequence of {"omega": .., "backlash": ..}
            Every point must set the same parameters.

        Returns
        -------
        {"health": [Portrait, ...], "fault": [...]} in the order of ``points``.
        """
        from casgear.dynamics import signal_rate
        from casgear.dynamics.results import POINTS
        from casgear.plots import Trace, signal_label

        names = sorted(points[0])
        out: dict[str, list[Portrait]] = {}
        mode = self.mode
        for kind in ("health", "fault"):
            system = self.system(kind)
            pc = system.period_cycles
            n_samp = mode.portrait_health if kind == "health" else mode.portrait_fault_periods * pc
            varying = [k for k in names if len({float(p[k]) for p in points}) > 1]
            if len(varying) != 1:
                raise SpecError(f"portraits: the points must differ in exactly one parameter, got {varying}")
            var = varying[0]
            fix = {k: float(points[0][k]) for k in names if k != var}
            vals = np.array([float(p[var]) for p in points])
            res = self.sweep(f"{name}-{kind}", kind, {var: vals}, fix=fix, samples=n_samp, chunk_size=1)
            fres = self.fault_section(res) if pc > 1 else None
            pm = self.period_map(kind)
            lst = []
            for q, pt in enumerate(points):
                row = res.points[np.isclose(res.points[var], vals[q])].iloc[0]
                pvec = system.p({**fix, var: float(vals[q])})
                S = res.samples[res.samples["point"] == row["point"]]
                omega, b = float(pvec[system.param_index("omega")]), float(pvec[system.param_index("backlash")])
                T = system.base_period(pvec)
                labels = {"mesh": str(row["label"])}
                motions = {"mesh": (str(row["motion"]), int(row["period"]))}
                if fres is not None:
                    fr = fres.points[fres.points["point"] == row["point"]].iloc[0]
                    labels["fault"] = str(fr["label"])
                    motions["fault"] = (str(fr["motion"]), int(fr["period"]))
                if row["status"] != "ok" or len(S) == 0:
                    lst.append(Portrait(kind, omega, b, {}, labels, motions, float(row["lle"]), float("nan"),
                                        str(row["status"])))
                    continue
                xf = POINTS.final_state(row, system.states)
                tau_d, Xd = pm.dense(xf, pvec, mode.dense_periods, cycle0=int(row["cycle_final"]))
                y = system.output(tau_d, Xd, pvec)[VARIABLE]
                yd = signal_rate(system, VARIABLE, tau_d, Xd, pvec)
                tau_s = S["tau"].to_numpy()
                Xs = S[list(system.states)].to_numpy()
                y_s = S[VARIABLE].to_numpy()
                yd_s = signal_rate(system, VARIABLE, tau_s, Xs, pvec)
                lab, unit = signal_label(system, VARIABLE)
                traces = {}
                for sec in (("mesh", "fault") if pc > 1 else ("mesh",)):
                    sel = np.ones(len(S), bool) if sec == "mesh" else (S["cycle"].to_numpy() % pc == 0)
                    guess = labels[sec] + f"; LLE {float(row['lle']):+.3f}"
                    traces[sec] = Trace(label=kind, omega=omega, backlash=b, section=sec, period_cycles=pc, T=T,
                                        signal=VARIABLE, signal_label=lab, signal_unit=unit, tau=tau_d, y=y,
                                        ydot=yd, tau_p=tau_s[sel], y_p=y_s[sel], ydot_p=yd_s[sel],
                                        period_guess=guess)
                lst.append(Portrait(kind, omega, b, traces, labels, motions, float(row["lle"]),
                                    float(np.ptp(y_s)), "ok"))
            out[kind] = lst
        return out


#: The paper's words for a motion -> test on our (kind, period) in a section.
_EXPECT = {
    "period-1": lambda k, n: k == "periodic" and n == 1,
    "multi-period": lambda k, n: k == "periodic" and n > 1,
    "periodic": lambda k, n: k == "periodic",
    "quasi-periodic": lambda k, n: k == "quasi-periodic",
    "chaotic": lambda k, n: k == "chaotic",
    "multi-period or quasi-periodic": lambda k, n: (k == "periodic" and n > 1) or k == "quasi-periodic",
}


def matches(expect: str, motion: tuple[str, int]) -> bool:
    """Whether our motion ``(kind, period)`` is what the paper calls ``expect``
    (a key of the table above: "period-1", "multi-period", "chaotic", ...)."""
    if expect not in _EXPECT:
        raise SpecError(f"expect = {expect!r}: must be one of {', '.join(_EXPECT)}")
    return bool(_EXPECT[expect](motion[0], int(motion[1])))


def portrait_figures(ctx: StudyContext, portraits: Mapping[str, Sequence[Portrait]], *, fig_numbers: Sequence[int],
                     tag: str, expect: Sequence[tuple[str, str]], where: str) -> tuple[list[Figure], list[Claim], list[dict]]:
    """Figures, claims and a table for a phase-portrait study.

    Per point: ``figNN_<tag>.png``, the phase portrait with its Poincaré
    points (top) and the Poincaré map (bottom), health left, fault right,
    one sample per mesh period (the layout of the paper's Figs 11-15 and
    21-24); and ``figNN_<tag>_fault_sections.png``, the fault system's
    Poincaré map in both sections (mesh: coloured by the mesh cycle within the
    fault period; fault: one point per fault period).

    Parameters
    ----------
    portraits : {"health": [...], "fault": [...]} from :meth:`StudyContext.portraits`
    fig_numbers : the paper's figure number of each point
    tag : "omega" or "b": the varying parameter in the file names
    expect : per point, the paper's (health, fault) motion words (keys of :func:`matches`)
    where : text for the claims' "paper" column
    """
    from casgear.plots import overview_figure, poincare_figure

    figs, claims, rows = [], [], []
    pc = ctx.system("fault").period_cycles
    for q, (hp, fp) in enumerate(zip(portraits["health"], portraits["fault"])):
        num = fig_numbers[q]
        val = hp.omega if tag == "omega" else hp.backlash
        at = f"Omega = {hp.omega:g}, b = {hp.backlash:g}"
        stem = f"fig{num:02d}_{tag}{val:g}"
        if hp.status == "ok" and fp.status == "ok":
            fig = overview_figure([hp.traces["mesh"], fp.traces["mesh"]])
            fig.suptitle(f"Fig {num} equivalent: {at}; health (left), fault (right), one Poincaré point per mesh period",
                         fontsize=11)
            figs.append(ctx.save(fig, stem,
                                 f"{at}: phase portrait of the sun-planet DTE of planet 1 (trajectory over the last "
                                 f"{ctx.mode.dense_periods} mesh periods, Poincaré points every mesh period in red) "
                                 f"and the Poincaré map below, health left ({hp.labels['mesh']}, LLE {hp.lle:+.3f}), "
                                 f"fault right ({fp.labels['mesh']}, LLE {fp.lle:+.3f}).", str(num)))
            fig = poincare_figure([fp.traces["mesh"], fp.traces["fault"]])
            fig.suptitle(f"Fault system at {at}: Poincaré map per mesh period (left) and per fault period "
                         f"{pc} T (right)", fontsize=11)
            figs.append(ctx.save(fig, stem + "_fault_sections",
                                 f"Fault system at {at}: one Poincaré point per mesh period, coloured by the mesh "
                                 f"cycle within the fault period (left: {fp.labels['mesh']}), and one per fault "
                                 f"period {pc} T at fault phase 0 (right: {fp.labels['fault']}).", str(num)))
        eh, ef = expect[q]
        ok_h = matches(eh, hp.motions["mesh"])
        # the paper samples per mesh period; our fault-section label is given alongside
        ok_f = matches(ef, fp.motions["mesh"])
        ok_f_fs = matches(ef, fp.motions.get("fault", ("", 0)))
        agree = "yes" if ok_h and ok_f else "partly" if ok_h or ok_f else "no"
        note = ""
        if ef == "multi-period" and ok_f and not ok_f_fs:
            note = f"the fault's multiplicity is its own period: period-1 counted in fault periods ({pc} T)"
        claims.append(Claim(where=f"Fig {num}", paper=f"{at}: health {eh}, fault {ef}.",
                            ours=f"health {hp.labels['mesh']} (LLE {hp.lle:+.3f}); fault {fp.labels['mesh']} per mesh "
                                 f"period, {fp.labels.get('fault', '?')} per fault period (LLE {fp.lle:+.3f})",
                            agree=agree, note=note))
        rows.append({"paper fig": num, "Omega": hp.omega, "b": hp.backlash, "paper: health": eh,
                     "ours: health (mesh)": hp.labels["mesh"], "LLE health": hp.lle, "paper: fault": ef,
                     "ours: fault (mesh)": fp.labels["mesh"], "ours: fault (fault)": fp.labels.get("fault", ""),
                     "LLE fault": fp.lle, "DTE range health": hp.amplitude, "DTE range fault": fp.amplitude})
    return figs, claims, rows


# --------------------------------------------------------------------------
# index.html
# --------------------------------------------------------------------------
_AGREE_COLORS = {"yes": "#d9f2d9", "partly": "#fff2cc", "no": "#f8d7da", "n/a": "#eeeeee"}

_CSS = """
body { font-family: system-ui, -apple-system, Segoe UI, sans-serif; max-width: 1250px; margin: 2em auto;
       padding: 0 1em; color: #222; line-height: 1.45; }
h1 { font-size: 1.6em; } h2 { border-bottom: 1px solid #ccc; padding-bottom: .2em; margin-top: 2em; }
table { border-collapse: collapse; margin: 1em 0; font-size: .92em; }
th, td { border: 1px solid #ccc; padding: .35em .6em; vertical-align: top; text-align: left; }
th { background: #f3f3f3; }
figure { margin: 1.5em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: .93em; color: #333; margin-top: .4em; }
.small { font-size: .85em; color: #555; } code { background: #f5f5f5; padding: 0 .2em; }
.note { background: #f7f7fb; border-left: 4px solid #88a; padding: .5em 1em; }
"""


def _esc(s: Any) -> str:
    return html.escape(str(s))


def write_index(out: str | Path, studies: Sequence[StudyResult], meta: Mapping[str, Any]) -> Path:
    """Write ``out/index.html``, ``out/reproduce.json`` and ``out/claims.md``.

    Parameters
    ----------
    out : path
    studies : the finished studies, in paper order
    meta : run metadata (versions, revision, model hashes, solver settings,
        mode, wall times); shown in a table.

    Returns
    -------
    Path of index.html
    """
    out = Path(out)
    claims = [(s, c) for s in studies for c in s.claims]
    counts = {k: sum(1 for _, c in claims if c.agree == k) for k in ("yes", "partly", "no", "n/a")}
    h = ["<!DOCTYPE html>", "<html lang='en'><head><meta charset='utf-8'>",
         "<title>casgear reproduce: nonlinear dynamics of a planetary gear set with a chipped sun tooth</title>",
         f"<style>{_CSS}</style></head><body>",
         "<h1>casgear reproduce: the paper's figure set, health vs fault</h1>",
         "<p class='note'>Model: DESIGN.md's default planetary set (18/18/54 teeth, 3 planets, m = 3 mm, "
         "100 N m on the carrier, tip chip 1.5 mm deep on sun tooth 0), <b>not</b> the paper's own tables, "
         "which did not survive. The paper's intervals are quoted for comparison; our intervals are measured "
         "on our model and are expected to differ in position. Dimensionless: Ω = ω<sub>m</sub>/ω<sub>n</sub>, "
         "b = backlash/b<sub>c</sub> (b<sub>c</sub> = 10 µm); the diagram variable is the sun-planet dynamic "
         "transmission error of planet 1 over b<sub>c</sub>. Every period-n says the Poincaré section it counts "
         "in: <i>(mesh)</i> one sample per mesh period T, <i>(fault)</i> one per fault period 18 T.</p>",
         f"<p>Mode <b>{_esc(meta.get('mode', '?'))}</b>; wall time of the studies "
         f"<b>{_fmt_s(meta.get('wall_s_all_studies', meta.get('wall_s')))}</b> (this session "
         f"{_fmt_s(meta.get('wall_s'))}); {len(studies)} studies, "
         f"{sum(len(s.figures) for s in studies)} figures, {len(claims)} claims "
         f"({counts['yes']} agree, {counts['partly']} partly, {counts['no']} disagree, {counts['n/a']} n/a).</p>",
         "<h2 id='contents'>Contents</h2><ul>"]
    h.append("<li><a href='#claims'>Claims table: paper vs our result</a></li>")
    for s in studies:
        h.append(f"<li><a href='#{_esc(s.name)}'>{_esc(s.title)}</a> ({len(s.figures)} figures, "
                 f"{_fmt_s(s.wall_s)})</li>")
    h.append("<li><a href='#meta'>Run metadata</a></li></ul>")

    h.append("<h2 id='claims'>Claims table: paper's claim | our result</h2>")
    h.append("<table><tr><th>#</th><th>paper (figure)</th><th>paper's claim</th><th>our result</th>"
             "<th>agree?</th></tr>")
    for k, (s, c) in enumerate(claims, 1):
        col = _AGREE_COLORS.get(c.agree, "#fff")
        note = f"<br><span class='small'>{_esc(c.note)}</span>" if c.note else ""
        h.append(f"<tr><td>{k}</td><td>{_esc(c.where)}</td><td>{_esc(c.paper)}</td><td>{_esc(c.ours)}{note}</td>"
                 f"<td style='background:{col}'><b>{_esc(c.agree)}</b></td></tr>")
    h.append("</table>")

    for s in studies:
        h.append(f"<h2 id='{_esc(s.name)}'>{_esc(s.title)}</h2>")
        h.append(f"<p class='small'>study <code>studies/{_esc(s.name)}.py</code>, wall time {_fmt_s(s.wall_s)}"
                 + (", sweeps (points, compute time when run): " +
                    ", ".join(f"<code>{_esc(n)}</code> {v.get('points')} pts {_fmt_s(v.get('compute_s', v.get('wall_s')))}"
                              for n, v in s.sweeps.items())
                    if s.sweeps else "") + "</p>")
        for n in s.notes:
            h.append(f"<p>{_esc(n)}</p>")
        for f in s.figures:
            tag = f"Fig. {_esc(f.paper)} (paper) &mdash; " if f.paper else ""
            h.append(f"<figure id='{_esc(Path(f.file).stem)}'><a href='{_esc(f.file)}'><img src='{_esc(f.file)}' "
                     f"alt='{_esc(Path(f.file).stem)}' loading='lazy'></a>"
                     f"<figcaption><b>{tag}<code>{_esc(f.file)}</code></b>: {_esc(f.caption)}</figcaption></figure>")
        for tname, rows in (s.tables or {}).items():
            if not rows:
                continue
            cols = list(rows[0])
            h.append(f"<p><b>{_esc(tname)}</b></p><table><tr>" + "".join(f"<th>{_esc(c)}</th>" for c in cols) + "</tr>")
            for r in rows:
                h.append("<tr>" + "".join(f"<td>{_esc(_fmt_cell(r.get(c)))}</td>" for c in cols) + "</tr>")
            h.append("</table>")

    h.append("<h2 id='meta'>Run metadata</h2><table>")
    for k, v in meta.items():
        if isinstance(v, (dict, list)):
            v = json.dumps(v, indent=None, default=str)
        h.append(f"<tr><th>{_esc(k)}</th><td><code>{_esc(v)}</code></td></tr>")
    h.append("</table>")
    h.append("<p class='small'>Sweep tables: <code>casgear.dynamics.load_sweep(OUT/sweeps/NAME)</code>.</p>")
    h.append("</body></html>")
    path = write_text(out / "index.html", "\n".join(h) + "\n")
    doc = {"meta": _jsonable(dict(meta)), "studies": [s.as_dict() for s in studies]}
    write_text(out / "reproduce.json", json.dumps(doc, indent=1, default=str))
    write_text(out / "claims.md", claims_markdown(studies))
    return path


def claims_markdown(studies: Sequence[StudyResult]) -> str:
    """The claims table as Markdown (``OUT/claims.md``, docs/reproduce.md)."""
    def cell(s: str) -> str:
        return str(s).replace("|", "/").replace("\n", " ")

    lines = ["| # | paper (figure) | paper's claim | our result | agree? |", "| --- | --- | --- | --- | --- |"]
    k = 0
    for s in studies:
        for c in s.claims:
            k += 1
            ours = cell(c.ours) + (f" *({cell(c.note)})*" if c.note else "")
            lines.append(f"| {k} | {cell(c.where)} | {cell(c.paper)} | {ours} | **{c.agree}** |")
    return "\n".join(lines) + "\n"


def _fmt_cell(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}" if math.isfinite(v) else "-"
    return "" if v is None else str(v)


def _fmt_s(v: Any) -> str:
    try:
        v = float(v)
    except (TypeError, ValueError):
        return "?"
    if not math.isfinite(v):
        return "?"
    return f"{v:.0f} s" if v < 120 else f"{v / 60:.1f} min"


def run_metadata(mode: Mode, *, wall_s: float | None = None, studies: Sequence[StudyResult] = ()) -> dict[str, Any]:
    """Provenance of a reproduce run: versions, git revision, model and code
    hashes, solver settings, sizes and wall times."""
    import casadi

    from casgear import __version__
    from casgear.io import git_revision

    meta: dict[str, Any] = {
        "mode": mode.name,
        "casgear_version": __version__,
        "git_revision": git_revision(),
        "casadi_version": casadi.__version__,
        "python": platform.python_version(),
        "host": platform.node(),
        "cores": os.cpu_count(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "command": " ".join(["casgear", *sys.argv[1:]]) if sys.argv else "",
    }
    for kind in ("health", "fault"):
        spec, _, system = _build(kind)
        meta[f"model_{kind}"] = f"{MODELS[kind]} (model hash {spec.model_hash()}, code hash {system.code_hash()}, " \
                                f"excitation {system.excitation.digest() if system.excitation else 'none'})"
    meta["solver"] = (f"RK4 fixed step, {mode.steps_per_period} steps per mesh period, generated C (compiled, "
                      f"cached by content hash); cold start from the static deflection at every point")
    meta["sizes"] = {k: v for k, v in mode.as_dict().items() if k not in ("name", "dpi")}
    meta["classification"] = (f"period-n: x_(k+n) = x_k to {mode.rtol:g} of the attractor size (max-norm, all "
                              f"states), n <= 64 and <= samples/2; otherwise chaotic if LLE > 5e-3, "
                              f"quasi-periodic if |LLE| <= 5e-3, unresolved if LLE < -5e-3")
    if wall_s is not None:
        meta["wall_s"] = round(float(wall_s), 1)  # this session (a resumed run counts only its own part)
    if studies:
        meta["wall_s_per_study"] = {s.name: round(float(s.wall_s), 1) for s in studies}
        meta["wall_s_all_studies"] = round(float(sum(s.wall_s for s in studies if math.isfinite(s.wall_s))), 1)
    return meta


# --------------------------------------------------------------------------
# running one study as a script
# --------------------------------------------------------------------------
def studies_dir() -> Path:
    """The repository's ``studies/`` directory (next to ``casgear/``)."""
    return Path(__file__).resolve().parent.parent / "studies"


def study_main(run, name: str, argv: Sequence[str] | None = None) -> int:
    """Command line of one study script: ``python studies/NAME.py [--quick]
    --out DIR [--resume] [--workers N]``; writes the figures, ``DIR/index.html``
    (this study only) and ``DIR/studies/NAME.json``."""
    import argparse

    ap = argparse.ArgumentParser(prog=f"studies/{name}.py", description=f"casgear study {name}")
    ap.add_argument("--quick", action="store_true", help="fewer points and periods (the quick reproduce)")
    ap.add_argument("--smoke", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--out", required=True, metavar="DIR")
    ap.add_argument("--resume", action="store_true", help="continue interrupted sweeps in DIR")
    ap.add_argument("--workers", type=int, default=None, metavar="N")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    res = run(a.out, a.quick, smoke=a.smoke, resume=a.resume, workers=a.workers, show_progress=not a.quiet)
    mode = mode_for(a.quick, a.smoke)
    save_study(a.out, res)
    write_index(a.out, [res], run_metadata(mode, wall_s=time.perf_counter() - t0, studies=[res]))
    print(f"{name}: {len(res.figures)} figures, {len(res.claims)} claims, {res.wall_s:.1f} s -> "
          f"{Path(a.out) / 'index.html'}")
    return 0


def save_study(out: str | Path, res: StudyResult) -> Path:
    return write_text(Path(out) / "studies" / f"{res.name}.json", json.dumps(res.as_dict(), indent=1, default=str))


def load_study(out: str | Path, name: str) -> StudyResult | None:
    p = Path(out) / "studies" / f"{name}.json"
    if not p.exists():
        return None
    try:
        return StudyResult.from_dict(json.loads(p.read_text()))
    except (ValueError, TypeError, KeyError):
        return None
