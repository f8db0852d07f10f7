"""The paper's motion sequence searched globally, judged by the paper's own protocol (issue 22).

Every number here is computed with the **jump-aligned event-located RK4 map**
(``RK4(grid="aligned", events=True)``, 256 steps per mesh period, compiled),
asked for explicitly, so the numbers stay valid whatever the default map is.

The objective (:func:`sweep_ends`, :func:`score`) is what a cold-start sweep
shows, not what a continuation says: at every grid value the motion is
started from the static state, the transient discarded and the mesh-period
Poincare samples classified (:func:`casgear.dynamics.attractor`, the
sweeps' point computation).  From the classified sweep:

* Omega sweep at b = 2: ``omega_p1_end`` = where the period-1 run that holds
  the sweep's first value (Omega = 0.3) ends (the paper: 0.69);
  ``omega_window_lo`` / ``_hi`` = the later period-1 run (at least
  ``MIN_RUN`` points) nearest the paper's 1.28..1.48;
* b sweep at Omega = 1.6: ``b_p1_end`` (paper 1.095) and ``b_window_lo`` /
  ``_hi`` (1.29..1.53) the same way, from b = 0.

An end between grid values ``x_i`` (period-1) and ``x_{i+1}`` (not) sits at
the midpoint (a resolution of half the step).  The residual of an end is
model minus paper, capped at ``CAP`` in absolute value; a missing end costs
``CAP``.  ``R_omega`` and ``R_b`` are the RMS of the three residuals of each
sweep, ``J = R_omega^2 + R_b^2`` the scalar objective; the Pareto front is
over (``R_omega``, ``R_b``).

Unknowns (:data:`RANGES`; docs/paper-fit.md says why each is physical):
STE amplitude (both meshes, um, log axis), STE phasing (``mesh`` |
``common``) and phase ``phi_0`` (deg), the two mesh damping ratios and the
backlash scale ``s`` (the paper's b is our ``s b`` at b_c = 10 um; log
axis).  The input torque is fixed at the paper's 100 N m: the STE, the
static deflection and the backlash scale by one common factor leave the
dimensionless equations unchanged, so only two of (STE, torque, s) are
identifiable.

Stages (all checkpointed, one JSON line per evaluated set, resumable)::

    python studies/paper_search.py screen  --out /work/fitruns/screen [--n 320] [--shard I/K]
    python studies/paper_search.py refine  --out /work/fitruns/refine --from /work/fitruns/screen
    python studies/paper_search.py final   --out /work/fitruns/final  --from DIR [DIR ...] [--top 3]
    python studies/paper_search.py ship    --from /work/fitruns/final   (writes models/paper-fitted*.toml)
    python studies/paper_search.py figure  --from DIR [DIR ...] --png docs/img/paper_search_pareto.png
"""
from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import os
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from casgear.errors import InputError

#: The paper's interval ends (Sec. 3.1 and 3.2).
TARGETS = {"omega_p1_end": 0.69, "omega_window_lo": 1.28, "omega_window_hi": 1.48,
           "b_p1_end": 1.095, "b_window_lo": 1.29, "b_window_hi": 1.53}
OMEGA_KEYS = ("omega_p1_end", "omega_window_lo", "omega_window_hi")
B_KEYS = ("b_p1_end", "b_window_lo", "b_window_hi")
B_PAPER = 2.0       # b of the Omega sweep
OMEGA_PAPER = 1.6   # Omega of the b sweep
B_C_UM = 10.0       # length scale of the default model (um)
TORQUE = 100.0      # N m, the paper's; fixed (degenerate with STE and s)
CAP = 0.5           # cap of |residual|, and the cost of a missing end
MIN_RUN = 2         # grid points of a period-1 run that counts as a window
P1 = "period-1 (mesh)"

#: Ranges of the unknowns: (lo, hi, axis).
RANGES = {"ste_um": (0.1, 20.0, "log"), "zeta_sp": (0.01, 0.15, "lin"), "zeta_rp": (0.01, 0.15, "lin"),
          "scale": (0.25, 2.5, "log"), "ste_phase_deg": (0.0, 360.0, "lin"), "phasing": ("mesh", "common", "cat")}
DIMS = tuple(RANGES)

#: Sweep grids: (lo, hi, step) of Omega at b = 2 and of b at Omega = 1.6.
GRIDS = {"screen": {"omega": (0.3, 2.0, 0.04), "backlash": (0.0, 3.0, 0.05)},
         "protocol": {"omega": (0.3, 2.0, 0.01), "backlash": (0.0, 3.0, 0.01)}}
#: Transient and samples per stage ("auto": the adaptive transient, at most 500 periods).
PROTOCOLS = {"screen": ("auto", 64), "protocol": (500, 200)}
STEPS_PER_PERIOD = 256


@dataclass(frozen=True)
class Point:
    """One set of the unknowns (torque fixed at :data:`TORQUE`)."""

    ste_um: float = 2.0
    zeta_sp: float = 0.05
    zeta_rp: float = 0.05
    scale: float = 1.0
    ste_phase_deg: float = 0.0
    phasing: str = "mesh"

    def __post_init__(self):
        if self.phasing not in ("mesh", "common"):
            raise InputError(f"phasing = {self.phasing!r}: must be 'mesh' or 'common'")
        for k in ("ste_um", "zeta_sp", "zeta_rp", "scale"):
            v = float(getattr(self, k))
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"{k} = {v!r}: must be a finite number > 0")
        if not math.isfinite(float(self.ste_phase_deg)):
            raise InputError(f"ste_phase_deg = {self.ste_phase_deg!r} deg: must be finite")

    def as_dict(self) -> dict[str, Any]:
        return {k: (round(float(v), 10) if not isinstance(v, str) else v) for k, v in dataclasses.asdict(self).items()}

    def key(self) -> str:
        return hashlib.sha1(json.dumps(self.as_dict(), sort_keys=True).encode()).hexdigest()[:16]

    def overrides(self) -> dict[str, Any]:
        """Model-file overrides of paper-health giving this set with b_c = scale * 10 um."""
        return {"mesh.ste_amplitude_sun_planet_um": float(self.ste_um),
                "mesh.ste_amplitude_ring_planet_um": float(self.ste_um),
                "mesh.damping_ratio_sun_planet": float(self.zeta_sp),
                "mesh.damping_ratio_ring_planet": float(self.zeta_rp),
                "mesh.ste_phasing": self.phasing, "mesh.ste_phase_deg": float(self.ste_phase_deg) % 360.0,
                "load.input_torque_N_m": TORQUE, "dynamics.length_scale_m": float(self.scale) * B_C_UM * 1e-6}


# ---------------------------------------------------------------------------
# the design
# ---------------------------------------------------------------------------
def from_unit(u: Sequence[float]) -> Point:
    """The set at unit-cube coordinates ``u`` (one per :data:`DIMS`)."""
    if len(u) != len(DIMS):
        raise InputError(f"u has {len(u)} coordinates: need {len(DIMS)} ({', '.join(DIMS)})")
    kw = {}
    for d, x in zip(DIMS, u):
        x = min(max(float(x), 0.0), 1.0)
        lo, hi, ax = RANGES[d]
        if ax == "log":
            kw[d] = float(lo * (hi / lo) ** x)
        elif ax == "lin":
            kw[d] = float(lo + (hi - lo) * x)
        else:
            kw[d] = lo if x < 0.5 else hi
    return Point(**kw)


def to_unit(pt: Point) -> np.ndarray:
    u = []
    for d in DIMS:
        lo, hi, ax = RANGES[d]
        v = getattr(pt, d)
        if ax == "log":
            u.append(math.log(v / lo) / math.log(hi / lo))
        elif ax == "lin":
            u.append((v - lo) / (hi - lo))
        else:
            u.append(0.25 if v == lo else 0.75)
    return np.clip(np.array(u), 0.0, 1.0)


def design(n: int = 320, seed: int = 22) -> list[Point]:
    """A Latin hypercube of ``n`` sets over :data:`RANGES` (scipy.stats.qmc, optimised for
    space filling): every dimension's ``n`` equal strata hold one set each."""
    from scipy.stats import qmc

    n = int(n)
    if n < 2:
        raise InputError(f"n = {n}: the design needs at least 2 sets")
    u = qmc.LatinHypercube(d=len(DIMS), seed=seed).random(n)
    return [from_unit(row) for row in u]


def local_design(center: Point, n: int, radius: float = 0.08, seed: int = 0) -> list[Point]:
    """``n`` sets of a Latin hypercube in the box of half-width ``radius`` (unit-cube units) around
    ``center``, the phasing kept."""
    from scipy.stats import qmc

    c = to_unit(center)
    u = qmc.LatinHypercube(d=len(DIMS), seed=seed).random(n)
    pts = []
    for row in u:
        x = np.clip(c + radius * (2 * row - 1), 0, 1)
        x[DIMS.index("phasing")] = c[DIMS.index("phasing")]
        pts.append(from_unit(x))
    return pts


# ---------------------------------------------------------------------------
# the objective
# ---------------------------------------------------------------------------
def _runs(x: np.ndarray, ok: np.ndarray) -> list[tuple[int, int]]:
    out, i0 = [], None
    for i, s in enumerate(list(ok) + [False]):
        if s and i0 is None:
            i0 = i
        elif not s and i0 is not None:
            out.append((i0, i - 1))
            i0 = None
    return out


def sweep_ends(x: Sequence[float], labels: Sequence[str], targets: tuple[float, float, float],
               min_run: int = MIN_RUN) -> tuple[float, float, float]:
    """(first end, window lower end, window upper end) of a classified cold-start sweep.

    ``x`` increasing grid values, ``labels`` their motion labels; period-1 is
    :data:`P1`.  The first end: where the period-1 run holding ``x[0]`` ends
    (the midpoint to the next grid value); NaN if ``x[0]`` is not period-1 or
    the run reaches the last value.  The window: among the later period-1
    runs of at least ``min_run`` points, the one with the least
    ``|lo - targets[1]| + |hi - targets[2]|``, its ends at the midpoints to
    the neighbouring values (a run ending at the last value ends there).
    """
    x = np.asarray(x, float)
    ok = np.asarray([lb == P1 for lb in labels], bool)
    if x.ndim != 1 or x.size != ok.size or x.size < 2 or np.any(np.diff(x) <= 0):
        raise InputError(f"x: need >= 2 increasing values, as many as labels ({x.size} values, {ok.size} labels)")
    runs = _runs(x, ok)

    def lo_end(i):
        return float(x[0]) if i == 0 else 0.5 * float(x[i - 1] + x[i])

    def hi_end(j):
        return float(x[-1]) if j == x.size - 1 else 0.5 * float(x[j] + x[j + 1])

    first = float("nan")
    later = runs
    if runs and runs[0][0] == 0:
        later = runs[1:]
        if runs[0][1] < x.size - 1:
            first = hi_end(runs[0][1])
    cand = [(lo_end(i), hi_end(j)) for i, j in later if j - i + 1 >= min_run]
    if not cand:
        return first, float("nan"), float("nan")
    lo, hi = min(cand, key=lambda w: abs(w[0] - targets[1]) + abs(w[1] - targets[2]))
    return first, lo, hi


def score(ends: dict[str, float]) -> dict[str, Any]:
    """Residuals (model - paper, capped at :data:`CAP`; missing = CAP), R_omega, R_b (RMS of each sweep's
    three) and J = R_omega^2 + R_b^2."""
    res = {}
    for k, t in TARGETS.items():
        v = ends.get(k, float("nan"))
        res[k] = float(v) - t if v is not None and math.isfinite(v) else float("nan")
    cost = {k: (CAP if not math.isfinite(r) else min(abs(r), CAP)) for k, r in res.items()}
    ro = math.sqrt(sum(cost[k] ** 2 for k in OMEGA_KEYS) / 3)
    rb = math.sqrt(sum(cost[k] ** 2 for k in B_KEYS) / 3)
    return {"residuals": res, "R_omega": ro, "R_b": rb, "J": ro * ro + rb * rb}


# ---------------------------------------------------------------------------
# evaluation
# ---------------------------------------------------------------------------
def integrator():
    """The map every number of this module uses: jump-aligned, event-located RK4, 256 steps per period."""
    from casgear.solve import RK4
    return RK4(steps_per_period=STEPS_PER_PERIOD, grid="aligned", events=True)


_SYS: dict[tuple, Any] = {}


def system(pt: Point):
    """The healthy model at ``pt`` (phasing and phase are data of the excitation: no new code)."""
    key = (pt.phasing, round(float(pt.ste_phase_deg) % 360.0, 9))
    s = _SYS.get(key)
    if s is None:
        from casgear.model import build_planetary
        from casgear.spec import load_model

        if len(_SYS) > 8:
            _SYS.clear()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Sainsot's fit-range warning (docs/stiffness.md)
            s = _SYS[key] = build_planetary(load_model("paper-health", {"mesh.ste_phasing": pt.phasing,
                                                                         "mesh.ste_phase_deg": key[1]}))
    return s


def pvec(pt: Point, sysm, *, omega: float, backlash_paper: float) -> np.ndarray:
    """The parameter vector of :func:`system` at ``pt`` (b in the paper's units: our b is ``scale`` times it)."""
    return sysm.p_vector({"omega": float(omega), "backlash": float(backlash_paper) * pt.scale,
                          "ste": pt.ste_um / B_C_UM, "zeta_sp": pt.zeta_sp, "zeta_rp": pt.zeta_rp,
                          "load": 1.0})


def grid_values(spec: tuple[float, float, float]) -> np.ndarray:
    lo, hi, step = spec
    n = int(round((hi - lo) / step)) + 1
    return np.round(lo + step * np.arange(n), 9)


def classified_sweep(pt: Point, param: str, values: Iterable[float], *, transient="auto", samples: int = 64
                     ) -> list[str]:
    """Cold-start labels of the healthy model at ``pt`` along ``param`` ("omega" at b = 2, "backlash" in the
    paper's units at Omega = 1.6), each point as a sweep computes it."""
    from casgear.dynamics import attractor
    from casgear.dynamics.point import AutoTransient

    s = system(pt)
    tr = AutoTransient() if transient == "auto" else int(transient)
    out = []
    for v in values:
        om, b = (v, B_PAPER) if param == "omega" else (OMEGA_PAPER, v)
        a = attractor(s, pvec(pt, s, omega=om, backlash_paper=b), transient=tr, samples=samples,
                      integrator=integrator(), outputs=False)
        out.append(a.motion.label if a.ok else f"failed: {a.status.message}"[:60])
    return out


def evaluate(pt: Point, stage: str = "screen", grids: dict | None = None) -> dict[str, Any]:
    """Both classified sweeps of ``pt`` at ``stage`` ("screen" or "protocol"), their ends and score."""
    if stage not in PROTOCOLS:
        raise InputError(f"stage = {stage!r}: must be one of {', '.join(PROTOCOLS)}")
    grids = grids or GRIDS[stage]
    tr, ns = PROTOCOLS[stage]
    t0 = time.perf_counter()
    rec: dict[str, Any] = {"key": pt.key(), "stage": stage, "point": pt.as_dict(), "transient": tr, "samples": ns,
                           "grids": {k: list(v) for k, v in grids.items()}, "map": "RK4(grid='aligned', events=True, S=256)"}
    ends: dict[str, float] = {}
    for param, keys in (("omega", OMEGA_KEYS), ("backlash", B_KEYS)):
        x = grid_values(grids[param])
        lab = classified_sweep(pt, param, x, transient=tr, samples=ns)
        e = sweep_ends(x, lab, tuple(TARGETS[k] for k in keys))
        ends.update(dict(zip(keys, e)))
        rec[f"labels_{param}"] = _compress(lab)
    rec["ends"] = {k: (v if math.isfinite(v) else None) for k, v in ends.items()}
    sc = score(ends)
    rec.update(R_omega=sc["R_omega"], R_b=sc["R_b"], J=sc["J"],
               residuals={k: (v if math.isfinite(v) else None) for k, v in sc["residuals"].items()})
    rec["seconds"] = round(time.perf_counter() - t0, 2)
    return rec


_ABBR = {P1: "1", "chaotic": "C", "quasi-periodic": "Q"}


def _compress(labels: Sequence[str]) -> str:
    """Labels as one string: '1' period-1, 'C' chaotic, 'Q' quasi-periodic, 'n' for period-n (as 'p<n>,'),
    'F' failed; one character (or p<n>,) per grid value."""
    out = []
    for lb in labels:
        if lb in _ABBR:
            out.append(_ABBR[lb])
        elif lb.startswith("period-"):
            out.append("p" + lb.split()[0][7:] + ",")
        else:
            out.append("F")
    return "".join(out)


def expand(s: str) -> list[str]:
    """Inverse of :func:`_compress` (period-n labels as 'period-n (mesh)')."""
    out, i = [], 0
    inv = {v: k for k, v in _ABBR.items()}
    while i < len(s):
        c = s[i]
        if c == "p":
            j = s.index(",", i)
            out.append(f"period-{s[i + 1:j]} (mesh)")
            i = j + 1
        else:
            out.append(inv.get(c, "failed"))
            i += 1
    return out


# ---------------------------------------------------------------------------
# checkpointed runs
# ---------------------------------------------------------------------------
def read_records(dirs: Iterable[str | Path]) -> list[dict[str, Any]]:
    """Every JSON line of every ``*.jsonl`` in ``dirs`` (a truncated last line is skipped)."""
    recs = []
    for d in dirs:
        for f in sorted(Path(d).glob("*.jsonl")):
            for line in f.read_text().splitlines():
                try:
                    recs.append(json.loads(line))
                except json.JSONDecodeError:
                    pass
    return recs


def run(points: Sequence[Point], out: str | Path, stage: str, shard: tuple[int, int] = (0, 1),
        grids: dict | None = None, label: str = "") -> list[dict[str, Any]]:
    """Evaluate ``points`` (this shard's share: index % k == i) into ``out/<stage>.<i>.jsonl``, skipping the
    sets already there (any shard's file), with progress on stderr."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    i, k = shard
    done = {r["key"] for r in read_records([out]) if r.get("stage") == stage}
    mine = [p for j, p in enumerate(points) if j % k == i]
    todo = [p for p in mine if p.key() not in done]
    f = out / f"{stage}.{i}.jsonl"
    t0 = time.perf_counter()
    print(f"[{label or stage} {i}/{k}] {len(mine)} sets, {len(mine) - len(todo)} done, {len(todo)} to go -> {f}",
          file=sys.stderr, flush=True)
    recs = []
    for n, p in enumerate(todo, 1):
        r = evaluate(p, stage, grids)
        r["label"] = label or stage
        with open(f, "a") as fh:
            fh.write(json.dumps(r) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        recs.append(r)
        el = time.perf_counter() - t0
        print(f"[{label or stage} {i}/{k}] {n}/{len(todo)}  J {r['J']:.4f}  R_omega {r['R_omega']:.3f}  R_b "
              f"{r['R_b']:.3f}  ends {_fmt_ends(r['ends'])}  {r['seconds']:.1f} s  (eta {el / n * (len(todo) - n) / 60:.1f} min)",
              file=sys.stderr, flush=True)
    return recs


def _fmt_ends(ends):
    return " ".join("-" if ends.get(k) is None else f"{ends[k]:.3f}" for k in TARGETS)


def best(recs: Sequence[dict], n: int = 5, key: str = "J") -> list[dict]:
    seen, out = set(), []
    for r in sorted(recs, key=lambda r: r[key]):
        if r["key"] not in seen:
            seen.add(r["key"])
            out.append(r)
        if len(out) >= n:
            break
    return out


def pareto(recs: Sequence[dict]) -> list[dict]:
    """The non-dominated records in (R_omega, R_b), sorted by R_omega."""
    pts = sorted(recs, key=lambda r: (r["R_omega"], r["R_b"]))
    out, rb = [], math.inf
    for r in pts:
        if r["R_b"] < rb - 1e-12:
            out.append(r)
            rb = r["R_b"]
    return out


#: The issue's acceptance: the shipped set's Omega sweep leaves period-1 within this of 0.69.
FIRST_END_TOL = 0.03


def first_end_ok(rec: dict, tol: float = FIRST_END_TOL) -> bool:
    e = rec["ends"].get("omega_p1_end")
    return e is not None and abs(e - TARGETS["omega_p1_end"]) <= tol


def centres(recs: Sequence[dict], top: int) -> list[dict]:
    """The sets refined (and taken to the protocol): the ``top`` best by J, the ``top`` best by J among those
    whose first end is within :data:`FIRST_END_TOL` of 0.69 (the issue's acceptance), and the two ends of
    the Pareto front (least R_omega, least R_b); each once."""
    out, seen = [], set()
    front = pareto(recs) if recs else []
    groups = [best(recs, top), best([r for r in recs if first_end_ok(r)], top),
              [min(front, key=lambda r: r["R_omega"]), min(front, key=lambda r: r["R_b"])] if front else []]
    for g in groups:
        for r in g:
            if r["key"] not in seen:
                seen.add(r["key"])
                out.append(r)
    return out


def first_ends_distance(rec: dict) -> float:
    """|omega_p1_end - 0.69| + |b_p1_end - 1.095| (a missing end: CAP): how near a set is to the paper's pair
    of first ends, the two ends the Pareto front trades against each other."""
    tot = 0.0
    for k in ("omega_p1_end", "b_p1_end"):
        v = rec["ends"].get(k)
        tot += CAP if v is None else min(abs(v - TARGETS[k]), CAP)
    return tot


def choose(fin: Sequence[dict]) -> dict:
    """The shipped set among the protocol records: the least J among those meeting the issue's acceptance
    (first end within :data:`FIRST_END_TOL` of 0.69); if none does, the one whose first end is nearest 0.69
    (the acceptance is what the file is judged on), ties by J."""
    ok = [r for r in fin if first_end_ok(r)]
    if ok:
        return min(ok, key=lambda r: r["J"])

    def miss(r):
        e = r["ends"].get("omega_p1_end")
        return math.inf if e is None else abs(e - TARGETS["omega_p1_end"])
    return min(fin, key=lambda r: (miss(r), r["J"]))


def _point(rec) -> Point:
    return Point(**rec["point"])


def figure(recs: Sequence[dict], png: str | Path, finals: Sequence[dict] = ()) -> None:
    """Left: every screened/refined set in (R_omega, R_b), the Pareto front, the finals by the protocol.
    Right: the two first ends against each other (Omega sweep's ``omega_p1_end`` vs b sweep's ``b_p1_end``;
    a missing end drawn at the axis), the paper's pair marked: where the two sweeps pull apart."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from casgear.io import atomic_write

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 5.6))
    groups = (("screen", "0.55", "o", "screen"), ("refine", "tab:blue", "s", "refine"))
    for stage, c, m, name in groups:
        rr = [r for r in recs if r.get("label", r["stage"]) == stage]
        if not rr:
            continue
        ax.scatter([r["R_omega"] for r in rr], [r["R_b"] for r in rr], s=14, c=c, marker=m, alpha=0.7,
                   label=f"{name}: {len(rr)} sets (coarse grid, adaptive transient)")
        e1 = np.array([np.nan if r["ends"]["omega_p1_end"] is None else r["ends"]["omega_p1_end"] for r in rr])
        b1 = np.array([np.nan if r["ends"]["b_p1_end"] is None else r["ends"]["b_p1_end"] for r in rr])
        both = np.isfinite(e1) & np.isfinite(b1)
        bx.scatter(e1[both], b1[both], s=14, c=c, marker=m, alpha=0.7, label=name)
        bx.scatter(np.where(np.isfinite(e1), e1, 0.29)[~both], np.where(np.isfinite(b1), b1, -0.05)[~both], s=18,
                   facecolors="none", edgecolors=c, marker=m, alpha=0.7,
                   label=f"{name}, one end missing (drawn on the axis)")
    front = pareto(recs)
    ax.plot([r["R_omega"] for r in front], [r["R_b"] for r in front], "k-", lw=1, label="Pareto front (screening)")
    if finals:
        ax.scatter([r["R_omega"] for r in finals], [r["R_b"] for r in finals], s=90, c="tab:red", marker="*",
                   label=f"finals by the paper's protocol ({len(finals)})", zorder=5)
        bx.scatter([np.nan if r["ends"]["omega_p1_end"] is None else r["ends"]["omega_p1_end"] for r in finals],
                   [np.nan if r["ends"]["b_p1_end"] is None else r["ends"]["b_p1_end"] for r in finals], s=90,
                   c="tab:red", marker="*", label="finals (protocol)", zorder=5)
    if finals:
        sh = choose(finals)
        ax.scatter([sh["R_omega"]], [sh["R_b"]], s=260, facecolors="none", edgecolors="k", lw=1.5, zorder=6,
                   label="shipped (models/paper-fitted.toml)")
        bx.scatter([sh["ends"]["omega_p1_end"]], [sh["ends"]["b_p1_end"]], s=260, facecolors="none",
                   edgecolors="k", lw=1.5, zorder=6, label="shipped")
    ax.set_xlabel("R_omega: RMS residual of the three Omega-sweep ends (b = 2)")
    ax.set_ylabel("R_b: RMS residual of the three b-sweep ends (Omega = 1.6)")
    ax.set_xlim(0, CAP * 1.05)
    ax.set_ylim(0, CAP * 1.05)
    ax.set_title("Residuals by cold-start sweeps (|residual| capped at 0.5; a missing end costs 0.5)", fontsize=10)
    ax.legend(fontsize=8, loc="lower left")
    bx.plot([TARGETS["omega_p1_end"]], [TARGETS["b_p1_end"]], "kx", ms=14, mew=2.5, label="the paper (0.69, 1.095)")
    bx.axvspan(TARGETS["omega_p1_end"] - FIRST_END_TOL, TARGETS["omega_p1_end"] + FIRST_END_TOL, color="tab:green",
               alpha=0.15, label="0.69 +- 0.03 (the issue's acceptance)")
    bx.set_xlabel("end of period-1, Omega sweep at b = 2 (omega_p1_end)")
    bx.set_ylabel("end of period-1, b sweep at Omega = 1.6 (b_p1_end)")
    bx.set_xlim(0.28, 2.02)
    bx.set_ylim(-0.08, 3.02)
    bx.set_title("The two first ends of every set", fontsize=10)
    bx.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    atomic_write(png, lambda tmp: fig.savefig(tmp, dpi=100, format="png"))
    plt.close(fig)


# ---------------------------------------------------------------------------
# the fitted model files and the fine check of their ends
# ---------------------------------------------------------------------------
FITTED = "paper-fitted"
#: Fine check of every end: grid step and points either side (none on the end itself).
FINE_STEP = 0.0025
FINE_N = 3
#: Which side of each end is period-1.
P1_BELOW = {"omega_p1_end": True, "omega_window_lo": False, "omega_window_hi": True,
            "b_p1_end": True, "b_window_lo": False, "b_window_hi": True}


def file_labels(model: str, param: str, values: Iterable[float], *, transient: int = 500, samples: int = 200
                ) -> list[str]:
    """Labels of a cold-start sweep of the model file ``model`` (its own b_c: the paper's b) by the paper's
    protocol, on the aligned event-located map: what ``casgear sweep MODEL --transient 500`` computes."""
    from casgear.dynamics import attractor
    from casgear.model import build_planetary
    from casgear.spec import load_model

    key = ("file", str(model), Path(model).read_text() if Path(model).exists() else "")
    s = _SYS.get(key)
    if s is None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            s = _SYS[key] = build_planetary(load_model(model))
    out = []
    for v in values:
        p = {"omega": float(v), "backlash": B_PAPER} if param == "omega" else \
            {"omega": OMEGA_PAPER, "backlash": float(v)}
        a = attractor(s, p, transient=transient, samples=samples, integrator=integrator(), outputs=False)
        out.append(a.motion.label if a.ok else "failed")
    return out


def fine_check(model: str, ends: dict[str, Any], *, step: float = FINE_STEP, n: int = FINE_N) -> list[dict]:
    """Every finite end of ``ends`` checked by the paper's protocol on the model file: ``n`` grid values
    either side at ``step`` (half a step off the end), one row per end with the labels, the last period-1 /
    first other value next to the end, the refined end (the midpoint of the change nearest the end; NaN if
    the labels do not change there) and whether the declared end lies within one step of it."""
    rows = []
    for key, prm in [(k, "omega") for k in OMEGA_KEYS] + [(k, "backlash") for k in B_KEYS]:
        e = ends.get(key)
        if e is None or not math.isfinite(e):
            continue
        x = np.round(e + step * (np.arange(-n, n) + 0.5), 6)
        x = x[x >= 0]
        lab = file_labels(model, prm, x)
        ok = np.array([lb == P1 for lb in lab])
        below = P1_BELOW[key]
        # changes between consecutive values from the expected side to the other
        ch = [j for j in range(len(x) - 1) if ok[j] == below and ok[j + 1] != below]
        if ch:
            j = min(ch, key=lambda j: abs(0.5 * (x[j] + x[j + 1]) - e))
            fine = 0.5 * float(x[j] + x[j + 1])
        else:
            fine = float("nan")
        rows.append({"end": key, "declared": float(e), "paper": TARGETS[key], "fine_end": fine,
                     "residual_fine": fine - TARGETS[key] if math.isfinite(fine) else None,
                     "step": step, "values": [float(v) for v in x], "labels": _compress(lab),
                     "confirmed": bool(math.isfinite(fine) and abs(fine - e) <= step * 2 + 1e-9)})
    return rows


def model_text(pt: Point, rec: dict[str, Any], fine: list[dict], extra: dict[str, Any], *, fault: bool = False) -> str:
    """The TOML of the fitted model (health, or with the default tip chip) with the protocol's residuals in
    its header and the machine-readable ``# fit.<key> = <json>`` record (studies/paper_fit.declared_fit)."""
    import re
    from casgear.spec import bundled_model_path

    base = bundled_model_path("paper-fault" if fault else "paper-health").read_text().splitlines()
    while base and base[0].startswith("#"):
        base.pop(0)
    ov = pt.overrides()
    name = FITTED + ("-fault" if fault else "")
    desc = ("FITTED to the paper's reported interval ends (Omega sweep at b = 2: 0.69, 1.28, 1.48; b sweep at "
            "Omega = 1.6: 1.095, 1.29, 1.53) by cold-start sweeps with the paper's protocol (studies/paper_search.py, "
            f"issue 22): DESIGN.md's gear set with STE {pt.ste_um:.4g} um ({pt.phasing} phasing, phase "
            f"{pt.ste_phase_deg % 360:.4g} deg), damping ratios {pt.zeta_sp:.4g} (sun-planet) / {pt.zeta_rp:.4g} "
            f"(ring-planet), input torque {TORQUE:g} N m, b_c = {pt.scale * B_C_UM:.4g} um"
            + (", tip chip on sun tooth 0" if fault else "") + "; not the paper's own tables")
    repl = {"name": f'"{name}"', "description": json.dumps(desc),
            "input_torque_N_m": f"{TORQUE:g}",
            "damping_ratio_sun_planet": f"{pt.zeta_sp:.6g}", "damping_ratio_ring_planet": f"{pt.zeta_rp:.6g}",
            "ste_amplitude_sun_planet_um": f"{pt.ste_um:.6g}", "ste_amplitude_ring_planet_um": f"{pt.ste_um:.6g}",
            "ste_phasing": f'"{pt.phasing}"', "ste_phase_deg": f"{ov['mesh.ste_phase_deg']:.6g}",
            "length_scale_m": f"{ov['dynamics.length_scale_m']:.6g}"}
    body = []
    seen = set()
    for line in base:
        m = re.match(r"^(\w+)\s*=", line)
        if m and m.group(1) in repl:
            seen.add(m.group(1))
            line = f"{m.group(1)} = {repl[m.group(1)]}"
        body.append(line)
    missing = set(repl) - seen
    if missing:
        raise InputError(f"the base model has no key(s) {', '.join(sorted(missing))} to set")
    fd = {r["end"]: r for r in fine}
    head = [f"# {name}: FITTED to the paper's reported interval ends, not the paper's own (lost) tables.",
            f"# Regenerate: {extra.get('command', 'python studies/paper_search.py ...')} (docs/paper-fit.md).",
            "# Interval ends of this model by the paper's protocol: cold-start sweeps (static state, 500 transient",
            "# mesh periods, 200 samples), Omega 0.3..2 at b = 2 and b 0..3 at Omega = 1.6, step 0.01, each end at the",
            "# midpoint between the last period-1 value and the next; then checked on a 0.0025 grid around it. Map:",
            "# jump-aligned event-located RK4, RK4(grid='aligned', events=True), 256 steps per mesh period.",
            "# Residual = model - paper; '-' = no such interval in the sweep:"]
    for k, t in TARGETS.items():
        v = rec["ends"].get(k)
        f = fd.get(k)
        if v is None:
            head.append(f"#   {k:16s} paper {t:<6g} not in the sweep")
        else:
            fs = (f"; 0.0025 grid: {f['fine_end']:.4f} (residual {f['residual_fine']:+.4f})"
                  if f and f["residual_fine"] is not None else
                  f"; 0.0025 grid: no change within +-{FINE_N * FINE_STEP:g} (labels {f['labels']})" if f else "")
            head.append(f"#   {k:16s} paper {t:<6g} sweep {v:.3f}  residual {v - t:+.3f}{fs}")
    head.append(f"# R_omega = {rec['R_omega']:.4f}, R_b = {rec['R_b']:.4f} (RMS of each sweep's residuals, capped at "
                f"{CAP}; a missing end costs {CAP}), J = {rec['J']:.4f}")
    head.append("# Machine-readable record (studies/paper_fit.declared_fit):")
    head.append(f"# fit.params = {json.dumps(pt.as_dict())}")
    head.append(f"# fit.torque = {json.dumps(TORQUE)}")
    head.append(f"# fit.ends = {json.dumps(rec['ends'])}")
    head.append(f"# fit.residuals = {json.dumps(rec['residuals'])}")
    for k in ("R_omega", "R_b", "J"):
        head.append(f"# fit.{k} = {json.dumps(rec[k])}")
    head.append(f"# fit.fine = {json.dumps({r['end']: [r['fine_end'] if math.isfinite(r['fine_end']) else None, r['labels']] for r in fine})}")
    head.append(f"# fit.protocol = {json.dumps({'transient': rec['transient'], 'samples': rec['samples'], 'grids': rec['grids'], 'map': rec['map']})}")
    for k, v in extra.items():
        head.append(f"# fit.{k} = {json.dumps(v)}")
    return "\n".join(head) + "\n\n" + "\n".join(body) + "\n"


def ship(final_dirs: Sequence[str | Path], all_dirs: Sequence[str | Path], models_dir: Path | None = None,
         command: str = "") -> dict[str, Any]:
    """Write models/paper-fitted.toml and -fault.toml from the best set by the protocol (least J)."""
    from casgear.io import write_text
    from casgear.spec import bundled_model_path

    fin = [r for r in read_records(final_dirs) if r["stage"] == "protocol"]
    if not fin:
        raise InputError(f"no protocol records in {', '.join(map(str, final_dirs))}")
    rec = choose(fin)
    pt = _point(rec)
    allr = read_records(all_dirs)
    scr = [r for r in allr if r["stage"] == "screen"]
    mdir = Path(models_dir) if models_dir else bundled_model_path("paper-health").parent
    extra = {"evaluations": {"screen": sum(1 for r in scr if r.get("label") == "screen"),
                             "refine": sum(1 for r in scr if r.get("label") == "refine"), "protocol": len(fin)},
             "wall_seconds_summed": round(sum(r["seconds"] for r in allr), 1),
             "command": command or "studies/paper_search.py (screen, refine, final, ship)"}
    # the fine check runs on the model file itself: write it first (the checks read it), then again with them
    write_text(mdir / f"{FITTED}.toml", model_text(pt, rec, [], extra))
    fine = fine_check(str(mdir / f"{FITTED}.toml"), rec["ends"])
    write_text(mdir / f"{FITTED}.toml", model_text(pt, rec, fine, extra))
    write_text(mdir / f"{FITTED}-fault.toml", model_text(pt, rec, fine, extra, fault=True))
    return {"record": rec, "fine": fine}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="paper_search.py", description=__doc__.split("\n")[0])
    ap.add_argument("stage", choices=("screen", "refine", "final", "ship", "figure"))
    ap.add_argument("--out", help="results directory (outside git)")
    ap.add_argument("--from", dest="src", nargs="*", default=[], help="earlier results directories")
    ap.add_argument("--n", type=int, default=320, help="screen: sets of the design")
    ap.add_argument("--seed", type=int, default=22)
    ap.add_argument("--top", type=int, default=3, help="refine/final: best sets taken")
    ap.add_argument("--per", type=int, default=12, help="refine: local sets per centre")
    ap.add_argument("--radius", type=float, default=0.08, help="refine: half-width of the local box (unit cube)")
    ap.add_argument("--shard", default="0/1", help="I/K: this process evaluates sets I, I+K, ...")
    ap.add_argument("--focus", choices=("J", "first-ends", "accepted"), default="J",
                    help="refine/final: centres by J (and the acceptance and the Pareto ends: centres()) or the "
                         "--top sets nearest the paper's pair of first ends (first_ends_distance); refine only: "
                         "'accepted', around the protocol records that meet the acceptance")
    ap.add_argument("--png", help="figure: output PNG")
    a = ap.parse_args(argv)
    i, k = (int(v) for v in a.shard.split("/"))
    if a.stage == "screen":
        run(design(a.n, a.seed), a.out, "screen", (i, k))
    elif a.stage == "refine":
        allr = read_records(a.src)
        recs = [r for r in allr if r["stage"] == "screen"]
        pts = []
        if a.focus == "accepted":  # around the protocol records meeting the acceptance, best J first
            cs = sorted([r for r in allr if r["stage"] == "protocol" and first_end_ok(r)], key=lambda r: r["J"])[:a.top]
        else:
            cs = centres(recs, a.top) if a.focus == "J" else \
                sorted({r["key"]: r for r in recs}.values(), key=first_ends_distance)[:a.top]
        for j, r in enumerate(cs):
            pts += local_design(_point(r), a.per, a.radius,
                                seed={"J": 100, "first-ends": 200, "accepted": 300}[a.focus] + j)
        run(pts, a.out, "screen", (i, k), label="refine")
    elif a.stage == "final":
        recs = [r for r in read_records(a.src) if r["stage"] == "screen"]
        cs = centres(recs, a.top) if a.focus == "J" else \
            sorted({r["key"]: r for r in recs}.values(), key=first_ends_distance)[:a.top]
        run([_point(r) for r in cs], a.out, "protocol", (i, k), label="final")
    elif a.stage == "ship":
        res = ship(a.src, a.src, command="python studies/paper_search.py ship --from " + " ".join(
            "RUNS/" + Path(d).name for d in a.src))
        print(json.dumps({"record": {k: res["record"][k] for k in ("point", "ends", "residuals", "R_omega", "R_b", "J")},
                          "fine": [{k: r[k] for k in ("end", "declared", "fine_end", "labels", "confirmed")}
                                   for r in res["fine"]]}, indent=1))
    elif a.stage == "figure":
        recs = read_records(a.src)
        scr = [r for r in recs if r["stage"] == "screen"]
        fin = [r for r in recs if r["stage"] == "protocol"]
        figure(scr, a.png, fin)
    return 0


if __name__ == "__main__":
    sys.exit(main())
