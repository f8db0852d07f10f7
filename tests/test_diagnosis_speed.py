"""What the detectability map's speed-ups rest on (casgear.diagnosis.sensor, casgear.diagnosis.maps): each
shortcut gives the very numbers of the path it replaces.

* An orbit's sensor signal builds its rolled DTE and contact copies only when they are read
  (sensor._LazyArrays): the same arrays, bit for bit, as the eager TSA; the same keys in the same order;
  a plain dict when pickled.
* The map's batch-kernel check (maps._kernel) is made once per check point and period map, and again for
  another point or where the check itself is another function.
"""
import pickle

import numpy as np
import pytest


@pytest.fixture(scope="module")
def orbit_record():
    """One period of the chipped (1.5 mm) gearbox's orbit at Omega = 0.5, b = 2 (a PeriodicRecord, what the
    map records where its iteration recurs)."""
    from casgear.diagnosis.maps import _iterate
    from casgear.model import build_planetary
    from casgear.spec import load_model

    fs = build_planetary(load_model("paper-fault", ["fault.depth_mm=1.5"]))
    p = fs.p({"omega": 0.5, "backlash": 2.0})
    rec, _, _ = _iterate(fs, p, 18, None, 0, 500)
    assert rec is not None
    return fs, p, rec


def _eager(system, source):
    """The TSA of every DTE and the rolled contact states of ``source``, computed as sensor_signal did before
    they were lazy: the outputs of the whole signal period (mesh_forces, gathered), averaged over its
    revolutions and rolled to theta = 0."""
    from casgear.diagnosis.sensor import _tsa, mesh_forces
    from casgear.model.speeds import gear_set

    zr = int(gear_set(system)["teeth_ring"])
    phi, out, _, _ = mesh_forces(system, source)
    S = int(round(1.0 / (phi[1] - phi[0])))
    M = S * zr
    first = int(round(phi[0] * S)) % M
    dte = {n: _tsa(phi, out[n], S, zr)[0] for n in system.output_names if n.startswith("dte_") and n.endswith("_m")}
    contact = {n: np.roll(out[n][:M], first) for n in system.output_names if n.startswith("contact_")}
    return dte, contact


def test_an_orbits_lazy_dte_and_contact_are_the_eager_arrays(orbit_record):
    """The lazy DTE and contact copies of an orbit's signal: nothing built before a read, then the eager
    computation's arrays bit for bit, under the same names in the same order (both paths, read in another
    order than the names'), kept once built; forces, values, extremes untouched; a plain dict pickled."""
    from casgear.diagnosis.sensor import _LazyArrays, sensor_signal

    fs, p, rec = orbit_record
    sig = sensor_signal(fs, rec)
    dte, contact = _eager(fs, rec)
    assert isinstance(sig.dte_m, _LazyArrays) and isinstance(sig.contact, _LazyArrays)
    assert not sig.dte_m._got and not sig.contact._got             # the map reads neither: nothing built
    assert list(sig.dte_m) == list(dte) and list(sig.contact) == list(contact) and len(sig.contact) == 6
    for name in reversed(list(contact)):
        assert sig.contact[name].dtype == contact[name].dtype
        assert np.array_equal(sig.contact[name], contact[name])
    for name in dte:
        assert np.array_equal(sig.dte_m[name], dte[name])
        assert sig.dte_m[name] is sig.dte_m[name]                  # built once
    assert "dte_sp1_m" in sig.dte_m and "force_sp1_N" not in sig.dte_m
    with pytest.raises(KeyError):
        sig.dte_m["force_sp1_N"]
    assert {**sig.dte_m}.keys() == dte.keys()
    # the extremes are the record's own (the keys of the lazy mapping, its arrays not needed)
    assert set(sig.extremes) == set(sig.forces) | set(dte)
    back = pickle.loads(pickle.dumps(sig.dte_m))
    assert type(back) is dict and all(np.array_equal(back[n], dte[n]) for n in dte)


def test_lazy_arrays_are_built_on_first_read_only():
    """_LazyArrays calls its builder once per name read, never for names not read, and refuses others."""
    from casgear.diagnosis.sensor import _LazyArrays

    calls = []

    def make(name):
        calls.append(name)
        return np.full(3, float(len(calls)))

    m = _LazyArrays(["a", "b", "c"], make)
    assert len(m) == 3 and list(m) == ["a", "b", "c"] and "b" in m and "d" not in m and calls == []
    assert np.array_equal(m["b"], [1.0, 1.0, 1.0]) and np.array_equal(m["b"], [1.0, 1.0, 1.0])
    assert calls == ["b"]
    with pytest.raises(KeyError):
        m["d"]
    assert calls == ["b"]
    assert dict(m).keys() == {"a", "b", "c"} and calls == ["b", "a", "c"]


def test_a_simulated_signal_keeps_plain_dicts(orbit_record):
    """A simulation's signal (several revolutions averaged) builds its DTE and contact copies as before (plain
    dicts): laziness only where the record is one orbit period."""
    from casgear.diagnosis.sensor import continue_attractor, sensor_signal

    fs, p, rec = orbit_record
    sol = continue_attractor(fs, rec.x_final, rec.cycle_final, fs.p_vector(p), 2, align=False)
    sig = sensor_signal(fs, sol)
    dte, contact = _eager(fs, sol)
    assert type(sig.dte_m) is dict and type(sig.contact) is dict
    assert all(np.array_equal(sig.dte_m[n], dte[n]) for n in dte)
    assert all(np.array_equal(sig.contact[n], contact[n]) for n in contact)


def test_the_kernel_check_is_made_once_per_point(orbit_record, monkeypatch):
    """maps._kernel: kernel_for's verdict (the kernel or None), the check (BatchMap.matches) run once per check
    point and period map; again at another point, and where the check is another function (a stand-in)."""
    import casgear.dynamics.batch as batch
    from casgear.diagnosis import maps
    from casgear.solve.simulation import solver_for

    fs, p, rec = orbit_record
    pm = solver_for(fs, None)
    pv = fs.p_vector(p)
    real, seen = batch.BatchMap.matches, []

    def counted(self, pm_, p_, x_, **k):
        seen.append(np.asarray(x_, dtype=float).copy())
        return real(self, pm_, p_, x_, **k)

    monkeypatch.setattr(batch.BatchMap, "matches", counted)
    direct = batch.kernel_for(fs, pm, pv, rec.x0, "auto")
    assert len(seen) == 1
    a = maps._kernel(fs, pm, pv, rec.x0)
    b = maps._kernel(fs, pm, pv, np.array(rec.x0))                 # the same bits: kept
    assert len(seen) == 2 and a is b and (a is None) == (direct is None)
    c = maps._kernel(fs, pm, pv, rec.X[256])                       # another point: checked
    assert len(seen) == 3 and (c is None) == (direct is None)
    monkeypatch.setattr(batch.BatchMap, "matches", lambda self, *a, **k: False)
    assert maps._kernel(fs, pm, pv, rec.x0) is None                # another check: its own verdict
    monkeypatch.setattr(batch.BatchMap, "matches", counted)
    assert maps._kernel(fs, pm, pv, rec.x0) is a and len(seen) == 4
