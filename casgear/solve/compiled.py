"""Generate C from CasADi functions, compile it, cache the library on disk.

The cache key is the SHA-256 of the generated C source, the compiler's
identity (resolved path and ``--version`` line) and the flags -- never a
model name, so a changed model can never load a stale library.  Files in the
cache directory (``$CASGEAR_CACHE_DIR``, default ``~/.cache/casgear``)::

    casgear_<key24>.c      the generated source (kept for inspection)
    casgear_<key24>.so     the shared library, loaded with casadi.external
    casgear_<key24>.json   metadata: label, functions, compiler, flags, timings
    casgear_<key24>.lock   flock'ed while compiling
    casgear_index_<f24>    the library name for a graph fingerprint (below)
    casgear_flags_<h24>    "ok": the compiler builds with the x86-64-v3 flags (:func:`isa_flags`)
    casgear_batch_<key24>.{c,so,json,lock}   a batch kernel (:mod:`casgear.dynamics.batch`), cached
                           the same way (:func:`cached_library`), its index entries among the above

A cache hit has to regenerate the C source to compute its hash; to skip
even that, callers may give a *fingerprint* of everything that determines
the source (the serialized CasADi functions, the graph settings, the CasADi
version and the generator's own source files): an index file maps it to the
library.  A missing or stale index entry only costs the full path; the
library itself is always named by its source hash.

Concurrency: the first process to take the ``flock`` compiles, the others
wait and find the library there.  Every file is written to a temporary name
in the same directory and moved into place with ``os.replace`` (atomic on
POSIX), so a reader never sees half a file even without the lock (e.g. on
file systems where ``flock`` is advisory only or missing).

Compiler: ``$CASGEAR_CC``, else ``$CC``, else ``gcc``.  Flags:
``$CASGEAR_CFLAGS`` (split on spaces), else :func:`default_flags`: ``-O3``,
plus ``-march=x86-64-v3 -mno-fma -ffp-contract=off`` (:data:`ISA_FLAGS`)
where this CPU has the x86-64-v3 level (AVX2, BMI2: Intel since 2013, AMD
since 2015) and the compiler builds with them (:func:`isa_flags`).  The
three together give the bits of ``-O3`` alone: gcc vectorises independent
operations (the tangent map's directions: the fault model's 18-period
linearisation ~1.3x faster), but with no FMA instruction to use, without
contraction and without ``-ffast-math`` every operation is the same IEEE
operation in the same order (tests/test_compiled.py checks the bits and
that the library holds no FMA instruction).  A CPU without x86-64-v3 gets
``-O3`` and another cache key, so the cache never serves it such a library;
a library reached by path (a pickled map on another host) is checked by
:func:`runs_here`.  ``-fPIC -shared`` are always added.  With
``-march=native`` the CPU model and a digest of its feature flags enter the key
too (a library built for one CPU is not served to another that shares the
cache directory, nor to a virtual machine that hides some of its instructions).
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import platform
import shlex
import shutil
import subprocess
import tempfile
import time
from functools import lru_cache
from pathlib import Path
from typing import Iterable, Sequence

import casadi as ca

from casgear.cachedir import cache_dir as _shared_cache_dir
from casgear.errors import CompileError
from casgear.io import atomic_write

__all__ = [
    "CompileError",
    "cache_dir",
    "compiler_command",
    "default_flags",
    "isa_flags",
    "runs_here",
    "library_flags",
    "library_compiler",
    "generate_source",
    "build_library",
    "cached_library",
    "load_library",
    "index_lookup",
    "index_store",
    "cache_entries",
    "clear_cache",
    "verify_library",
]

DEFAULT_FLAGS = ("-O3",)
_ALWAYS = ("-fPIC", "-shared")


def cache_dir(path: str | Path | None = None) -> Path:
    """The library cache directory (created if missing).

    ``path``, else ``$CASGEAR_CACHE_DIR``, else ``~/.cache/casgear``
    (:func:`casgear.cachedir.cache_dir`, shared with the TVMS cache; a
    private temporary directory, with one warning, when it is not usable).
    """
    return _shared_cache_dir(path)


def _file_digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


_NO_METADATA = "no valid metadata (size and hash) recorded"


def verify_library(path: str | Path) -> str | None:
    """Why the cached library at ``path`` must not be loaded, or None if it
    is sound: its size and SHA-256 must match what :func:`build_library`
    recorded in the metadata file next to it (a truncated or zero-length
    library would crash the process in ``dlopen``)."""
    so = Path(path)
    meta_file = so.with_suffix(".json")
    try:
        st = so.stat()
    except OSError:
        return "missing"
    size = st.st_size
    if size == 0:
        return "empty file"
    try:
        meta = json.loads(meta_file.read_text())
        want_bytes, want_hash = int(meta["library_bytes"]), str(meta["library_sha256"])
    except (OSError, ValueError, KeyError, TypeError):
        return _NO_METADATA
    if size != want_bytes:
        return f"size {size} bytes, {want_bytes} recorded (truncated?)"
    ident = (str(so), size, st.st_mtime_ns, st.st_ino, want_hash)
    if ident in _SOUND:                  # hashed already, and the file is the same one since
        return None
    if _file_digest(so) != want_hash:
        return "content differs from the recorded SHA-256"
    if len(_SOUND) >= 256:
        _SOUND.clear()
    _SOUND.add(ident)
    return None


#: Libraries this process found sound, by path, size, modification time, inode and recorded
#: hash: the next check of the same file reads no more than its metadata (hashing the fault
#: model's 2.4 MB library takes 4.4 ms; every period map built checks its library twice).
_SOUND: set[tuple] = set()


def _discard(so: Path) -> None:
    for f in (so, so.with_suffix(".json")):
        with contextlib.suppress(OSError):
            f.unlink()


_cache_dir = cache_dir  # build_library's argument shadows the name


def compiler_command(compiler: str | None = None) -> str:
    """The C compiler: argument, ``$CASGEAR_CC``, ``$CC`` or ``gcc``."""
    return compiler or os.environ.get("CASGEAR_CC") or os.environ.get("CC") or "gcc"


def default_flags(flags: Sequence[str] | None = None, compiler: str | None = None) -> tuple[str, ...]:
    """Optimisation flags: argument, ``$CASGEAR_CFLAGS``, or ``-O3`` with :func:`isa_flags` (of
    ``compiler``, default :func:`compiler_command`'s)."""
    if flags is not None:
        return tuple(flags)
    env = os.environ.get("CASGEAR_CFLAGS")
    return tuple(shlex.split(env)) if env else DEFAULT_FLAGS + isa_flags(compiler)


#: CPU features (``/proc/cpuinfo`` names) of the x86-64-v3 level (x86-64-v2's and v3's, as the
#: psABI lists them; Linux calls SSE3 ``pni``, LZCNT ``abm`` and shows OSXSAVE as ``xsave``).
X86_64_V3 = frozenset({"cx16", "lahf_lm", "popcnt", "pni", "sse4_1", "sse4_2", "ssse3",
                       "avx", "avx2", "bmi1", "bmi2", "f16c", "fma", "abm", "movbe", "xsave"})

#: What :func:`isa_flags` adds where the CPU and the compiler have x86-64-v3: its vector instructions
#: without fused multiply-adds, so that the results are the bits of ``-O3`` alone.  ``-mno-fma`` is
#: needed as well as ``-ffp-contract=off``: gcc 12's SLP vectoriser turns a pair ``a*c - b``, ``a*c + b``
#: into ``vfmaddsub`` whatever the contraction setting (found by review: 7 of 2000 random inputs of the
#: fault model's event stage gave other bits); without the FMA instructions it cannot.
ISA_FLAGS = ("-march=x86-64-v3", "-mno-fma", "-ffp-contract=off")


@lru_cache(maxsize=4)
def _cpuinfo(field: str) -> str | None:
    """The first ``field`` of ``/proc/cpuinfo`` (``model name``, ``flags``), or None where there is none."""
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith(field):
                return line.split(":", 1)[1].strip()
    return None


def _cpu_flags() -> frozenset:
    """The CPU's feature names (``/proc/cpuinfo``; empty where there is none)."""
    return frozenset((_cpuinfo("flags") or "").split())


@lru_cache(maxsize=8)
def _accepts(cc: str, flags: tuple[str, ...]) -> bool:
    """Whether compiler ``cc`` compiles a small function with ``flags`` (to an object file: the
    assembler must know the instructions too).  A yes is kept in the cache directory, named by the
    compiler's identity and the flags (a first check compiles, ~20-50 ms; later processes read one
    small file); a no is not kept (a transient failure must not stick), and a cache directory that
    is missing or read-only only costs the check."""
    try:
        ident = _compiler_identity(cc)
    except CompileError:
        return False
    h = hashlib.sha256("\0".join((ident, *flags)).encode()).hexdigest()[:24]
    memo = _shared_cache_dir(None, create=False) / f"casgear_flags_{h}"
    try:
        if memo.read_text().strip() == "ok":
            return True
    except (OSError, ValueError):
        pass
    with tempfile.TemporaryDirectory(prefix="casgear-flags-") as d:
        src = Path(d) / "t.c"
        src.write_text("void casgear_t(int n, double *restrict y, const double *restrict x) {\n"
                       "  for (int i = 0; i < n; ++i) y[i] = 2.0 * x[i] + y[i];\n}\n")
        try:
            r = subprocess.run([shutil.which(cc) or cc, *flags, "-O3", "-c", str(src), "-o", str(Path(d) / "t.o")],
                               capture_output=True, timeout=60)
        except (OSError, subprocess.TimeoutExpired):
            return False
    ok = r.returncode == 0
    if ok and memo.parent.is_dir():
        try:
            atomic_write(memo, "ok\n")
        except Exception:                            # read-only or full: the answer stands, unkept
            pass
    return ok


def _has_v3(cpu_flags: frozenset | None = None) -> bool:
    """Whether this CPU (``cpu_flags``, default ``/proc/cpuinfo``'s) is x86-64 with every feature of
    :data:`X86_64_V3`."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return False
    have = _cpu_flags() if cpu_flags is None else frozenset(cpu_flags)
    return X86_64_V3 <= have


def isa_flags(compiler: str | None = None, cpu_flags: frozenset | None = None) -> tuple[str, ...]:
    """:data:`ISA_FLAGS` where this CPU (``cpu_flags``, default ``/proc/cpuinfo``'s) has every feature
    of :data:`X86_64_V3` and the compiler accepts them, else ``()`` (another CPU, another
    architecture, an older compiler): the module docstring says why the bits do not change."""
    if not _has_v3(cpu_flags):
        return ()
    return ISA_FLAGS if _accepts(compiler_command(compiler), ISA_FLAGS) else ()


def _recorded(library: str | Path | None, field: str):
    """One field of a cached library's metadata (``<library>.json``), or None (no library, no
    metadata, no such field)."""
    if library is None:
        return None
    try:
        meta = json.loads(Path(library).with_suffix(".json").read_text())
    except (OSError, ValueError):
        return None
    return meta.get(field) if isinstance(meta, dict) else None


def library_compiler(library: str | Path | None) -> str | None:
    """The compiler (its resolved path, from the metadata's identity) a cached library was built with,
    or None: with :func:`library_flags`, how a library built later for the same map is built."""
    path = str(_recorded(library, "compiler") or "").split("|", 1)[0]
    return path if path and shutil.which(path) else None


def library_flags(library: str | Path | None) -> tuple[str, ...] | None:
    """The optimisation flags a cached library was built with (its metadata, without ``-fPIC
    -shared``), or None (no library or no metadata): what a library built for the same map later
    (the parameter tangent) is built with."""
    flags = _recorded(library, "flags")
    return None if not isinstance(flags, list) else tuple(f for f in flags if f not in _ALWAYS)


def runs_here(library: str | Path) -> bool:
    """Whether a cached library can run on this CPU: False when its metadata records
    :data:`ISA_FLAGS`' ``-march`` and this CPU lacks x86-64-v3 (a library built on another host
    that shares the cache or a pickled map's path; the cache key already keeps the two apart).
    No metadata: True (:func:`verify_library` decides)."""
    flags = library_flags(library) or ()
    return not (ISA_FLAGS[0] in flags and not _has_v3())


@lru_cache(maxsize=16)
def _compiler_identity(cc: str) -> str:
    exe = shutil.which(cc)
    if exe is None:
        raise CompileError(f"C compiler {cc!r} not found (set CASGEAR_CC to a working compiler)")
    try:
        r = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise CompileError(f"C compiler {cc!r} does not run: {exc}") from None
    if r.returncode != 0:
        raise CompileError(f"C compiler {cc!r} --version failed: {r.stderr.strip()[:200]}")
    first = (r.stdout.strip().splitlines() or [""])[0]
    return f"{os.path.realpath(exe)}|{first}"


@lru_cache(maxsize=1)
def _cpu_model() -> str:
    """The CPU model name."""
    return _cpuinfo("model name") or platform.processor() or platform.machine()


def _cpu_key() -> str:
    """What a ``-march=native`` build depends on: the CPU model and a digest of its feature flags (a virtual
    machine may hide instructions, AVX-512 say, under the same model name: a shared cache must not serve
    it a library built where they were there)."""
    flags = " ".join(sorted(_cpu_flags()))
    return f"{_cpu_model()} [{hashlib.sha256(flags.encode()).hexdigest()[:12]}]"


# CasADi's C99 branch of casadi_fmax/fmin calls libm fmax/fmin: gcc cannot
# inline those without -ffinite-math-only, so every dead zone (max(d - b, 0) +
# min(d + b, 0)) cost two function calls per mesh and RK4 stage.  A ternary
# compiles to maxsd/minsd.  Semantics differ only if the SECOND argument is
# NaN (then the ternary returns NaN, fmax the first argument), which can only
# make a NaN state more visible.
_MINMAX_PATCH = (
    ("casadi_real casadi_fmax(casadi_real x, casadi_real y) {",
     "static inline casadi_real casadi_fmax(casadi_real x, casadi_real y) {"),
    ("casadi_real casadi_fmin(casadi_real x, casadi_real y) {",
     "static inline casadi_real casadi_fmin(casadi_real x, casadi_real y) {"),
    ("  return fmax(x, y);", "  return x > y ? x : y;"),
    ("  return fmin(x, y);", "  return x < y ? x : y;"),
)


@lru_cache(maxsize=8)
def generator_digest(module_file: str) -> str:
    """SHA-256 of the code that turns a System into a library: ``module_file``
    (the generator module, e.g. rk4.py or cvodes.py) and this module.  Part of
    every fingerprint, so a changed generator never finds an old library."""
    h = hashlib.sha256()
    for mod in (module_file, __file__):
        h.update(Path(mod).read_bytes())
    return h.hexdigest()


#: Functions whose CasADi name ends so are *cold*: the event-located
#: step's tangent-carrying event stage (:mod:`casgear.solve.events`,
#: monodromy, LLE, ``dP/dp``), run on the few steps that contain a
#: switching event.  gcc compiles them at this level instead of the
#: library's: at -O3 the planetary stage (20k lines of C with its tangent)
#: took the compile from 5 s to 44 s; at -O1 the whole library takes 18 s.
#: The state-only stage (``events.STATE_STAGE_NAME``: ``advance``, sweeps,
#: the batch kernel) is not cold: it is compiled with the library's flags
#: (planetary model, 256 steps: events/plain 1.31x -> 1.29x best, 1.29x ->
#: 1.25x median; with the Newton iteration only where a sign changed,
#: ``events.EventStep._root_function``, the library compiles in 7.5 s as
#: before; docs/events.md).
COLD_SUFFIX = "_stage"
COLD_LEVEL = "O1"


def _cold_pragmas(src: str) -> str:
    """Wrap every cold function (``COLD_SUFFIX``) of CasADi's generated C in
    ``#pragma GCC optimize`` (gcc only; other compilers see nothing)."""
    out, inside = [], False
    for line in src.split("\n"):
        if line.startswith("/* cg_") and line.split(":", 1)[0].endswith(COLD_SUFFIX):
            out += ["#if defined(__GNUC__) && !defined(__clang__)", "#pragma GCC push_options",
                    f'#pragma GCC optimize ("{COLD_LEVEL}")', "#endif"]
            inside = True
        out.append(line)
        if inside and line == "}":
            out += ["#if defined(__GNUC__) && !defined(__clang__)", "#pragma GCC pop_options", "#endif"]
            inside = False
    return "\n".join(out)


def generate_source(functions: Iterable[ca.Function], *, inline_minmax: bool = True) -> str:
    """C source of ``functions`` in one translation unit (CasADi CodeGenerator),
    with ``casadi_fmax``/``casadi_fmin`` made inlinable (see ``_MINMAX_PATCH``;
    ``inline_minmax=False`` keeps CasADi's libm calls, to measure the difference)
    and cold functions compiled at ``COLD_LEVEL`` (:data:`COLD_SUFFIX`)."""
    cg = ca.CodeGenerator("casgear_gen.c", {"with_header": False, "verbose": False})
    for fn in functions:
        cg.add(fn)
    src = cg.dump()
    for old, new in _MINMAX_PATCH if inline_minmax else ():
        src = src.replace(old, new)
    return _cold_pragmas(src) if COLD_SUFFIX + ":" in src else src


def _key(source: str, cc_id: str, flags: tuple[str, ...]) -> str:
    h = hashlib.sha256()
    h.update(source.encode())
    h.update(b"\0" + cc_id.encode() + b"\0" + " ".join(flags).encode())
    if any(f.startswith(("-march=native", "-mtune=native", "-mcpu=native")) for f in flags):
        h.update(b"\0" + _cpu_key().encode() + platform.machine().encode())
    return h.hexdigest()


@contextlib.contextmanager
def _locked(path: Path):
    try:
        import fcntl
    except ImportError:  # pragma: no cover - non-POSIX: rely on atomic renames only
        yield
        return
    with open(path, "a+") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)


def build_library(functions: Sequence[ca.Function], *, cache_dir: str | Path | None = None,
                  compiler: str | None = None, flags: Sequence[str] | None = None,
                  label: str = "", source: str | None = None) -> Path:
    """Generate, compile and cache ``functions`` as one shared library.

    Parameters
    ----------
    functions : sequence of casadi.Function
        Loaded back by their names with :func:`load_library`.
    cache_dir, compiler, flags : optional
        See the module docstring.
    label : str
        Free text stored in the metadata (e.g. the system name); not part of the key.
    source : str, optional
        Pre-generated source of ``functions`` (skips :func:`generate_source`).

    Returns
    -------
    pathlib.Path
        The library.  A cache hit returns the same path without compiling.

    Raises
    ------
    CompileError
        No working compiler, or compilation failed (message has the
        compiler's first error lines).
    """
    t0 = time.perf_counter()
    cc = compiler_command(compiler)
    fl = default_flags(flags, cc)
    cc_id = _compiler_identity(cc)
    src = generate_source(functions) if source is None else source
    t_gen = time.perf_counter() - t0
    key = _key(src, cc_id, fl)[:24]

    def build(d: Path, tmp_so: str) -> dict:
        c_file = d / f"casgear_{key}.c"
        atomic_write(c_file, src)
        t1 = time.perf_counter()
        cmd = [shutil.which(cc) or cc, *fl, *_ALWAYS, str(c_file), "-o", tmp_so, "-lm"]
        try:
            r = subprocess.run(cmd, capture_output=True, text=True)
        except OSError as exc:
            raise CompileError(f"{cc!r} failed to start: {exc}") from None
        if r.returncode != 0:
            err = " | ".join(r.stderr.strip().splitlines()[:3])
            raise CompileError(f"{' '.join(cmd[:1] + list(fl))} failed (exit {r.returncode}): {err}")
        return {"label": label, "functions": [f.name() for f in functions], "compiler": cc_id,
                "flags": list(fl) + list(_ALWAYS), "casadi": ca.__version__, "source_bytes": len(src),
                "seconds_generate": round(t_gen, 3), "seconds_compile": round(time.perf_counter() - t1, 3)}

    return cached_library(key, build, cache_dir=cache_dir)


def cached_library(key: str, build, *, cache_dir: str | Path | None = None, prefix: str = "casgear_") -> Path:
    """The shared library ``<prefix><key>.so`` of the cache, built once: the cache's part of
    :func:`build_library`, and of every other library casgear compiles (the batch kernels,
    :mod:`casgear.dynamics.batch`), so that all are found, checked and written the same way.

    A sound copy (:func:`verify_library`: its recorded size and SHA-256) is returned as it is, in a
    read-only cache too (:func:`_readonly_hit`).  Otherwise, under the key's ``flock``
    (``<prefix><key>.lock``; a process that waited finds the library there), a damaged copy is
    discarded (one warning; a library of an older casgear without metadata silently) and
    ``build(d, tmp_so)`` is called: it writes the library to the temporary path ``tmp_so`` in the
    cache directory ``d`` (raising :class:`CompileError` on failure: no temporary file is left behind;
    the C source a build writes next to it stays, for inspection) and
    returns its metadata, to which the creation time, size and SHA-256 are added.  The metadata
    is written first, then the library moved into place (``os.replace``): a reader never sees a
    library without its record.  ``key`` must name everything the library depends on (its
    source, compiler and flags)."""
    name = f"{prefix}{key}.so"
    ro = _readonly_hit(cache_dir, name)
    if ro is not None:  # a read-only cache that already holds it: used as it is
        return ro
    d = _cache_dir(cache_dir)
    so = d / name
    if so.exists() and verify_library(so) is None:
        return so
    with _locked(d / f"{prefix}{key}.lock"):
        if so.exists():  # another process may have compiled it while we waited
            why = verify_library(so)
            if why is None:
                return so
            if why != _NO_METADATA:  # a library of an older casgear has none: rebuilt silently
                import warnings

                warnings.warn(f"casgear: cached library {so.name} is corrupt ({why}); rebuilding it",
                              RuntimeWarning, stacklevel=3)
            _discard(so)
        fd, tmp_so = tempfile.mkstemp(dir=d, prefix=f".{prefix}{key}.", suffix=".so")
        os.close(fd)
        try:
            meta = dict(build(d, tmp_so))
            os.chmod(tmp_so, 0o755)
            meta.update(created=time.strftime("%Y-%m-%dT%H:%M:%S"), library_bytes=os.path.getsize(tmp_so),
                        library_sha256=_file_digest(Path(tmp_so)))
            # metadata first: a library without it is never loaded (verify_library)
            atomic_write(d / f"{prefix}{key}.json", json.dumps(meta, indent=1))
            os.replace(tmp_so, so)
        finally:
            with contextlib.suppress(OSError):
                if os.path.exists(tmp_so):
                    os.unlink(tmp_so)
    return so


def _readonly_hit(cache_dir_arg, name: str) -> Path | None:
    """``name`` in the cache directory as asked, if that directory is there
    but not writable and holds a sound copy: read from it without creating
    the private temporary fallback (:func:`casgear.cachedir.cache_dir`),
    so a shared read-only cache is used with no recompile and nothing left
    behind."""
    raw = _shared_cache_dir(cache_dir_arg, create=False)
    if not (name.startswith("casgear_") and name.endswith(".so") and Path(name).name == name):
        return None
    if not raw.is_dir() or (os.access(raw, os.W_OK | os.X_OK) and _writable_fs(raw)):
        return None
    so = raw / name
    return so if so.exists() and verify_library(so) is None else None


def _writable_fs(d: Path) -> bool:
    """``os.access`` says nothing true for root on a read-only mount: ask the file system."""
    try:
        return not (os.statvfs(d).f_flag & os.ST_RDONLY)
    except OSError:
        return True


def _index_file(d: Path, fingerprint: str, cc_id: str, flags: tuple[str, ...]) -> Path:
    h = hashlib.sha256(f"{fingerprint}\0{cc_id}\0{' '.join(flags)}".encode()).hexdigest()[:24]
    return d / f"casgear_index_{h}"


def index_lookup(fingerprint: str, *, cache_dir: str | Path | None = None, compiler: str | None = None,
                 flags: Sequence[str] | None = None, compiler_id: str | None = None) -> Path | None:
    """The library recorded for ``fingerprint`` (and compiler, flags), if it exists.  ``compiler_id``:
    the compiler's identity as the caller already has it (not asked again)."""
    try:
        cc_id = _compiler_identity(compiler_command(compiler)) if compiler_id is None else str(compiler_id)
    except CompileError:
        return None
    raw = _shared_cache_dir(cache_dir, create=False)
    name = _index_file(raw, fingerprint, cc_id, default_flags(flags, compiler)).name
    with contextlib.suppress(OSError):  # a read-only cache: read its index where it is
        so = _readonly_hit(cache_dir, (raw / name).read_text().strip())
        if so is not None:
            return so
    d = _cache_dir(cache_dir)
    idx = _index_file(d, fingerprint, cc_id, default_flags(flags, compiler))
    try:
        so = d / idx.read_text().strip()
    except OSError:
        return None
    if not (so.name.startswith("casgear_") and so.suffix == ".so") or verify_library(so) is not None:
        return None
    return so


def index_store(fingerprint: str, library: Path, *, cache_dir: str | Path | None = None,
                compiler: str | None = None, flags: Sequence[str] | None = None,
                compiler_id: str | None = None) -> None:
    """Record ``library`` as the build of ``fingerprint`` (atomic write); ``compiler_id`` as in
    :func:`index_lookup`."""
    cc_id = _compiler_identity(compiler_command(compiler)) if compiler_id is None else str(compiler_id)
    d = _cache_dir(cache_dir)
    atomic_write(_index_file(d, fingerprint, cc_id, default_flags(flags, compiler)), Path(library).name)


def load_library(path: str | Path, names: Iterable[str]) -> dict[str, ca.Function]:
    """Load functions ``cg_<name>`` from a library built by :func:`build_library`.

    Returns a dict ``name -> casadi.Function`` (``casadi.external``).
    """
    why = verify_library(path)
    if why is not None:
        raise CompileError(f"cannot load {path}: {why}")
    path = str(Path(path))
    try:
        return {n: ca.external(f"cg_{n}", path) for n in names}
    except RuntimeError as exc:
        raise CompileError(f"cannot load {path}: {str(exc).splitlines()[0][:200]}") from None


def cache_entries(path: str | Path | None = None) -> list[dict]:
    """One dict per cached library: key, files, bytes, and its metadata."""
    d = cache_dir(path)
    out = []
    for so in sorted(d.glob("casgear_*.so")):
        if so.name.startswith("casgear_index_"):
            continue
        key = so.stem[len("casgear_"):]
        files = list(d.glob(f"casgear_{key}.*"))
        meta = {}
        with contextlib.suppress(OSError, ValueError):
            meta = json.loads((d / f"casgear_{key}.json").read_text())
        out.append({"key": key, "library": so, "bytes": sum(f.stat().st_size for f in files),
                    "mtime": so.stat().st_mtime, **meta})
    return out


def clear_cache(path: str | Path | None = None) -> tuple[int, int]:
    """Delete every casgear file in the cache directory.

    Returns ``(files_removed, bytes_freed)``.  Other files are left alone.
    """
    d = cache_dir(path)
    n = b = 0
    for f in list(d.glob("casgear_*")) + list(d.glob(".casgear_*")):
        with contextlib.suppress(OSError):
            sz = f.stat().st_size
            f.unlink()
            n += 1
            b += sz
    return n, b
