"""The ``casgear`` command.  One module per subcommand in ``casgear.cli``;
each defines ``register(subparsers)`` which adds its parser and sets
``func`` to a ``run(args) -> int``.

Input errors (:class:`casgear.errors.InputError`, the model file's
``SpecError`` among them) print one line ``casgear: error: ...`` and exit
with status 2, never a traceback; a solver that cannot run
(:class:`casgear.errors.SolverError`) prints one line and exits with 1.
Warnings print as one line each (``casgear: warning: ...``, never a source
dump) while a command runs (:func:`one_line_warnings`).  Figures use
matplotlib's Agg backend, chosen here (the plotting modules do not choose a
backend at import).
"""
from __future__ import annotations

import argparse
import contextlib
import importlib
import sys
import warnings

from casgear import __version__
from casgear.errors import InputError, SolverError

#: Subcommand modules, in the order ``--help`` lists them.
COMMANDS = [
    "stiffness",
    "simulate",
    "codegen",
    "cache",
    "modes",
    "model",
    "sweep",
    "reproduce",
    "orbit",
    "continue_",
]


def add_model_args(parser: argparse.ArgumentParser, *, nargs: str | None = None) -> None:
    """The arguments every model command shares: MODEL and ``--set``."""
    parser.add_argument("model", metavar="MODEL", nargs=nargs,
                        help="model file (models/*.toml) or bundled name, e.g. paper-fault")
    parser.add_argument("--set", dest="overrides", metavar="SECTION.KEY=VALUE", action="append", default=[],
                        help="override a model value, e.g. --set gears.module_mm=2.5 (repeatable)")


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    print(f"casgear: warning: {str(message).splitlines()[0]}", file=sys.stderr if file is None else file)


@contextlib.contextmanager
def one_line_warnings():
    """Show warnings as ``casgear: warning: <first line>`` on stderr while
    the block runs (the one warning hook of the command line)."""
    old = warnings.showwarning
    warnings.showwarning = _one_line_warning
    try:
        yield
    finally:
        warnings.showwarning = old


def use_agg_backend() -> None:
    """Draw without a display (the command line writes PNG files only)."""
    import matplotlib

    matplotlib.use("Agg")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="casgear",
        description="Nonlinear dynamics of planetary gear trains with tooth faults: mesh stiffness, "
                    "CasADi models, compiled integrators, bifurcation analysis.")
    parser.add_argument("--version", action="version", version=f"casgear {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"casgear.cli.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    use_agg_backend()
    try:
        with one_line_warnings():
            return int(args.func(args) or 0)
    except InputError as exc:
        print(f"casgear: error: {exc}", file=sys.stderr)
        return 2
    except SolverError as exc:
        print(f"casgear: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("casgear: interrupted; finished work is kept (resume with --resume where offered)", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
