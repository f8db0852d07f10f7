"""CasADi functions evaluated at many points at once (collocation nodes, dense
orbits), compiled once per system and called through zero-copy buffers.

The CasADi virtual machine is the bottleneck of a collocation residual (the
gearbox's excitation is ~1300 operations per node), so the node functions are
generated as C, compiled with the package's compiler (:mod:`casgear.solve.compiled`,
cached on disk by content hash) and loaded lazily: nothing is built at import.
"""
from __future__ import annotations

import hashlib
import threading
import warnings
from typing import Callable

import casadi as ca
import numpy as np

__all__ = ["NodeFunctions", "node_functions", "call", "buffered"]

def call(F: ca.Function, args, buffers: dict | None = None) -> list[np.ndarray]:
    """Evaluate ``F`` on numpy arrays through ``Function.buffer`` (no DM
    conversions: 30x faster than a DM call for ~10^4 columns).  An argument
    with a single column is broadcast over a mapped function's columns.
    Outputs are dense ``(rows, cols)`` arrays, new on every call.
    ``buffers``: the caller's dict for ``F`` alone, where the buffer, the
    sizes and the input arrays (bound to the buffer once, the arguments copied
    in) are kept per thread (a buffer is not shared between threads)."""
    key = _get_ident()
    ent = None if buffers is None else buffers.get(key)
    if ent is None:
        buf, run = F.buffer()
        size_in = [F.size_in(i) for i in range(F.n_in())]
        ins = [np.empty((c, r)) for r, c in size_in]
        for i, a in enumerate(ins):
            buf.set_arg(i, memoryview(a))
        spec = [(r, c, r * c, a) for (r, c), a in zip(size_in, ins)]
        ent = (buf, run, spec, [(c, r) for r, c in (F.size_out(i) for i in range(F.n_out()))])
        if buffers is not None:
            buffers[key] = ent
    buf, run, spec, shape_out = ent
    for i, a in enumerate(args):
        r, c, rc, dst = spec[i]
        if type(a) is not np.ndarray or a.dtype != _F64:
            a = np.asarray(a, dtype=float)
        n = a.size
        if n == rc:
            a = a.reshape(c, r) if a.ndim == 1 or c == 1 else a.reshape(r, c).T
        elif n == r:
            a = a.reshape(1, r)                      # broadcast over the columns
        else:
            raise ValueError(f"{F.name()}: input {i} has {a.size} values, expected {r} x {c}")
        np.copyto(dst, a)
    outs = []
    for i, sh in enumerate(shape_out):
        o = np.empty(sh)
        _set_res(buf, i, memoryview(o))
        outs.append(o.T)
    run()
    return outs


_get_ident = threading.get_ident
_F64 = np.dtype(float)
_set_res = ca._casadi.FunctionBuffer_set_res


def buffered(F: ca.Function) -> Callable[..., list[np.ndarray]]:
    """``(*args) -> outputs`` of ``F`` through :func:`call`, with its own buffers."""
    return lambda *args, F=F, bufs={}: call(F, args, bufs)  # noqa: B006 - this function's buffers


class NodeFunctions:
    """A set of CasADi functions of one system, mapped over ``n`` columns on demand."""

    def __init__(self, fns: dict[str, ca.Function]):
        self.fns = fns
        self._maps: dict = {}

    def __contains__(self, name: str) -> bool:
        return name in self.fns

    def mapped(self, name: str, n: int) -> Callable[..., list[np.ndarray]]:
        """``(*args) -> outputs`` of ``fns[name]`` over ``n`` columns."""
        k = (name, int(n))
        if k not in self._maps:
            if len(self._maps) > 96:
                self._maps.clear()
            self._maps[k] = buffered(self.fns[name].map(int(n)) if n > 1 else self.fns[name])
        return self._maps[k]

    def accumulated(self, name: str, n: int) -> Callable[..., list[np.ndarray]]:
        """``(*args) -> outputs`` of ``fns[name].mapaccum(n)``: the first input
        and output carried from column to column (``Function.mapaccum``)."""
        k = (name, int(n), "accum")
        if k not in self._maps:
            if len(self._maps) > 96:
                self._maps.clear()
            self._maps[k] = buffered(self.fns[name].mapaccum(int(n)) if n > 1 else self.fns[name])
        return self._maps[k]

    def composed(self, key, build: Callable[[], ca.Function]) -> Callable[..., list[np.ndarray]]:
        """``(*args) -> outputs`` of a function composed of these (``build()``,
        called once per ``key``), kept with the mapped ones."""
        k = ("composed", key)
        if k not in self._maps:
            if len(self._maps) > 96:
                self._maps.clear()
            self._maps[k] = buffered(build())
        return self._maps[k]


#: Environment that decides which library an index entry names (cache directory, compiler, flags).
_ENV_KEYS = ("CASGEAR_CACHE_DIR", "CASGEAR_CC", "CC", "CASGEAR_CFLAGS", "HOME")
_LOOKUPS: dict = {}


def _index_lookup(fp: str):
    """:func:`casgear.solve.compiled.index_lookup`, remembered for this process
    (a new System of a model already loaded skips the index read and the
    library's verification; the entry is checked to still exist): ~1-3 ms per
    library and System object.  Only paths are kept here: the loaded functions
    live on their System (tests/test_sweep.py)."""
    import os

    from casgear.solve import compiled

    key = (fp,) + tuple(os.environ.get(k) for k in _ENV_KEYS)
    path = _LOOKUPS.get(key)
    if path is not None and path.exists():
        return path
    path = compiled.index_lookup(fp)
    if path is not None:
        if len(_LOOKUPS) > 256:
            _LOOKUPS.clear()
        _LOOKUPS[key] = path
    return path


def _compile(label: str, fns: dict[str, ca.Function], fingerprint: str | None = None) -> dict[str, ca.Function]:
    """``fns`` as compiled C (cached by content hash); the interpreted
    functions, with one warning, when no compiler works.  ``fingerprint``:
    also record the library under it (:func:`node_functions`)."""
    from casgear.solve import compiled

    names = sorted(fns)
    h = hashlib.sha256()
    for nm in names:
        ser = fns[nm].serialize()
        h.update(ser.encode() if isinstance(ser, str) else bytes(ser))
    h.update(("orbit-nodes", ca.__version__).__repr__().encode())
    fp = h.hexdigest()
    try:
        path = _index_lookup(fp)
        if path is None:
            path = compiled.build_library([fns[nm] for nm in names], label=label)
            compiled.index_store(fp, path)
        if fingerprint is not None:
            compiled.index_store(fingerprint, path)
        try:
            return {nm: ca.external(fns[nm].name(), str(path)) for nm in names}
        except RuntimeError as exc:
            raise compiled.CompileError(f"cannot load {path}: {str(exc).splitlines()[0][:200]}") from None
    except compiled.CompileError as exc:
        warnings.warn(f"casgear: cannot compile {label} ({exc}); using the interpreted CasADi functions "
                      "(same results, slower)", RuntimeWarning, stacklevel=4)
        return fns


def node_functions(system, key, make: Callable[[], dict[str, ca.Function]], *, compiled: bool = True,
                   label: str = "", fingerprint: str | None = None,
                   names: dict[str, str] | None = None) -> NodeFunctions:
    """The :class:`NodeFunctions` ``make()`` builds, compiled or not, cached on
    ``system`` under ``key``.

    ``fingerprint`` (with ``names``, the CasADi name of every function
    ``make()`` returns): a digest of everything ``make()``'s functions depend
    on (the model's CasADi functions, the generator's source, the settings).
    A library recorded under it is loaded without calling ``make()`` -- for
    functions whose construction costs more than their use (the fused
    collocation linearisation: ~0.1 s of SX building per System object)."""
    def build():
        if compiled and fingerprint is not None and names:
            from casgear.solve import compiled as cmod

            try:
                path = _index_lookup(fingerprint)
                if path is not None:
                    return NodeFunctions({k: ca.external(v, str(path)) for k, v in names.items()})
            except (RuntimeError, OSError, cmod.CompileError):
                pass                      # build it (below)
        fns = make()
        if compiled:
            fns = _compile(label or f"{system.name} (orbit nodes)", fns, fingerprint=fingerprint)
        return NodeFunctions(fns)

    return system.cached(("orbit_nodes", key, bool(compiled)), build)
