"""The detectability map's statistical comparison where the healthy motion has no stable orbit
(``detectability_map(chaos_windows=W)``, issue 21 item 4: chaos changes the indicators; does the chip?).

Oracles: where the motion is periodic the windows must give the exact orbits' indicators (Newton's
orbits, an independent computation); a chip without effect (depth 0) must change nothing, exactly; a chip
of almost no effect (0.02 mm) on chaotic motions must not be detected (the null); transients and drifts must
be recognised; the table's columns must follow their stated rule."""
from __future__ import annotations

import numpy as np
import pytest

from casgear.diagnosis import detectability_map, maps
from casgear.errors import InputError


def _run(values, settling=False):
    return {"values": [{"a": float(v)} for v in values], "settling": settling}


def test_windows_give_the_orbits_where_the_motion_is_periodic():
    """At Omega = 0.4, b = 2 the healthy gearbox runs on a stable period-1 orbit and the 1.5 mm chip leads it
    to a stable 18-period orbit (largest multipliers ~1e-7).  Started on the healthy orbit, the windows of the
    healthy gearbox are that orbit's and the chipped gearbox's windows, after two revolutions (six orbit
    periods: the transient decays by ~1e-42), are the chipped orbit's: each window's indicators equal the
    orbits' (``point_orbits``, Newton to 1e-11) to 1e-9 relative (measured 6e-13; an 8th moment amplifies a
    relative error of the record at most ~8 times), the change of the means is the orbits' change, the
    windows' scatter and the null replicas' change are round-off, the runs are stationary.  So ``detected``
    follows the orbits' change: FM4 (+490 %), M6A, M8A and ER (+100 %) detected, RMS (-0.02 %) not.  Each
    gearbox runs at its own parameters: a first version gave the chipped gearbox the healthy one's mean mesh
    stiffness (its damping), 2.6e-3 off in M8A."""
    from casgear.diagnosis.condition import indicator_values
    from casgear.diagnosis.sensor import sensor_signal
    from casgear.spec import load_model

    s0 = maps.built(load_model("paper-fault", ["fault.depth_mm=0"]))
    s1 = maps.built(load_model("paper-fault", ["fault.depth_mm=1.5"]))
    pt = {"omega": 0.4, "backlash": 2.0}
    orbits, how = maps.point_orbits(s0, s1, pt)
    h, f = orbits["healthy"], orbits["faulty"]
    assert how == "the healthy orbit" and h.stable and f.stable
    assert abs(f.max_multiplier) < 1e-3
    rec = {"ok": False, "stable": False, "motion_values": {"rms": 1.0}, "x_end": h.x0, "cycle_end": int(h.cycle0)}
    maps._motion_windows([s0, s1], [(0, h.x0, int(h.cycle0), pt)], [rec], {}, 8)
    hv, fv = indicator_values(sensor_signal(s0, h)), indicator_values(sensor_signal(s1, f))
    hw, fw = rec["motion_windows"], rec["chaos"][1]
    assert len(hw["values"]) == 8 and len(fw["values"]) == 8 and set(rec["chaos"]) == {1}
    assert not hw["settling"] and not fw["settling"] and len(rec["null_windows"]) == maps.CHAOS_REPLICAS
    detected = set()
    for n in hv:
        for w in hw["values"]:
            assert w[n] == pytest.approx(hv[n], rel=1e-9), n
        for w in fw["values"]:
            assert w[n] == pytest.approx(fv[n], rel=1e-9), n
        hm, fm, change, se, null, det, steady = maps._simulated_change(hw, fw, n, 0.1, rec["null_windows"])
        assert steady is True, n
        assert hm == pytest.approx(hv[n], rel=1e-9) and fm == pytest.approx(fv[n], rel=1e-9)
        assert change == pytest.approx((fv[n] - hv[n]) / abs(hv[n]), rel=1e-6, abs=1e-9), n
        assert se < 1e-9 * max(1.0, abs(change)) and null < 1e-9, n     # a stable orbit: the perturbation decays
        assert det == (abs((fv[n] - hv[n]) / hv[n]) >= 0.1), n
        if det:
            detected.add(n)
    assert detected == {"fm4", "m6a", "m8a", "er"}


def test_window_statistics_and_the_detection_rule():
    # _window_stats: the mean and the standard error of the mean
    ws = [{"a": 1.0}, {"a": 2.0}, {"a": 3.0}, {"a": 6.0}]
    m, se, k = maps._window_stats(ws, "a")
    assert (m, k) == (3.0, 4) and se == pytest.approx(np.std([1, 2, 3, 6], ddof=1) / 2, rel=1e-15)
    assert np.isnan(maps._window_stats(ws[:1], "a")[0])                    # one window: no scatter
    assert np.isnan(maps._window_stats(ws + [{"a": np.nan}], "a")[0])
    assert np.isnan(maps._window_stats(ws + [{}], "a")[0])
    # _simulated_change: the threshold, the windows' standard errors, the null replicas
    base = [10.0 + e for e in (-0.1, 0.1) * 4]                             # mean 10, 8 windows
    healthy = _run(base)
    se_h = maps._window_stats(healthy["values"], "a")[1]
    for shift, want in ((0.5, False), (2.0, True), (0.9, False)):           # 5 %, 20 %, 9 %
        faulty = _run([v + shift for v in base])
        hm, fm, change, se, null, det, steady = maps._simulated_change(healthy, faulty, "a", 0.1)
        assert change == pytest.approx(shift / 10.0, rel=1e-12) and steady is True and np.isnan(null)
        assert se == pytest.approx(np.hypot(se_h, se_h) / 10.0, rel=1e-12)
        assert det is want
    faulty = _run([v + 2.0 for v in base])                                  # +20 %, far beyond the windows' scatter
    # two healthy runs whose means differ by 6 %: a 20 % change is less than 4 null changes -> not detected
    nulls = [_run([v + 0.6 for v in base]), _run([v - 0.6 for v in base])]
    _, _, change, _, null, det, steady = maps._simulated_change(healthy, faulty, "a", 0.1, nulls)
    assert null == pytest.approx(0.06, rel=1e-12) and change < maps.CHAOS_SIGMAS * null and det is False
    nulls = [_run([v + 0.01 for v in base]), _run([v - 0.01 for v in base])]   # the null 0.1 %: detected
    assert maps._simulated_change(healthy, faulty, "a", 0.1, nulls)[5] is True
    # 20 % but within the windows' own scatter: not detected
    noisy = [10.0 + e for e in (-5.0, 5.0) * 4]
    _, _, change, se, _, det, _ = maps._simulated_change(_run(noisy), _run([v + 2.0 for v in noisy]), "a", 0.1)
    assert change == pytest.approx(0.2) and 0.2 < maps.CHAOS_SIGMAS * se and det is False
    # unknown: no chipped windows; not stationary: a run settling onto an orbit, or drifting
    assert maps._simulated_change(_run(noisy), _run([]), "a", 0.1)[5] is None
    r = maps._simulated_change(healthy, _run([v + 2.0 for v in base], settling=True), "a", 0.1)
    assert r[6] is False and r[5] is None
    drifting = _run([11.89, 8.63, 7.06, 6.19, 6.18, 6.18, 6.18, 6.18])      # the review's transient onto an orbit
    r = maps._simulated_change(drifting, faulty, "a", 0.1)
    assert r[6] is False and r[5] is None


def test_a_drift_is_told_from_a_stationary_scatter():
    rng = np.random.default_rng(7)
    w = lambda v: [{"a": float(x)} for x in v]                            # noqa: E731
    assert maps._drifts(w([11.89, 8.63, 7.06, 6.19, 6.18, 6.18, 6.18, 6.18]), "a")
    assert maps._drifts(w(np.linspace(1.0, 2.0, 8)), "a")                  # a steady trend
    assert not maps._drifts(w([5.0] * 8), "a")                             # periodic, all windows equal
    assert not maps._drifts(w([4.0, 6.0] * 4), "a")                        # two phases alternating
    assert maps._drifts(w([5.0] * 4 + [5.1] * 4), "a")                      # no scatter, a step
    assert maps._drifts(w([6.2] * 5 + [10.0, 8.0, 12.0]), "a")              # leaving a settled value
    assert not maps._drifts(w(10 + rng.normal(size=8)), "a")               # 4.4 sigma: P ~ 1e-3; this seed 0.4
    assert not maps._drifts(w([1.0, 2.0, 3.0]), "a")                       # too few for halves


def test_a_run_that_settles_approaches_or_leaves_an_orbit_is_not_stationary():
    """``_settling`` on constructed runs (432 states, the 8 windows of the map): an orbit everywhere and chaos
    everywhere are stationary; settling onto an orbit, a slow approach (the second review's Omega 1.0354:
    recurrence 1e-5 at the start, 1e-9 later), and leaving an orbit are not."""
    rng = np.random.default_rng(11)
    orbit = np.vstack([rng.normal(size=(6, 5))] * 72)                    # period 6, 432 states
    chaos = rng.normal(size=(432, 5))
    t = np.arange(432)[:, None]
    assert not maps._settling(orbit) and not maps._settling(chaos)
    onto = np.vstack([chaos[:150], orbit[150:]])
    assert maps._settling(onto)
    slow = orbit + 1e-4 * 0.97 ** t * np.array([1.0, 0, 0, 0, 0])     # 1e-4 .. 2e-10: an approach
    assert maps._settling(slow)
    leave = np.vstack([orbit[:290], chaos[290:]])
    assert maps._settling(leave)
    assert not maps._settling(orbit[:6])                               # too short to judge


@pytest.fixture(scope="module")
def chaotic_map():
    """Omega 1.2 (chaotic at b = 2 over 1.15..1.6: docs/diagnosis.md) with a chip of depth 0, 0.02 and
    2.5 mm, 8 windows."""
    return detectability_map("paper-health", "paper-fault", omega=[1.2], depths_mm=[0.0, 0.02, 2.5], backlash=2.0,
                             chaos_windows=8, workers=1)


def test_a_chip_without_effect_changes_nothing_on_a_chaotic_motion(chaotic_map):
    """Depth 0 as a severity is the healthy gearbox itself: its windows start at the same cycle from the same
    state as the healthy ones, so the change of the means is exactly zero, while the windows of the chaotic
    motion and the null replicas scatter.  A first design started the healthy windows one revolution earlier
    than the chipped ones: on a periodic motion of another period that read a phase difference (e.g. 5 % in ER
    at Omega 0.904, period 5) as a chip's change."""
    t = chaotic_map.table
    assert (chaotic_map.points.healthy_motion == "simulated").all()
    zero = t[t.depth_mm == 0.0]
    assert (zero.change_simulated == 0.0).all() and (zero.faulty_simulated == zero.healthy_windows).all()
    assert (zero.change_simulated_se > 1e-3).all() and (zero.change_null > 1e-3).all()   # chaos: runs differ
    assert not zero.detected_simulated.fillna(False).astype(bool).any()
    assert chaotic_map.settings["chaos_windows"] == 8


def test_a_chip_of_no_effect_is_not_detected_on_a_chaotic_motion(chaotic_map):
    """The null: a 0.02 mm chip barely changes the gearbox, but its chaotic run differs from the healthy one
    as two runs of one chaotic motion do.  It must not be detected.  Before the null replicas it was, at 8 of
    230 cells of Omega 0.69-1.10 (5-7 standard errors of the windows, where the windows of an intermittent
    motion are correlated over several revolutions); with them, none.  A second review replayed Omega 1.2
    sixty times with the start moved at round-off: the 0.02 mm chip passed the two-replica null test in 7
    (ratios 4-8), stopped by the windows' scatter; with six replicas and the t quantile (6.0 null changes) the
    null alone has a ~1e-3 chance per indicator.  Only the verdict is asserted (a statistic of a chaotic
    motion otherwise)."""
    t = chaotic_map.table
    tiny = t[t.depth_mm == 0.02]
    assert tiny.windows_stationary.notna().all()
    assert not tiny.detected_simulated.fillna(False).astype(bool).any()


def test_the_chaotic_columns_follow_their_rule(chaotic_map):
    t = chaotic_map.table[chaotic_map.table.depth_mm == 2.5]
    assert np.isfinite(t.change_simulated).all() and t.windows_stationary.notna().all()
    steady = t.windows_stationary.astype(bool)
    assert t[~steady].detected_simulated.isna().all() and t[steady].detected_simulated.notna().all()
    c, se, null = t.change_simulated.abs(), t.change_simulated_se, t.change_null
    want = (c >= 0.1) & (c >= maps.CHAOS_SIGMAS * se) & (c >= maps.CHAOS_SIGMAS * null)
    assert (t[steady].detected_simulated.astype(bool) == want[steady]).all()
    rel = (t.faulty_simulated - t.healthy_windows) / t.healthy_windows.abs()
    assert np.allclose(rel, t.change_simulated, rtol=1e-12, atol=0)
    # no orbit pair: the orbit columns stay empty; masked is known from the stationary windows (a period-1
    # baseline exists at 1.2): the healthy motion's own change (the windows' mean) against the chip's
    assert t.change.isna().all() and not t.detected.any()
    assert t[steady].masked.notna().all()
    own = (t.healthy_windows - t.period1).abs()
    chip = (t.faulty_simulated - t.healthy_windows).abs()
    one = (t.healthy_simulated - t.period1).abs()
    want_m = (np.maximum(own, one) > np.maximum(chip, maps.MASKED_FLOOR * t.period1.abs()))
    assert (t[steady].masked.astype(bool) == want_m[steady]).all()


def test_chaos_windows_change_no_other_column():
    """The review found that the windows' mean had replaced the one-revolution value of the healthy motion, so
    ``chaos_windows`` moved ``bifurcation_change`` and ``false_alarm`` (50 of 480 rows): now only the new columns
    and ``masked`` (unknown before, known where the windows are stationary) differ."""
    kw = dict(omega=[0.5, 1.2], depths_mm=[1.5], backlash=2.0, indicators=["fm4", "rms", "er"], workers=1)
    off = detectability_map("paper-health", "paper-fault", **kw)
    on = detectability_map("paper-health", "paper-fault", chaos_windows=8, **kw)
    new = ["healthy_windows", "faulty_simulated", "change_simulated", "change_simulated_se", "change_null",
           "windows_stationary", "detected_simulated"]
    assert off.table[new].isna().all().all()
    assert str(off.table.detected_simulated.dtype) == "boolean" and str(off.table.windows_stationary.dtype) == "boolean"
    orbit = (on.table.healthy_motion == "orbit").to_numpy()
    assert orbit.any() and (~orbit).any()                            # 0.5 an orbit, 1.2 chaos (simulated)
    assert on.table[orbit][new].isna().all().all()
    assert off.table.drop(columns=new + ["masked"]).equals(on.table.drop(columns=new + ["masked"]))
    assert off.table[orbit].masked.equals(on.table[orbit].masked)
    assert off.table[~orbit].masked.isna().all()
    assert on.table[~orbit].windows_stationary.notna().all()


@pytest.mark.parametrize("bad", [1, 3, 7, -1, True, 8.5, "8"])
def test_chaos_windows_refused(bad):
    with pytest.raises(InputError, match="chaos_windows"):
        detectability_map("paper-health", "paper-fault", omega=[0.5], depths_mm=[1.0], backlash=2.0,
                          chaos_windows=bad, workers=1)


def test_the_progress_bar_counts_the_windows(capsys):
    # 3 values x (period 1, depth 0, one severity) cells, and at the two values without a stable orbit
    # (1.2 and 1.3, chaos) the windows of two gearboxes and the null replicas each: 9 + 2 (2 + 2)
    m = detectability_map("paper-health", "paper-fault", omega=[0.5, 1.2, 1.3], depths_mm=[1.5], backlash=2.0,
                          indicators=["fm4"], chaos_windows=8, workers=1, show_progress=True)
    assert (m.points.healthy_motion == "simulated").sum() == 2
    want = 9 + 2 * (2 + maps.CHAOS_REPLICAS)
    last = [seg for seg in capsys.readouterr().err.replace("\r", "\n").split("\n") if "detectability map" in seg][-1]
    assert f"{want}/{want}" in last                            # the total grew from 9 as the windows were found


def test_the_windows_on_the_worker_pool_give_the_serial_table(chaotic_map):
    # every windows task on the worker that holds its gearbox: the same values as in one process
    pooled = detectability_map("paper-health", "paper-fault", omega=[1.2], depths_mm=[0.0, 0.02, 2.5], backlash=2.0,
                               chaos_windows=8, workers=2)
    assert pooled.table.equals(chaotic_map.table) and pooled.points.equals(chaotic_map.points)
