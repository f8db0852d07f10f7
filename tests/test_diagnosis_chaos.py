"""The detectability map's statistical comparison where the healthy motion has no stable orbit
(``detectability_map(chaos_windows=W)``, issue 21 item 4: chaos changes the indicators; does the chip?).

Oracles: where the motion is periodic the windows must give the exact orbits' indicators (Newton's
orbits, an independent computation); a chip without effect (depth 0) must change nothing, exactly; the
table's columns must follow their stated rule."""
from __future__ import annotations

import numpy as np
import pytest

from casgear.diagnosis import detectability_map, maps
from casgear.errors import InputError


def test_windows_give_the_orbits_where_the_motion_is_periodic():
    """At Omega = 0.4, b = 2 the healthy gearbox runs on a stable period-1 orbit and the 1.5 mm chip leads it
    to a stable 18-period orbit (largest multipliers ~1e-7).  Started on the healthy orbit, the windows of the
    healthy gearbox are that orbit's and the chipped gearbox's windows, after one revolution (three orbit
    periods: the transient decays by ~1e-21), are the chipped orbit's: each window's indicators equal the
    orbits' (``point_orbits``, Newton to 1e-11) to 1e-9 relative (measured 6e-13; an 8th moment amplifies a
    relative error of the record at most ~8 times), the change of the means is the orbits' change, and the
    windows' scatter is round-off.  So ``detected`` follows the orbits' change: FM4 (+490 %), M6A, M8A and
    ER (+100 %) detected, RMS (-0.02 %) not.  Each gearbox runs at its own parameters: a first version
    gave the chipped gearbox the healthy one's mean mesh stiffness (its damping), 2.6e-3 off in M8A."""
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
    maps._motion_windows([s0, s1], [(0, h.x0, int(h.cycle0), pt)], [rec], {}, 3)
    hv, fv = indicator_values(sensor_signal(s0, h)), indicator_values(sensor_signal(s1, f))
    assert len(rec["motion_windows"]) == 3 and len(rec["chaos"][1]) == 3 and set(rec["chaos"]) == {1}
    for n in hv:
        for w in rec["motion_windows"]:
            assert w[n] == pytest.approx(hv[n], rel=1e-9), n
        for w in rec["chaos"][1]:
            assert w[n] == pytest.approx(fv[n], rel=1e-9), n
        hm, fm, change, se, detected = maps._simulated_change(rec["motion_windows"], rec["chaos"][1], n, 0.1)
        assert hm == pytest.approx(hv[n], rel=1e-9) and fm == pytest.approx(fv[n], rel=1e-9)
        assert change == pytest.approx((fv[n] - hv[n]) / abs(hv[n]), rel=1e-6, abs=1e-9), n
        assert se < 1e-9 * max(1.0, abs(change)), n
        assert detected == (abs((fv[n] - hv[n]) / hv[n]) >= 0.1), n
    assert {n for n in hv if maps._simulated_change(rec["motion_windows"], rec["chaos"][1], n, 0.1)[4]} == \
        {"fm4", "m6a", "m8a", "er"}


def test_window_statistics_and_the_detection_rule():
    # _window_stats: the mean and the standard error of the mean; _simulated_change: the rule
    ws = [{"a": 1.0}, {"a": 2.0}, {"a": 3.0}, {"a": 6.0}]
    m, se, k = maps._window_stats(ws, "a")
    assert (m, k) == (3.0, 4) and se == pytest.approx(np.std([1, 2, 3, 6], ddof=1) / 2, rel=1e-15)
    assert np.isnan(maps._window_stats(ws[:1], "a")[0])                    # one window: no scatter
    assert np.isnan(maps._window_stats(ws + [{"a": np.nan}], "a")[0])
    assert np.isnan(maps._window_stats(ws + [{}], "a")[0])
    healthy = [{"a": 10.0 + e} for e in (-0.1, 0.1, -0.1, 0.1)]             # mean 10, se 0.1 / sqrt(4) * ...
    se_h = maps._window_stats(healthy, "a")[1]
    for shift, want in ((0.5, False), (2.0, True), (0.9, False)):           # 5 %, 20 %, 9 %
        faulty = [{"a": w["a"] + shift} for w in healthy]
        hm, fm, change, se, det = maps._simulated_change(healthy, faulty, "a", 0.1)
        assert change == pytest.approx(shift / 10.0, rel=1e-12)
        assert se == pytest.approx(np.hypot(se_h, se_h) / 10.0, rel=1e-12)
        assert det is want
    # 20 % but within the scatter: not detected (CHAOS_SIGMAS standard errors)
    noisy = [{"a": 10.0 + e} for e in (-5.0, 5.0, -5.0, 5.0)]
    faulty = [{"a": w["a"] + 2.0} for w in noisy]
    _, _, change, se, det = maps._simulated_change(noisy, faulty, "a", 0.1)
    assert change == pytest.approx(0.2) and 0.2 < maps.CHAOS_SIGMAS * se and det is False
    assert maps._simulated_change(noisy, [], "a", 0.1)[4] is None           # no chipped windows: unknown


@pytest.fixture(scope="module")
def chaotic_map():
    """Omega 1.0 (chaotic at b = 2: docs/diagnosis.md) with a chip of depth 0 and 1.5 mm, 4 windows."""
    return detectability_map("paper-health", "paper-fault", omega=[1.0], depths_mm=[0.0, 1.5], backlash=2.0,
                             indicators=["fm4", "er", "rms", "m6a"], chaos_windows=4, workers=1)


def test_a_chip_without_effect_changes_nothing_on_a_chaotic_motion(chaotic_map):
    """Depth 0 as a severity is the healthy gearbox itself: its windows start at the same cycle from the same
    state as the healthy ones, so the change of the means is exactly zero, while the windows of the chaotic
    motion scatter (a standard error > 1e-3).  A first design started the healthy windows one revolution
    earlier than the chipped ones: on a periodic motion of another period that gave a phase difference (e.g.
    5 % in ER at Omega 0.904, period 5), not a chip's change."""
    t = chaotic_map.table
    assert (chaotic_map.points.healthy_motion == "simulated").all()
    zero = t[t.depth_mm == 0.0]
    assert (zero.change_simulated == 0.0).all() and (zero.faulty_simulated == zero.healthy_simulated).all()
    assert (zero.change_simulated_se > 1e-3).all()
    assert not zero.detected_simulated.astype(bool).any()
    assert chaotic_map.settings["chaos_windows"] == 4


def test_the_chaotic_columns_follow_their_rule(chaotic_map):
    t = chaotic_map.table[chaotic_map.table.depth_mm == 1.5]
    assert t.detected_simulated.notna().all() and np.isfinite(t.change_simulated).all()
    c, se = t.change_simulated.abs(), t.change_simulated_se
    want = (c >= 0.1) & (c >= maps.CHAOS_SIGMAS * se)
    assert (t.detected_simulated.astype(bool) == want).all()
    rel = (t.faulty_simulated - t.healthy_simulated) / t.healthy_simulated.abs()
    assert np.allclose(rel, t.change_simulated, rtol=1e-12, atol=0)
    # no orbit pair: the orbit columns stay empty; masked is known from the windows (a period-1 baseline
    # exists at 1.0): the healthy motion's own change against the chip's
    assert t.change.isna().all() and not t.detected.any()
    assert t.masked.notna().all()
    own = (t.healthy_simulated - t.period1).abs()
    chip = (t.faulty_simulated - t.healthy_simulated).abs()
    assert (t.masked.astype(bool) == (own > np.maximum(chip, maps.MASKED_FLOOR * t.period1.abs()))).all()
    # the bifurcation change is taken from the windows' mean
    assert np.allclose(t.bifurcation_change, (t.healthy_simulated - t.period1) / t.period1.abs(), rtol=1e-12)


def test_without_chaos_windows_the_columns_are_empty_and_orbit_cells_unchanged():
    kw = dict(omega=[0.5, 1.0], depths_mm=[1.5], backlash=2.0, indicators=["fm4", "rms"], workers=1)
    off = detectability_map("paper-health", "paper-fault", **kw)
    on = detectability_map("paper-health", "paper-fault", chaos_windows=3, **kw)
    new = ["faulty_simulated", "change_simulated", "change_simulated_se", "detected_simulated"]
    assert off.table[new[:3]].isna().all().all() and off.table.detected_simulated.isna().all()
    assert str(off.table.detected_simulated.dtype) == "boolean"
    orbit = (on.table.healthy_motion == "orbit").to_numpy()
    assert orbit.any() and (~orbit).any()                            # 0.5 an orbit, 1.0 chaos (simulated)
    assert on.table[new[:3]][orbit].isna().all().all()
    assert off.table[orbit].drop(columns=new).equals(on.table[orbit].drop(columns=new))
    assert on.table[~orbit].detected_simulated.notna().all()


@pytest.mark.parametrize("bad", [1, 2, -1, True, 3.5, "4"])
def test_chaos_windows_refused(bad):
    with pytest.raises(InputError, match="chaos_windows"):
        detectability_map("paper-health", "paper-fault", omega=[0.5], depths_mm=[1.0], backlash=2.0,
                          chaos_windows=bad, workers=1)


def test_the_progress_bar_counts_the_windows(capsys):
    # 3 values x (period 1, depth 0, one severity) cells, and at the two values without a stable orbit
    # (1.0 and 1.2, chaos) the windows of two gearboxes each: 9 + 4
    m = detectability_map("paper-health", "paper-fault", omega=[0.5, 1.0, 1.2], depths_mm=[1.5], backlash=2.0,
                          indicators=["fm4"], chaos_windows=3, workers=1, show_progress=True)
    assert (m.points.healthy_motion == "simulated").sum() == 2
    err = capsys.readouterr().err
    last = [seg for seg in err.replace("\r", "\n").split("\n") if "detectability map" in seg][-1]
    assert "13/13" in last                                     # the total grew from 9 as the windows were found


def test_the_windows_on_the_worker_pool_give_the_serial_table(chaotic_map):
    # every gearbox's windows one pool task on the worker that holds it: the same values as in one process
    pooled = detectability_map("paper-health", "paper-fault", omega=[1.0], depths_mm=[0.0, 1.5], backlash=2.0,
                               indicators=["fm4", "er", "rms", "m6a"], chaos_windows=4, workers=2)
    assert pooled.table.equals(chaotic_map.table) and pooled.points.equals(chaotic_map.points)
