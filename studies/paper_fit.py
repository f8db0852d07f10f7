"""Beyond the paper: which model parameters give the paper's motion sequence?

The paper's parameter tables are lost; our default model (DESIGN.md) loses
period-1 at Omega = 0.536 (b = 2) where the paper has 0.69, and at Omega =
1.6 it is periodic only up to b = 0.12 where the paper has 1.095.  This
study maps, by continuation of the healthy period-1 orbit (shooting on the
RK4 map the sweeps iterate), how the paper's interval ends move with the
parameters the paper does not give, fits them to the paper's reported ends
(``models/paper-fitted.toml``) and confirms the fitted ends by brute-force
sweeps (the paper's protocol: cold starts, 500 transient mesh periods, RK4).

Interval ends computed by continuation (:func:`interval_ends`):

* ``omega_p1_end``: where the union of the stable stretches of the period-1
  branch continued in Omega from 0.3 at b = 2 ends (the paper: 0.69): a
  cold-start sweep on the branch jumps across its folds onto another stable
  stretch and stays period-1 until no stable period-1 orbit is left;
* ``omega_window``: the next interval of that union that overlaps the
  paper's periodic window 1.28..1.48 most (the paper reports period-1 at
  1.34 and 1.47);
* ``b_p1_end``: the same for the period-1 branch continued in b from 0 at
  Omega = 1.6 (the paper: 1.095), and ``b_window`` the next interval
  nearest the paper's 1.29..1.53.

Parameters (:class:`Params`, ranges :data:`RANGES`): STE amplitude (um),
mesh damping ratio (both meshes), input torque (N m), STE phasing (``mesh`` |
``common``) and the backlash scale ``s``: the paper's dimensionless b is our
``s b`` at b_c = 10 um, i.e. a model with ``length_scale_m = s * 1e-5``.

Run as part of ``casgear reproduce`` (section ``paper_fit``) or alone:
``python studies/paper_fit.py [--quick] --out DIR``; the fit itself (every
number of ``models/paper-fitted.toml``): ``python studies/paper_fit.py fit``.
See docs/paper-fit.md.
"""
from __future__ import annotations

import dataclasses
import json
import math
import re
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from casgear.errors import InputError
from casgear.report import Claim, Study, StudyContext, StudyResult

NAME = "paper_fit"
TITLE = "Beyond the paper: the paper's interval ends against the unknown parameters, and a fitted model"

#: The paper's interval ends (Sec. 3.1: Omega sweep at b = 2; Sec. 3.2: b sweep at Omega = 1.6).
TARGETS = {"omega_p1_end": 0.69, "omega_window_lo": 1.28, "omega_window_hi": 1.48,
           "b_p1_end": 1.095, "b_window_lo": 1.29, "b_window_hi": 1.53}
B_PAPER = 2.0       # b of the Omega sweep
OMEGA_PAPER = 1.6   # Omega of the b sweep
OMEGA_START = 0.3   # where the period-1 orbit is found (the attractor of a transient)
OMEGA_STARTS = (0.3, 0.2, 0.12)  # ... or lower, when the transient at 0.3 is not a stable period-1 orbit
B_C_UM = 10.0       # length scale of the default model (um)
TORQUE_REF = 100.0  # input torque of the default model (N m)

#: Plausible ranges (docs/paper-fit.md says why).
RANGES = {"ste_um": (0.1, 20.0), "zeta": (0.01, 0.15), "torque": (20.0, 500.0), "scale": (0.25, 2.5)}
PHASINGS = ("mesh", "common")
FITTED_MODEL = "paper-fitted"


@dataclass(frozen=True)
class Params:
    """One point of the parameter space.

    ``ste_um``: STE amplitude of both meshes (um); ``zeta``: mesh damping
    ratio of both meshes; ``torque``: input torque on the carrier (N m);
    ``phasing``: ``mesh`` | ``common``; ``scale``: backlash scale (the
    paper's b is our ``scale * b`` at b_c = 10 um).
    """

    ste_um: float = 2.0
    zeta: float = 0.05
    torque: float = 100.0
    phasing: str = "mesh"
    scale: float = 1.0

    def __post_init__(self):
        if self.phasing not in PHASINGS:
            raise InputError(f"phasing = {self.phasing!r}: must be one of {', '.join(PHASINGS)}")
        for k in ("ste_um", "zeta", "torque", "scale"):
            v = float(getattr(self, k))
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"{k} = {v!r}: must be a finite number > 0")

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def overrides(self) -> dict[str, Any]:
        """``--set`` overrides of the health model that give this point with b_c = scale * 10 um."""
        return {"mesh.ste_amplitude_sun_planet_um": float(self.ste_um),
                "mesh.ste_amplitude_ring_planet_um": float(self.ste_um),
                "mesh.damping_ratio_sun_planet": float(self.zeta), "mesh.damping_ratio_ring_planet": float(self.zeta),
                "load.input_torque_N_m": float(self.torque), "mesh.ste_phasing": self.phasing,
                "dynamics.length_scale_m": float(self.scale) * B_C_UM * 1e-6}


DEFAULT = Params()

# ---------------------------------------------------------------------------
# systems (one per STE phasing; every other parameter is a symbolic parameter)
# ---------------------------------------------------------------------------
_SYSTEMS: dict[str, Any] = {}


def system(phasing: str = "mesh"):
    """The healthy default model with this STE phasing (built once per process)."""
    s = _SYSTEMS.get(phasing)
    if s is None:
        from casgear.model import build_planetary
        from casgear.spec import load_model

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Sainsot's fit-range warning (docs/stiffness.md)
            s = _SYSTEMS[phasing] = build_planetary(load_model("paper-health", {"mesh.ste_phasing": phasing}))
    return s


def pvec(par: Params, *, omega: float, backlash_paper: float, sysm=None) -> np.ndarray:
    """The parameter vector of :func:`system` at ``par``, ``omega`` and the paper's b."""
    sysm = system(par.phasing) if sysm is None else sysm
    return sysm.p_vector({"omega": float(omega), "backlash": float(backlash_paper) * par.scale,
                          "ste": par.ste_um / B_C_UM, "zeta_sp": par.zeta, "zeta_rp": par.zeta,
                          "load": par.torque / TORQUE_REF})


# ---------------------------------------------------------------------------
# interval ends by continuation
# ---------------------------------------------------------------------------
DETECT = ("period-doubling", "fold", "neimark-sacker")


def branch_omega(par: Params, hi: float = 1.6, *, max_steps: int = 1500):
    """The period-1 branch in Omega from 0.3 at the paper's b = 2 (forward)."""
    from casgear.orbits import continuation, find_orbit

    sysm = system(par.phasing)
    for start in OMEGA_STARTS:
        o = find_orbit(sysm, pvec(par, omega=start, backlash_paper=B_PAPER), estimate_accuracy=False)
        if o.ok and o.stable:
            break
    else:
        raise InputError(f"no stable period-1 orbit at Omega = {', '.join(map(str, OMEGA_STARTS))} for {par}: "
                         f"{o.status.message}")
    return continuation(o, "omega", (start, hi), direction="forward", detect=DETECT, max_steps=max_steps)


def branch_backlash(par: Params, hi: float = 1.7, *, max_steps: int = 1500):
    """The period-1 branch in b (our units, ``scale`` times the paper's) from 0 at Omega = 1.6."""
    from casgear.orbits import continuation, find_orbit

    sysm = system(par.phasing)
    o = find_orbit(sysm, pvec(par, omega=OMEGA_PAPER, backlash_paper=0.0), estimate_accuracy=False)
    if not o.ok:
        raise InputError(f"no period-1 orbit at b = 0, Omega = {OMEGA_PAPER} for {par}: {o.status.message}")
    from casgear.orbits.branches import ContinuationSettings

    # a coarser near-circle step than the default 5e-4: the branch in b crosses long stretches with a
    # multiplier near the unit circle, and only its first loss of stability and its stable stretches count here
    st = ContinuationSettings(near_step=2e-3, max_steps=max_steps)
    return continuation(o, "backlash", (0.0, hi * par.scale), direction="forward", detect=DETECT, settings=st)


def stable_stretches(branch) -> list[tuple[float, float]]:
    """``[(lo, hi)]`` of the parameter over the stable runs of the branch, in branch order."""
    st = [bool(o.stable) for o in branch.points]
    v = branch.values
    out, i0 = [], None
    for i, s in enumerate(st + [False]):
        if s and i0 is None:
            i0 = i
        elif not s and i0 is not None:
            seg = v[i0:i]
            out.append((float(seg.min()), float(seg.max())))
            i0 = None
    return out


def first_loss(branch) -> tuple[float, str]:
    """(value, kind) of the first period doubling or Neimark-Sacker that ends a
    stable stretch (folds inside the stable range are jumps between period-1
    orbits: the motion stays period-1); (nan, "") if there is none."""
    for sp in branch.special_points:
        if sp.kind in ("period-doubling", "neimark-sacker") and 0 <= sp.index < len(branch.points) \
                and branch.points[sp.index].stable:
            return float(sp.value), sp.kind
    return float("nan"), ""


def covered(stretches, tol: float = 1e-6) -> list[tuple[float, float]]:
    """The union of the stable stretches as disjoint intervals, sorted: where *some* stable orbit of the
    branch exists.  A cold-start sweep that is on the branch stays period-1 across a fold as long as
    another stable stretch covers the next value (it jumps onto it), so its period-1 interval ends where
    the union ends, not at the first loss of stability along the branch."""
    out: list[list[float]] = []
    for a, b in sorted(stretches):
        if out and a <= out[-1][1] + tol:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return [(a, b) for a, b in out]


def p1_end(branch, start: float) -> tuple[float, str]:
    """(value, kind) where the union of the branch's stable stretches that holds ``start`` ends, and the
    kind of the special point there (period-doubling, neimark-sacker or fold); (nan, "") if the branch
    is stable up to its bound or not stable at the start."""
    cov = covered(stable_stretches(branch))
    first = next(((a, b) for a, b in cov if a <= start + 1e-9 <= b + 2e-9), None)
    if first is None or first[1] >= branch.bounds[1] - 1e-9:
        return float("nan"), ""
    e = first[1]
    sps = [sp for sp in branch.special_points if sp.kind in ("period-doubling", "neimark-sacker", "fold")]
    kind = min(sps, key=lambda sp: abs(sp.value - e)).kind if sps else ""
    return float(e), kind


def _window(stretches, after: float, lo_t: float, hi_t: float, width: float = 0.01):
    """The stable stretch above ``after`` that overlaps [lo_t, hi_t] most, else the nearest; (nan, nan) if none."""
    cand = [(a, b) for a, b in stretches if a > after + 1e-9 and b - a >= width]
    if not cand:
        return float("nan"), float("nan")

    def score(w):
        a, b = w
        ov = min(b, hi_t) - max(a, lo_t)
        return ov if ov > 0 else -min(abs(a - hi_t), abs(b - lo_t))
    a, b = max(cand, key=score)
    return a, b


def interval_ends(par: Params, *, which=("omega", "b"), omega_hi: float = 1.6, b_hi: float = 1.7,
                  branches: dict | None = None) -> dict[str, Any]:
    """The paper's interval ends of the model at ``par``, by continuation.

    Returns ``{"omega_p1_end", "omega_p1_kind", "omega_window_lo", "omega_window_hi",
    "b_p1_end", "b_p1_kind", "b_window_lo", "b_window_hi", "seconds"}`` (the b values in the
    paper's units, our b over ``scale``; NaN where the branch does not give one); the branches
    themselves go into ``branches`` when given.
    """
    out: dict[str, Any] = {}
    t0 = time.perf_counter()
    if "omega" in which:
        br = branch_omega(par, omega_hi)
        e, kind = p1_end(br, br.values[0])
        lo, hi = _window(covered(stable_stretches(br)), e if math.isfinite(e) else omega_hi,
                         TARGETS["omega_window_lo"], TARGETS["omega_window_hi"])
        out.update(omega_p1_end=e, omega_p1_kind=kind, omega_window_lo=lo, omega_window_hi=hi,
                   omega_status=br.stops.get("forward", ""))
        if branches is not None:
            branches["omega"] = br
    if "b" in which:
        br = branch_backlash(par, b_hi)
        e, kind = p1_end(br, 0.0)
        st = [(a / par.scale, b / par.scale) for a, b in covered(stable_stretches(br))]
        lo, hi = _window(st, e / par.scale if math.isfinite(e) else b_hi, TARGETS["b_window_lo"],
                         TARGETS["b_window_hi"])
        out.update(b_p1_end=e / par.scale, b_p1_kind=kind, b_window_lo=lo, b_window_hi=hi,
                   b_status=br.stops.get("forward", ""))
        if branches is not None:
            branches["b"] = br
    out["seconds"] = time.perf_counter() - t0
    return out


def residuals(ends: dict[str, Any]) -> dict[str, float]:
    """Model minus paper for every interval end the run computed (NaN: not reached)."""
    return {k: float(ends[k]) - t for k, t in TARGETS.items() if k in ends}


#: Weights of the fit's objective; a missing end costs MISSING.
WEIGHTS = {"omega_p1_end": 4.0, "omega_window_lo": 1.0, "omega_window_hi": 1.0, "b_p1_end": 1.0,
           "b_window_lo": 0.5, "b_window_hi": 0.5}
MISSING = 0.5


def objective(res: dict[str, float]) -> float:
    """Weighted sum of squared residuals (relative to the target)."""
    tot = 0.0
    for k, r in res.items():
        rel = r / TARGETS[k] if math.isfinite(r) else MISSING
        tot += WEIGHTS[k] * min(rel * rel, MISSING * MISSING)
    return tot


# ---------------------------------------------------------------------------
# the fitted model file
# ---------------------------------------------------------------------------
def models_dir() -> Path:
    from casgear.spec import bundled_model_path

    p = bundled_model_path("paper-health")
    return p.parent


def declared_fit(path: str | Path | None = None) -> dict[str, Any]:
    """The fit's record in the fitted model file: its ``# fit.<key> = <json>`` lines."""
    path = Path(path) if path is not None else models_dir() / f"{FITTED_MODEL}.toml"
    if not path.exists():
        return {}
    rec: dict[str, Any] = {}
    for line in path.read_text().splitlines():
        m = re.match(r"#\s*fit\.(\w+)\s*=\s*(.+)$", line.strip())
        if m:
            rec[m.group(1)] = json.loads(m.group(2))
    return rec


def fitted_params(path=None) -> Params | None:
    """The fitted set as :class:`Params` when the file was written by this module's continuation fit (one
    damping ratio); None for the protocol search's record (studies/paper_search.py: :func:`fitted_point`)."""
    rec = declared_fit(path)
    return Params(**rec["params"]) if "params" in rec and "zeta" in rec["params"] else None


def search_module():
    """studies/paper_search.py as a module (the global search by the paper's protocol, issue 22)."""
    import importlib.util

    name = "casgear_studies.paper_search"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, Path(__file__).with_name("paper_search.py"))
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    return sys.modules[name]


def fitted_point(path=None):
    """The fitted set (:class:`paper_search.Point`) of the protocol search's record, or None."""
    rec = declared_fit(path)
    if "params" not in rec or "zeta_sp" not in rec["params"]:
        return None
    return search_module().Point(**rec["params"])


def model_text(par: Params, ends: dict[str, Any], extra: dict[str, Any], *, fault: bool = False) -> str:
    """The TOML of the fitted model (health, or with the default tip chip)."""
    from casgear.spec import bundled_model_path

    base = bundled_model_path("paper-fault" if fault else "paper-health").read_text()
    res = residuals(ends)
    name = FITTED_MODEL + ("-fault" if fault else "")
    lines = []
    skip = False
    for line in base.splitlines():
        if line.startswith("#") and not lines and not skip:
            continue  # the header comment of the default model
        skip = True
        lines.append(line)
    body = "\n".join(lines) + "\n"
    ov = par.overrides()
    repl = {"name": f'"{name}"',
            "description": json.dumps(
                "FITTED to the paper's reported interval ends (Omega sweep at b = 2: 0.69, 1.28, 1.48; b sweep at "
                "Omega = 1.6: 1.095, 1.29, 1.53) by continuation (studies/paper_fit.py fit): DESIGN.md's gear set "
                f"with STE {par.ste_um:.4g} um ({par.phasing} phasing), damping ratio {par.zeta:.4g}, input torque "
                f"{par.torque:.4g} N m, b_c = {par.scale * B_C_UM:.4g} um" + (", tip chip on sun tooth 0" if fault else
                                                                              "") + "; not the paper's own tables"),
            "input_torque_N_m": f"{ov['load.input_torque_N_m']:.6g}",
            "damping_ratio_sun_planet": f"{par.zeta:.6g}", "damping_ratio_ring_planet": f"{par.zeta:.6g}",
            "ste_amplitude_sun_planet_um": f"{par.ste_um:.6g}", "ste_amplitude_ring_planet_um": f"{par.ste_um:.6g}",
            "ste_phasing": f'"{par.phasing}"', "length_scale_m": f"{ov['dynamics.length_scale_m']:.6g}"}
    out = []
    for line in body.splitlines():
        m = re.match(r"^(\w+)\s*=", line)
        if m and m.group(1) in repl:
            line = f"{m.group(1)} = {repl[m.group(1)]}"
        out.append(line)
    head = [f"# {name}: FITTED to the paper's reported interval ends, not the paper's own (lost) tables.",
            f"# Regenerate every number below with: {extra.get('command', 'python studies/paper_fit.py fit')}",
            "# (docs/paper-fit.md; without --start the fit begins with its coarse grid)",
            "# The interval ends of this model by continuation of the healthy period-1 orbit (shooting on the RK4",
            "# map, 256 steps per mesh period) and their residuals (model - paper); NaN = not reached:"]
    for k, t in TARGETS.items():
        if k in ends:
            head.append(f"#   {k:16s} paper {t:<6g} " + (f"model {ends[k]:.5g}  residual {res[k]:+.4g}" if math.isfinite(res[k]) else "not reached"))
    head.append("# Machine-readable record of the fit (studies/paper_fit.declared_fit):")
    head.append(f"# fit.params = {json.dumps(par.as_dict())}")
    head.append(f"# fit.ends = {json.dumps({k: (v if not isinstance(v, float) or math.isfinite(v) else None) for k, v in ends.items()})}")
    head.append(f"# fit.residuals = {json.dumps({k: (v if math.isfinite(v) else None) for k, v in res.items()})}")
    for k, v in extra.items():
        head.append(f"# fit.{k} = {json.dumps(v)}")
    return "\n".join(head) + "\n\n" + "\n".join(out) + "\n"


# ---------------------------------------------------------------------------
# the fit
# ---------------------------------------------------------------------------
_LOG = ("ste_um", "torque", "scale")
FREE = ("ste_um", "zeta", "torque", "scale")


def _to_u(par: Params, free=FREE) -> np.ndarray:
    u = []
    for k in free:
        lo, hi = RANGES[k]
        v = getattr(par, k)
        u.append((math.log(v / lo) / math.log(hi / lo)) if k in _LOG else (v - lo) / (hi - lo))
    return np.array(u)


def _from_u(u, base: Params, free=FREE) -> Params:
    kw = {}
    for k, x in zip(free, u):
        lo, hi = RANGES[k]
        x = min(max(float(x), 0.0), 1.0)  # stay inside the plausible range
        kw[k] = lo * (hi / lo) ** x if k in _LOG else lo + x * (hi - lo)
    return dataclasses.replace(base, **kw)


def evaluate(par: Params, which=("omega", "b"), log=None) -> tuple[float, dict[str, Any]]:
    """(objective, ends) at ``par``; a failing continuation scores as every end missing."""
    from casgear.errors import CasgearError

    ends: dict[str, Any] = {"seconds": 0.0}
    for w in which:  # each sweep on its own: a failure of one leaves the other's ends
        try:
            e = interval_ends(par, which=(w,))
        except (CasgearError, np.linalg.LinAlgError) as exc:
            e = {f"error_{w}": str(exc)[:200], **{k: float("nan") for k in TARGETS if k.split("_")[0] == w}}
        ends["seconds"] += e.pop("seconds", 0.0)
        ends.update(e)
    res = residuals(ends)
    f = objective(res)
    if log is not None:
        log.append({"params": par.as_dict(), "objective": f, "which": list(which), **ends})
    return f, ends


def DEFAULT_GRID(phasings=PHASINGS) -> list[Params]:  # noqa: N802 - a constant's recipe
    """Stage 1 of the fit: a coarse grid in (STE, damping) at the paper's 100 N m and b_c = 10 um, both
    phasings (the one-at-a-time scan: the first end rises with the damping and falls with the STE)."""
    g = [Params(ste_um=a, zeta=z, phasing="mesh") for a in (0.25, 0.5, 1.0) for z in (0.03, 0.05)] \
        if "mesh" in phasings else []
    g += [Params(ste_um=a, zeta=0.04, phasing="common") for a in (0.25, 0.5)] if "common" in phasings else []
    return g


#: Fitted by Nelder-Mead.  The torque is not: scaling STE, torque and backlash scale by one factor scales
#: every length of the model and leaves the dimensionless dynamics unchanged (exactly), so one of the three
#: is redundant; it is kept at the paper's 100 N m (docs/paper-fit.md, "Degeneracy").
NM_FREE = ("ste_um", "zeta", "scale")


def fit(*, phasings=PHASINGS, grid=None, max_evals: int = 20, which=("omega", "b"), free=NM_FREE,
        start: Params | None = None, show=print) -> dict[str, Any]:
    """Stage 1, a coarse grid (:func:`DEFAULT_GRID`, the Omega sweep's ends only), then Nelder-Mead on
    ``free`` (log STE, zeta, log scale) from the best grid point (or from ``start``) with every end;
    every evaluation is one continuation run per sweep (:func:`interval_ends`)."""
    from scipy.optimize import minimize

    log: list[dict] = []
    t0 = time.perf_counter()
    if start is None:
        grid = grid if grid is not None else DEFAULT_GRID(phasings)
        best = None
        for par in grid:  # stage 1: the Omega sweep's ends only (one continuation per point)
            f, ends = evaluate(par, ("omega",), log)
            show(f"grid {par}: f = {f:.4g}, ends {_short(ends)}")
            if best is None or f < best[0]:
                best = (f, par, ends)
        start = best[1]
    n = [0]

    def fun(u):
        par = _from_u(u, start, free)
        f, ends = evaluate(par, which, log)
        n[0] += 1
        show(f"NM {n[0]} {par}: f = {f:.4g}, ends {_short(ends)}")
        return f

    u0 = _to_u(start, free)
    simplex = [u0] + [np.clip(u0 + 0.12 * np.eye(len(u0))[i] * (1 if u0[i] < 0.85 else -1), 0, 1)
                      for i in range(len(u0))]
    r = minimize(fun, u0, method="Nelder-Mead", options={"maxfev": max_evals, "initial_simplex": np.array(simplex),
                                                          "xatol": 0.01, "fatol": 1e-4})
    full = [e for e in log if set(e["which"]) == set(which)] or log
    cand = min(full, key=lambda e: e["objective"])
    par = Params(**cand["params"])
    return {"params": par, "objective": cand["objective"], "ends": {k: cand[k] for k in cand if k not in
                                                                      ("params", "objective", "which")},
            "evaluations": len(log), "seconds": time.perf_counter() - t0, "log": log, "nm_message": r.message}


def _short(ends):
    return ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in ends.items()
                     if k in TARGETS)


def _cmdline(argv) -> str:
    """The fit's options as typed (without --out/--models, which change where, not what)."""
    out, skip = [], False
    for x in argv:
        if skip:
            skip = False
            continue
        if x in ("--out", "--models"):
            skip = True
            continue
        out.append(x if re.fullmatch(r"[-\w.]+", x) else f"'{x}'")
    return "".join(f" {x}" for x in out)


def fit_main(argv=None) -> int:
    """``python studies/paper_fit.py fit [--max-evals N] [--out DIR]``: run the fit, write
    models/paper-fitted.toml (+ -fault) and DIR/paper_fit_log.json."""
    import argparse

    from casgear.io import write_json, write_text

    ap = argparse.ArgumentParser(prog="studies/paper_fit.py fit")
    ap.add_argument("--max-evals", type=int, default=20, help="Nelder-Mead evaluations (default 20)")
    ap.add_argument("--start", default=None, metavar="JSON",
                    help='skip the grid, start Nelder-Mead here, e.g. \'{"ste_um": 0.33, "zeta": 0.04, "scale": 0.67}\'')
    ap.add_argument("--phasing", choices=PHASINGS, nargs="+", default=list(PHASINGS))
    ap.add_argument("--free", nargs="+", choices=FREE, default=list(NM_FREE), help="parameters Nelder-Mead moves")
    ap.add_argument("--which", nargs="+", choices=("omega", "b"), default=["omega", "b"],
                    help="sweeps whose ends enter the objective (the record always has both)")
    ap.add_argument("--out", default="results/paper_fit")
    ap.add_argument("--models", default=None,
                    help="where to write the model files (default: --out; the shipped models/paper-fitted*.toml "
                         "come from studies/paper_search.py, the protocol search)")
    a = ap.parse_args(argv)
    start = Params(**json.loads(a.start)) if a.start else None
    res = fit(phasings=tuple(a.phasing), max_evals=a.max_evals, start=start, free=tuple(a.free),
              which=tuple(a.which))
    par = res["params"]
    ends = interval_ends(par)  # a fresh run at the chosen point: the declared numbers
    extra = {"objective": objective(residuals(ends)), "evaluations": res["evaluations"],
             "fit_seconds": round(res["seconds"], 1),
             "command": "python studies/paper_fit.py fit" + _cmdline(argv if argv is not None else sys.argv[2:])}
    mdir = Path(a.models) if a.models else Path(a.out)
    write_text(mdir / f"{FITTED_MODEL}.toml", model_text(par, ends, extra))
    write_text(mdir / f"{FITTED_MODEL}-fault.toml", model_text(par, ends, extra, fault=True))
    write_json(Path(a.out) / "paper_fit_log.json", {"best": par.as_dict(), "ends": ends, "log": res["log"]})
    print(f"fitted {par}: ends {_short(ends)}; residuals {residuals(ends)}")
    return 0


# ---------------------------------------------------------------------------
# the study
# ---------------------------------------------------------------------------
#: One-at-a-time values of the sensitivity scan (full mode), around the default model.
SCAN = {"ste_um": (0.3, 0.6, 1.0, 2.0, 4.0), "zeta": (0.02, 0.035, 0.05, 0.1, 0.15),
        "torque": (30.0, 60.0, 100.0, 200.0, 400.0), "scale": (0.5, 1.0, 2.0)}
LABELS = {"ste_um": "STE amplitude (um)", "zeta": "mesh damping ratio", "torque": "input torque (N m)",
          "scale": "backlash scale s (b_c = s x 10 um)", "phasing": "STE phasing"}


def _stretch_rows(branch, par_key, par_value, scale=1.0):
    return [{"param": par_key, "value": par_value, "lo": a / scale, "hi": b / scale}
            for a, b in stable_stretches(branch)]


def sensitivity(out: Path, *, scan=SCAN, base: Params = DEFAULT, show=None) -> dict[str, Any]:
    """Interval ends of the Omega sweep (and of the b sweep for the backlash scale) at the
    one-at-a-time values of ``scan`` around ``base`` and for both phasings; cached in
    ``out/sensitivity.json`` (reused when its definition is the same)."""
    from casgear.io import write_json

    defn = {"scan": {k: list(v) for k, v in scan.items()}, "base": base.as_dict(), "version": 2}
    path = out / "sensitivity.json"
    if path.exists():
        try:
            old = json.loads(path.read_text())
            if old.get("definition") == defn:
                return old
        except ValueError:
            pass
    rows, stretches = [], []
    points = [(k, v) for k, vals in scan.items() for v in vals] + [("phasing", ph) for ph in PHASINGS]
    done: dict = {}
    for k, v in points:
        par = dataclasses.replace(base, **{k: v})
        which = ("omega", "b") if k == "scale" else ("omega",)
        br: dict = {}
        try:
            key = (par, which)
            if key not in done:  # the base point recurs in every parameter's scan
                done[key] = (interval_ends(par, which=which, branches=br), br)
            e, br = done[key]
            e = dict(e)
        except Exception as exc:  # noqa: BLE001 - a failed point is a gap in the figure, said in the table
            from casgear.errors import CasgearError

            if not isinstance(exc, (CasgearError, np.linalg.LinAlgError)):
                raise
            e = {"error": str(exc)[:160]}
        rows.append({"param": k, "value": v, **{kk: e.get(kk, float("nan")) for kk in TARGETS},
                     "omega_p1_kind": e.get("omega_p1_kind", ""), "seconds": e.get("seconds", float("nan")),
                     "error": e.get("error", "")})
        if "omega" in br:
            stretches += [dict(r, sweep="omega") for r in _stretch_rows(br["omega"], k, v)]
        if "b" in br:
            stretches += [dict(r, sweep="b") for r in _stretch_rows(br["b"], k, v, par.scale)]
        if show:
            show(f"sensitivity {k} = {v}: {_short(e)}")
    doc = {"definition": defn, "rows": rows, "stretches": stretches}
    write_json(path, doc)
    return json.loads(path.read_text())


def local_sensitivity(out: Path, par: Params, *, rel: float = 0.1) -> list[dict[str, Any]]:
    """d(end)/d(log parameter) of the Omega sweep's ends at ``par`` by central differences (+-``rel``
    relative), and the ends with the other STE phasing; cached in ``out/local_sensitivity.json``."""
    from casgear.io import write_json

    path = out / "local_sensitivity.json"
    defn = {"par": par.as_dict(), "rel": rel, "version": 2}
    if path.exists():
        try:
            old = json.loads(path.read_text())
            if old.get("definition") == defn:
                return old["rows"]
        except ValueError:
            pass
    keys = ("omega_p1_end", "omega_window_lo", "omega_window_hi")

    def ends_at(p):
        from casgear.errors import CasgearError

        try:
            return interval_ends(p, which=("omega",))
        except (CasgearError, np.linalg.LinAlgError):
            return {k: float("nan") for k in keys}
    rows = []
    for k in ("ste_um", "zeta", "torque", "scale"):
        v = getattr(par, k)
        lo, hi = (ends_at(dataclasses.replace(par, **{k: v * f})) for f in (1 - rel, 1 + rel))
        row = {"parameter": k, "value": v}
        for e in keys:
            d = (hi[e] - lo[e]) / (2 * rel)
            row[f"d {e} / d ln {k}"] = d
            row[f"{e} at -{rel:.0%} / +{rel:.0%}"] = f"{lo[e]:.4g} / {hi[e]:.4g}"
        rows.append(row)
    other = "common" if par.phasing == "mesh" else "mesh"
    e = ends_at(dataclasses.replace(par, phasing=other))
    rows.append({"parameter": f"phasing = {other}", "value": float("nan"),
                 **{f"{k} at -{rel:.0%} / +{rel:.0%}": f"{e[k]:.4g}" for k in keys}})
    write_json(path, {"definition": defn, "rows": rows})
    return json.loads(path.read_text())["rows"]


def _ends_figure(sens):
    import matplotlib.pyplot as plt

    keys = list(SCAN)
    fig, axs = plt.subplots(1, len(keys) + 1, figsize=(4.0 * (len(keys) + 1), 3.8), constrained_layout=True)
    rows = sens["rows"]
    for ax, k in zip(axs, keys + ["phasing"]):
        R = [r for r in rows if r["param"] == k]
        x = np.arange(len(R)) if k == "phasing" else np.array([r["value"] for r in R], float)
        for key, mk, lab in (("omega_p1_end", "o-", "end of period-1 (Omega, b = 2)"),
                             ("omega_window_lo", "v--", "stable window lo (Omega)"),
                             ("omega_window_hi", "^--", "stable window hi (Omega)"),
                             ("b_p1_end", "s-", "end of period-1 (b, Omega = 1.6)")):
            y = np.array([np.nan if r.get(key) is None else r[key] for r in R], float)
            if np.isfinite(y).any():
                ax.plot(x, y, mk, ms=4, label=lab)
        for key, t in TARGETS.items():
            if key in ("omega_p1_end", "omega_window_lo", "omega_window_hi") or (k == "scale" and key == "b_p1_end"):
                ax.axhline(t, color="0.6", lw=0.8, ls=":")
        if k == "phasing":
            ax.set_xticks(x, [r["value"] for r in R])
        elif k in _LOG:
            ax.set_xscale("log")
            ax.xaxis.set_minor_locator(plt.NullLocator())
            ax.set_xticks(x, [f"{v:g}" for v in x])
        if k == "scale":
            ax.legend(fontsize=7, loc="upper right")
        ax.set_xlabel(LABELS[k])
        ax.axvline(getattr(DEFAULT, k) if k != "phasing" else 0, color="k", lw=0.6, alpha=0.4)
        ax.grid(alpha=0.3)
    axs[0].set_ylabel("interval end (Omega, or b)")
    axs[0].legend(fontsize=7, loc="upper right")
    fig.suptitle("The paper's interval ends against each unknown parameter (one at a time around the default "
                 "model; continuation of the healthy period-1 orbit); dotted: the paper's values", fontsize=10)
    return fig


def _chart_figure(sens, source=None):
    """The stability chart over Omega, one panel per scanned parameter; ``source`` (default the healthy model,
    :func:`system`) gives the mesh Hz and input rpm axes: no scanned parameter (STE, damping, torque,
    backlash scale) changes the natural frequency ``f_n``, so every panel shares the model's."""
    import matplotlib.pyplot as plt

    from casgear.plots.base import speed_axes

    source = system() if source is None else source
    keys = list(SCAN)
    fig, axs = plt.subplots(1, len(keys), figsize=(4.2 * len(keys), 4.6), constrained_layout=True)
    st = [r for r in sens["stretches"] if r["sweep"] == "omega"]
    for ax, k in zip(axs, keys):
        vals = sorted({r["value"] for r in sens["rows"] if r["param"] == k})
        yy = np.arange(len(vals))
        for j, v in enumerate(vals):
            ax.plot([OMEGA_START, 1.6], [j, j], color="0.85", lw=4, solid_capstyle="butt")
            for r in st:
                if r["param"] == k and r["value"] == v:
                    ax.plot([r["lo"], r["hi"]], [j, j], color="tab:green", lw=4, solid_capstyle="butt")
            e = next((r["omega_p1_end"] for r in sens["rows"] if r["param"] == k and r["value"] == v), None)
            if e is not None and np.isfinite(e):
                ax.plot(e, j, "rv", ms=6)
        for t in ("omega_p1_end", "omega_window_lo", "omega_window_hi"):
            ax.axvline(TARGETS[t], color="k", ls=":", lw=0.9)
        ax.set_yticks(yy, [f"{v:g}" for v in vals])
        ax.set_ylabel(LABELS[k])
        ax.set_xlabel("Omega (b = 2)")
        ax.set_xlim(OMEGA_START - 0.02, 1.62)
        speed_axes(ax, source)
    fig.suptitle("Stability chart of the healthy period-1 branch in (Omega, parameter): green = a stable "
                 "period-1 orbit of the branch exists (grey: none),\nred = end of period-1 (where the union of "
                 "the stable stretches ends); dotted: the paper's 0.69, 1.28, 1.48", fontsize=10)
    return fig


def _confirm_grid(e: float, step: float, n: int = 3) -> np.ndarray:
    return np.round(e + step * np.arange(-n, n + 1), 6)


def _bracket(x, is_p1, e, rising: bool):
    """Brute-force bracket of a change of ``is_p1`` next to ``e``: (last point on the period-1 side, first
    on the other); ``rising``: period-1 above ``e`` (a window's lower end)."""
    x = np.asarray(x)
    ok = np.asarray(is_p1, bool)
    tol = 1e-6  # the grid point at the end itself (rounded to 1e-6) sits on the bifurcation: on neither side
    off = np.abs(x - e) > tol
    side = (x > e) if rising else (x < e)
    left = x[ok & side & off]
    right = x[(~ok) & ~side & off]
    if not len(left) or not len(right):
        return float("nan"), float("nan")
    return (float(left.min()), float(right.max())) if rising else (float(left.max()), float(right.min()))


_CONFIRM = (("omega_p1_end", "omega", False), ("omega_window_lo", "omega", True), ("omega_window_hi", "omega", False),
            ("b_p1_end", "backlash", False), ("b_window_lo", "backlash", True), ("b_window_hi", "backlash", False))


def confirm(ctx: StudyContext, kind: str, ends: dict[str, Any], *, steps=None, n: int = 3):
    """Brute-force sweeps (the paper's protocol: cold starts, 500 transient mesh periods, RK4, 256 steps per
    period) of model ``kind`` (its own b_c: the paper's b) at ``n`` points either side of every interval end,
    one sweep per swept parameter, in-process (a few dozen points); rows of the check."""
    steps = steps or {"omega": 0.004, "backlash": 0.01}
    fixes = {"omega": {"backlash": B_PAPER}, "backlash": {"omega": OMEGA_PAPER}}
    rows = []
    for param in ("omega", "backlash"):
        todo = [(key, rising, float(ends[key])) for key, prm, rising in _CONFIRM
                if prm == param and ends.get(key) is not None and math.isfinite(ends[key])]
        if not todo:
            continue
        step = steps[param]
        grid = np.unique(np.concatenate([_confirm_grid(e, step, n) for _, _, e in todo]))
        grid = grid[grid > 0] if param == "omega" else grid[grid >= 0]
        workers = ctx.workers
        ctx.workers = 1  # in-process: no pool start for a few dozen points
        try:
            res = ctx.sweep(f"paper_fit-confirm-{kind}-{param}", kind, {param: grid}, fix=fixes[param],
                            lyapunov=False, transient=500)
        finally:
            ctx.workers = workers
        P = res.points.sort_values(param)
        x_all = P[param].to_numpy()
        lab_all = P["label"].to_numpy()
        for key, rising, e in todo:
            sel = np.abs(x_all - e) <= n * step + 1e-6
            x, lab = x_all[sel], lab_all[sel]
            is_p1 = lab == "period-1 (mesh)"
            lo, hi = _bracket(x, is_p1, e, rising)
            on_grid = bool(np.any(np.abs(x - e) <= 1e-6))  # then the bracket spans the two neighbours
            ok = math.isfinite(lo) and min(lo, hi) - 1e-6 <= e <= max(lo, hi) + 1e-6 and \
                abs(hi - lo) <= (2 if on_grid else 1) * step + 1e-6
            near = math.isfinite(lo) and min(abs(e - lo), abs(e - hi)) <= step + 1e-6
            rows.append({"end": key, "continuation": e, "paper": TARGETS[key], "brute force: last period-1": lo,
                         "brute force: first other": hi, "grid step": step,
                         "labels": "; ".join(f"{v:g}: {lb}" for v, lb in zip(x, lab)),
                         "confirmed": "yes" if ok else "within a step" if near else "no"})
    return rows


def _fitted_claims(ctx: StudyContext, quick: bool) -> dict[str, list[dict]]:
    """The paper's Omega-sweep and b-sweep claims (studies fig06_09_omega, fig16_19_backlash) evaluated on the
    fitted model.  Full mode: health and fault sweeps of the fitted model at the mode's sizes; quick mode: the
    health sweeps only, at half the points, and only the claims about the health system."""
    from casgear.report import back_contact, compare_motions, load_study_module, studies_dir

    out = {}
    pc = ctx.system("fitted-fault").period_cycles
    n = max(ctx.mode.points // (4 if quick else 1), 5)
    for study, param, lo_hi, fix in (("fig06_09_omega", "omega", (0.05, 2.0), {"backlash": B_PAPER}),
                                     ("fig16_19_backlash", "backlash", (0.0, 3.0), {"omega": OMEGA_PAPER})):
        mod = load_study_module(study, studies_dir() / f"{study}.py")
        axes = {param: np.linspace(*lo_hi, n)}
        h = ctx.sweep(f"paper_fit-fitted-{param}", "fitted", axes, fix=fix)
        if quick:
            f = h
            ff = ctx.fault_section(h) if pc == 1 else h
        else:
            f = ctx.sweep(f"paper_fit-fitted-fault-{param}", "fitted-fault", axes, fix=fix)
            ff = ctx.fault_section(f)
        cmp = compare_motions(h, f, ff, param, 1 if quick else pc)
        if param == "backlash":
            cmp["h_back"] = back_contact(h).reindex(h.points.sort_values("i")["point"]).fillna(False).to_numpy()
            claims, _ = mod.backlash_claims(cmp)
        else:
            claims, _ = mod.omega_claims(cmp)
        rows = []
        for c in claims:
            if quick and not (c.paper.startswith("Health") or "amplitude of the motion" in c.paper):
                continue
            rows.append({"where": c.where, "paper": c.paper, "ours": c.ours + (" [quick: health sweep only, "
                                                                                f"{n} points]" if quick else ""),
                         "agree": c.agree})
        out[study] = rows
    return out


def _verdict(v, t):
    """yes: within 0.03 of the paper (the issue's tolerance for 0.69); partly: within 10 %; else no."""
    if v is None or not math.isfinite(v):
        return "no"
    return "yes" if abs(v - t) <= 0.03 else "partly" if abs(v - t) <= 0.1 * t else "no"


def compute(ctx: StudyContext) -> StudyResult:
    """Interval ends of the default model by continuation, of the fitted model by the paper's protocol
    (declared by the search, every end checked afresh on a 0.0025 grid), the sensitivity to each unknown
    parameter (full mode), and the paper's sweep claims on the fitted model."""
    from casgear.io import write_json

    mode = ctx.mode.name
    work = ctx.out / "paper_fit"
    work.mkdir(parents=True, exist_ok=True)
    fitted = fitted_point()
    rec = declared_fit()
    figs, claims, notes, tables = [], [], [], {}
    if fitted is None:
        notes.append("models/paper-fitted.toml carries no record of the protocol search: run studies/paper_search.py "
                     "(docs/paper-fit.md).")
    ends_fit = {k: v for k, v in (rec.get("ends") or {}).items() if v is not None}
    if mode == "smoke":
        notes.append("smoke mode: no continuation or sweep; the fitted model's declared interval ends only.")
        ends_def = {}
    elif mode == "full":
        ends_def = interval_ends(DEFAULT)
    else:  # quick: the first end of the default model's Omega sweep afresh
        ends_def = interval_ends(DEFAULT, which=("omega",), omega_hi=0.56)
        ends_def = {k: ends_def[k] for k in ("omega_p1_end", "omega_p1_kind")}
        notes.append("quick mode: the default model's first end of the Omega sweep is continued afresh (up to "
                     "Omega = 0.56).")
    fine = {}
    if mode != "smoke" and fitted is not None:
        ps = search_module()
        fine = {r["end"]: r for r in ps.fine_check(FITTED_MODEL, ends_fit)}
    fnum = lambda v: f"{v:.4g}" if isinstance(v, (int, float)) and v is not None and math.isfinite(v) else "-"  # noqa: E731
    rows = []
    for k, t in TARGETS.items():
        f = ends_fit.get(k)
        rows.append({"interval end": k, "paper": t, "default model (continuation)": ends_def.get(k, float("nan")),
                     "fitted model (protocol, step 0.01)": f if f is not None else float("nan"),
                     "residual (fitted - paper)": (f - t) if f is not None else float("nan"),
                     "fitted, 0.0025 grid": fine[k]["fine_end"] if k in fine else float("nan")})
    tables["interval ends: default model by continuation, fitted model by the paper's protocol (b in the paper's "
           "units)"] = rows
    if fitted is not None:
        notes.append(f"Fitted model (models/paper-fitted.toml): {fitted}; torque {rec.get('torque', 100)} N m; "
                     f"R_omega {rec.get('R_omega', float('nan')):.4g}, R_b {rec.get('R_b', float('nan')):.4g} by the "
                     f"protocol; evaluations {rec.get('evaluations')}.")
    # the interval-end claims: default model by continuation, fitted model by the protocol
    for k, paper in (("omega_p1_end", "Health, b = 2: period-1 up to Omega = 0.69 (first end of the Omega sweep)."),
                     ("omega_window_lo", "Health, b = 2: periodic (period-1) again from Omega = 1.28."),
                     ("omega_window_hi", "Health, b = 2: ... up to Omega = 1.48."),
                     ("b_p1_end", "Health, Omega = 1.6: period-1 up to b = 1.095."),
                     ("b_window_lo", "Health, Omega = 1.6: period-1 again from b = 1.29."),
                     ("b_window_hi", "Health, Omega = 1.6: ... up to b = 1.53.")):
        t = TARGETS[k]
        d, f = ends_def.get(k), ends_fit.get(k)
        if fitted is None:
            fcol, fag = "", ""
        elif f is None:
            fcol, fag = "protocol: no such interval in the cold-start sweep (step 0.01)", "no"
        else:
            fr = fine.get(k)
            fcol = (f"protocol: {f:.3f} (residual {f - t:+.3f}; step 0.01)"
                    + (f"; 0.0025 grid: {fr['fine_end']:.4f} (residual {fr['fine_end'] - t:+.4f})"
                       if fr and math.isfinite(fr["fine_end"]) else "; 0.0025 grid: no change within 0.0075"
                       if fr else ""))
            fv = fr["fine_end"] if fr and math.isfinite(fr["fine_end"]) else f
            fag = _verdict(fv, t)
        claims.append(Claim(where="Secs. 3.1-3.2 (interval ends)", paper=paper,
                            ours=(f"continuation: {fnum(d)}" if d is not None else "not computed in this mode"),
                            agree=_verdict(d, t) if d is not None else "n/a", fitted=fcol, fitted_agree=fag,
                            note="default model: where the union of the stable stretches of the healthy period-1 "
                                 "branch ends; fitted model: cold-start sweeps by the paper's protocol "
                                 "(docs/paper-fit.md); yes = within 0.03, partly = within 10 %"))
    # acceptance: every end of the fitted model by the protocol on the 0.0025 grid
    if fine:
        tables["acceptance: every end of the fitted model by the protocol on a 0.0025 grid (500 transient periods, "
               "aligned event-located RK4)"] = [
            {"end": r["end"], "sweep (step 0.01)": r["declared"], "0.0025 grid": r["fine_end"],
             "residual": r["residual_fine"], "labels": r["labels"], "values": f"{r['values'][0]:g}..{r['values'][-1]:g}",
             "confirmed": "yes" if r["confirmed"] else "no"} for r in fine.values()]
        bounds = {k: ps.GRIDS["protocol"]["omega" if k.startswith("omega") else "backlash"][1] for k in TARGETS}
        for r in fine.values():
            if not math.isfinite(r["fine_end"]) and abs(r["declared"] - bounds[r["end"]]) < 1e-9:
                claims.append(Claim(where="acceptance (docs/paper-fit.md)",
                                    paper=f"The fitted model's {r['end']} of the step-0.01 protocol sweep is where a "
                                          f"0.0025-grid protocol sweep's period-1 changes.", ours="(fitted model only)",
                                    agree="n/a", fitted=(f"the period-1 run reaches the sweep's last value "
                                                         f"({r['declared']:g}): an end at the bound, period-1 on "
                                                         f"both sides (labels {r['labels']})"), fitted_agree="n/a"))
                continue
            claims.append(Claim(where="acceptance (docs/paper-fit.md)",
                                paper=f"The fitted model's {r['end']} of the step-0.01 protocol sweep is where a "
                                      f"0.0025-grid protocol sweep's period-1 changes.", ours="(fitted model only)",
                                agree="n/a",
                                fitted=(f"sweep {r['declared']:.3f}; 0.0025 grid {fnum(r['fine_end'])} (labels "
                                        f"{r['labels']} at {r['values'][0]:g}..{r['values'][-1]:g})"),
                                fitted_agree="yes" if r["confirmed"] else "no"))
    # sensitivity and stability charts (full mode)
    if mode == "full":
        sens = sensitivity(work)
        figs.append(ctx.save(_ends_figure(sens), "paper_fit_ends",
                             "The paper's interval ends against each unknown parameter, one at a time around the "
                             "default model: end of period-1 (first period doubling of the healthy period-1 "
                             "branch, b = 2), the stable stretch of that branch nearest the paper's window, and "
                             "(backlash scale) the end of period-1 of the b sweep at Omega = 1.6; by "
                             "continuation; dotted: the paper's values."))
        figs.append(ctx.save(_chart_figure(sens), "paper_fit_stability_chart",
                             "Stability chart in (Omega, parameter) at b = 2: where the healthy period-1 orbit "
                             "(continued from Omega = 0.3) is stable, for each value of the sensitivity scan."))
        tables["sensitivity (one at a time around the default model)"] = [
            {k: r[k] for k in ("param", "value", "omega_p1_end", "omega_window_lo", "omega_window_hi", "b_p1_end",
                               "seconds")} for r in sens["rows"]]
    else:
        notes.append("The sensitivity figures (interval ends against each parameter, stability chart) are drawn in "
                     "the full run only (about 25 continuation runs).")
    pareto_png = Path(__file__).resolve().parent.parent / "docs" / "img" / "paper_search_pareto.png"
    if pareto_png.exists() and mode != "smoke":  # drawn by the search (paper_search.py figure), not recomputed
        from casgear.io import atomic_write
        from casgear.report.records import Figure

        data = pareto_png.read_bytes()
        atomic_write(ctx.fig_dir / "paper_search_pareto.png", data)
        figs.append(Figure(f"{ctx.fig_dir.name}/paper_search_pareto.png",
                           "The global search by cold-start sweeps (docs/paper-fit.md): every screened and refined "
                           "set's RMS residual of the Omega-sweep ends (b = 2) against that of the b-sweep ends "
                           "(Omega = 1.6), the Pareto front, and the finals by the paper's protocol (drawn by "
                           "studies/paper_search.py figure)."))
    # the paper's sweep claims on the fitted model
    fc = {}
    if mode != "smoke" and fitted is not None:
        fc = _fitted_claims(ctx, quick=(mode != "full"))
    write_json(work / "ends.json", {"default": ends_def, "fitted": ends_fit, "fine": fine,
                                    "fitted_params": dataclasses.asdict(fitted) if fitted else None})
    return StudyResult(NAME, TITLE, figs, claims, notes=notes, tables=tables, fitted_claims=fc)


STUDY = Study(NAME, TITLE, compute)

if __name__ == "__main__":
    if sys.argv[1:2] == ["fit"]:
        raise SystemExit(fit_main(sys.argv[2:]))
    raise SystemExit(STUDY.main())
