"""The data flow of DESIGN.md, checked on the source: every module of every
layer imports only the layers above it (module-level and function-level
imports alike, parsed with ``ast``), and the packaging lists every package."""
from __future__ import annotations

import ast
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "casgear"

#: Layer of each top-level part of the package, in the order of the data flow.
LAYERS = {
    "casgear.errors": 0, "casgear.io": 0, "casgear.spec": 0, "casgear.cachedir": 0,
    "casgear.gears": 1,
    "casgear.model": 2,
    "casgear.solve": 3,
    "casgear.dynamics": 4,
    "casgear.orbits": 5,
    "casgear.diagnosis": 6,
    "casgear.plots": 7,
    "casgear.report": 8, "casgear.studies": 8,
    "casgear.cli": 9,
}
#: What a layer must not know although it sits below (docs/architecture.md's table).
FORBIDDEN = {
    "casgear.model.lagrange": ("casgear.gears",),
    "casgear.model.components": ("casgear.gears",),
    "casgear.model.system": ("casgear.gears",),
    "casgear.model.examples": ("casgear.gears",),
    "casgear.solve": ("casgear.gears",),
    "casgear.dynamics": ("casgear.gears",),
    "casgear.orbits": ("casgear.gears",),
    "casgear.diagnosis": ("casgear.gears",),
    "casgear.gears": ("casadi",),
    "casgear.spec": ("casadi",),
}


def _part(module: str) -> str | None:
    for name in sorted(LAYERS, key=len, reverse=True):
        if module == name or module.startswith(name + "."):
            return name
    return None


def _modules():
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        yield ".".join(parts), path
    for path in sorted((ROOT / "studies").glob("*.py")):  # shipped as casgear.studies
        yield f"casgear.studies.{path.stem}", path


def _imports(module: str, path: Path):
    tree = ast.parse(path.read_text(), filename=str(path))
    is_pkg = path.name == "__init__.py"
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against this module's package
                base = module.split(".") if is_pkg else module.split(".")[:-1]
                base = base[:len(base) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            yield name, node.lineno
            for a in node.names:  # "from casgear import plots" imports casgear.plots
                yield f"{name}.{a.name}", node.lineno


MODULES = list(_modules())


def test_every_module_is_in_a_layer():
    unplaced = [m for m, _ in MODULES if m != "casgear" and _part(m) is None]
    assert not unplaced, f"modules outside the layer table: {unplaced}"
    assert len(MODULES) > 60


@pytest.mark.parametrize("module,path", MODULES, ids=[m for m, _ in MODULES])
def test_imports_follow_the_data_flow(module, path):
    me = _part(module)
    bad = []
    for name, line in _imports(module, path):
        if not name.startswith("casgear"):
            rules = [v for k, v in FORBIDDEN.items() if module == k or module.startswith(k + ".")]
            if any(name == f or name.startswith(f + ".") for fs in rules for f in fs):
                bad.append(f"line {line}: {name} (this layer does not know it)")
            continue
        other = _part(name)
        if other is None:  # the package root (__version__, the curated API) or a name in it
            continue
        if me is not None and LAYERS[other] > LAYERS[me]:
            bad.append(f"line {line}: {name} ({other} is below {me} in the data flow)")
        rules = [v for k, v in FORBIDDEN.items() if module == k or module.startswith(k + ".")]
        if any(name == f or name.startswith(f + ".") for fs in rules for f in fs):
            bad.append(f"line {line}: {name} (this layer does not know it)")
    assert not bad, f"{module}: " + "; ".join(bad)


def test_nothing_imports_the_cli_but_the_cli():
    users = sorted({m for m, p in MODULES for name, _ in _imports(m, p)
                    if (name == "casgear.cli" or name.startswith("casgear.cli.")) and not m.startswith("casgear.cli")})
    assert not users, users


def test_pyproject_lists_every_package():
    conf = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(conf["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in PKG.rglob("__init__.py")}
    assert found <= listed, f"packages missing from pyproject.toml: {sorted(found - listed)}"
    assert conf["package-dir"] == {"casgear.models": "models", "casgear.studies": "studies"}


def test_every_name_a_module_exports_exists():
    """Each module's ``__all__`` names only what the module has (``from module import *`` fails
    otherwise: ``casgear.report.analysis`` listed ``fault_section``, which lives in
    ``casgear.dynamics.results``)."""
    import importlib

    missing = []
    for path in sorted(PKG.rglob("*.py")):
        mod = ".".join(path.relative_to(ROOT).with_suffix("").parts)
        if mod.endswith(".__main__"):
            continue
        mod = mod.removesuffix(".__init__")
        m = importlib.import_module(mod)
        missing += [f"{mod}.{n}" for n in getattr(m, "__all__", ()) if not hasattr(m, n)]
    assert missing == []
