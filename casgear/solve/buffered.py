"""CasADi functions called on numpy arrays through ``Function.buffer``.

A call of a CasADi ``Function`` on DM arguments allocates the function's work
vector and zeroes it on every call.  For the compiled period maps that vector
is large (the planetary model's block function: ~460k doubles, 3.7 MB, above
glibc's mmap threshold, so every call maps, zeroes and unmaps fresh pages:
~40 % of a sweep's CPU, measured with ``perf`` and by setting
``MALLOC_MMAP_THRESHOLD_``; docs/benchmarks.md).  ``Function.buffer()``
allocates the work once; :class:`Buffered` keeps one buffer per thread (a
buffer must not be shared between threads) and binds numpy arrays to it, so a
call copies nothing but its outputs.

Arguments are dense numpy arrays (any shape with the input's number of
entries, read column-major as CasADi stores them), scalars, or ``DM``s
(converted once and kept by identity with a reference, so a table or start
value cached by its owner costs nothing per call).  Outputs come back as ``DM``-shaped dense arrays ``(rows, cols)``, new
on every call.  A function with a sparse input or output is called the plain
way (its arguments as given).

Its sibling :func:`casgear.orbits.nodes.call` serves the collocation node
functions: small inputs copied into arrays bound once (cheaper than binding
per call at that size) and a single column broadcast over a mapped
function's columns.  Here the inputs are never copied, which is what a 2 MB
excitation table needs; an input is bound again only when it is another array
than the one bound last (kept referenced until replaced, so its memory cannot
move: a cached table or parameter vector passed call after call is bound once).
"""
from __future__ import annotations

import threading

import casadi as ca
import numpy as np

__all__ = ["Buffered"]

#: DM arguments are converted once and kept by identity (with a reference, so an identity is never
#: reused while kept), at most this many per function: a caller that makes a new DM per call only
#: refills the cache (pass numpy arrays for values that change).
_KEEP_DMS = 64


class Buffered:
    """``fn`` called through per-thread ``Function.buffer`` s; see the module docstring."""

    def __init__(self, fn: ca.Function):
        self.fn = fn
        self.n_in, self.n_out = fn.n_in(), fn.n_out()
        self.size_out = [fn.size_out(i) for i in range(self.n_out)]
        self.nnz_in = [fn.nnz_in(i) for i in range(self.n_in)]
        self.dense = (all(fn.sparsity_in(i).is_dense() for i in range(self.n_in))
                      and all(fn.sparsity_out(i).is_dense() for i in range(self.n_out)))
        self._threads: dict[int, tuple] = {}
        self._kept: dict[int, tuple[ca.DM, np.ndarray]] = {}

    def __getstate__(self):
        return {"fn": self.fn}

    def __setstate__(self, state):
        self.__init__(state["fn"])

    def _array(self, i: int, a) -> np.ndarray:
        if isinstance(a, ca.DM):
            hit = self._kept.get(id(a))
            if hit is None or hit[0] is not a:
                if len(self._kept) >= _KEEP_DMS:
                    self._kept.clear()
                hit = (a, np.ascontiguousarray(np.asarray(a.full(), dtype=float).ravel(order="F")))
                self._kept[id(a)] = hit
            return hit[1]
        if not (type(a) is np.ndarray and a.ndim == 1 and a.dtype == np.float64 and a.flags.c_contiguous):
            a = np.asarray(a, dtype=float)
            a = a.ravel(order="F") if a.ndim > 1 else a.reshape(-1)
            a = np.ascontiguousarray(a)
        if a.size != self.nnz_in[i]:
            raise ValueError(f"{self.fn.name()}: input {i} has {a.size} values, expected {self.nnz_in[i]}")
        return a

    def __call__(self, *args) -> list[np.ndarray]:
        if not self.dense:
            out = self.fn(*args)
            out = out if isinstance(out, (list, tuple)) else [out]
            return [np.asarray(o.full(), dtype=float) for o in out]
        key = threading.get_ident()
        ent = self._threads.get(key)
        if ent is None:
            ent = self._threads[key] = (*self.fn.buffer(), [None] * self.n_in)
        buf, run, bound = ent
        for i, a in enumerate(args):
            a = self._array(i, a)
            if a is not bound[i]:         # the array bound last stays referenced: its memory cannot move
                buf.set_arg(i, memoryview(a))
                bound[i] = a
        outs = []
        for i, (r, c) in enumerate(self.size_out):
            o = np.empty((c, r))
            outs.append(o)
            buf.set_res(i, memoryview(o))
        run()
        return [o.T for o in outs]
