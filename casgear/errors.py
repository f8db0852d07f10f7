"""The package's vocabulary for outcomes: one error hierarchy and one status type.

Every layer imports this module (it imports nothing from casgear), so a
caller anywhere can tell the kinds of failure apart:

=====================  =====================================================
``InputError``         bad input: a key, a value, a unit, what is allowed.
                       Fix the call; retrying cannot help.  The CLI prints
                       its one-line message and exits with status 2.
``SpecError``          an ``InputError`` in a model file or ``--set``
                       override (raised by :mod:`casgear.spec` and the gear
                       layer).
``SolverError``        a computation could not be carried out (a compiler
                       that fails, a solver that stops).
``ConvergenceError``   an iteration did not converge (Newton, the static
                       state, a continuation corrector): a smaller step, a
                       better guess or other settings may succeed.
``StaticStateError``   no static state found (a ``ConvergenceError``).
``CompileError``       no working C compiler, or it failed (a ``SolverError``).
=====================  =====================================================

Results never raise for a numerical outcome: they carry a :class:`Status`
(``result.status``, ``result.ok``), e.g. a diverged integration, a Newton
iteration that did not converge, a failed point of a sweep.

The status codes (:data:`STATUS_CODES`) are a closed set:

``ok``
    Finished as asked.
``diverged``
    The state became non-finite (NaN or overflow).
``not-converged``
    An iteration (Newton, a corrector) stopped before its tolerance.
``failed``
    The computation raised (the message says what); or it could not start.
"""
from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "STOP_SIGNALS",
    "stop_requested",
    "HasStatus",
    "CasgearError",
    "InputError",
    "SpecError",
    "SolverError",
    "ConvergenceError",
    "StaticStateError",
    "CompileError",
    "SweepIncompleteError",
    "STATUS_CODES",
    "Status",
]


class CasgearError(Exception):
    """Base class of every error casgear raises on purpose."""


class InputError(CasgearError, ValueError):
    """Invalid input.  The message is one line naming the key (or argument),
    the value, its unit and what is allowed."""


class SpecError(InputError):
    """A model file or override is invalid (an :class:`InputError`)."""


class SolverError(CasgearError, RuntimeError):
    """A computation could not be carried out."""


class ConvergenceError(SolverError):
    """An iteration did not converge; other settings or a better start may
    succeed (a continuation corrector shrinks its step on this)."""


class StaticStateError(ConvergenceError):
    """Newton (and the relaxation fallback) found no static state."""


class CompileError(SolverError):
    """No working C compiler, or the compiler failed on the generated code."""


class SweepIncompleteError(SolverError):
    """Points of a sweep could not be computed for a reason that is not theirs
    (their worker process died on every attempt, the Dask cluster lost its
    workers).  They are *missing*, never stored as results; the finished
    chunks are kept in the sweep's ``chunks/`` directory and
    ``resume=True`` (``--resume``) computes the rest.

    Attributes
    ----------
    missing : tuple of int
        Point ids that were not computed.
    n_points : int
        Points of the whole sweep.
    result : SweepResult or None
        The finished points (``complete`` False).
    """

    def __init__(self, message: str, *, missing=(), n_points: int = 0, result=None):
        super().__init__(message)
        self.missing = tuple(int(i) for i in missing)
        self.n_points = int(n_points)
        self.result = result


#: The closed set of status codes (module docstring).
STATUS_CODES = ("ok", "diverged", "not-converged", "failed")


@dataclass(frozen=True, eq=False)
class Status:
    """Outcome of a computation: a code from :data:`STATUS_CODES` and a message.

    A status compares equal to its code (``status == "ok"``) and to another
    status with the same code and message; ``str(status)`` is the code.

    Parameters
    ----------
    code : str
        One of :data:`STATUS_CODES`.
    message : str
        Why, when the code is not ``"ok"``: what happened, where (e.g. the
        base period of a divergence), and what to try.

    Examples
    --------
    >>> s = Status("diverged", "state non-finite in base period 12")
    >>> s.ok, s == "diverged", str(s)
    (False, True, 'diverged')
    """

    code: str = "ok"
    message: str = ""

    def __post_init__(self):
        if self.code not in STATUS_CODES:
            raise InputError(f"status code = {self.code!r}: must be one of {', '.join(STATUS_CODES)}")
        object.__setattr__(self, "message", str(self.message))

    @property
    def ok(self) -> bool:
        """True when the code is ``"ok"``."""
        return self.code == "ok"

    @classmethod
    def of(cls, value: "Status | str | None", message: str = "") -> "Status":
        """A status from a status, a code or None (``"ok"``)."""
        if isinstance(value, Status):
            return value
        return cls("ok" if value is None else str(value), message)

    @classmethod
    def from_exception(cls, exc: BaseException) -> "Status":
        """``failed`` (``not-converged`` for a :class:`ConvergenceError`)
        with the exception's type and first line as message."""
        code = "not-converged" if isinstance(exc, ConvergenceError) else "failed"
        text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        return cls(code, f"{type(exc).__name__}: {text}"[:500])

    def __eq__(self, other) -> bool:
        if isinstance(other, Status):
            return self.code == other.code and self.message == other.message
        if isinstance(other, str):
            return self.code == other
        return NotImplemented

    def __hash__(self) -> int:
        return hash(self.code)

    def __str__(self) -> str:
        return self.code

    def __repr__(self) -> str:
        return f"Status({self.code!r}, {self.message!r})" if self.message else f"Status({self.code!r})"

    def as_dict(self) -> dict[str, str]:
        return {"status": self.code, "message": self.message}


class HasStatus:
    """What every result offers about its :class:`Status`: ``.ok`` and
    ``.message`` (a mixin for result dataclasses with a ``status`` field)."""

    __slots__ = ()

    @property
    def ok(self) -> bool:
        """True when the result's status is ``"ok"``."""
        return self.status.ok

    @property
    def message(self) -> str:
        """The status message (empty when ok)."""
        return self.status.message


#: Signals (SIGTERM, SIGINT) that asked this process to stop, appended by the command line's handlers
#: (:func:`casgear.cli.main.sigterm_as_interrupt`).  A handler raises ``KeyboardInterrupt``, but raised
#: inside a C extension's call it can come out as another exception; a loop that records a failed item
#: and goes on (a sweep point, a sweep chunk) checks :func:`stop_requested` there, so that the run
#: stops all the same (exit status 130, finished work kept) instead of recording the interrupt as a
#: failure and running to its end.
STOP_SIGNALS: list[int] = []


def stop_requested() -> bool:
    """True after a stop signal (:data:`STOP_SIGNALS`) in this process."""
    return bool(STOP_SIGNALS)
