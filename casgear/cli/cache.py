"""``casgear cache info|clear``: the compiled-library cache.

Libraries are keyed by the SHA-256 of their generated C source, compiler and
flags (``casgear.solve.compiled``); the directory is ``--cache-dir``, else
``$CASGEAR_CACHE_DIR``, else ``~/.cache/casgear``.
"""
from __future__ import annotations

import argparse
import time


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("cache", help="show or clear the compiled-library cache",
                       description="Show the compiled libraries (info: period maps, their tangents, batch "
                                   "kernels, signal functions) or delete everything casgear cached there "
                                   "(clear: the libraries and the stiffness tables).")
    p.add_argument("action", choices=["info", "clear"], help="info: list libraries; clear: delete them")
    p.add_argument("--cache-dir", default=None, metavar="DIR",
                   help="cache directory (default $CASGEAR_CACHE_DIR or ~/.cache/casgear)")
    p.set_defaults(func=run)


def _size(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB"):
        if n < 1000 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return f"{n:.1f} GB"  # pragma: no cover


def run(args: argparse.Namespace) -> int:
    from casgear.solve import compiled

    d = compiled.cache_dir(args.cache_dir)
    if args.action == "clear":
        n, b = compiled.clear_cache(d)
        print(f"removed {n} files ({_size(b)}) from {d}")
        return 0
    entries = compiled.cache_entries(d)
    total = sum(e["bytes"] for e in entries)
    print(f"cache directory: {d}")
    print(f"libraries: {len(entries)}, {_size(total)}")
    for e in entries:
        when = time.strftime("%Y-%m-%d %H:%M", time.localtime(e["mtime"]))
        flags = " ".join(e.get("flags", []))
        comp = e.get("seconds_compile")
        comp = f", compiled in {comp:.1f} s" if isinstance(comp, (int, float)) else ""
        print(f"  {e['key']}  {e.get('label', '?'):<24} {_size(e['bytes']):>9}  {when}  [{flags}{comp}]")
    return 0
