"""casgear: nonlinear dynamics of planetary gear trains with tooth faults.

The public API is curated here; implementation modules stay behind it.
Layers (each imports only the ones above it): spec -> gears -> model ->
solve -> dynamics -> plots/report/cli.  See docs/architecture.md.

Imports are lazy (PEP 562): ``import casgear`` loads neither CasADi nor
numpy, and each name below is imported on first use (``casgear.load_model``
loads the spec module, ``casgear.System`` the model's), so a command line
that fails on its input, or prints its help, starts in a fraction of a
second.  The subpackages (``casgear.model``, ``casgear.gears``,
``casgear.solve``, ``casgear.orbits``, ``casgear.plots``, ``casgear.report``)
do the same with :func:`_lazy_attributes`.
"""
from __future__ import annotations

import importlib



def _package_version() -> str:
    # importlib.metadata costs ~0.1-0.25 s to import (email, zipfile, ...): only on first use
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("casgear")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        return "0.1.0"


def _lazy_attributes(package: str, exports: dict[str, str]):
    """``(__getattr__, __dir__)`` for a package whose public names live in
    its modules: ``exports[name] = module``.  A name is imported on first
    access and then stored in the package (later accesses are plain
    attribute lookups); a submodule name (``casgear.model.planetary``) is
    imported as such."""
    def __getattr__(name: str):
        mod = exports.get(name)
        pkg = importlib.import_module(package)
        if mod is None:
            try:
                value = importlib.import_module(f"{package}.{name}")
            except ModuleNotFoundError as exc:
                if exc.name != f"{package}.{name}":
                    raise
                raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        else:
            value = getattr(importlib.import_module(mod), name)
        setattr(pkg, name, value)
        return value

    def __dir__():
        return sorted(set(vars(importlib.import_module(package))) | set(exports))

    __getattr__.exports = dict(exports)  # what the package offers, for tests and tools
    return __getattr__, __dir__


_getattr, __dir__ = _lazy_attributes(__name__, {
    "ModelSpec": "casgear.spec",
    "SpecError": "casgear.spec",
    "load_model": "casgear.spec",
    "Excitation": "casgear.model.system",
    "System": "casgear.model.system",
    "TableExcitation": "casgear.model.system",
})


def __getattr__(name: str):
    if name == "__version__":
        v = _package_version()
        globals()["__version__"] = v
        return v
    return _getattr(name)


__getattr__.exports = _getattr.exports


__all__ = [
    "__version__",
    "ModelSpec",
    "SpecError",
    "load_model",
    "Excitation",
    "System",
    "TableExcitation",
]
