"""The closed sets of the orbit layer: kinds of special points and why a branch stops.

Both are string enums, so a member compares equal to its text (``Kind.FOLD ==
"fold"``) and tables and JSON keep the plain strings they always had.
"""
from __future__ import annotations

from enum import Enum

__all__ = ["Kind", "Stop", "SPECIAL_KINDS", "STOP_REASONS"]


class _Text(str, Enum):
    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)


class Kind(_Text):
    """Kinds of special points of a branch (docs/continuation.md).

    ``FOLD`` (a multiplier +1, the parameter turns), ``PERIOD_DOUBLING``
    (a real multiplier -1), ``NEIMARK_SACKER`` (a complex pair on the unit
    circle), ``BRANCH_POINT`` (a multiplier +1, the parameter goes on),
    ``GRAZING`` (an extremum of a dead-zone deflection touches its edge).
    """

    FOLD = "fold"
    PERIOD_DOUBLING = "period-doubling"
    NEIMARK_SACKER = "neimark-sacker"
    BRANCH_POINT = "branch-point"
    GRAZING = "grazing"

    @classmethod
    def of(cls, value) -> "Kind":
        from casgear.errors import InputError

        try:
            return cls(value)
        except ValueError:
            raise InputError(f"kind {value!r}: not a kind of special point; allowed: "
                             f"{', '.join(k.value for k in cls)}") from None


class Stop(_Text):
    """Why a direction of a branch ended.

    ``BOUND`` (the parameter bound was reached: the last point lies on it),
    ``CLOSED_LOOP`` (the branch returned to its start), ``MERGED`` (a doubled
    branch returned to its parent at a period doubling), ``MAX_STEPS``
    (the step budget ran out before a bound: the branch is incomplete),
    ``CORRECTOR_FAILED`` (the corrector failed down to the smallest step).
    Only the first three are a complete direction (:attr:`complete`).
    """

    BOUND = "bound"
    CLOSED_LOOP = "closed-loop"
    MERGED = "merged"
    MAX_STEPS = "max-steps"
    CORRECTOR_FAILED = "corrector-failed"

    @property
    def complete(self) -> bool:
        """The direction ended where it should (not on a budget or a failure)."""
        return self in (Stop.BOUND, Stop.CLOSED_LOOP, Stop.MERGED)


#: The kinds as strings, in the documented order.
SPECIAL_KINDS = tuple(k.value for k in Kind)
#: The stop reasons as strings.
STOP_REASONS = tuple(s.value for s in Stop)
