"""Continuation in the report: the branches drawn over the brute-force
diagrams (Figs 6, 9 and 16, health) and the records of the section "beyond
the paper".

For every periodic interval of a brute-force diagram (a run of points with
the same periodic label, :func:`periodic_runs`) the report continues the
orbit the sweep sits on and names what bounds its stable stretch: a fold, a
period doubling, a Neimark-Sacker point, a branch point (a period doubling of
the half-period orbit, seen from the doubled one), or the end of the swept
range.  The period-1 branch that leaves the first period-1 interval is also
switched at its period doubling, recursively, giving the period-doubling
cascade into chaos and the ratios of its successive intervals; the grazings
met on the way (a mesh deflection's extremum touching the dead-zone edge or
the back flank) are the contact-loss and back-contact onsets.

Method: shooting on the sweep's own RK4 map in the quick and smoke modes
(the branch is the fixed point the sweep iterates, so its stable stretches
coincide with the sweep's points), collocation of the ODE in the full mode
(the accurate values; they differ from the map's by its discretisation
error, ~1e-4 in Omega here).  :data:`METHOD_BY_MODE`.

Every record is a plain dict (JSON) in ``StudyResult.beyond``; the page
writes them as tables (:func:`casgear.report.page.write_index`).
"""
from __future__ import annotations

import math
import time
from typing import Any, Mapping, Sequence

import numpy as np

from casgear.report.modes import VARIABLE

__all__ = ["METHOD_BY_MODE", "periodic_runs", "stretches", "BranchStudy", "continue_intervals", "overlay_figure",
           "claim_text"]

#: Orbit method of the continuation per reproduce mode.
METHOD_BY_MODE = {"smoke": "shooting", "quick": "shooting", "full": "collocation"}
#: Switching depth of the period-doubling cascade per mode (1 -> 2 -> 4 -> 8 for 3).
CASCADE_DEPTH = {"smoke": 1, "quick": 2, "full": 3}
#: Periodic runs of fewer points are not continued.
MIN_POINTS = {"smoke": 1, "quick": 4, "full": 4}
#: At most this many runs per diagram (the longest first).
MAX_RUNS = {"smoke": 2, "quick": 6, "full": 14}
#: Longest period continued (mesh periods).
MAX_PERIOD = {"smoke": 2, "quick": 6, "full": 8}

#: Continuation settings per mode (quick and smoke: localisation to 1e-8 or 1e-9 instead of 1e-12, and at
#: most 14 trials per point in quick mode: the RK4 map's jumping test functions take up to 20).
SETTINGS = {"smoke": {"loc_tol": 1e-9, "max_steps": 25},
            "quick": {"loc_tol": 1e-8, "loc_max_iter": 14},
            "full": {}}
#: Quick mode: the period-1 branch is continued from this fraction of the diagram's range below the end
#: of the first period-1 interval (the full run continues it from the diagram's start).
QUICK_P1_SPAN = 0.06

_NAMES = {"fold": "fold", "period-doubling": "period doubling", "neimark-sacker": "Neimark-Sacker",
          "branch-point": "branch point", "grazing": "grazing"}


def periodic_runs(result, param: str, *, min_points: int = 2) -> list[dict[str, Any]]:
    """Runs of consecutive sweep points with the same periodic label.

    Returns ``[{"label", "period", "lo", "hi", "points", "rows": [row indices of
    result.points in parameter order], "step"}]`` in parameter order.
    """
    P = result.points.sort_values(param)
    x = P[param].to_numpy(float)
    lab = P["label"].astype(str).to_numpy()
    mot = P["motion"].astype(str).to_numpy()
    per = P["period"].to_numpy()
    step = float(np.median(np.diff(x))) if len(x) > 1 else float("nan")
    out = []
    i = 0
    while i < len(x):
        j = i
        while j + 1 < len(x) and lab[j + 1] == lab[i]:
            j += 1
        if mot[i] == "periodic" and int(per[i]) > 0 and j - i + 1 >= min_points:
            out.append({"label": lab[i], "period": int(per[i]), "lo": float(x[i]), "hi": float(x[j]),
                        "points": j - i + 1, "rows": [int(k) for k in P.index[i:j + 1]], "step": step})
        i = j + 1
    return out


def pieces_of_one_stretch(low: dict[str, Any], high: dict[str, Any]) -> bool:
    """Whether two stable stretches (of :func:`stretches`; ``low`` the one
    matched at a sweep interval's low end, ``high`` at its high end) are one
    stretch continued in two pieces: ``low`` ends towards higher parameter
    and ``high`` begins towards lower parameter without a special point --
    where their branches' continuation ranges end, not where stability is
    lost.  Then nothing separates them (the report once read such a gap,
    0.7251..0.7261 in the period-3 window, as a "cut" of the window)."""
    return bool(low["stable"] and high["stable"] and low["ends"][1] is None and high["ends"][0] is None
                and low["hi"] <= high["hi"] and high["lo"] >= low["lo"])


def stretches(branch) -> list[dict[str, Any]]:
    """Stretches of equal stability along a branch, in order of arclength:
    ``{"stable", "lo", "hi", "i0", "i1", "ends": (SpecialPoint or None at the
    low-parameter end, ... at the high end)}``.  A stretch's ends are the
    special points (other than grazings) between its last point and the next
    stretch's first; None at the branch's ends."""
    pts = branch.points
    if not pts:
        return []
    st = [bool(o.stable) for o in pts]
    v = branch.values
    out = []
    i0 = 0
    for i in range(1, len(st) + 1):
        if i == len(st) or st[i] != st[i0]:
            out.append({"stable": st[i0], "i0": i0, "i1": i - 1, "lo": float(v[i0:i].min()),
                        "hi": float(v[i0:i].max())})
            i0 = i
    sps = [sp for sp in branch.special_points if sp.kind != "grazing"]
    for k, s in enumerate(out):
        before = [sp for sp in sps if sp.index == s["i0"] - 1] if s["i0"] > 0 else []
        after = [sp for sp in sps if sp.index == s["i1"]] if s["i1"] < len(pts) - 1 else []
        # the special point that changes the stability: the one nearest the stretch
        # genuine crossings first (not a jump of the RK4 map's multipliers at a contact change)
        b = max(before, key=lambda q: (not q.info.get("test_jumps"), q.s)) if before else None
        a = min(after, key=lambda q: (bool(q.info.get("test_jumps")), q.s)) if after else None
        first, last = (b, a)
        if v[s["i1"]] < v[s["i0"]]:      # the stretch runs towards lower parameter
            first, last = a, b
        s["ends"] = (first, last)
        s["end_kinds"] = tuple("bound" if e is None else e.kind for e in s["ends"])
    return out


def _halves_agree(sp) -> bool:
    """The special point's orbit is a period-2k orbit whose two halves agree: the period-k orbit
    traversed twice, i.e. where the doubled branch meets the orbit it doubles (its period doubling)."""
    return sp.orbit is not None and sp.orbit.halves_agree(1e-4)


def _name(sp, branch, param: str) -> str:
    """'period doubling at omega = 0.53937' (a fold or branch point of a doubled orbit
    whose halves agree is the period doubling of the half-period orbit: the doubled
    branch's turning point in the parameter where it meets that orbit)."""
    if sp is None:
        return "-"
    kind = _NAMES.get(sp.kind, sp.kind)
    if sp.kind in ("branch-point", "fold") and _halves_agree(sp):
        kind = f"period doubling of the period-{sp.orbit.periods // 2} orbit"
    return f"{kind} at {sp.at(param, '.6f')}"


def _born_at(branch, sp) -> float | None:
    """Where the doubled branch through the fold ``sp`` is born, when the fold ends an unstable stretch
    that reaches back to a period doubling of the half-period orbit (a subcritical doubling: the
    doubled orbits are unstable there and gain their stability at this fold); None otherwise.  The
    doubling is the branch's start (a branch switched at its parent's doubling, continued either way
    from it) or a point of the unstable stretch whose orbit's halves agree (a branch seeded on the
    doubled orbit itself)."""
    if sp is None or sp.kind != "fold" or branch.periods % 2:
        return None
    # the unstable stretch beside the fold (a special point sits after its stretch's last point)
    st = [t for t in stretches(branch) if not t["stable"] and sp.index in (t["i1"], t["i0"] - 1)]
    for t in st:
        par = branch.parent
        # the stretch with its neighbours: the doubling itself (|mu| = 1) may count either way
        near = np.asarray(branch.values)[max(t["i0"] - 1, 0):t["i1"] + 2]
        if par is not None and par.kind == "period-doubling" and \
                near.min() - 1e-9 * (1 + abs(near.min())) <= par.value <= near.max() + 1e-9 * (1 + abs(near.max())):
            # the switched branch's start (the parent's doubling) lies on this unstable stretch
            return float(par.value)
        for q in branch.special_points:
            if q is not sp and t["i0"] - 1 <= q.index <= t["i1"] and _halves_agree(q):
                return float(q.value)
    return None


def _poincare_values(branch, i: int, variable: str) -> np.ndarray:
    rec = branch._records[i]
    pc = rec.get("_poincare") or {}
    return np.asarray(pc.get(variable, []), float)


def _matches(branch, s: dict, run: dict, result, param: str, variable: str, tol: float, at: str = "hi") -> bool:
    """The branch's stretch ``s`` is the attractor of the sweep's run at its
    last (``at="hi"``) or first (``"lo"``) point: same period, the point
    inside the stretch (within a grid step) and the sweep's Poincaré values
    there equal the branch's (set-wise, to ``tol``)."""
    if not s["stable"] or branch.periods != run["period"]:
        return False
    step = run["step"] if math.isfinite(run["step"]) else 0.0
    x = run[at]
    if not (s["lo"] - step <= x <= s["hi"] + step):
        return False
    v = branch.values[s["i0"]:s["i1"] + 1]
    i = s["i0"] + int(np.argmin(np.abs(v - x)))
    yb = _poincare_values(branch, i, variable)
    row = result.points.loc[run["rows"][-1 if at == "hi" else 0]]
    S = result.samples[result.samples["point"] == row["point"]][variable].to_numpy(float)
    if not len(yb) or not len(S):
        return False
    # the branch's nearest point lies up to a grid step away: allow its slope
    j = min(max(i, s["i0"] + 1), s["i1"]) if s["i1"] > s["i0"] else i
    slope = 0.0
    if j != i or s["i1"] > s["i0"]:
        k = j - 1 if j > s["i0"] else j + 1
        yk = _poincare_values(branch, k, variable)
        dv = abs(float(branch.values[j] - branch.values[k]))
        if len(yk) == len(yb) and dv > 0:
            slope = float(np.max(np.abs(np.sort(_poincare_values(branch, j, variable)) - np.sort(yk)))) / dv
    gap = abs(float(branch.values[i]) - x)
    return bool(np.max(np.min(np.abs(S[:, None] - yb[None, :]), axis=1)) <= tol + 2 * slope * gap)


class BranchStudy:
    """The continuation part of one diagram: branches, records, overlay.

    Parameters
    ----------
    ctx : StudyContext
    result : SweepResult
        The health sweep of the diagram (mesh section).
    param : str
    fix : mapping
        The sweep's fixed parameters.
    figure : str
        The paper figure the diagram reproduces ("6", "9", "16").
    bounds : (lo, hi), optional
        The continuation's range (default the sweep's).
    """

    def __init__(self, ctx, result, param: str, fix: Mapping[str, float], figure: str,
                 bounds: Sequence[float] | None = None):
        self.ctx, self.result, self.param, self.fix, self.figure = ctx, result, param, dict(fix), figure
        x = result.points[param].to_numpy(float)
        self.bounds = (float(x.min()), float(x.max())) if bounds is None else tuple(map(float, bounds))
        self.mode = ctx.mode.name
        self.method = METHOD_BY_MODE.get(self.mode, "shooting")
        if self.method == "collocation" and param == "backlash" and self.bounds[0] <= 0 and np.any(x > 0):
            # collocation's event segments need a dead zone of nonzero width: at b = 0 the drive and
            # back flanks meet, the separated segments have zero length and the solve at the bound
            # converges to a spurious orbit (x0_z -0.50 where shooting gives -0.66 at Omega 1.6): the
            # branches end at the sweep's smallest positive b
            self.bounds = (float(x[x > 0].min()), self.bounds[1])
        self.branches: list[Any] = []       # roots (each with its children)
        self.intervals: list[dict[str, Any]] = []
        self.cascade: list[dict[str, Any]] = []
        self.grazings: list[dict[str, Any]] = []
        self.seconds = 0.0
        self.cpu_seconds = 0.0
        self.errors: list[str] = []
        self.pool: list[Any] = []          # branches of another diagram to match first (the zoom)

    # --- orbits ---------------------------------------------------------------
    def _orbit(self, row: int, periods: int | None = None):
        import dataclasses

        from casgear.orbits import Collocation, find_orbit, seed_from_sweep

        system = self.ctx.system("health")
        P = self.result.points
        kw = seed_from_sweep(self.result, int(P.index.get_loc(row)))
        if periods is not None:
            kw["periods"] = periods
        integ = self.ctx.period_map("health")
        kw.pop("integrator", None)
        o = find_orbit(system, kw["p"], periods=kw["periods"], x0=kw["x0"], cycle0=kw["cycle0"],
                       integrator=integ, estimate_accuracy=False)
        if o.ok and self.method == "collocation":
            oc = find_orbit(system, o.p, periods=o.periods, x0=o.x0, cycle0=o.cycle0,
                            method=dataclasses.replace(Collocation(), estimate_accuracy=False))
            if oc.ok:
                return oc
        return o

    def _continue(self, orbit, lo: float, hi: float, switch_pd: int = 0):
        from casgear.orbits import continuation

        # one name per branch in the figures and records: a second period-k branch (another stretch
        # of the same interval, or another window) is "Pkb", a third "Pkc", ...
        base = f"P{orbit.periods}"
        used = {b.label for b in self.branches}
        label, n = base, 0
        while label in used:
            label, n = base + "bcdefghijklmnopqrstuvwxyz"[min(n, 24)], n + 1
        return continuation(orbit, self.param, (lo, hi), switch_pd=switch_pd, settings=self._settings(), label=label)

    def _all(self):
        return [b for r in self.branches for b in r.all_branches()]

    # --- the analysis ---------------------------------------------------------
    def run(self, *, cascade: bool = True) -> "BranchStudy":
        t0, c0 = time.perf_counter(), time.thread_time()
        mode = self.mode
        res = self.result
        runs = periodic_runs(res, self.param, min_points=MIN_POINTS.get(mode, 3))
        runs = [r for r in runs if r["period"] <= MAX_PERIOD.get(mode, 6)]
        keep = sorted(sorted(runs, key=lambda r: -r["points"])[:MAX_RUNS.get(mode, 8)], key=lambda r: r["lo"])
        S = res.samples[VARIABLE].to_numpy(float) if len(res.samples) else np.zeros(1)
        tol = 2e-3 * float(np.ptp(S)) + 1e-9
        lo_b, hi_b = self.bounds
        depth = CASCADE_DEPTH.get(mode, 2) if cascade else 0
        first_p1 = True
        chaotic = res.points.sort_values(self.param)
        cx = chaotic[self.param].to_numpy(float)[chaotic["motion"].astype(str).to_numpy() == "chaotic"]
        for run in keep:
            found = {"hi": self._find(run, res, tol, "hi"), "lo": None}
            if found["hi"] is None:
                pad = self._pad(run)
                lo, hi = max(lo_b, run["lo"] - pad), min(hi_b, run["hi"] + pad)
                casc = depth if (first_p1 and run["period"] == 1) else 0
                if casc:
                    # the cascade runs on into chaos: to the first chaotic point after the run
                    after = cx[cx > run["hi"]]
                    if len(after):
                        hi = min(hi_b, max(hi, min(float(after[0]) + run["step"], run["hi"] + 3 * self._pad(run))))
                    first_p1 = False
                    if self.mode != "full":
                        # quick: the period-1 branch from a little below the interval's end (its folds,
                        # grazings and period doublings), not from the diagram's start
                        lo = max(lo, run["hi"] - QUICK_P1_SPAN * (hi_b - lo_b))
                self._seed(run, run["rows"][-1], lo, hi, 0)
                found["hi"] = self._find(run, res, tol, "hi")
                if casc and found["hi"] is not None:
                    self._cascade(*found["hi"], casc)
            found["lo"] = self._find(run, res, tol, "lo")
            if found["lo"] is None and found["hi"] is not None:
                b, s_ = found["hi"]
                if s_["lo"] <= run["lo"] + run["step"]:
                    found["lo"] = found["hi"]
            if found["lo"] is None and run["points"] >= 2:
                # the stretch the interval ends on does not reach its first point (another stable
                # orbit there: two coexisting stretches, e.g. A and C below Omega 0.535 at b = 2):
                # continue from the first point too, also when the interval begins at the diagram's start
                pad = self._pad(run)
                self._seed(run, run["rows"][0], max(lo_b, run["lo"] - pad), min(hi_b, run["hi"] + pad), 0)
                found["lo"] = self._find(run, res, tol, "lo")
            if found["lo"] is None and found["hi"] is not None and run["lo"] <= lo_b + 1e-12:
                # the interval begins at the diagram's start: nothing to bound it there
                found["lo"] = "start"
            self.intervals.append(self._record(run, found["lo"], found["hi"]))
        self._collect()
        self.seconds = time.perf_counter() - t0
        self.cpu_seconds = time.thread_time() - c0  # this thread's: it may run beside the sweeps
        return self

    def _cascade(self, branch, stretch, depth: int) -> None:
        """Switch at the period doubling that ends ``stretch`` of ``branch``,
        then at the one that ends the doubled branch's first stable stretch,
        ``depth`` levels deep (the cascade the sweep follows into chaos)."""
        from casgear.orbits import switch_period_doubling
        from casgear.orbits.branches import child_label

        sp = stretch["ends"][1]
        chain = []
        b = branch
        for _ in range(depth):
            if sp is None or sp.kind != "period-doubling":
                break
            chain.append((b, sp))
            try:
                child = switch_period_doubling(b, sp, label=child_label(b), settings=self._settings())
            except Exception as exc:  # noqa: BLE001 - recorded, the study goes on
                self.errors.append(f"switching at the period doubling at {sp.value:.6g}: {str(exc)[:120]}")
                sp = None
                break
            b.children.append(child)
            # the doubled branch's first stable stretch that ends at a period doubling (after a
            # subcritical doubling the child is unstable at first and gains its stability at a fold)
            st = [s for s in stretches(child) if s["stable"] and s["ends"][1] is not None
                  and s["ends"][1].kind == "period-doubling"]
            nxt = st[0]["ends"][1] if st else None
            b, sp = child, nxt
        if sp is not None and sp.kind == "period-doubling":
            chain.append((b, sp))
        vals = [q.value for _, q in chain]
        for n, (b, q) in enumerate(chain):
            iv = vals[n] - vals[n - 1] if n else float("nan")
            rt = (vals[n - 1] - vals[n - 2]) / iv if n >= 2 and iv else float("nan")
            self.cascade.append({"figure": self.figure, "level": n, "branch": b.label, "periods": int(b.periods),
                                 "value": float(q.value), "interval": float(iv), "ratio": float(rt),
                                 "text": f"period-{int(b.periods)} -> period-{2 * int(b.periods)} at "
                                         f"{self.param} = {q.value:.6f}"})

    def _pad(self, run) -> float:
        """How far beyond a run its branch is continued: 4 grid steps or 15 % of its width (the
        smoke mode's few points: at most 5 % of the range)."""
        pad = max(4 * run["step"], 0.15 * (run["hi"] - run["lo"]))
        if self.mode == "smoke":
            pad = min(pad, 0.05 * (self.bounds[1] - self.bounds[0]))
        return pad

    def _settings(self):
        from casgear.orbits import ContinuationSettings

        return ContinuationSettings(**SETTINGS.get(self.mode, {}))

    def _find(self, run, res, tol, at):
        """The stable stretch the sweep's run sits on at its end ``at``: of those that
        match, the one nearest the point (containing it), then the longest."""
        x = run[at]
        best, key = None, None
        for b in self._all() + [c for r in self.pool for c in r.all_branches()]:
            for s in stretches(b):
                if _matches(b, s, run, res, self.param, VARIABLE, tol, at=at):
                    k = (max(s["lo"] - x, x - s["hi"], 0.0), -(s["hi"] - s["lo"]))
                    if key is None or k < key:
                        best, key = (b, s), k
        return best

    def _seed(self, run, row, lo, hi, switch_pd):
        try:
            o = self._orbit(row)
            if not o.ok:
                raise RuntimeError(o.status.message)
            br = self._continue(o, lo, hi, switch_pd=switch_pd)
        except Exception as exc:  # noqa: BLE001 - recorded in the report, the study goes on
            self.errors.append(f"{run['label']} {run['lo']:.4g}..{run['hi']:.4g}: {str(exc)[:160]}")
            return None
        self.branches.append(br)
        return br

    def _record(self, run, lo_match, hi_match) -> dict[str, Any]:
        p = self.param
        rec = {"figure": self.figure, "motion": run["label"],
               "brute force": f"{run['lo']:.4g}..{run['hi']:.4g} ({run['points']} points, step {run['step']:.3g})",
               "begins": "-", "ends": "-", "begin_kind": "", "begin_value": float("nan"), "end_kind": "",
               "end_value": float("nan"), "lo": run["lo"], "hi": run["hi"], "branch": ""}
        if lo_match is None and hi_match is None:
            rec["begins"] = rec["ends"] = "(not continued)"
            return rec
        labels = []
        if lo_match == "start":
            b_, s_ = hi_match
            lo_c = float(b_.values.min())
            rec["begins"] = (f"at the diagram's start ({p} = {run['lo']:.4g}; the branch continued from "
                             f"{lo_c:.4g})" if lo_c > run["lo"] + 1e-9 else "stable from the diagram's start")
            rec["begin_kind"], rec["begin_value"] = "bound", float(run["lo"])
            lo_match = None
        for key, m in (("begin", lo_match), ("end", hi_match)):
            if m is None and key == "begin" and rec["begin_kind"] == "bound":
                continue
            if m is None:
                rec[f"{key}s"] = "(not continued)"
                continue
            branch, s = m
            labels.append(branch.label)
            sp = s["ends"][0 if key == "begin" else 1]
            edge = s["lo"] if key == "begin" else s["hi"]
            if key == "begin" and branch.parent is not None and sp is None and s["i0"] == 0 \
                    and abs(edge - branch.parent.value) <= 1e-9 * (1 + abs(edge)):
                # a switched branch stable from its start: it begins at its parent's (supercritical)
                # period doubling
                sp = branch.parent
                rec[f"{key}s"] = (f"period doubling of the period-{branch.periods // 2} orbit at {p} = "
                                  f"{sp.value:.6f}")
                rec[f"{key}_kind"] = sp.kind
                rec[f"{key}_value"] = float(sp.value)
                continue
            born = _born_at(branch, sp) if key == "begin" else None
            if born is not None:
                # a doubled branch born unstable (a subcritical period doubling) that gains its
                # stability at a fold: the stretch begins at the fold, the doubling is where the
                # half-period orbit loses its stability (hysteresis between the two)
                rec[f"{key}s"] = (f"{_name(sp, branch, p)} (the period-{branch.periods} branch born unstable "
                                  f"at the subcritical period doubling of the period-{branch.periods // 2} "
                                  f"orbit at {p} = {born:.6f} turns there)")
                rec[f"{key}_kind"] = sp.kind
                rec[f"{key}_value"] = float(sp.value)
                continue
            if sp is None:
                at_bound = abs(edge - (self.bounds[0] if key == "begin" else self.bounds[1])) <= \
                    1e-6 * (self.bounds[1] - self.bounds[0])
                outside = edge < self.bounds[0] if key == "begin" else edge > self.bounds[1]
                if at_bound:
                    rec[f"{key}s"] = (f"stable {'from' if key == 'begin' else 'to'} the diagram's "
                                      f"{'start' if key == 'begin' else 'end'}")
                elif outside:
                    # a branch continued for another, wider diagram (Fig 9's zoom reuses Fig 6's)
                    rec[f"{key}s"] = (f"stable {'from before' if key == 'begin' else 'to after'} the diagram's "
                                      f"{'start' if key == 'begin' else 'end'} (the stable stretch reaches "
                                      f"{p} = {edge:.4g})")
                else:
                    # the branch's continuation range ended inside the diagram, the orbit still stable
                    rec[f"{key}s"] = f"stable beyond the continued range ({p} = {edge:.4g})"
                rec[f"{key}_kind"] = "bound"
                rec[f"{key}_value"] = float(edge)
            else:
                rec[f"{key}s"] = _name(sp, branch, p)
                rec[f"{key}_kind"] = sp.kind
                rec[f"{key}_value"] = float(sp.value)
        rec["branch"] = "/".join(dict.fromkeys(labels))
        if lo_match is not None and hi_match is not None and \
                (lo_match[0] is not hi_match[0] or lo_match[1]["i0"] != hi_match[1]["i0"]):
            s0, s1 = lo_match[1], hi_match[1]
            if pieces_of_one_stretch(s0, s1):
                rec["ends"] += (f" (continued in two pieces, {s0['lo']:.4g}..{s0['hi']:.4g} and "
                                f"{s1['lo']:.4g}..{s1['hi']:.4g}, each ending where its continuation range "
                                f"ends, not at a bifurcation)")
            else:
                rec["ends"] += (f" (the sweep's interval spans two stable stretches: {s0['lo']:.4g}..{s0['hi']:.4g} "
                                f"and {s1['lo']:.4g}..{s1['hi']:.4g}"
                                + (", coexisting" if s0["hi"] > s1["lo"] else "") + ")")
        return rec

    def _collect(self):
        p = self.param
        seen = set()
        for b in self._all():
            for sp in b.special("grazing"):
                key = (round(sp.value, 7), sp.meshes, sp.flank)
                if key in seen:
                    continue
                seen.add(key)
                self.grazings.append({
                    "figure": self.figure, "value": float(sp.value), "branch": b.label,
                    "stable": bool(sp.orbit.stable) if sp.orbit is not None else None,
                    "meshes": ",".join(sp.meshes) or (sp.mesh or ""), "flank": sp.flank or "",
                    "event": sp.event or "", "appears": sp.appears or "",
                    "error": float(sp.error), "converged": bool(sp.converged),
                    "text": f"{sp.event} on {','.join(sp.meshes) or sp.mesh} ({sp.flank} flank) at "
                            f"{sp.at(p, '.6f')}, for {sp.appears} {p} (branch {b.label}, "
                            f"{'stable' if sp.orbit is not None and sp.orbit.stable else 'unstable'} orbit)"})
        self.grazings.sort(key=lambda r: r["value"])

    # --- report pieces --------------------------------------------------------
    def records(self) -> list[dict[str, Any]]:
        """The records of the section "beyond the paper" (``item``: periodic
        interval, grazing, period-doubling cascade, method)."""
        out = [{"item": "periodic interval", **{k: v for k, v in r.items() if k not in ("lo", "hi")}}
               for r in self.intervals]
        out += [{"item": "grazing", **r} for r in self.grazings]
        out += [{"item": "period-doubling cascade", **r} for r in self.cascade]
        out.append({"item": "method", "figure": self.figure, "method": self.method, "mode": self.mode,
                    "param": self.param, "range": list(self.bounds), "seconds": round(self.seconds, 2), "cpu_s": round(self.cpu_seconds, 2),
                    "branches": len(self._all()), "orbits": int(sum(len(b.points) for b in self._all())),
                    "errors": "; ".join(self.errors)})
        return out

    def end_of(self, label: str, lo: float | None = None) -> dict[str, Any] | None:
        """The interval record of the first run labelled ``label`` (at or after ``lo``)."""
        for r in self.intervals:
            if r["motion"] == label and (lo is None or r["hi"] >= lo):
                return r
        return None

    def method_text(self) -> str:
        return ("shooting on the sweep's RK4 map (256 steps per mesh period; its fixed points are the sweep's "
                "periodic points)" if self.method == "shooting" else
                "collocation of the ODE (event-aware, Gauss-Legendre degree 4; the accurate values, which differ "
                "from the RK4 map's by its discretisation error)")


def continue_intervals(ctx, result, param: str, fix: Mapping[str, float], figure: str, *, bounds=None,
                       cascade: bool = True) -> BranchStudy:
    """:class:`BranchStudy` of one diagram, run."""
    return BranchStudy(ctx, result, param, fix, figure, bounds=bounds).run(cascade=cascade)


def overlay_figure(bs: BranchStudy, *, title: str, xlim: Sequence[float] | None = None, branches=None):
    """The sweep's diagram with the continued branches on it
    (:func:`casgear.plots.branches.plot_branches`: stable solid, unstable
    dashed, special points marked and labelled)."""
    from casgear.plots.branches import plot_branches
    from casgear.report.analysis import relabel

    res = relabel(bs.result, "health")
    if xlim is not None:
        lo, hi = xlim
        P = res.points[(res.points[bs.param] >= lo) & (res.points[bs.param] <= hi)]
        S = res.samples[res.samples["point"].isin(P["point"])] if len(res.samples) else res.samples
        from casgear.dynamics import SweepResult

        res = SweepResult(P, S, dict(res.meta), res.path, res.complete)
    brs = bs.branches if branches is None else branches
    if not brs:
        from casgear.plots import plot_bifurcation

        return plot_bifurcation(res, lle=False, title=title + " (no branch continued)")
    # the title as the figure's (plot_bifurcation leaves room for it above its motion legend)
    fig = plot_branches(brs, sweep=res, variable=VARIABLE, kinds=None,
                        sweep_kw={"figsize": (10.0, 6.0), "title": title})
    ax = fig.axes[0]
    ax.set_xlabel("")   # the motion band below carries the axis label
    if xlim is not None:
        ax.set_xlim(*xlim)
    # the branches' unstable parts can run far outside the attractors: keep the diagram's range
    if len(res.samples):
        y = res.samples[VARIABLE].to_numpy(float)
        pad = 0.15 * float(np.ptp(y)) + 1e-6
        ax.set_ylim(float(y.min()) - pad, float(y.max()) + pad)
    return fig


def claim_text(rec: dict[str, Any] | None, method: str) -> str:
    """Continuation values next to a claim's brute-force interval."""
    if rec is None:
        return ""
    return f"continuation ({method}): {rec['motion']} begins: {rec['begins']}; ends: {rec['ends']}"
