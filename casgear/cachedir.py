"""The on-disk cache directory shared by every layer.

Compiled code (:mod:`casgear.solve.compiled`) and the mesh-stiffness cache
(:func:`casgear.gears.stiffness.planetary_tvms`) live in the same directory.
This module sits at the top of the layer order (``spec -> gears -> model ->
solve``), next to :mod:`casgear.spec`, and imports nothing from casgear, so
that ``gears`` can use it without importing ``solve``.

Directory: the ``path`` argument, else ``$CASGEAR_CACHE_DIR``, else
``~/.cache/casgear``.
"""
from __future__ import annotations

import os
from pathlib import Path

__all__ = ["ENV_VAR", "cache_dir"]

#: Environment variable naming the cache directory.
ENV_VAR = "CASGEAR_CACHE_DIR"


def cache_dir(path: str | Path | None = None, *, create: bool = True) -> Path:
    """The cache directory, created if missing (``create=True``).

    Parameters
    ----------
    path : path, optional
        Explicit directory; default ``$CASGEAR_CACHE_DIR``, else
        ``~/.cache/casgear``.
    create : bool
        Create the directory (and its parents).

    Raises
    ------
    OSError
        ``create`` and the directory cannot be created.
    """
    p = Path(path) if path is not None else Path(os.environ.get(ENV_VAR) or Path.home() / ".cache" / "casgear")
    p = p.expanduser()
    if create:
        p.mkdir(parents=True, exist_ok=True)
    return p
