"""Sweeps on the batch kernel (``sweep(kernel="auto" | "batch" | "scalar")``, issue 20 item 2).

With ``kernel="auto"`` the cold starts of a chunk integrate their transients as the lanes of the batch
kernel (casgear.dynamics.batch, the same RK4 map with located events, compiled SIMD C, one parameter
vector per lane), with the per-point decisions of ``transient="auto"`` between blocks, and each point is
then finished from its lane's end state by the scalar map.  Oracle: the scalar path (``kernel="scalar"``,
what :func:`casgear.dynamics.attractor` computes), the same map to round-off.

Bounds (derived, not measured):

* a lane's transient: the two kernels evaluate the same instructions in another order (-ffast-math in
  the kernel's SIMD loop), so each step of the ``n_ops`` instructions rounds differently by at most
  ``n_ops eps X`` (``X`` the state's size): per period ``delta = S n_ops eps X``; a difference made in period
  ``k`` grows by the monodromy of the periods after it, ``Phi(N, k) = M_N ... M_{k+1}``, so after ``N``
  periods ``|dx_N| <= delta sum_k max(1, |M_k|) |Phi(N, k)|`` (the factor ``max(1, |M_k|)`` for the growth
  inside the period where it is made).  Over an attracting orbit ``Phi`` decays: a real bound over
  hundreds of periods (the product of the norms would be vacuous).
* a periodic point's samples: each kernel's sample ``s`` of a period-``n`` orbit is within
  ``|(M - I)^-1| (|F(s)| + rho)`` of the map's fixed point ``x*`` (``F(s) = P^n(s) - s`` evaluated by the
  scalar map, ``rho`` the round-off of that evaluation, bounded as above over the ``n`` periods, ``M`` the
  monodromy over them; to first order in ``|s - x*|``, a factor 2 for the rest), so
  ``|s_a - s_b| <= 2 |(M - I)^-1| (|F(s_a)| + |F(s_b)| + 2 rho)``.

Chaotic points are compared only in kind (never as trajectories).
"""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from casgear.dynamics import AutoTransient, sweep
from casgear.errors import InputError
from casgear.model.examples import deadzone_oscillator
from casgear.solve import period_map

EPS = np.finfo(float).eps


def _n_ops(pm) -> int:
    """Instructions of one RK4 step of the kernel's map (the fast step of the event map, else the plain)."""
    from casgear.dynamics.batch import _event_parts, _step_sx

    parts = _event_parts(pm.system, pm.steps_per_period) if getattr(pm, "events", False) else None
    if parts is not None:
        return parts["fast"].n_instructions()
    return _step_sx(pm.system, pm.steps_per_period, getattr(pm, "grid", "aligned")).n_instructions()


def trajectory_bound(pm, x0, p, n: int, cycle0: int = 0) -> float:
    """Round-off bound on the state after ``n`` periods from ``x0`` by two operation orders (docstring)."""
    Ms, x, size = [], np.asarray(x0, dtype=float), max(1.0, float(np.max(np.abs(x0))))
    for i in range(n):
        x, M = pm.monodromy(x, p, cycle0=cycle0 + i)
        Ms.append(M)
        size = max(size, float(np.max(np.abs(x))))
    delta = pm.steps_per_period * _n_ops(pm) * EPS * size
    total, Phi = 0.0, np.eye(len(x))
    for M in reversed(Ms):  # Phi(N, k) for k = N, N-1, ..., 1
        total += max(1.0, float(np.linalg.norm(M, np.inf))) * float(np.linalg.norm(Phi, np.inf))
        Phi = Phi @ M
    return delta * total


def orbit_bound(A, B, system, p, n: int, cycle0: int, integrator=None, step: int = 1) -> np.ndarray:
    """Bound on ``max |A_j - B_j|`` for two kernels' samples ``A_j``, ``B_j`` of one orbit of ``n`` base
    periods at the same phase, sample ``j`` at base cycle ``cycle0 + j step`` (module docstring); one bound
    per row."""
    pm = period_map(system, integrator)
    out = []
    for j in range(len(A)):
        total = 0.0
        for x in (np.asarray(A[j], float), np.asarray(B[j], float)):
            xe, M = pm.monodromy(x, p, n_periods=n, cycle0=cycle0 + j * step)
            F = float(np.max(np.abs(xe - x)))
            rho = trajectory_bound(pm, x, p, n, cycle0 + j * step)
            K = float(np.linalg.norm(np.linalg.inv(M - np.eye(len(x))), np.inf))
            total += 2.0 * K * (F + 2.0 * rho)
        out.append(total)
    return np.array(out)


def _gearbox():
    from casgear import load_model
    from casgear.model import build_planetary

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return build_planetary(load_model("paper-health"))


def _compare(system, a, b, integrator=None, section="mesh"):
    """The scalar sweep ``a`` against the batch sweep ``b``: classification equal; periodic points'
    transients equal and their samples within :func:`orbit_bound`; chaotic ones in kind only.
    Returns (periodic points compared, largest |difference| / bound)."""
    Pa, Pb = a.points.set_index("point"), b.points.set_index("point")
    assert (Pa["motion"] == Pb["motion"]).all()
    per = Pa.index[Pa["motion"] == "periodic"]
    assert (Pa.loc[per, "period"] == Pb.loc[per, "period"]).all()
    assert (Pa.loc[per, "label"] == Pb.loc[per, "label"]).all()
    st = list(system.states)
    worst = 0.0
    for pid in per:
        n = int(Pa.loc[pid, "period"])
        sa = a.samples[a.samples["point"] == pid]
        sb = b.samples[b.samples["point"] == pid]
        # where the transient ends is the watch's decision, which round-off can move by a window on an
        # orbit converged to round-off (test below); then the samples start at another phase of the
        # orbit: each of a's n phases is matched to b's nearest one (a period-n orbit visits each once)
        A, B = sa[st].to_numpy()[:n], sb[st].to_numpy()[:n]
        B = B[[int(np.argmin(np.max(np.abs(B - x), axis=1))) for x in A]]
        pv = np.array(a.meta["sweep"]["base_p"], dtype=float)
        for k in a.params:
            pv[system.param_index(k)] = float(Pa.loc[pid, k])
        c = int(system.period_cycles) if section == "fault" else 1
        bound = orbit_bound(A, B, system, pv, n * c, int(sa["cycle"].iloc[0]), integrator, step=c)
        d = np.max(np.abs(A - B), axis=1)
        assert np.all(d <= bound), (pid, d, bound)
        worst = max(worst, float(np.max(d / bound)))
        # the rest of the samples repeat the orbit (refined) or follow it (integrated, contracting)
        for X in (sa[st].to_numpy(), sb[st].to_numpy()):
            assert np.all(np.min([np.max(np.abs(X - x), axis=1) for x in A], axis=0) <= 2 * np.max(bound))
    return len(per), worst


@pytest.fixture(scope="module")
def dz():
    return deadzone_oscillator(zeta=0.05, b=1.0)  # period-1, period-8 and chaotic points over omega


@pytest.mark.parametrize("transient, lyapunov", [("auto", True), (200, False)])
def test_deadzone_oscillator_batch_equals_scalar(dz, transient, lyapunov):
    # auto with exponents: the transients in the kernel; a fixed one without: the samples too
    s = dz
    om = np.linspace(0.5, 0.95, 8)
    tr = AutoTransient(max=250) if transient == "auto" else transient
    kw = dict(workers=1, transient=tr, samples=64, lyapunov=lyapunov, x0=[0.0, 0.0])  # (its static state: a slow root solve)
    a = sweep(s, {"omega": om}, kernel="scalar", **kw)
    b = sweep(s, {"omega": om}, kernel="batch", **kw)
    assert a.meta["sweep"]["kernel_used"] == "scalar" and b.meta["sweep"]["kernel_used"] == "batch"
    assert b.meta["sweep"]["kernel"] == "batch"
    n_per, worst = _compare(s, a, b)
    assert n_per >= 4 and "chaotic" in set(a.points["motion"])
    assert worst < 1.0


def test_gearbox_zoom_batch_equals_scalar():
    # the report's Omega zoom at b = 2 with the quick protocol (auto transient up to 300 periods, 144
    # samples, LLE, rtol 1e-5): period-1, -2, -3 and chaotic points
    s = _gearbox()
    om = np.linspace(0.40, 0.80, 10)
    kw = dict(fix={"backlash": 2.0}, workers=1, transient="auto", samples=144, lyapunov=True,
              classify={"rtol": 1e-5}, keep_samples=144)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = sweep(s, {"omega": om}, kernel="scalar", **kw)
        b = sweep(s, {"omega": om}, **kw)  # the default, "auto": the batch kernel
    assert b.meta["sweep"]["kernel_used"] == "batch" and b.meta["sweep"]["chunk_size"] == 3
    n_per, worst = _compare(s, a, b)
    assert n_per >= 5 and {"periodic", "chaotic"} <= set(a.points["motion"])
    assert worst < 1.0


def test_batch_transients_follow_the_scalar_watch_lane_by_lane():
    # the transient itself (casgear.dynamics.point.batch_transients against _auto_run, the scalar path):
    # the same decisions (where sampling starts, the recurrence's lag), the states within the trajectory
    # bound over the whole transient
    from casgear.dynamics.batch import kernel_for
    from casgear.dynamics.classify import find_period
    from casgear.dynamics.point import _auto_run, _validate_settings, _Watch, batch_transients
    from casgear.solve import static_state

    s = _gearbox()
    st, pm = _validate_settings(s, transient="auto", samples=144, integrator=None, section="mesh", lyapunov=1,
                                outputs=False, keep_samples=None, x0=None, classify={"rtol": 1e-5})
    P = np.vstack([s.p_vector({"omega": w, "backlash": 2.0}) for w in (0.42, 0.53, 0.6, 0.7)])
    XS = np.vstack([static_state(s, p) for p in P])
    bm = kernel_for(s, pm, P[0], XS[0], "batch")
    got = batch_transients(bm, s, P, XS, st, pm)
    for q in range(len(P)):
        ntr, H, final, rec = _auto_run(pm, XS[q], P[q], 0, 1, 144, st, _Watch(s, st, dict(st.classify)))
        g = got[q]
        assert (g.ntr, g.final, len(g.H)) == (ntr, final, len(H)) and g.diverged == 0
        assert (g.rec is None) == (rec is None)
        if rec is not None:
            # the lag found: on an orbit converged to round-off the watch's "not growing" test compares
            # mismatches of ~1e-15 (below its floor 1e-6 tol only by noise), so it may accept a multiple of
            # the period first: the same orbit, refined over that many periods.  Both lags are multiples
            # of the least period of the states.
            m = find_period(H[-32:], rtol=1e-6)[0]
            assert m > 0 and g.rec[0] == rec[0] and g.rec[1] % m == 0 and rec[1] % m == 0
        assert np.max(np.abs(g.H[-1] - H[-1])) <= trajectory_bound(pm, XS[q], P[q], len(H))


def test_kernel_option(dz):
    s = dz
    om = np.linspace(0.8, 1.0, 4)
    kw = dict(workers=1, transient=20, samples=8, x0=[0.0, 0.0])
    with pytest.raises(InputError, match="kernel = 'fast'"):
        sweep(s, {"omega": om}, kernel="fast", **kw)
    # warm chains run point after point: "auto" says so, "batch" is refused before any work
    r = sweep(s, {"omega": om}, warm="up", **kw)
    assert r.meta["sweep"]["kernel_used"] == "scalar" and "warm" in r.meta["sweep"]["kernel_note"]
    with pytest.raises(InputError, match="kernel = 'batch': warm chains"):
        sweep(s, {"omega": om}, warm="up", kernel="batch", **kw)
    # the uniform grid with events is no batch kernel's map: auto falls back, batch is refused
    from casgear.solve import RK4

    u = sweep(s, {"omega": om}, integrator=RK4(grid="uniform"), **kw)
    assert u.meta["sweep"]["kernel_used"] == "scalar"
    with pytest.raises(InputError, match="kernel = 'batch'"):
        sweep(s, {"omega": om}, integrator=RK4(grid="uniform"), kernel="batch", **kw)
    # fixed transients, a chunk of cold starts as lanes: the same kinds and periods as the scalar path
    a = sweep(s, {"omega": om}, kernel="scalar", **kw)
    b = sweep(s, {"omega": om}, kernel="batch", **kw)
    assert (a.points["label"] == b.points["label"]).all() and (a.points["transient"] == 20).all()
    # a 2-D grid (each lane its own omega and dead zone), on 2 worker processes: the same labels
    g2 = {"omega": np.linspace(0.8, 1.0, 3), "b": np.array([0.8, 1.2])}
    a2 = sweep(s, g2, kernel="scalar", **kw)
    b2 = sweep(s, g2, kernel="batch", **{**kw, "workers": 2})
    assert b2.meta["sweep"]["kernel_used"] == "batch" and b2.meta["execution"]["backend"] == "processes"
    assert a2.points["label"].tolist() == b2.points["label"].tolist()
    # no transient: the samples are the kernel's lanes from the start, within the trajectory bound
    a = sweep(s, {"omega": om}, kernel="scalar", **{**kw, "transient": 0})
    b = sweep(s, {"omega": om}, kernel="batch", **{**kw, "transient": 0})
    pm = period_map(s)
    for pid, w in enumerate(om):
        A = a.samples[a.samples["point"] == pid][["x", "v"]].to_numpy()
        B = b.samples[b.samples["point"] == pid][["x", "v"]].to_numpy()
        p = s.p_vector({"omega": w})
        assert np.max(np.abs(A - B)) <= trajectory_bound(pm, np.zeros(2), p, 8)


def test_cli_kernel_flag(tmp_path, capsys):
    # --kernel batch where it cannot run is bad input (exit 2, nothing written) before any model is swept;
    # --kernel scalar / the default run and say which kernel ran
    from casgear.cli.main import main

    base = ["sweep", "--param", "omega", "--range", "0.5", "0.6", "--points", "4", "--fix", "backlash=2",
            "--transient", "8", "--samples", "4", "--workers", "1", "--no-figures", "--quiet"]
    out = tmp_path / "bad"
    assert main([*base, "paper-health", "--warm", "up", "--kernel", "batch", "--out", str(out)]) == 2
    assert "--warm" in capsys.readouterr().err and not out.exists()
    assert main([*base, "paper-health", "--out", str(tmp_path / "auto")]) == 0
    assert "batch kernel" in capsys.readouterr().out
    from casgear.dynamics import load_sweep

    assert load_sweep(tmp_path / "auto").meta["sweep"]["kernel_used"] == "batch"


@pytest.mark.parametrize("section", ["mesh", "fault"])
def test_three_cycle_excitation_batch_equals_scalar(section):
    # an excitation period of three base cycles (a table with a weaker first cycle, the chipped tooth's
    # caricature; dead zone: events located): the watch reads every base period (BatchMap.advance_periods),
    # blocks of whole excitation periods, samples on the section's phase
    from casgear.solve.examples import table_oscillator

    s = table_oscillator(period_cycles=3)
    om = np.linspace(0.7, 0.9, 6)
    kw = dict(workers=1, transient=AutoTransient(max=240), samples=40, lyapunov=True, section=section,
              x0=[0.0, 0.0])
    a = sweep(s, {"omega": om}, kernel="scalar", **kw)
    b = sweep(s, {"omega": om}, kernel="batch", **kw)
    assert b.meta["sweep"]["kernel_used"] == "batch"
    n_per, worst = _compare(s, a, b, section=section)
    assert n_per >= 3 and worst < 1.0
