"""The on-disk cache directory shared by every layer.

Compiled code (:mod:`casgear.solve.compiled`) and the mesh-stiffness cache
(:func:`casgear.gears.stiffness.planetary_tvms`) live in the same directory.
This module sits at the top of the layer order (``spec -> gears -> model ->
solve``), next to :mod:`casgear.spec`, and imports nothing from casgear, so
that ``gears`` can use it without importing ``solve``.

Directory: the ``path`` argument, else ``$CASGEAR_CACHE_DIR``, else
``~/.cache/casgear``.  When that directory cannot be created or written (a
file in the way, read-only, no permission), a private temporary directory
of this process is used instead, with one warning: caching still works for
this run, nothing is kept for the next.
"""
from __future__ import annotations

import os
import tempfile
import warnings
from pathlib import Path

__all__ = ["ENV_VAR", "cache_dir"]

#: Environment variable naming the cache directory.
ENV_VAR = "CASGEAR_CACHE_DIR"


_FALLBACK_DIRS: dict[str, Path] = {}


def _usable(d: Path) -> bool:
    """``d`` exists (or can be created), is a directory and is writable."""
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return d.is_dir() and os.access(d, os.W_OK | os.X_OK)


def cache_dir(path: str | Path | None = None, *, create: bool = True) -> Path:
    """The cache directory, created if missing (``create=True``).

    Parameters
    ----------
    path : path, optional
        Explicit directory; default ``$CASGEAR_CACHE_DIR``, else
        ``~/.cache/casgear``.
    create : bool
        Create the directory (and its parents); when it cannot be created or
        written, return a private temporary directory (one warning per
        process and directory).  ``create=False``: return the path as is.
    """
    p = Path(path) if path is not None else Path(os.environ.get(ENV_VAR) or Path.home() / ".cache" / "casgear")
    p = p.expanduser()
    if not create or _usable(p):
        return p
    key = str(p)
    if key not in _FALLBACK_DIRS:
        tmp = Path(tempfile.mkdtemp(prefix="casgear-cache-"))
        _FALLBACK_DIRS[key] = tmp
        warnings.warn(f"casgear: the cache directory {p} cannot be used (not a writable directory); "
                      f"using the temporary {tmp} for this run (set {ENV_VAR} to a writable directory "
                      f"to keep compiled code)", RuntimeWarning, stacklevel=3)
    return _FALLBACK_DIRS[key]
