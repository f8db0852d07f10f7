"""Basins of attraction and basin fractions (casgear.dynamics.basins) against an independent brute force.

Oracle: the hardening Duffing oscillator x'' + 0.1 x' + x + x^3 = 0.3 cos(1.6 tau), inside its hysteresis
band (a small and a large period-1 orbit coexist), integrated here by a plain numpy RK4 (64 steps per
period, a fixed 120-period transient: the multipliers' modulus is 0.82, 0.82^120 ~ 5e-11 of any start's
distance to its orbit is left, far below the 1.3 between the two orbits) over the same initial
conditions; each end state is given to the orbit it lands on.  The basin boundary is a smooth curve at this
forcing, so the two labelings may differ only within a cell or two of it (the two RK4 maps differ by their
discretisation error, which decides only starts on the boundary).  Periodic attractors are checked against
find_orbit started from the oracle's end state (1e-8) and against Liouville's formula for the multipliers
(|mu_1 mu_2| = exp(-delta T), closed form).
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from casgear.dynamics import basin_fractions, basins
from casgear.errors import InputError
from casgear.model.examples import duffing
from casgear.model.system import System
from casgear.orbits import find_orbit

DELTA, F, W = 0.1, 0.3, 1.6
BOX = {"x": (-3.0, 3.0), "v": (-3.0, 3.0)}


def _rk4_duffing(x, v, *, delta=DELTA, alpha=1.0, beta=1.0, gamma=F, omega=W, periods=120, steps=64,
                 escape=1e3):
    """Own brute force: numpy RK4 over arrays of starts at tau = 0; NaN once |x| or |v| passes ``escape``."""
    x, v = np.array(x, dtype=float), np.array(v, dtype=float)
    h = 2 * np.pi / omega / steps

    def f(t, x, v):
        return v, -delta * v - alpha * x - beta * x ** 3 + gamma * np.cos(omega * t)

    with np.errstate(over="ignore", invalid="ignore"):
        for n in range(periods * steps):
            t = n * h
            a1, b1 = f(t, x, v)
            a2, b2 = f(t + h / 2, x + h / 2 * a1, v + h / 2 * b1)
            a3, b3 = f(t + h / 2, x + h / 2 * a2, v + h / 2 * b2)
            a4, b4 = f(t + h, x + h * a3, v + h * b3)
            x = x + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
            v = v + h / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
            gone = ~(np.abs(x) < escape) | ~(np.abs(v) < escape)
            x, v = np.where(gone, np.nan, x), np.where(gone, np.nan, v)
    return x, v


def _nearest(points_by_label: dict[int, np.ndarray], X: np.ndarray) -> np.ndarray:
    """Label of the attractor point nearest each row of X (-2 for NaN rows)."""
    labs, pts = zip(*[(k, P) for k, P in points_by_label.items()])
    d = np.stack([np.min(np.max(np.abs(X[:, None, :] - P[None]), axis=-1), axis=1) for P in pts], axis=1)
    out = np.asarray(labs)[np.argmin(np.nan_to_num(d, nan=np.inf), axis=1)]
    return np.where(np.all(np.isfinite(X), axis=1), out, -2)


def _near_boundary(ref: np.ndarray, i: int, j: int, lab: int, reach: int = 2) -> bool:
    win = ref[max(0, i - reach):i + reach + 1, max(0, j - reach):j + reach + 1]
    return bool(np.any(win == lab))


@pytest.fixture(scope="module")
def system():
    return duffing(delta=DELTA, alpha=1.0, beta=1.0, gamma=F, omega=W)


@pytest.fixture(scope="module")
def grid_result(system):
    return basins(system, None, {"x": (*BOX["x"], 30), "v": (*BOX["v"], 30)}, base=[0.0, 0.0],
                  find_orbit=find_orbit)


@pytest.fixture(scope="module")
def oracle(grid_result):
    X, V = np.meshgrid(grid_result.axes["x"], grid_result.axes["v"], indexing="ij")
    xe, ve = _rk4_duffing(X.ravel(), V.ravel())
    return np.column_stack([xe, ve])


def test_two_period1_attractors_with_exact_orbits(system, grid_result, oracle):
    b = grid_result
    assert [a.kind for a in b.attractors] == ["period-1 (mesh)"] * 2
    T = 2 * np.pi / W
    amps = sorted(float(np.hypot(a.points[0, 0], a.points[0, 1] / W)) for a in b.attractors)
    assert amps[0] < 0.5 < 1.0 < amps[1]  # the small and the large orbit of the hysteresis band
    for a in b.attractors:
        assert a.orbit is not None and a.orbit.ok
        assert a.stable
        mu = np.abs(a.orbit.multipliers)
        # Liouville: det M = exp(-delta T) for the flow; the RK4 map's determinant differs per step by
        # O((|lambda| h)^5 / 5!), |lambda| <= 3 on these orbits, h = T / 256: 256 * 0.046^5 / 120 ~ 4e-7
        assert np.prod(mu) == pytest.approx(math.exp(-DELTA * T), rel=1e-6)
        # find_orbit from the oracle's end state that landed on this attractor: the same orbit
        near = np.max(np.abs(oracle - a.points[0]), axis=1)
        seed = oracle[int(np.nanargmin(near))]
        ref = find_orbit(system, None, x0=seed)
        assert ref.ok
        assert np.max(np.abs(ref.x0 - a.orbit.x0)) <= 1e-8
        np.testing.assert_allclose(a.points[0], a.orbit.x0, atol=1e-12)


def test_labels_agree_with_brute_force_except_at_the_boundary(grid_result, oracle):
    b = grid_result
    ref = _nearest({a.id: a.points for a in b.attractors}, oracle).reshape(b.labels.shape)
    assert not np.any(b.labels < 0) and not np.any(ref < 0)
    bad = np.argwhere(b.labels != ref)
    assert len(bad) <= 0.03 * b.labels.size
    for i, j in bad:  # every disagreement sits next to the other basin
        assert _near_boundary(ref, i, j, b.labels[i, j]), (i, j)
    for a in b.attractors:
        f_ref = float(np.mean(ref == a.id))
        assert abs(a.fraction - f_ref) <= 3 * a.stderr
        assert a.count == int(np.sum(b.labels == a.id))
    assert sum(a.fraction for a in b.attractors) == pytest.approx(1.0)


def test_most_starts_stop_early(grid_result):
    # recurrence, not a fixed transient: the brute force above needs 200 periods for every start
    assert np.median(grid_result.periods) <= 48
    assert grid_result.periods.max() < 600


def test_fractions_within_their_standard_error(system, grid_result):
    fr = basin_fractions(system, None, samples=300, box=BOX, seed=7, base=[0.0, 0.0])
    S = fr.samples
    # the oracle on the same starts and on a fine grid (the area fraction: its own error ~ the boundary
    # cells, 2 % of them, far below 3 se = 8 %), in one run of the brute force
    g = np.linspace(-3, 3, 50)
    X, V = np.meshgrid(g, g, indexing="ij")
    xe, ve = _rk4_duffing(np.concatenate([S[:, 0], X.ravel()]), np.concatenate([S[:, 1], V.ravel()]))
    lab = _nearest({a.id: a.points for a in fr.attractors}, np.column_stack([xe, ve]))
    ref, area = lab[:300], lab[300:]
    assert np.mean(ref != fr.labels) <= 0.03
    for a in fr.attractors:
        assert a.stderr == pytest.approx(math.sqrt(a.fraction * (1 - a.fraction) / 300))
        assert abs(a.fraction - float(np.mean(area == a.id))) <= 3 * a.stderr
    assert fr.undecided == (0.0, 0.0) and fr.diverged == (0.0, 0.0)
    df = fr.frame()
    assert set(df["kind"]) == {"period-1 (mesh)", "undecided", "diverged"}


def test_diverging_region_is_labelled_minus_two():
    # softening Duffing (escape from a potential well): inside the well a period-1 orbit, outside blow-up
    sysd = duffing(delta=0.1, alpha=1.0, beta=-1.0, gamma=0.05, omega=1.0)
    b = basins(sysd, None, {"x": (-1.5, 1.5, 21), "v": (-1.5, 1.5, 21)}, base=[0.0, 0.0], find_orbit=find_orbit)
    assert len(b.attractors) == 1 and b.attractors[0].kind == "period-1 (mesh)" and b.attractors[0].stable
    X, V = np.meshgrid(b.axes["x"], b.axes["v"], indexing="ij")
    xe, ve = _rk4_duffing(X.ravel(), V.ravel(), alpha=1.0, beta=-1.0, gamma=0.05, omega=1.0, periods=60)
    ref = np.where(np.isfinite(xe), 0, -2).reshape(b.labels.shape)
    assert 0.2 < np.mean(ref == -2) < 0.9  # both regions are there
    assert np.all(b.labels[b.labels != ref] >= -2)
    bad = np.argwhere(b.labels != ref)
    assert len(bad) <= 0.03 * b.labels.size
    for i, j in bad:
        assert _near_boundary(ref, i, j, b.labels[i, j]), (i, j)
    assert b.fractions.get(-2, 0.0) == pytest.approx(np.mean(ref == -2), abs=0.03)
    assert b.frame().query("label == -2")["kind"].eq("diverged").all()


def _two_duffings() -> System:
    """Two uncoupled copies of the oracle oscillator: four states, four product attractors."""
    x = ca.SX.sym("x", 4)
    t = ca.SX.sym("tau")
    p = ca.SX.sym("p", 1)

    def acc(y, v):
        return -DELTA * v - y - y ** 3 + F * ca.cos(p[0] * t)

    rhs = ca.vertcat(x[1], acc(x[0], x[1]), x[3], acc(x[2], x[3]))
    return System.from_ode("two_duffings", x, rhs, p=p, tau=t, states=("x1", "v1", "x2", "v2"),
                           params=("omega",), defaults=[W], period=2 * ca.pi / p[0])


def test_fractions_in_four_dimensions_are_products(grid_result):
    sys4 = _two_duffings()
    fr = basin_fractions(sys4, None, samples=150, seed=3, base=np.zeros(4),
                         box={"x1": BOX["x"], "v1": BOX["v"], "x2": BOX["x"], "v2": BOX["v"]})
    assert len(fr.attractors) == 4 and all(a.kind == "period-1 (mesh)" for a in fr.attractors)
    # each 4-D start reaches the pair of the attractors its two halves reach in 2-D (same map, exact split)
    S = fr.samples
    pts = {a.id: a.points for a in grid_result.attractors}
    n = len(S)
    xe, ve = _rk4_duffing(np.concatenate([S[:, 0], S[:, 2]]), np.concatenate([S[:, 1], S[:, 3]]))
    lab = _nearest(pts, np.column_stack([xe, ve]))
    l1, l2 = lab[:n], lab[n:]
    pair = {}
    for a in fr.attractors:
        i = int(_nearest(pts, a.points[:, :2])[0])
        j = int(_nearest(pts, a.points[:, 2:])[0])
        pair[a.id] = (i, j)
    got = np.array([pair[int(k)] for k in fr.labels])
    assert np.mean((got[:, 0] == l1) & (got[:, 1] == l2)) >= 0.95
    assert sum(a.fraction for a in fr.attractors) == pytest.approx(1.0)


def test_frame_and_save_with_provenance(grid_result, tmp_path):
    from casgear.io import read_table

    b = grid_result
    df = b.frame()
    assert len(df) == b.labels.size and list(df.columns[:2]) == ["x", "v"]
    assert df.loc[(df.x == b.axes["x"][3]) & (df.v == b.axes["v"][5]), "label"].item() == b.labels[3, 5]
    out = b.save(tmp_path / "basin")
    t, meta = read_table(out / "basins.parquet")
    assert t["label"].to_numpy().tolist() == b.labels.ravel().tolist()
    assert meta["model"] == "duffing" and meta["analysis"] == "basins" and "git_revision" in meta
    att, _ = read_table(out / "attractors.parquet")
    assert att["stable"].all() and (att["max_abs_multiplier"] < 1).all()
    pts, _ = read_table(out / "attractor_points.parquet")
    assert set(pts["attractor"]) == {0, 1}


@pytest.mark.parametrize("kw, words", [
    ({"grid": {"q": (0, 1, 5), "v": (0, 1, 5)}}, ["grid", "'q'", "states"]),
    ({"grid": {"x": (0, 1, 1), "v": (0, 1, 5)}}, ["grid['x']", "n = 1", ">= 2"]),
    ({"grid": {"x": (1, 0, 5), "v": (0, 1, 5)}}, ["grid['x']", "lo < hi"]),
    ({"grid": {"x": (0, 1, 5)}}, ["grid", "two or three"]),
    ({"grid": {"x": (0, 1, 5), "v": (0, 1, 5)}, "cell": -1}, ["cell = -1"]),
    ({"grid": {"x": (0, 1, 5), "v": (0, 1, 5)}, "base": [0.0]}, ["base", "2"]),
])
def test_bad_input_is_named(system, kw, words):
    with pytest.raises(InputError) as e:
        basins(system, None, **kw)
    for w in words:
        assert w in str(e.value)


def test_bad_fraction_input_is_named(system):
    with pytest.raises(InputError, match=r"box\['x'\]"):
        basin_fractions(system, None, samples=10, box={"x": (1, 1)})
    with pytest.raises(InputError, match="samples = 0"):
        basin_fractions(system, None, samples=0, box=BOX)


def test_basin_figure(grid_result, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from casgear.plots import plot_basins, save_figure

    fig = plot_basins(grid_result)
    texts = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert len(texts) == 2 and all("period-1 (mesh)" in t for t in texts)
    assert sum(float(t.split(", ")[-1].rstrip(" %")) for t in texts) == pytest.approx(100.0, abs=0.2)
    path = save_figure(fig, tmp_path / "basins.png")
    assert path.stat().st_size > 10_000


def test_workers_and_resume_give_the_same_labels(system, tmp_path):
    grid = {"x": (-3.0, 3.0, 16), "v": (-3.0, 3.0, 16)}
    one = basins(system, None, grid, base=[0.0, 0.0], chunk_size=64, out=tmp_path / "a")
    two = basins(system, None, grid, base=[0.0, 0.0], chunk_size=64, workers=2)
    np.testing.assert_array_equal(one.labels, two.labels)
    assert [a.kind for a in one.attractors] == [a.kind for a in two.attractors]
    chunks = sorted((tmp_path / "a" / "chunks").glob("chunk_*.json"))
    assert len(chunks) == 4
    for f in chunks[2:]:  # an interrupted run: two chunks missing
        f.unlink()
    again = basins(system, None, grid, base=[0.0, 0.0], chunk_size=64, out=tmp_path / "a", resume=True)
    np.testing.assert_array_equal(one.labels, again.labels)
    with pytest.raises(InputError, match="different basins run"):
        basins(system, {"omega": 1.5}, grid, base=[0.0, 0.0], chunk_size=64, out=tmp_path / "a", resume=True)


def test_corrupt_checkpoint_is_named_and_recomputed(system, tmp_path):
    """A truncated chunk checkpoint: a warning naming the file, the chunk computed again, the same labels."""
    grid = {"x": (-3.0, 3.0, 12), "v": (-3.0, 3.0, 12)}
    one = basins(system, None, grid, base=[0.0, 0.0], chunk_size=48, out=tmp_path / "a")
    bad = sorted((tmp_path / "a" / "chunks").glob("chunk_*.json"))[1]
    bad.write_text(bad.read_text()[: 40])
    with pytest.warns(RuntimeWarning, match=rf"{bad.name}: unreadable checkpoint .*chunk 1 is computed again"):
        again = basins(system, None, grid, base=[0.0, 0.0], chunk_size=48, out=tmp_path / "a", resume=True)
    np.testing.assert_array_equal(one.labels, again.labels)
    assert bad.exists() and bad.read_text().startswith("{")      # written again, whole


def test_continuation_matches_attractors_along_omega(system):
    from casgear.dynamics import attractor_continuation

    # below the band only the large orbit, in it both, above it only the small one (steps of 0.1 move the
    # section points by less than the matching distance: the same id all along each orbit)
    vals = np.round(np.linspace(1.3, 1.9, 7), 10)
    df = attractor_continuation(system, "omega", vals, samples=40, box=BOX, seed=2, base=[0.0, 0.0])
    att = df[df["attractor"] >= 0]
    per = {round(k, 6): v for k, v in att.groupby("omega")["attractor"].apply(list).to_dict().items()}
    assert len(per[1.3]) == 1 and len(per[1.6]) == 2 and len(per[1.9]) == 1
    big, small = per[1.3][0], per[1.9][0]
    assert big != small and set(per[1.6]) == {big, small}
    assert set(att["attractor"]) == {big, small}  # nothing re-numbered on the way
    for v, g in df.groupby("omega"):
        assert g["fraction"].sum() == pytest.approx(1.0)


def _uncertain_fraction(labels: np.ndarray, k: int) -> float:
    """Share of grid neighbours k cells apart (both directions) with different labels: f(eps = k h)."""
    d = np.concatenate([(labels[k:, :] != labels[:-k, :]).ravel(), (labels[:, k:] != labels[:, :-k]).ravel()])
    return float(d.mean())


def _uncertainty_exponent(labels: np.ndarray) -> float:
    """alpha in f(eps) ~ eps^alpha (Grebogi, McDonald, Ott & Yorke 1983): 1 for a smooth basin boundary
    in the plane (f is then the boundary's length times eps), 2 - D below 1 for a fractal one of
    box-counting dimension D."""
    ks = np.array([1, 2, 4])
    f = np.array([_uncertain_fraction(labels, k) for k in ks])
    return float(np.polyfit(np.log(ks), np.log(f), 1)[0])


@pytest.mark.parametrize("delta, gamma, smooth", [(0.25, 0.1, True), (0.15, 0.15, False)])
def test_fractal_boundary_by_the_uncertainty_exponent(delta, gamma, smooth):
    # the double-well Duffing x'' + delta x' - x + x^3 = gamma cos(tau): two period-1 orbits, one per well.
    # At delta = 0.25, gamma = 0.1 their basins are separated by smooth curves (alpha ~ 1); at delta = 0.15,
    # gamma = 0.15 they interleave in ever thinner strips (Moon & Li 1985): alpha measured 0.18 on this grid.
    s = duffing(delta=delta, alpha=-1.0, beta=1.0, gamma=gamma, omega=1.0)
    b = basins(s, None, {"x": (-2.0, 2.0, 60), "v": (-2.0, 2.0, 60)}, base=[0.0, 0.0], find_orbit=find_orbit)
    assert len(b.attractors) == 2 and all(a.kind == "period-1 (mesh)" and a.stable for a in b.attractors)
    assert np.all(b.labels >= 0)
    # the brute force on the same grid (150 periods: the multipliers' modulus exp(-delta pi) <= 0.63), its
    # own labels, its own exponent
    X, V = np.meshgrid(b.axes["x"], b.axes["v"], indexing="ij")
    xe, ve = _rk4_duffing(X.ravel(), V.ravel(), delta=delta, alpha=-1.0, beta=1.0, gamma=gamma, omega=1.0,
                          periods=150)
    ref = _nearest({a.id: a.points for a in b.attractors}, np.column_stack([xe, ve])).reshape(b.labels.shape)
    a_ours, a_ref = _uncertainty_exponent(b.labels), _uncertainty_exponent(ref)
    assert abs(a_ours - a_ref) < 0.1
    if smooth:
        assert a_ours > 0.75 and a_ref > 0.75
        assert np.mean(ref != b.labels) <= 0.01
    else:  # labels may differ anywhere near the boundary -- and the boundary is everywhere: compare statistics
        assert a_ours < 0.4 and a_ref < 0.4
    for a in b.attractors:
        assert abs(a.fraction - float(np.mean(ref == a.id))) <= 0.05


def test_a_chaotic_attractor_becomes_a_cloud():
    # Ueda's oscillator x'' + 0.05 x' + x^3 = 7.5 cos(tau): one chaotic attractor takes every start.  The
    # first lanes run to max_periods and classify as chaotic; the cloud's cells then stop the later starts.
    from casgear.model.examples import ueda

    s = ueda()
    b = basins(s, None, {"x": (-4.0, 4.0, 10), "v": (-6.0, 6.0, 10)}, base=[0.0, 0.0], max_periods=150,
               cloud_samples=100, lanes=16)
    assert [a.kind for a in b.attractors] == ["chaotic"] and b.attractors[0].orbit is None
    assert np.all(b.labels == 0)
    assert np.median(b.periods) < 150  # most starts stopped at the cloud's cells
    # the cloud against brute-force trajectories of the same attractor: per-state quantiles.  The reference is
    # 20 starts x 200 section points, not one trajectory of 100: a chaotic trajectory's samples differ from
    # machine to machine at round-off, and a quantile's sampling error ~ sqrt(q (1 - q) / n_eff) / density
    # left one trajectory's reference within 0.24 of the 0.25 bound over 60 starts moved by 1e-12 (the
    # twelfth session's review); with 4000 points the worst of 30 such runs was 0.11
    rng = np.random.default_rng(7)
    x, v = rng.uniform(-4.0, 4.0, 20), rng.uniform(-6.0, 6.0, 20)
    pts = []
    x, v = _rk4_duffing(x, v, delta=0.05, alpha=0.0, beta=1.0, gamma=7.5, omega=1.0, periods=100)
    for _ in range(200):
        x, v = _rk4_duffing(x, v, delta=0.05, alpha=0.0, beta=1.0, gamma=7.5, omega=1.0, periods=1, steps=256)
        pts.extend(zip(x, v))
    P, C = np.array(pts), b.attractors[0].points
    size = np.ptp(P, axis=0)
    for q in (10, 50, 90):
        assert np.all(np.abs(np.percentile(C, q, axis=0) - np.percentile(P, q, axis=0)) <= 0.25 * size)


def test_gearbox_fractions_over_all_eight_states():
    # the healthy gearbox at b = 2, Omega = 0.5: two stable period-1 orbits coexist (continuation:
    # 0.4399 < Omega < 0.5349); starts drawn in all 8 states around the static deflection
    import warnings

    from casgear import load_model
    from casgear.model import build_planetary
    from casgear.solve import static_state

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = build_planetary(load_model("paper-health"))
    p = s.p_vector({"omega": 0.5, "backlash": 2.0})
    xs = static_state(s, p)
    box = {name: (x - 0.5, x + 0.5) for name, x in zip(s.states, xs)}
    fr = basin_fractions(s, p, samples=40, box=box, seed=5, find_orbit=find_orbit)
    # the default map locates the contact changes (fourth order across them); so does the batch kernel
    assert fr.settings["kernel"] == "batch"
    assert fr.samples.shape == (40, 8) and np.all(np.ptp(fr.samples, axis=0) > 0.5)
    assert [a.kind for a in fr.attractors] == ["period-1 (mesh)"] * 2
    for a in fr.attractors:
        assert a.orbit.ok and a.stable and a.orbit.residual < 1e-9
        np.testing.assert_allclose(a.points[0], a.orbit.x0, atol=1e-12)
    assert np.max(np.abs(fr.attractors[0].orbit.x0 - fr.attractors[1].orbit.x0)) > 0.05  # two orbits
    assert sum(a.fraction for a in fr.attractors) + fr.undecided[0] + fr.diverged[0] == pytest.approx(1.0)
    assert fr.diverged[0] == 0.0


def test_attractors_named_after_the_stable_stretches_of_a_branch(system, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from casgear.dynamics import attractor_continuation
    from casgear.orbits import continuation
    from casgear.plots import plot_fractions, save_figure

    # the continued period-1 branch is an S: a large-amplitude stable stretch, a fold, an unstable middle,
    # a fold, the small-amplitude stable stretch; each attractor lies on one stretch
    big = find_orbit(system, {"omega": 1.3}, x0=[1.0, 0.0])
    br = continuation(big, "omega", (1.2, 2.0), label="P")
    assert [sp.kind for sp in br.special_points].count("fold") == 2
    df = attractor_continuation(system, "omega", np.round(np.linspace(1.3, 1.9, 7), 10), samples=30, box=BOX,
                                seed=4, base=[0.0, 0.0], branches=[br])
    att = df[df["attractor"] >= 0]
    assert att["branch"].str.match(r"^P/[12]$").all()
    names = {(round(v, 6), a): n for v, a, n in att[["omega", "attractor", "branch"]].itertuples(index=False)}
    a_big = att[att["omega"] == 1.3]["attractor"].item()
    a_small = att[att["omega"] == 1.9]["attractor"].item()
    assert names[(1.3, a_big)] == names[(1.6, a_big)] != names[(1.6, a_small)] == names[(1.9, a_small)]
    fig = plot_fractions(df, "omega", branches=[br])
    texts = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert any(t.endswith(names[(1.3, a_big)]) for t in texts)
    assert {t.get_text().strip() for t in fig.axes[0].texts} == {"P/1 stable", "P/2 stable"}
    save_figure(fig, tmp_path / "fractions.png")


def test_a_three_cycle_excitation_counts_in_the_fault_section():
    # period_cycles = 3 (a "fault" table over three base cycles): the section is every third base period,
    # a period-1 attractor there is a 3-base-period orbit, labelled in the fault section
    from casgear.solve.examples import table_oscillator

    s = table_oscillator(period_cycles=3)
    b = basins(s, None, {"x": (-2.0, 2.0, 6), "v": (-2.0, 2.0, 6)}, base=[0.0, 0.0], find_orbit=find_orbit)
    assert [a.kind for a in b.attractors] == ["period-1 (fault)"]
    o = b.attractors[0].orbit
    assert o.ok and o.periods == 3 and b.attractors[0].stable
    # the section point is the orbit's start, and three base periods of the map bring it back
    np.testing.assert_allclose(b.attractors[0].points[0], o.x0, atol=1e-12)
    from casgear.solve import period_map

    back = period_map(s).advance(o.x0, None, 3)[-1]
    assert np.max(np.abs(back - o.x0)) <= 1e-9


def test_three_state_grid(grid_result):
    import matplotlib

    matplotlib.use("Agg")
    from casgear.plots import plot_basins

    sys4 = _two_duffings()
    g = {"x1": (-3.0, 3.0, 5), "v1": (-3.0, 3.0, 4), "x2": (-3.0, 3.0, 3)}
    b = basins(sys4, None, g, base=np.zeros(4))
    assert b.labels.shape == (5, 4, 3) and np.all(b.labels >= 0)
    df = b.frame()
    assert list(df.columns[:3]) == ["x1", "v1", "x2"] and len(df) == 60
    row = df[(df.x1 == b.axes["x1"][2]) & (df.v1 == b.axes["v1"][1]) & (df.x2 == b.axes["x2"][0])]
    assert row["label"].item() == b.labels[2, 1, 0]
    fig = plot_basins(b)
    assert fig.axes[0].get_title().endswith(", x2 = 0")  # the middle slice


def test_a_cloud_is_filled_from_its_own_base_cycle():
    # a start undecided at max_periods becomes a cloud filled on from its state there: the state at base cycle
    # max_periods * period_cycles = 6 (excitation phase 0).  Oracle: the trajectory of that start from cycle 0
    # on the scalar period map, sampled every excitation period, must be the cloud's points row for row (the
    # fill was once continued from cycle 2, the count of excitation periods: its rows then differ by ~0.2).
    from casgear.solve import period_map
    from casgear.solve.examples import table_oscillator

    s = table_oscillator(period_cycles=3)
    b = basins(s, None, {"x": (1.0, 1.5, 2), "v": (-1.0, -0.5, 2)}, base=[0.0, 0.0], max_periods=2, batch=2)
    assert b.labels.size == 4 and [a.kind for a in b.attractors] == ["quasi-periodic"]
    pts = np.asarray(b.attractors[0].points)
    n = pts.shape[0]
    assert n > 2 * 100                              # 2 settled samples, then the fill (3 * cloud_samples)
    pm = period_map(s)
    starts = [np.array([x, v]) for x in (1.0, 1.5) for v in (-1.0, -0.5)]
    # the first start that became the cloud: its whole trajectory, every excitation period (3 base periods);
    # the batch kernel (its first rows) and the scalar map (the fill) differ by round-off, which a
    # quasi-periodic motion grows at most linearly: 1e-9 is ~1e4 x the 3e-15 measured, far below the 0.2
    # of a fill from the wrong excitation phase
    err = min(float(np.max(np.abs(pm.advance(x0, None, 3 * n, cycle0=0)[2::3] - pts))) for x0 in starts)
    assert err <= 1e-9 * (1 + float(np.max(np.abs(pts))))
