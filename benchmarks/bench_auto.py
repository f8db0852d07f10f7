"""casgear against AUTO-07p on the same problems, in one run (issue 17.5).

Problems (each solved by both codes, alternating, one thread each):

* **Duffing** ``x'' + 0.05 x' + x + 0.1 x^3 = 0.18 cos(W t)``, ``W`` from 0.9
  to 1.5: the two folds, against harmonic balance (``tests/oracles/duffing.py``,
  ``hb_fold`` with 25 harmonics, ~1e-15).  AUTO: the forcing by an appended
  oscillator (``u3 = sin W t``, ``u4 = cos W t``), the period ``PAR(11)``,
  started at ``F = 0`` (``x = 0``, exact), continued in ``F`` to 0.18, then
  in ``W`` with fold detection (``ILP = 1``), NTST 40; both timed (since
  2026-12-24: casgear's start, ``find_orbit`` from a transient, always was).
* **Dead-zone oscillator** ``x'' + 0.1 x' + f_b(x) = 0.1 + 0.05 cos(W t)``,
  ``b = 2``, ``W`` from 0.4 to 1.3: the two folds against the exact
  piecewise-linear flow (``tests/oracles/deadzone.py``), the two grazings
  against their closed form (casgear only: AUTO has no such test).  casgear:
  the events on segment boundaries (exact); AUTO: ``f_b`` smoothed by
  softplus at ``eps`` 1e-2 and 1e-3 (started at ``F = 0`` on the equilibrium
  ``x = 2.1``, continued in ``F`` to 0.05 (timed, as casgear's start), then both directions in
  ``W``, timed), NTST 100 at DSMAX 0.02 (eps 1e-3 also NTST 400, and NTST 100
  at DSMAX 0.015 and 0.005: at DSMAX 0.02 AUTO steps over the upper fold on
  every mesh; NTST 100 / DSMAX 0.015 is the cheapest run of a scan,
  ``--scan``, that finds exactly the two folds, and the target's baseline).
  casgear's rows: collocation (events on segment boundaries, 64 intervals),
  shooting on the event-located RK4 map (``DEADZONE_RK4_STEPS`` a period) at
  the default step control, and shooting at casgear's own cheapest correct
  step control (``DEADZONE_CASGEAR_CHEAPEST``, from the same ``--scan``: method
  x ``max_angle`` x ``max_dmu``); the target compares the two codes' cheapest
  correct runs.
* **Van der Pol** ``x'' - mu (1 - x^2) x' + x = 0``, ``mu`` from 0.1 to 5: the
  periods at ``mu = 1, 2, 5`` against DOP853 at rtol 1e-13 from the orbit's own
  start (between two upward zero crossings).  AUTO: started from the
  harmonic ``2 cos t`` at ``mu = 0.1``, NTST 100.

casgear (Duffing, van der Pol): ``find_orbit`` then ``continuation`` at the defaults (collocation,
adaptive mesh of 64 intervals, degree 4; one van der Pol row with the step bound
``ds_max = 0.05``, the default before issue 17.5, instead of 0.5), the ``find_orbit`` inside
the timing (AUTO's start is too); a warm-up run first (code generation and the compiled
cache are not timed).  AUTO: the equation compiled once with gfortran and
linked with the package's objects; each run is one process with
``OMP_NUM_THREADS=1`` (its start-up, a few ms, inside the timing).  Times are
CPU seconds (the machine is shared: wall time measures the load, not the
code): casgear's ``time.process_time`` (BLAS on one thread), AUTO's from
``getrusage(RUSAGE_CHILDREN)``.  Its
solution and branch files (fort.8 / fort.7) parsed here (the package's Python
layer cannot read them with numpy 2.x).  Best of ``--repeat`` runs each.

Run: ``PYTHONPATH=. python benchmarks/bench_auto.py [--repeat 3] [--scan]``.  Without
AUTO-07p (``apt-get install auto-07p gfortran``) it prints why and exits 0.
"""
from __future__ import annotations

import argparse
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

AUTO_DIR = Path(os.environ.get("AUTO_DIR", "/usr/lib/auto-07p"))

_STUBS = """
SUBROUTINE BCND
END SUBROUTINE BCND
SUBROUTINE ICND
END SUBROUTINE ICND
SUBROUTINE FOPT
END SUBROUTINE FOPT
SUBROUTINE PVLS
END SUBROUTINE PVLS
"""

_HEAD = """SUBROUTINE FUNC(NDIM,U,ICP,PAR,IJAC,F,DFDU,DFDP)
  IMPLICIT NONE
  INTEGER, INTENT(IN) :: NDIM, ICP(*), IJAC
  DOUBLE PRECISION, INTENT(IN) :: U(NDIM), PAR(*)
  DOUBLE PRECISION, INTENT(OUT) :: F(NDIM)
  DOUBLE PRECISION, INTENT(INOUT) :: DFDU(NDIM,NDIM), DFDP(NDIM,*)
"""

_STPNT = """SUBROUTINE STPNT(NDIM,U,PAR,T)
  IMPLICIT NONE
  INTEGER, INTENT(IN) :: NDIM
  DOUBLE PRECISION, INTENT(INOUT) :: U(NDIM),PAR(*)
  DOUBLE PRECISION, INTENT(IN) :: T
  DOUBLE PRECISION, PARAMETER :: PI = 3.14159265358979324D0
"""

#: Duffing, PAR(1) = W, PAR(2) = F; u3, u4 the forcing oscillator (sin, cos of W t).
DUFFING_F90 = _HEAD + """  DOUBLE PRECISION R
  R = U(3)**2 + U(4)**2
  F(1) = U(2)
  F(2) = -0.05D0*U(2) - U(1) - 0.1D0*U(1)**3 + PAR(2)*U(4)
  F(3) = U(3) + PAR(1)*U(4) - U(3)*R
  F(4) = -PAR(1)*U(3) + U(4) - U(4)*R
END SUBROUTINE FUNC
""" + _STPNT + """  PAR(1) = 0.9D0
  PAR(2) = 0.0D0
  PAR(11) = 2.0D0*PI/PAR(1)
  U(1) = 0.0D0
  U(2) = 0.0D0
  U(3) = SIN(2.0D0*PI*T)
  U(4) = COS(2.0D0*PI*T)
END SUBROUTINE STPNT
""" + _STUBS

#: Van der Pol, PAR(1) = mu; the start: the harmonic 2 cos t at mu = 0.1.
VDP_F90 = _HEAD + """  F(1) = U(2)
  F(2) = PAR(1)*(1.0D0 - U(1)**2)*U(2) - U(1)
  IF (IJAC == 0) RETURN
  DFDU(1,1) = 0.0D0
  DFDU(1,2) = 1.0D0
  DFDU(2,1) = -2.0D0*PAR(1)*U(1)*U(2) - 1.0D0
  DFDU(2,2) = PAR(1)*(1.0D0 - U(1)**2)
  IF (IJAC == 1) RETURN
  DFDP(1,1) = 0.0D0
  DFDP(2,1) = (1.0D0 - U(1)**2)*U(2)
END SUBROUTINE FUNC
""" + _STPNT + """  PAR(1) = 0.1D0
  PAR(11) = 2.0D0*PI
  U(1) = 2.0D0*COS(2.0D0*PI*T)
  U(2) = -2.0D0*SIN(2.0D0*PI*T)
END SUBROUTINE STPNT
""" + _STUBS

#: The dead-zone oscillator x'' + 0.1 x' + f(x) = 0.1 + F cos(W t), b = 2, f smoothed by
#: softplus: eps [sp((x - b)/eps) - sp((-x - b)/eps)], sp(z) = log(1 + e^z) (PAR(3) = eps).
DEADZONE_F90 = _HEAD + """  DOUBLE PRECISION R, E, ZP, ZM, FB
  R = U(3)**2 + U(4)**2
  E = PAR(3)
  ZP = (U(1) - 2.0D0)/E
  ZM = (-U(1) - 2.0D0)/E
  FB = E*(MAX(ZP, 0.0D0) + LOG(1.0D0 + EXP(-ABS(ZP)))) - E*(MAX(ZM, 0.0D0) + LOG(1.0D0 + EXP(-ABS(ZM))))
  F(1) = U(2)
  F(2) = -0.1D0*U(2) - FB + 0.1D0 + PAR(2)*U(4)
  F(3) = U(3) + PAR(1)*U(4) - U(3)*R
  F(4) = -PAR(1)*U(3) + U(4) - U(4)*R
END SUBROUTINE FUNC
""" + _STPNT + """  PAR(1) = 0.6D0
  PAR(2) = 0.0D0
  PAR(3) = {eps}D0
  PAR(11) = 2.0D0*PI/PAR(1)
  U(1) = 2.1D0
  U(2) = 0.0D0
  U(3) = SIN(2.0D0*PI*T)
  U(4) = COS(2.0D0*PI*T)
END SUBROUTINE STPNT
""" + _STUBS

_COMMON = "NPR=10000, MXBF=0, IID=0, ITMX=12, ITNW=10, NWTN=3, IPLT=0, NBC=0, NINT=0, ISW=1, IADS=1\n"

DUFFING_C_FORCE = """NDIM=4, IPS=2, IRS=0, ILP=0, ISP=0
ICP=[2, 11]
NTST={ntst}, NCOL=4, IAD=3, JAC=0, NMX=200
EPSL=1e-10, EPSU=1e-10, EPSS=1e-8
DS=0.02, DSMIN=1e-6, DSMAX=0.05
UZSTOP={{2: 0.18}}
""" + _COMMON

DUFFING_C_OMEGA = """s='{s}'
NDIM=4, IPS=2, IRS={irs}, ILP=1, ISP=0
ICP=[1, 11]
NTST={ntst}, NCOL=4, IAD=3, JAC=0, NMX=1000
EPSL=1e-11, EPSU=1e-11, EPSS=1e-10
DS=0.01, DSMIN=1e-6, DSMAX={dsmax}
UZSTOP={{1: 1.5}}
""" + _COMMON

DEADZONE_C_FORCE = """NDIM=4, IPS=2, IRS=0, ILP=0, ISP=0
ICP=[2, 11]
NTST={ntst}, NCOL=4, IAD=3, JAC=0, NMX=200
EPSL=1e-10, EPSU=1e-10, EPSS=1e-8
DS=0.005, DSMIN=1e-6, DSMAX=0.01
UZSTOP={{2: 0.05}}
""" + _COMMON

DEADZONE_C_OMEGA = """s='{s}'
NDIM=4, IPS=2, IRS={irs}, ILP=1, ISP=0
ICP=[1, 11]
NTST={ntst}, NCOL=4, IAD=3, JAC=0, NMX=2000
EPSL=1e-11, EPSU=1e-11, EPSS=1e-10
DS={ds}, DSMIN=1e-7, DSMAX={dsmax}
UZSTOP={{1: [0.4, 1.3]}}
""" + _COMMON

VDP_C = """NDIM=2, IPS=2, IRS=0, ILP=0, ISP=0
ICP=[1, 11]
NTST={ntst}, NCOL=4, IAD=3, JAC=1, NMX=1000
EPSL=1e-11, EPSU=1e-11, EPSS=1e-8
DS=0.02, DSMIN=1e-6, DSMAX={dsmax}
UZR={{1: [1.0, 2.0]}}
UZSTOP={{1: 5.0}}
""" + _COMMON


# ---------------------------------------------------------------------------
# AUTO-07p: build, run, read its files
# ---------------------------------------------------------------------------
def auto_missing() -> str | None:
    """Why AUTO-07p cannot run here (None: it can)."""
    if not (AUTO_DIR / "lib").is_dir() or not list((AUTO_DIR / "lib").glob("*.o")):
        return f"AUTO-07p not found ({AUTO_DIR}/lib/*.o; apt-get install auto-07p, or set AUTO_DIR)"
    if shutil.which("gfortran") is None:
        return "gfortran not found (AUTO-07p's equations are compiled with it: apt-get install gfortran)"
    return None


def build(workdir: Path, name: str, source: str) -> Path:
    src = workdir / f"{name}.f90"
    src.write_text(source)
    obj, exe = workdir / f"{name}.o", workdir / f"{name}.exe"
    subprocess.run(["gfortran", "-O2", "-fopenmp", "-c", str(src), "-o", str(obj)], check=True, cwd=workdir)
    subprocess.run(["gfortran", "-O2", "-fopenmp", str(obj), "-o", str(exe), *map(str, sorted((AUTO_DIR / "lib").glob("*.o")))],
                   check=True, cwd=workdir)
    return exe


def run_auto(exe: Path, constants: str, workdir: Path) -> tuple[float, str, str]:
    """One AUTO run (constants on stdin, as its ``@r`` does): ``(CPU seconds of
    the process, b-file text, s-file text)``."""
    for f in ("fort.7", "fort.8", "fort.9"):
        (workdir / f).unlink(missing_ok=True)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run([str(exe)], input=constants, text=True, cwd=workdir, env=env, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    dt = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return dt, (workdir / "fort.7").read_text(), (workdir / "fort.8").read_text()




def _floats(line: str) -> list[float]:
    # AUTO writes exponents of three digits without the E (1.0-100)
    out = []
    for tok in line.split():
        tok = tok.replace("D", "E").replace("d", "E")
        if "E" not in tok and re.search(r"\d[-+]\d+$", tok):
            tok = re.sub(r"(\d)([-+]\d+)$", r"\1E\2", tok)
        out.append(float(tok))
    return out


def parse_s(text: str) -> list[dict]:
    """Solutions of an AUTO-07p s-file: ``label``, ``type``, ``par`` (PAR(1..)),
    ``t`` (scaled times), ``u`` (states at them)."""
    lines = text.splitlines()
    out, i = [], 0
    while i < len(lines):
        h = lines[i].split()
        i += 1
        if len(h) < 12:
            continue
        ibr, ntot, itp, lab, nfpr, isw, ntpl, nar, nrowpr, ntst, ncol, npar = (int(v) for v in h[:12])
        block = lines[i:i + nrowpr]
        i += nrowpr
        rows_per_pt = -(-nar // 7)
        vals = []
        for ln in block[:ntpl * rows_per_pt]:
            vals += _floats(ln)
        tu = np.array(vals).reshape(ntpl, nar)
        rest = []
        for ln in block[ntpl * rows_per_pt:]:
            rest += _floats(ln)
        par = np.array(rest[-npar:])
        out.append({"label": lab, "type": itp, "par": par, "t": tu[:, 0], "u": tu[:, 1:], "ntst": ntst})
    return out


def parse_b(text: str) -> list[dict]:
    """The labelled points of an AUTO-07p b-file: ``type`` (its code: 2 LP,
    -4 UZ, 9 EP, ...), ``label``, ``values`` (the printed columns)."""
    out = []
    for ln in text.splitlines():
        f = ln.split()
        if len(f) < 5 or f[0] == "0":
            continue
        try:
            pt, ty, lab = int(f[1]), int(f[2]), int(f[3])
        except ValueError:
            continue
        if lab:
            out.append({"point": abs(pt), "type": ty, "label": lab, "values": _floats(" ".join(f[4:]))})
    return out


def n_points(btext: str) -> int:
    return max((p["point"] for p in parse_b_all(btext)), default=0)


def parse_b_all(text: str) -> list[dict]:
    out = []
    for ln in text.splitlines():
        f = ln.split()
        if len(f) < 5 or f[0] == "0":
            continue
        try:
            out.append({"point": abs(int(f[1])), "type": int(f[2]), "label": int(f[3])})
        except ValueError:
            continue
    return out


# ---------------------------------------------------------------------------
# the references
# ---------------------------------------------------------------------------
def vdp_period(mu: float, x0, T: float) -> float:
    """DOP853 at rtol 1e-13 from a point of the cycle (tests/oracles/smooth.py)."""
    from tests.oracles.smooth import van_der_pol_period

    return van_der_pol_period(mu, x0, T)


DUFF = dict(delta=0.05, alpha=1.0, beta=0.1, gamma=0.18)


def duffing_fold_refs(fold_orbits) -> list[float]:
    """The two folds by harmonic balance (25 harmonics, ~1e-15), each seeded
    with the Fourier coefficients of an orbit near it (as
    tests/test_continuation.py); ``fold_orbits``: ``(special point, side)``,
    the side of the fold where the branch's neighbouring point lies."""
    from tests.oracles import duffing as df

    hb = df.HB(25)
    out = []
    for sp, side in fold_orbits:
        # the fixed-omega seed solve 1e-7 inside the branch (at the fold's omega it may diverge)
        tau, X = sp.orbit.dense(hb.N)
        r = df.hb_fold(dict(DUFF), omega_guess=sp.value + 1e-7 * side, c_guess=hb.P @ np.asarray(X)[:hb.N, 0])
        out.append(float(r["omega"]))
    return sorted(out)


# ---------------------------------------------------------------------------
# the runs
# ---------------------------------------------------------------------------
def casgear_duffing(intervals: int):
    from casgear.model.examples import duffing
    from casgear.orbits import Collocation, continuation, find_orbit

    s = duffing(**DUFF, omega=0.9)
    t = time.process_time()
    o = find_orbit(s, s.p(omega=0.9), method=Collocation(intervals_per_period=intervals), estimate_accuracy=False)
    br = continuation(o, "omega", (0.9, 1.5))
    dt = time.process_time() - t
    casgear_duffing.folds = [(sp, float(np.sign(br.points[sp.index].p[s.param_index("omega")] - sp.value)))
                             for sp in br.special("fold")]
    return dt, sorted(sp.value for sp in br.special("fold")), len(br.points)


def auto_duffing(exe: Path, workdir: Path, ntst: int, dsmax: float):
    """The start (the continuation in F from the exact F = 0 solution to 0.18) and the branch in
    W, both timed: casgear's time includes its start (``find_orbit`` from a transient) too.
    ``auto_duffing.start``: the start's share of the last call."""
    t0, _, s1 = run_auto(exe, DUFFING_C_FORCE.format(ntst=ntst), workdir)
    sols = parse_s(s1)
    lab = [q["label"] for q in sols if abs(q["par"][1] - 0.18) < 1e-9][-1]
    (workdir / "s.force").write_text(s1)
    dt, b, s2 = run_auto(exe, DUFFING_C_OMEGA.format(s="force", irs=lab, ntst=ntst, dsmax=dsmax), workdir)
    folds = sorted(q["par"][0] for q in parse_s(s2) if q["type"] == 5)
    auto_duffing.start = t0
    return t0 + dt, folds, n_points(b)


DZ = {"zeta": 0.05, "F_m": 0.1, "F_a": 0.05, "b": 2.0}


#: The AUTO-07p dead-zone runs: (eps, NTST, DSMAX).  At eps 1e-3 and DSMAX 0.02 (the step bound
#: of the eps 1e-2 run) AUTO steps over the upper fold on every mesh from NTST 100 on (100-800).
#: The scan ``--scan`` (eps 1e-3, NTST 25, 50, 100, 200, 400, 800 x DSMAX 0.02, 0.015, 0.01,
#: 0.0075, 0.005; docs/benchmarks.md, 2026-12-24): NTST 25 and 50 give spurious folds at every
#: DSMAX; NTST 100 finds exactly the two at DSMAX 0.015, 0.0075 and 0.005 (three at 0.01); finer
#: meshes find them at smaller DSMAX and cost 2x and more.  The cheapest run with the right answer,
#: NTST 100 / DSMAX 0.015, is the target's baseline (its fold count is printed with it).
DEADZONE_AUTO_RUNS = ((1e-2, 100, 0.02), (1e-3, 100, 0.02), (1e-3, 400, 0.02), (1e-3, 100, 0.015),
                      (1e-3, 100, 0.005))
DEADZONE_AUTO_CORRECT = (1e-3, 100, 0.015)


def _dz_label(eps: float, ntst: int, dsmax: float) -> str:
    return f"eps {eps:g}, NTST {ntst}, DSMAX {dsmax:g}"


#: casgear's shooting rows: the event-located RK4 map (the default integrator's map) at this
#: many steps per period (folds within 2.4e-9, grazings within 3.0e-10 of the exact flow's,
#: absolute; at 256 steps 3.4e-8 / 6.3e-9, at 1024 1.6e-10 / 2.3e-11: fourth order).
DEADZONE_RK4_STEPS = 512

#: casgear's own cheapest correct dead-zone run (``--scan``, as for AUTO: method x the step
#: control's two path limits ``max_angle`` x ``max_dmu``, the cheapest run that finds exactly
#: the two folds and the two grazings; docs/benchmarks.md, 2026-12-24 fifth session).
DEADZONE_CASGEAR_CHEAPEST = ("shooting", {"max_angle": 0.5, "max_dmu": 0.8})

#: The scan's grid of casgear's step control (its defaults 0.35 and 0.2 the first).
DEADZONE_CASGEAR_SCAN = ((0.35, 0.5, 0.7, 1.0), (0.2, 0.4, 0.8, 1.6))


def casgear_deadzone(method: str = "collocation", **settings):
    """One dead-zone branch: ``method`` "collocation" (events on segment boundaries, the
    default 64 intervals) or "shooting" (the event-located RK4 map, DEADZONE_RK4_STEPS);
    ``settings``: ContinuationSettings' fields beside ``ds = 0.02``."""
    from casgear.model.examples import deadzone_oscillator
    from casgear.orbits import Collocation, ContinuationSettings, Shooting, continuation, find_orbit
    from casgear.solve import RK4
    from tests.oracles import deadzone as dz

    s = deadzone_oscillator()
    t = time.process_time()
    # (find_orbit's own flag, as in the other rows: the settings' estimate_accuracy is
    # read by solve_collocation, not by find_orbit, which solved again at twice the mesh here)
    if method == "collocation":
        how = dict(method=Collocation(estimate_accuracy=False))
    else:
        how = dict(method=Shooting(), integrator=RK4(steps_per_period=DEADZONE_RK4_STEPS))
    o = find_orbit(s, {**DZ, "omega": 0.6}, x0=dz.CASES["hysteresis_small"]["x_guess"], estimate_accuracy=False,
                   **how)
    br = continuation(o, "omega", (0.4, 1.3), settings=ContinuationSettings(ds=0.02, **settings))
    dt = time.process_time() - t
    return dt, sorted(sp.value for sp in br.special("fold")), len(br.points), \
        sorted(sp.value for sp in br.special("grazing"))


def auto_deadzone(exe: Path, workdir: Path, ntst: int, dsmax: float):
    """The start (the continuation in F from the equilibrium to 0.05) and both directions from
    Omega = 0.6 (two runs), all timed, as casgear's ``find_orbit`` is."""
    t0, _, s1 = run_auto(exe, DEADZONE_C_FORCE.format(ntst=ntst), workdir)
    lab = [q["label"] for q in parse_s(s1) if abs(q["par"][1] - 0.05) < 1e-9][-1]
    (workdir / "s.dzforce").write_text(s1)
    total, folds, npts = t0, [], 0
    for ds in (0.005, -0.005):
        dt, b, s2 = run_auto(exe, DEADZONE_C_OMEGA.format(s="dzforce", irs=lab, ntst=ntst, ds=ds, dsmax=dsmax),
                             workdir)
        total += dt
        folds += [q["par"][0] for q in parse_s(s2) if q["type"] == 5]
        npts += n_points(b)
    return total, sorted(folds), npts


def casgear_vdp(intervals: int, adaptive: bool = True, ds_max: float | None = None):
    from casgear.model.examples import van_der_pol
    from casgear.orbits import Collocation, continuation, find_orbit

    s = van_der_pol(mu=0.1)
    t = time.process_time()
    # the start AUTO gets: the harmonic 2 cos t and its period 2 pi
    o = find_orbit(s, x0=[2.0, 0.0], period_guess=2 * np.pi,
                   method=Collocation(intervals_per_period=intervals, adaptive_mesh=adaptive), estimate_accuracy=False)
    br = continuation(o, "mu", (0.1, 5.0), ds_max=ds_max)
    dt = time.process_time() - t
    mu_b = np.array([q.p[0] for q in br.points])
    errs = {}
    for mu in (1.0, 2.0, 5.0):
        i = int(np.argmin(np.abs(mu_b - mu)))
        q = br.points[i]
        ref = vdp_period(float(mu_b[i]), q.x0, q.period)
        errs[mu] = abs(q.period - ref) / ref
    return dt, errs, len(br.points)


def auto_vdp(exe: Path, workdir: Path, ntst: int, dsmax: float):
    dt, b, s = run_auto(exe, VDP_C.format(ntst=ntst, dsmax=dsmax), workdir)
    errs = {}
    for q in parse_s(s):
        mu = float(q["par"][0])
        for m in (1.0, 2.0, 5.0):
            if abs(mu - m) < 1e-6:
                T = float(q["par"][10])
                ref = vdp_period(mu, q["u"][0], T)
                errs[m] = abs(T - ref) / ref
    return dt, errs, n_points(b)


def scan_deadzone(wd: Path) -> int:
    """AUTO-07p on the dead zone at eps 1e-3 over NTST x DSMAX, one run each: CPU s, points, folds
    and their largest error against the exact flow (where there are exactly two)."""
    from tests.oracles import deadzone as dz

    want = sorted(f["value"] for f in dz.CASES["resonance_folds"]["folds"])
    exe = build(wd, "dzscan", DEADZONE_F90.replace("{eps}", repr(1e-3)))
    print(f"AUTO-07p, dead zone, eps 1e-3; exact folds {want[0]:.10f}, {want[1]:.10f}")
    for ntst in (25, 50, 100, 200, 400, 800):
        for dsmax in (0.02, 0.015, 0.01, 0.0075, 0.005):
            r = auto_deadzone(exe, wd, ntst, dsmax)
            print(f"  NTST {ntst:4d}  DSMAX {dsmax:<7g} {r[0]:7.3f} s  points {r[2]:4d}  {_dz_errors(r, want, ())}",
                  flush=True)
    scan_casgear_deadzone()
    return 0


def _dz_errors(r, want, graz) -> str:
    """A dead-zone row's counts and largest relative errors (folds; grazings where given)."""
    folds = r[1]
    err = max(abs(f - w) / w for f, w in zip(folds, want)) if len(folds) == 2 else float("nan")
    out = f"folds {len(folds)}  max error {err:.1e}"
    if len(r) > 3:
        ge = max(abs(g - w) / w for g, w in zip(r[3], graz)) if len(r[3]) == 2 else float("nan")
        out += f"  grazings {len(r[3])}  max error {ge:.1e}"
    return out


def scan_casgear_deadzone() -> None:
    """casgear on the dead zone over method x max_angle x max_dmu (DEADZONE_CASGEAR_SCAN), as
    AUTO's scan: one run each after a warm-up, CPU s, points, folds and grazings with their
    largest errors."""
    from tests.oracles import deadzone as dz

    want = sorted(f["value"] for f in dz.CASES["resonance_folds"]["folds"])
    graz = sorted(dz.grazing_omegas(DZ["zeta"], DZ["F_m"], DZ["F_a"]))
    print(f"\ncasgear, dead zone (events exact); ContinuationSettings(ds=0.02, max_angle, max_dmu)")
    for method in ("collocation", "shooting"):
        casgear_deadzone(method)
        for ang in DEADZONE_CASGEAR_SCAN[0]:
            for dmu in DEADZONE_CASGEAR_SCAN[1]:
                r = casgear_deadzone(method, max_angle=ang, max_dmu=dmu)
                print(f"  {method:11s} max_angle {ang:<5g} max_dmu {dmu:<5g} {r[0]:7.3f} s  points {r[2]:4d}  "
                      f"{_dz_errors(r, want, graz)}", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3, help="runs of each code per problem (best taken)")
    ap.add_argument("--scan", action="store_true",
                    help="only the dead-zone scans: AUTO-07p at eps 1e-3 (NTST x DSMAX) and casgear (method x "
                         "max_angle x max_dmu): time, points, folds (and grazings)")
    args = ap.parse_args(argv)
    why = auto_missing()
    if why:
        print(f"bench_auto: skipped: {why}")
        return 0
    with tempfile.TemporaryDirectory(prefix="bench_auto_") as tmp:
        wd = Path(tmp)
        if args.scan:
            return scan_deadzone(wd)
        exe_d = build(wd, "duf", DUFFING_F90)
        exe_v = build(wd, "vdp", VDP_F90)
        print("one thread each, alternating; CPU seconds, best of", args.repeat, "runs; errors relative")
        # --- Duffing folds
        casgear_duffing(64)                       # warm-up: code generation, compiled cache
        refs = duffing_fold_refs(casgear_duffing.folds)
        rows = {}
        for _ in range(args.repeat):
            for key, fn in ((("AUTO-07p", "NTST 40"), lambda: auto_duffing(exe_d, wd, 40, 0.05)),
                            (("casgear", "64 adaptive"), lambda: casgear_duffing(64)),
                            (("casgear", "40 adaptive"), lambda: casgear_duffing(40))):
                dt, folds, npts = fn()
                best = rows.get(key)
                if best is None or dt < best[0]:
                    rows[key] = (dt, folds, npts)
        print(f"\nDuffing folds (W 0.9..1.5), harmonic-balance folds {refs[0]:.12f}, {refs[1]:.12f}; "
              f"each code's start timed (AUTO's continuation in F: {auto_duffing.start:.3f} s in its last run; "
              f"casgear's find_orbit)")
        base = rows[("AUTO-07p", "NTST 40")][0]
        for (code, mesh), (dt, folds, npts) in rows.items():
            err = max(abs(f - r) / r for f, r in zip(folds, refs)) if len(folds) == 2 else float("nan")
            print(f"  {code:9s} {mesh:12s} {dt:7.3f} s  x{dt / base:5.2f}  points {npts:4d}  folds {len(folds)}  "
                  f"max error {err:.1e}")
        # --- the dead-zone oscillator: casgear's events against AUTO's smoothing
        from tests.oracles import deadzone as dz

        want = sorted(f["value"] for f in dz.CASES["resonance_folds"]["folds"])
        graz = sorted(dz.grazing_omegas(DZ["zeta"], DZ["F_m"], DZ["F_a"]))
        exes = {eps: build(wd, f"dz{i}", DEADZONE_F90.replace("{eps}", repr(eps)))
                for i, eps in enumerate((1e-2, 1e-3))}
        casgear_deadzone()
        casgear_deadzone("shooting")
        cheap_m, cheap_kw = DEADZONE_CASGEAR_CHEAPEST
        cheap = ("casgear", f"{cheap_m}, cheapest correct")
        rows = {}
        for _ in range(args.repeat):
            # AUTO at eps 1e-3: at DSMAX 0.02 it steps over the upper fold on every mesh (NTST 100-800);
            # DEADZONE_AUTO_CORRECT is the cheapest run of a scan that finds exactly the two folds;
            # casgear's cheapest correct run found the same way (DEADZONE_CASGEAR_CHEAPEST)
            for key, fn in [(("casgear", "events, 64"), casgear_deadzone),
                            (("casgear", f"shooting, RK4 {DEADZONE_RK4_STEPS} ev."),
                             lambda: casgear_deadzone("shooting")),
                            (cheap, lambda: casgear_deadzone(cheap_m, **cheap_kw))] + \
                    [(("AUTO-07p", _dz_label(eps, n, dm)), lambda e=exes[eps], n=n, dm=dm: auto_deadzone(e, wd, n, dm))
                     for eps, n, dm in DEADZONE_AUTO_RUNS]:
                r = fn()
                best = rows.get(key)
                if best is None or r[0] < best[0]:
                    rows[key] = r
        print(f"\nDead-zone oscillator (b = 2, F_a = 0.05, Omega 0.4..1.3), exact folds {want[0]:.12f}, "
              f"{want[1]:.12f}, grazings {graz[0]:.10f}, {graz[1]:.10f}")
        base = rows[("casgear", "events, 64")][0]
        for (code, how), r in rows.items():
            print(f"  {code:9s} {how:30s} {r[0]:7.3f} s  x{r[0] / base:5.2f} of casgear  points {r[2]:4d}  "
                  f"{_dz_errors(r, want, graz)}")
        ref = rows[("AUTO-07p", _dz_label(*DEADZONE_AUTO_CORRECT))]
        print(f"  AUTO-07p at eps 1e-3 where it finds both folds ({_dz_label(*DEADZONE_AUTO_CORRECT)}, "
              f"its folds this time: {len(ref[1])}) against casgear:")
        for key in (("casgear", "events, 64"), ("casgear", f"shooting, RK4 {DEADZONE_RK4_STEPS} ev."), cheap):
            print(f"    {key[1]:30s} casgear {ref[0] / rows[key][0]:.2f}x faster")
        print(f"  target (casgear >= 3x faster, each code's cheapest correct run, {cheap_m} {cheap_kw}): "
              f"{ref[0] / rows[cheap][0]:.2f}x (casgear's folds {len(rows[cheap][1])}, "
              f"grazings {len(rows[cheap][3])})")
        # --- van der Pol periods
        casgear_vdp(64)
        rows = {}
        for _ in range(args.repeat):
            for key, fn in ((("AUTO-07p", "NTST 100"), lambda: auto_vdp(exe_v, wd, 100, 0.2)),
                            (("casgear", "64 adaptive"), lambda: casgear_vdp(64)),
                            (("casgear", "100 adaptive"), lambda: casgear_vdp(100)),
                            (("casgear", "64 uniform"), lambda: casgear_vdp(64, adaptive=False)),
                            # the default step bound before issue 17.5 (0.05; now 0.5)
                            (("casgear", "64 ad., ds_max .05"), lambda: casgear_vdp(64, ds_max=0.05))):
                dt, errs, npts = fn()
                best = rows.get(key)
                if best is None or dt < best[0]:
                    rows[key] = (dt, errs, npts)
        print("\nVan der Pol (mu 0.1..5), period error against DOP853 rtol 1e-13")
        base = rows[("AUTO-07p", "NTST 100")][0]
        for (code, mesh), (dt, errs, npts) in rows.items():
            e = "  ".join(f"mu={m:g}: {errs.get(m, float('nan')):.1e}" for m in (1.0, 2.0, 5.0))
            print(f"  {code:9s} {mesh:17s} {dt:7.3f} s  x{dt / base:5.2f}  points {npts:4d}  {e}")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    sys.exit(main())
