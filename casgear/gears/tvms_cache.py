"""The on-disk cache of the PEM pair curves: content-hashed ``.npz`` files
(never pickle), written atomically by :func:`casgear.io.atomic_write` and
verified array by array when read (docs/stiffness.md, "TVMS cache").
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from casgear.gears.pair import PairCurve
from casgear.gears.splines import PiecewiseCubic
from casgear.gears.tooth import TERMS
from casgear.errors import InputError
from casgear.io import atomic_write
from casgear.spec import ModelSpec

__all__ = ["TVMS_SPEC_KEYS", "TVMS_CACHE_VERSION", "tvms_cache_key", "cache_path", "save", "load", "CacheFileError"]


#: The model-file values the pair curves depend on, per section (``"*"``: the
#: whole section): what :func:`tvms_cache_key` hashes.  A test records every
#: value :func:`planetary_tvms` reads and checks it is here (except
#: ``numerics.points_per_cycle``, read on every call, never cached).
TVMS_SPEC_KEYS = {
    "gears": "*",
    "planets": "*",
    "fault": "*",
    "material": ("youngs_modulus_GPa", "poisson_ratio"),
    "mesh": ("ring_foundation",),
    "numerics": ("quadrature_points",),
}

#: Format of the cache files; part of the key.
TVMS_CACHE_VERSION = 1

#: healthy curve of the mesh each chipped curve may share its spline with
_SHARES = {"chip_sp": "pair_sp", "chip_rp": "pair_rp"}

_SOURCES_DIGEST: str | None = None


class CacheFileError(Exception):
    """A cache file that cannot be used (truncated, corrupt, another key)."""


def _cache_dir() -> Path:
    from casgear.cachedir import cache_dir
    return cache_dir()


def cache_path(key: str) -> Path | None:
    """The cache file of ``key`` (:func:`tvms_cache_key`), None when no cache
    directory can be had (then the curves are just computed)."""
    try:
        return _cache_dir() / f"casgear_tvms_{key[:24]}.npz"
    except OSError:
        return None


def _sources_digest() -> str:
    """SHA-256 of the code the pair curves come from: every module of
    ``casgear/gears`` plus ``casgear/spec.py`` (units) and ``casgear/cachedir.py``."""
    global _SOURCES_DIGEST
    if _SOURCES_DIGEST is None:
        import casgear.cachedir
        import casgear.spec
        here = Path(__file__).resolve().parent
        h = hashlib.sha256()
        for f in sorted(here.glob("*.py")) + [Path(casgear.spec.__file__), Path(casgear.cachedir.__file__)]:
            h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
        _SOURCES_DIGEST = h.hexdigest()
    return _SOURCES_DIGEST


def tvms_cache_key(spec: ModelSpec, *, nodes_per_segment: int = 160, quadrature_points: int | None = None) -> str:
    """SHA-256 (hex) of everything the pair curves of :func:`planetary_tvms` depend on.

    The file-unit values of :data:`TVMS_SPEC_KEYS` (not the model name,
    bodies, loads, damping, STE or dynamics), the keyword arguments (``quadrature_points``
    resolved), the source of ``casgear/gears/*.py``, ``casgear/spec.py`` and
    ``casgear/cachedir.py``, the numpy and scipy versions (full version
    strings: a spline solve that changes in a minor release would otherwise
    serve stale bits) and :data:`TVMS_CACHE_VERSION`.
    """
    import scipy
    nq = int(quadrature_points or spec.get("numerics.quadrature_points"))
    blob = {
        "version": TVMS_CACHE_VERSION,
        "spec": {sec: {k: v for k, v in spec.raw[sec].items() if keys == "*" or k in keys}
                 for sec, keys in TVMS_SPEC_KEYS.items() if sec in spec.raw},
        "nodes_per_segment": int(nodes_per_segment),
        "quadrature_points": nq,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "sources": _sources_digest(),
    }
    return hashlib.sha256(json.dumps(blob, sort_keys=True, default=repr).encode()).hexdigest()


def _arrays_digest(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def save(path: Path, key: str, curves: dict) -> bool:
    """Write the pair curves (breaks, spline knots and coefficients) as .npz,
    atomically (:func:`casgear.io.atomic_write`).  A read-only or full cache
    directory is no error: the result stands without it (returns False)."""
    arrays: dict[str, np.ndarray] = {}
    layout = {}
    for name, curve in curves.items():
        shared = curves.get(_SHARES.get(name, ""), None)
        arrays[f"{name}.breaks"] = np.asarray(curve.breaks, dtype=float)
        kinds = []
        for j, seg in enumerate(curve.segments):
            if seg is None:
                kinds.append("zero")
            elif shared is not None and seg is shared.segments[0]:
                kinds.append("shared")  # the healthy spline itself (bitwise healthy there)
            else:
                kinds.append("own")
                ks, ts = seg
                arrays[f"{name}.{j}.x"] = ks.x
                arrays[f"{name}.{j}.k"] = ks.c
                arrays[f"{name}.{j}.terms"] = ts.c
                if not (ks.extrapolate is True and ts.extrapolate is True and ks.axis == 0 and ts.axis == 1
                        and np.array_equal(ts.x, ks.x)):
                    raise ValueError("pair curve splines of an unexpected form (not from PairCurve.tabulate)")
        layout[name] = kinds
    meta = {"version": TVMS_CACHE_VERSION, "key": key, "layout": layout, "digest": _arrays_digest(arrays)}
    try:
        atomic_write(path, lambda tmp: np.savez(tmp, __meta__=np.array(json.dumps(meta)), **arrays))
    except (OSError, InputError):
        return False
    return True


def load(path: Path, key: str) -> dict:
    """Read and verify a cache file (format, key, layout, shapes, digest of
    every array); :class:`CacheFileError` when anything is off."""
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {name: z[name] for name in z.files}
    except Exception as err:  # noqa: BLE001 - zip, npy or OS errors of a damaged file all mean: rebuild
        raise CacheFileError(f"unreadable: {type(err).__name__}: {str(err)[:120]}") from None
    try:
        meta = json.loads(str(arrays.pop("__meta__")))
        if meta.get("version") != TVMS_CACHE_VERSION or meta.get("key") != key:
            raise CacheFileError("written for another key or format")
        if meta.get("digest") != _arrays_digest(arrays):
            raise CacheFileError("array digest mismatch")
        curves = {}
        for name in ("pair_sp", "pair_rp", "chip_sp", "chip_rp"):  # healthy curves first (shared splines)
            if name not in meta["layout"]:
                continue
            breaks = arrays[f"{name}.breaks"]
            kinds = meta["layout"][name]
            if breaks.ndim != 1 or breaks.size != len(kinds) + 1 or not np.all(np.diff(breaks) > 0):
                raise CacheFileError(f"{name}: bad breaks")
            segs = []
            for j, kind in enumerate(kinds):
                if kind == "zero":
                    segs.append(None)
                elif kind == "shared":
                    segs.append(curves[_SHARES[name]].segments[0])
                elif kind == "own":
                    x, kc, tc = arrays[f"{name}.{j}.x"], arrays[f"{name}.{j}.k"], arrays[f"{name}.{j}.terms"]
                    n = x.size - 1
                    if (x.ndim != 1 or n < 1 or kc.shape != (4, n) or tc.shape != (4, n, len(TERMS))
                            or not (np.all(np.isfinite(kc)) and np.all(np.isfinite(tc)) and np.all(np.diff(x) > 0))):
                        raise CacheFileError(f"{name}: segment {j} has bad shapes or values")
                    segs.append((PiecewiseCubic(kc, x, 0), PiecewiseCubic(tc, x, 1)))
                else:
                    raise CacheFileError(f"{name}: unknown segment kind {kind!r}")
            curves[name] = PairCurve(breaks, segs)
        if "pair_sp" not in curves or "pair_rp" not in curves:
            raise CacheFileError("healthy curves missing")
    except CacheFileError:
        raise
    except (KeyError, ValueError, TypeError, IndexError) as err:
        raise CacheFileError(f"inconsistent: {type(err).__name__}: {str(err)[:120]}") from None
    return curves
