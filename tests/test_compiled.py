"""Compiled period map: same numbers as the interpreted graph, content-hash
cache (hit, concurrency, key), loading by path in workers, compiler fallback."""
import os
import pickle
import re
import subprocess
import sys
import textwrap
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from casgear.cli.main import main as cli_main
from casgear.solve import compiled, period_map
from casgear.model.examples import duffing
from casgear.solve.examples import table_oscillator


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("casgear-cache")


@pytest.fixture(scope="module")
def faulty():
    return table_oscillator(period_cycles=3)


@pytest.fixture(scope="module")
def pm_pair(faulty, cache):
    return (period_map(faulty, steps_per_period=64, block_periods=6, method="rk4"),
            period_map(faulty, steps_per_period=64, block_periods=6, method="compiled", cache_dir=cache))


def test_compiled_matches_interpreted(pm_pair):
    pmi, pmc = pm_pair
    assert pmc.method == "compiled" and pmc.library_path.exists()
    x0 = np.array([1.5, 0.1])
    for cycle0, n in ((0, 20), (2, 11)):  # blocks, excitation periods and single periods
        Xi = pmi.advance(x0, None, n, cycle0=cycle0)
        Xc = pmc.advance(x0, None, n, cycle0=cycle0)
        np.testing.assert_allclose(Xc, Xi, rtol=1e-12, atol=1e-12 * np.max(np.abs(Xi)))
    _, Di = pmi.dense(x0, None, 2, cycle0=1)
    _, Dc = pmc.dense(x0, None, 2, cycle0=1)
    np.testing.assert_allclose(Dc, Di, rtol=1e-12, atol=1e-12)
    Q = np.eye(2)
    (xi, Mi), (xc, Mc) = pmi.advance_tangent(x0, Q, cycle0=1), pmc.advance_tangent(x0, Q, cycle0=1)
    np.testing.assert_allclose(Mc, Mi, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(xc, xi, rtol=1e-12, atol=1e-12)


@pytest.mark.slow
def test_cache_hit_same_path_no_rebuild(faulty, cache, pm_pair, monkeypatch):
    path = pm_pair[1].library_path
    n_before = len(list(cache.glob("*.so")))

    def no_build(*a, **k):
        raise AssertionError("a cache hit must not generate or compile code")

    with monkeypatch.context() as m:  # the hit goes through the fingerprint index: nothing is built
        m.setattr(compiled, "build_library", no_build)
        m.setattr("casgear.solve.rk4.build_functions", no_build)
        pm = period_map(faulty, steps_per_period=64, block_periods=6, method="compiled", cache_dir=cache)
        # parameter values are inputs: other defaults, same library
        other = table_oscillator(period_cycles=3, omega=1.7, backlash=0.1)
        assert period_map(other, steps_per_period=64, block_periods=6, method="compiled",
                          cache_dir=cache).library_path == path
    assert pm.library_path == path and pm.method == "compiled"
    assert len(list(cache.glob("*.so"))) == n_before
    # a different graph (steps per period) is a different key
    assert period_map(faulty, steps_per_period=32, block_periods=6, method="compiled",
                      cache_dir=cache).library_path != path
    # keyed by content, not by name: the smooth variant (same structure, other rhs) gets its own library,
    # and no file of the cache is named after a model
    smooth = table_oscillator(period_cycles=3, smooth=True)
    assert period_map(smooth, steps_per_period=64, block_periods=6, method="compiled",
                      cache_dir=cache).library_path != path
    assert not [f for f in cache.iterdir() if "table_oscillator" in f.name]
    assert not list(cache.glob(".casgear_*"))  # no temporary files left


def _advance_in_worker(args):
    pm, x0 = args
    return pm.method, str(pm.library_path), pm.advance(x0, None, 9)


def test_workers_load_library_by_path(pm_pair, cache):
    pmc = pm_pair[1]
    blob = pickle.dumps(pmc)
    assert len(blob) < 200_000  # the system and a path, not the code
    libs = sorted(cache.glob("*.so"))
    x0 = np.array([1.4, 0.0])
    with ProcessPoolExecutor(max_workers=2) as ex:
        res = list(ex.map(_advance_in_worker, [(pmc, x0), (pmc, x0 + 0.1)]))
    assert sorted(cache.glob("*.so")) == libs  # nothing recompiled
    for (method, lib, X), x in zip(res, (x0, x0 + 0.1)):
        assert method == "compiled" and lib == str(pmc.library_path)
        np.testing.assert_array_equal(X, pmc.advance(x, None, 9))


@pytest.mark.slow
def test_concurrent_compiles_share_one_library(tmp_path):
    """Several processes compiling the same model at once: one library, every
    process gets it, no partial or temporary files."""
    script = textwrap.dedent(f"""
        import sys, numpy as np
        from casgear.solve import period_map
        from casgear.model.examples import duffing
        pm = period_map(duffing(alpha=1.0, beta=0.1), steps_per_period=24, method="compiled", cache_dir={str(tmp_path)!r})
        x = pm.advance([0.1, 0.0], None, 3)[-1]
        print(pm.method, pm.library_path, repr(float(x[0])))
    """)
    procs = [subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for _ in range(3)]
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (out, err) in zip(procs, outs):
        assert p.returncode == 0, err
    lines = {o.strip() for o, _ in outs}
    assert len(lines) == 1 and lines.pop().startswith("compiled ")
    assert len(list(tmp_path.glob("*.so"))) == 1
    assert not list(tmp_path.glob(".casgear_*"))


def test_no_compiler_warns_and_falls_back(monkeypatch, tmp_path):
    monkeypatch.setenv("CASGEAR_CC", str(tmp_path / "no-such-cc"))
    sysm = duffing(alpha=1.0, beta=0.1)
    with pytest.warns(RuntimeWarning, match="falling back to the interpreted RK4"):
        pm = period_map(sysm, steps_per_period=24, method="compiled", cache_dir=tmp_path)
    assert pm.method == "rk4" and pm.library_path is None
    ref = period_map(sysm, steps_per_period=24, method="rk4").advance([0.1, 0.0], None, 5)
    np.testing.assert_array_equal(pm.advance([0.1, 0.0], None, 5), ref)
    assert not list(tmp_path.glob("*.so"))


def test_broken_compiler_warns_and_falls_back(monkeypatch, tmp_path):
    cc = tmp_path / "badcc"
    cc.write_text("#!/bin/sh\nif [ \"$1\" = --version ]; then echo badcc 1.0; exit 0; fi\n"
                  "echo 'badcc: internal error' >&2\nexit 1\n")
    cc.chmod(0o755)
    monkeypatch.setenv("CASGEAR_CC", str(cc))
    with pytest.warns(RuntimeWarning, match="badcc: internal error"):
        pm = period_map(duffing(alpha=1.0, beta=0.1), steps_per_period=8, method="compiled", cache_dir=tmp_path)
    assert pm.method == "rk4"
    assert not list(tmp_path.glob("*.so")) and not list(tmp_path.glob(".casgear_*"))


def test_cache_dir_from_environment_and_cli(monkeypatch, tmp_path, capsys, pm_pair):
    monkeypatch.setenv("CASGEAR_CACHE_DIR", str(tmp_path / "env-cache"))
    assert compiled.cache_dir() == tmp_path / "env-cache"
    # populate with a copy of an existing library entry (no compile needed)
    src = pm_pair[1].library_path
    for f in src.parent.glob(src.stem + ".*"):
        (tmp_path / "env-cache" / f.name).write_bytes(f.read_bytes())
    assert cli_main(["cache", "info"]) == 0
    out = capsys.readouterr().out
    assert "libraries: 1" in out and "table_oscillator" in out and str(tmp_path / "env-cache") in out
    assert cli_main(["cache", "clear"]) == 0
    assert "removed" in capsys.readouterr().out
    assert not list((tmp_path / "env-cache").iterdir())
    assert cli_main(["cache", "info"]) == 0
    assert "libraries: 0" in capsys.readouterr().out


@pytest.mark.slow
def test_stale_index_entry_rebuilds(faulty, tmp_path):
    pm = period_map(faulty, steps_per_period=16, method="compiled", cache_dir=tmp_path)
    lib = pm.library_path
    assert list(tmp_path.glob("casgear_index_*"))
    for f in tmp_path.glob(lib.stem + ".*"):
        f.unlink()  # the index now points to nothing
    pm2 = period_map(faulty, steps_per_period=16, method="compiled", cache_dir=tmp_path)
    assert pm2.method == "compiled" and pm2.library_path == lib and lib.exists()
    np.testing.assert_array_equal(pm2.advance([1.0, 0.0], None, 4), pm.advance([1.0, 0.0], None, 4))


@pytest.fixture(scope="module")
def paper_fault():
    import warnings

    from casgear import load_model
    from casgear.model.planetary import build_planetary

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Sainsot fit-range notes of the stiffness layer
        return build_planetary(load_model("paper-fault"))


@pytest.mark.slow
def test_default_fault_model_compiled_matches_interpreted(paper_fault, cache):
    from casgear.solve import static_state

    sysm = paper_fault
    assert sysm.nx == 8 and sysm.period_cycles == 18
    p = sysm.p(omega=1.3)
    x0 = static_state(sysm, p)
    pmi = period_map(sysm, steps_per_period=128)
    t0 = time.perf_counter()
    pmc = period_map(sysm, steps_per_period=128, method="compiled", cache_dir=cache)
    print(f"\npaper-fault: code generation + compile {time.perf_counter() - t0:.2f} s")
    Xi, Xc = pmi.advance(x0, p, 40, cycle0=3), pmc.advance(x0, p, 40, cycle0=3)
    np.testing.assert_allclose(Xc, Xi, rtol=1e-12, atol=1e-12 * np.abs(Xi).max())
    # blocks of 72 periods, excitation periods, single periods: the same numbers, also across
    # the wrap of the 18-cycle excitation period
    x, rows = x0, []
    for j in range(40):
        x = pmc.advance(x, p, 1, cycle0=3 + j)[0]
        rows.append(x)
    np.testing.assert_array_equal(np.array(rows), Xc)
    # tangent map of the real model against central differences
    x1 = Xc[-1]
    _, M = pmc.advance_tangent(x1, np.eye(8), p, cycle0=43)
    _, Mi = pmi.advance_tangent(x1, np.eye(8), p, cycle0=43)
    np.testing.assert_allclose(M, Mi, rtol=1e-11, atol=1e-12)
    eps = 1e-6
    fd = np.column_stack([(pmc.advance(x1 + eps * e, p, 1, cycle0=43)[0] - pmc.advance(x1 - eps * e, p, 1, cycle0=43)[0])
                          / (2 * eps) for e in np.eye(8)])
    np.testing.assert_allclose(M, fd, rtol=1e-5, atol=1e-6 * np.abs(M).max())


def test_isa_flags_only_where_the_cpu_has_every_x86_64_v3_feature(monkeypatch):
    full = compiled.X86_64_V3 | {"sse2", "avx512f"}
    monkeypatch.setattr(compiled.platform, "machine", lambda: "x86_64")
    monkeypatch.setattr(compiled, "_accepts", lambda cc, flags: cc == "gcc-that-takes-them")
    monkeypatch.delenv("CASGEAR_CFLAGS", raising=False)
    for missing in sorted(compiled.X86_64_V3):           # any one feature missing: plain -O3
        assert compiled.isa_flags("gcc-that-takes-them", cpu_flags=full - {missing}) == ()
    assert compiled.isa_flags("gcc-that-takes-them", cpu_flags=full) == compiled.ISA_FLAGS
    assert compiled.isa_flags("an-older-compiler", cpu_flags=full) == ()  # the compiler refuses them
    assert "-mno-fma" in compiled.ISA_FLAGS and "-ffp-contract=off" in compiled.ISA_FLAGS
    monkeypatch.setattr(compiled.platform, "machine", lambda: "aarch64")
    assert compiled.isa_flags("gcc-that-takes-them", cpu_flags=full) == ()
    assert compiled.default_flags(compiler="gcc-that-takes-them") == compiled.DEFAULT_FLAGS  # no x86 flags
    monkeypatch.setenv("CASGEAR_CFLAGS", "-O2 -g")
    assert compiled.default_flags() == ("-O2", "-g")                  # the environment wins


def test_native_builds_are_keyed_by_the_cpus_features(monkeypatch):
    """A -march=native library (the batch kernel, CASGEAR_CFLAGS=-march=native) depends on the CPU's
    instruction set, not only its model name: a virtual machine may hide AVX-512 under the same name.  The
    key sees the feature flags (the same flags in another order: the same key), and the batch kernel's
    library key and fingerprint use it."""
    import casgear.dynamics.batch as batch

    info = {"model name": "AMD EPYC", "flags": "fpu sse2 avx2 avx512f avx512bw"}
    monkeypatch.setattr(compiled, "_cpuinfo", lambda field: info.get(field))
    a = compiled._cpu_key()
    info["flags"] = "avx512bw avx2 fpu sse2 avx512f"
    assert compiled._cpu_key() == a and a.startswith("AMD EPYC")
    info["flags"] = "fpu sse2 avx2"                                   # AVX-512 hidden, same model name
    assert compiled._cpu_key() != a and batch._cpu() == compiled._cpu_key()
    src = "int f(void) { return 0; }"
    k_hidden = compiled._key(src, "gcc 12", ("-O3", "-march=native"))
    info["flags"] = "fpu sse2 avx2 avx512f avx512bw"
    assert compiled._key(src, "gcc 12", ("-O3", "-march=native")) != k_hidden
    assert compiled._key(src, "gcc 12", ("-O3",)) == compiled._key(src, "gcc 12", ("-O3",))


def test_batch_kernels_are_keyed_by_the_compilers_identity(faulty, monkeypatch, tmp_path):
    """The batch kernel's library key and its index's fingerprint name the compiler by its resolved path and
    version line (as the scalar libraries do), not by its command: an upgraded compiler under the same command
    builds its own kernels and is not served the old ones through the index; a compiler that does not run
    leaves the command in the key (its build then fails and says why)."""
    import casgear.dynamics.batch as batch
    from casgear.errors import CompileError

    src = "int f(void) { return 0; }"
    monkeypatch.setattr(compiled, "compiler_command", lambda compiler=None: "cc")
    monkeypatch.setattr(compiled, "_compiler_identity", lambda cc: "/usr/bin/gcc-12|gcc (Debian 12.2.0-14) 12.2.0")
    def keys():
        return (batch._compiler(), batch._library_key(src), batch._library_key(src, "extra"),
                batch._fingerprint(faulty, 64, "aligned", False))

    old = keys()
    assert old[0] == "/usr/bin/gcc-12|gcc (Debian 12.2.0-14) 12.2.0"
    monkeypatch.setattr(compiled, "_compiler_identity", lambda cc: "/usr/bin/gcc-12|gcc (Debian 12.3.0-1) 12.3.0")
    new = keys()
    assert all(a != b for a, b in zip(old, new))

    asked = []

    def broken(cc):
        asked.append(cc)
        raise CompileError("C compiler 'cc' does not run")

    monkeypatch.setattr(compiled, "_compiler_identity", broken)
    assert batch._compiler() == "cc" and batch._compiler() == "cc" and asked == ["cc"]   # asked once
    # the kernel's index lookup (the library cache's own) does not ask it again either
    assert batch._index_lookup(old[3], tmp_path) is None and batch._index_lookup(old[3], tmp_path) is None
    assert asked == ["cc"]


def test_the_flags_check_is_kept_in_the_cache_directory(tmp_path, monkeypatch):
    """The first check of a compiler and flags compiles a small function; a yes is a file in the
    cache directory, so the next process reads it instead of running the compiler.  A no is not kept
    (a transient failure must not stick), and a cache that cannot be written only costs the check."""
    from casgear.errors import InputError

    monkeypatch.setenv("CASGEAR_CACHE_DIR", str(tmp_path))
    cc = compiled.compiler_command()
    first = compiled._accepts.__wrapped__(cc, ("-O2",))
    memo = list(tmp_path.glob("casgear_flags_*"))
    assert first is True and len(memo) == 1 and memo[0].read_text().strip() == "ok"
    assert compiled._accepts.__wrapped__(cc, ("-fno-such-flag-casgear",)) is False
    assert len(list(tmp_path.glob("casgear_flags_*"))) == 1          # the no is not kept

    def cannot_write(*a, **k):
        raise InputError("cannot write: read-only file system")      # what atomic_write raises there

    monkeypatch.setattr(compiled, "atomic_write", cannot_write)
    assert compiled._accepts.__wrapped__(cc, ("-O1",)) is True          # answered, not kept, no error
    assert len(list(tmp_path.glob("casgear_flags_*"))) == 1
    memo[0].write_bytes(b"\xff\xfe")                                  # a garbled memo: checked again
    assert compiled._accepts.__wrapped__(cc, ("-O2",)) is True

    def no_compiler(*a, **k):
        raise AssertionError("the kept answer must be read, not computed again")

    memo[0].write_text("ok\n")
    monkeypatch.setattr(compiled.subprocess, "run", no_compiler)
    assert compiled._accepts.__wrapped__(cc, ("-O2",)) is True


def test_a_library_for_vector_instructions_is_not_loaded_on_a_cpu_without_them(tmp_path, monkeypatch):
    """A pickled compiled map names its library by path; on a host without x86-64-v3 (a worker on
    another machine sharing the cache) a library built with ISA_FLAGS would die of SIGILL: it is
    built again for that host instead."""
    flags = ("-O3",) + compiled.ISA_FLAGS
    if not compiled.isa_flags():
        pytest.skip("this CPU or compiler has no x86-64-v3: such a library cannot be built and run here")
    pm = period_map(duffing(), steps_per_period=20, method="compiled", cache_dir=tmp_path, flags=flags)
    assert compiled.runs_here(pm.library_path)
    monkeypatch.setattr(compiled, "_cpu_flags", lambda: frozenset({"sse2"}))   # an older CPU
    monkeypatch.delenv("CASGEAR_CFLAGS", raising=False)
    assert not compiled.runs_here(pm.library_path)
    back = pickle.loads(pickle.dumps(pm))
    assert back.method == "compiled" and back.library_path != pm.library_path
    assert "-march=x86-64-v3" not in " ".join(
        __import__("json").loads(back.library_path.with_suffix(".json").read_text())["flags"])
    x0 = np.array([0.3, 0.0])
    np.testing.assert_array_equal(back.advance(x0, None, 5), pm.advance(x0, None, 5))


def test_the_parameter_tangent_is_built_with_the_maps_own_flags(tmp_path):
    pm = period_map(duffing(), steps_per_period=20, method="compiled", cache_dir=tmp_path, flags=("-O2",))
    assert compiled.library_flags(pm.library_path) == ("-O2",)
    cc = compiled.library_compiler(pm.library_path)
    assert cc is not None and os.path.realpath(cc) == os.path.realpath(__import__("shutil").which(
        compiled.compiler_command()))
    x1, A, B = pm.advance_tangent_p(np.array([0.3, 0.0]), None)
    libs = [f for f in tmp_path.glob("casgear_*.json") if "parameter tangent" in f.read_text()]
    assert len(libs) == 1 and compiled.library_flags(libs[0].with_suffix(".so")) == ("-O2",)
    assert np.isfinite(A).all() and np.isfinite(B).all()


_FMA = re.compile(r"\bv?f(n)?m(add|sub|addsub|subadd)\d*[sp][sd]\b")


@pytest.mark.slow
def test_isa_flags_give_the_bits_of_plain_O3(paper_fault, tmp_path):
    """The vector instructions of ISA_FLAGS change how fast, never what: with no FMA instruction to use
    (``-mno-fma``: gcc's SLP vectoriser fuses an add/sub pair into ``vfmaddsub`` even under
    ``-ffp-contract=off``), no contraction and no -ffast-math, every operation is the same IEEE
    operation in the same order.  Checked two ways on the fault model (dead zones, TVMS jumps, located
    events): its library holds no fused multiply-add instruction, and the state, the tangent map
    (what gcc vectorises: its 8 directions) and the dense record are the same bits as with -O3 alone,
    over 90 periods with contact changes and from 200 starts scattered about the state."""
    from casgear.solve import static_state

    if not compiled.isa_flags():
        pytest.skip("this CPU or compiler has no x86-64-v3: the default flags are plain -O3, nothing differs")
    sysm = paper_fault
    pa = period_map(sysm, method="compiled", cache_dir=tmp_path, flags=("-O3",))
    pb = period_map(sysm, method="compiled", cache_dir=tmp_path, flags=("-O3",) + compiled.ISA_FLAGS)
    assert pa.library_path != pb.library_path
    dis = subprocess.run(["objdump", "-d", "--no-show-raw-insn", str(pb.library_path)], capture_output=True,
                         text=True)
    assert dis.returncode == 0 and "%ymm" in dis.stdout       # read, and AVX code (256-bit registers)
    assert not _FMA.findall(dis.stdout), sorted(set(m for m in _FMA.findall(dis.stdout)))[:5]
    rng = np.random.default_rng(7)
    for omega in (1.035, 0.7):
        p = sysm.p(omega=omega, backlash=2.0)
        x0 = static_state(sysm, p)
        Xa, Xb = pa.advance(x0, p, 90, cycle0=0), pb.advance(x0, p, 90, cycle0=0)
        assert np.array_equal(Xa, Xb)
        x1 = Xa[-1]
        for c in (90, 95):
            xa, Ma = pa.advance_tangent(x1, np.eye(8), p, cycle0=c)
            xb, Mb = pb.advance_tangent(x1, np.eye(8), p, cycle0=c)
            assert np.array_equal(xa, xb) and np.array_equal(Ma, Mb)
        ta, Da = pa.dense(x1, p, 18, cycle0=90)
        tb, Db = pb.dense(x1, p, 18, cycle0=90)
        assert np.array_equal(ta, tb) and np.array_equal(Da, Db)
        # starts scattered about the motion (contacts opening and closing at other stages)
        S = x1 + rng.normal(scale=0.3, size=(100, 8)) * (1.0 + np.abs(x1))
        for x in S:
            assert np.array_equal(pa.advance(x, p, 2, cycle0=90), pb.advance(x, p, 2, cycle0=90))


def _fresh_library(cache):
    pm = period_map(duffing(), steps_per_period=20, method="compiled", cache_dir=cache)
    return pm, pm.library_path


@pytest.mark.parametrize("damage", ["truncate", "empty", "garble"])
@pytest.mark.slow
def test_corrupt_cached_library_is_rebuilt_not_loaded(tmp_path, damage):
    """A damaged library in the cache would crash the process in dlopen
    (SIGSEGV/SIGBUS): its recorded size and SHA-256 are checked first and it
    is rebuilt, with one warning, in a fresh process as in this one."""
    pm, so = _fresh_library(tmp_path)
    ref = pm.advance([0.1, 0.0], None, 4)
    data = so.read_bytes()
    # damage a copy and move it into place (a new inode: this process keeps its mapping of the loaded original)
    bad = tmp_path / "damaged.tmp"
    bad.write_bytes({"truncate": data[: len(data) // 3], "empty": b"", "garble": data[:-64] + bytes(64)}[damage])
    bad.replace(so)
    assert compiled.verify_library(so) is not None
    script = textwrap.dedent(f"""
        import warnings, numpy as np
        from casgear.solve import period_map
        from casgear.model.examples import duffing
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            pm = period_map(duffing(), steps_per_period=20, method="compiled", cache_dir={str(tmp_path)!r})
        print(pm.method, [str(x.message) for x in w])
        np.save({str(tmp_path / "x.npy")!r}, pm.advance([0.1, 0.0], None, 4))
    """)
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.startswith("compiled") and "rebuilding" in r.stdout
    np.testing.assert_array_equal(np.load(tmp_path / "x.npy"), ref)
    assert compiled.verify_library(so) is None  # rebuilt in place


@pytest.mark.parametrize("kind", ["uncreatable", "file"])
@pytest.mark.slow
def test_unusable_cache_dir_falls_back_to_a_private_one(tmp_path, monkeypatch, kind):
    # (a read-only directory cannot be tested as root, who may write anyway;
    # _usable checks os.access, the same test as for these two cases)
    (tmp_path / "a-file").write_text("not a directory")
    bad = tmp_path / "a-file" / "cache" if kind == "uncreatable" else tmp_path / "a-file"
    monkeypatch.setenv("CASGEAR_CACHE_DIR", str(bad))
    from casgear import cachedir
    cachedir._FALLBACK_DIRS.clear()
    with pytest.warns(RuntimeWarning, match="cannot be used"):
        pm = period_map(duffing(), steps_per_period=20, method="compiled")
    assert pm.method == "compiled" and bad not in pm.library_path.parents
    ref = period_map(duffing(), steps_per_period=20, method="rk4").advance([0.1, 0.0], None, 3)
    np.testing.assert_allclose(pm.advance([0.1, 0.0], None, 3), ref, rtol=1e-12, atol=1e-14)


def _readonly_bind_works(d) -> bool:
    import shutil

    if shutil.which("unshare") is None:
        return False
    r = subprocess.run(["unshare", "-m", "sh", "-c", f"mount --bind -o ro '{d}' '{d}' && ! touch '{d}/probe'"],
                       capture_output=True)
    return r.returncode == 0


#: How a test builds each kind of library casgear compiles (in this process and in a fresh one): the
#: scalar period map's and the batch kernel's, both cached by compiled.cached_library.
_LIBRARIES = {
    "period map": ("from casgear.solve import period_map\n"
                   "lib = period_map(duffing(), steps_per_period=20, method='compiled', cache_dir=CACHE)\n"
                   "x = lib.advance([0.1, 0.0], None, 2)[-1]\n"
                   "print(lib.method, lib.library_path)\n"),
    "batch kernel": ("from casgear.dynamics.batch import BatchMap\n"
                     "lib = BatchMap(duffing(), 20, cache_dir=CACHE)\n"
                     "x = lib.advance([[0.1, 0.0]], None, 2, [0])\n"
                     "print('compiled', lib.library_path)\n"),
}


def _library_script(what: str, cache) -> str:
    return ("import numpy as np, warnings\nfrom casgear.model.examples import duffing\n"
            f"CACHE = {str(cache)!r}\n" + _LIBRARIES[what])


def _library_path(what: str, cache):
    ns: dict = {}
    exec(_library_script(what, cache).replace("print(", "(lambda *a: None)("), ns)
    return ns["lib"].library_path


@pytest.mark.slow
def test_a_damaged_batch_kernel_is_rebuilt_not_loaded(tmp_path):
    """The batch kernel's library is checked as the scalar maps' are (compiled.cached_library): a
    truncated copy in the cache is rebuilt, with one warning, in a fresh process (dlopen of the damaged
    file would crash it), and the rebuilt kernel computes what the first did."""
    from casgear.dynamics.batch import BatchMap

    bm = BatchMap(duffing(), 20, cache_dir=tmp_path)
    so = bm.library_path
    ref = bm.advance([[0.1, 0.0]], None, 3, [0])
    assert compiled.verify_library(so) is None and so.name.startswith("casgear_batch_")
    bad = tmp_path / "damaged.tmp"
    bad.write_bytes(so.read_bytes()[: so.stat().st_size // 3])
    bad.replace(so)
    assert compiled.verify_library(so) is not None
    script = _library_script("batch kernel", tmp_path).replace(
        "lib = BatchMap", "warnings.simplefilter('always')\nwith warnings.catch_warnings(record=True) as w:\n"
                          "    lib = BatchMap") + (
        f"np.save({str(tmp_path / 'x.npy')!r}, lib.advance([[0.1, 0.0]], None, 3, [0]))\n"
        "print([str(m.message) for m in w])\n")
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "rebuilding" in r.stdout and f"compiled {so}" in r.stdout
    np.testing.assert_array_equal(np.load(tmp_path / "x.npy"), ref)
    assert compiled.verify_library(so) is None  # rebuilt in place


@pytest.mark.parametrize("what", list(_LIBRARIES))
def test_read_only_cache_holding_the_library_is_used(tmp_path, what):
    """Issue 19.11: a cache directory mounted read-only (a read-only bind: root
    ignores chmod) that already holds the library is used as it is -- same
    library path, no compile, no warning, no temporary fallback cache left in
    $TMPDIR; the scalar period map's library and the batch kernel's alike."""
    cache = tmp_path / "shared-cache"
    cache.mkdir()
    # read-only for real: as root only a read-only bind mount (root ignores permissions); as another user
    # the permission bits (checked below by a failing write)
    root = os.geteuid() == 0
    if root and not _readonly_bind_works(cache):
        pytest.skip("running as root without a read-only bind mount (unshare -m and mount): root ignores the "
                    "permission bits, so no read-only directory can be made")
    path = _library_path(what, cache)
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    script = "import warnings\nwarnings.simplefilter('error')\n" + _library_script(what, cache)
    if root:
        r = subprocess.run(["unshare", "-m", "sh", "-c",
                            f"mount --bind -o ro '{cache}' '{cache}' && TMPDIR='{tmpdir}' '{sys.executable}' -c \"$0\"",
                            script], capture_output=True, text=True)
    else:
        dirs = [cache] + [d for d in cache.rglob("*") if d.is_dir()]
        for d in dirs:
            d.chmod(0o555)
        try:
            with pytest.raises(PermissionError):
                (cache / "probe").touch()
            r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                               env={**os.environ, "TMPDIR": str(tmpdir)})
        finally:
            for d in dirs:
                d.chmod(0o755)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split() == ["compiled", str(path)]
    assert list(tmpdir.iterdir()) == []  # no fresh temporary cache
