"""Floquet multipliers of a product of segment Jacobians, small ones included.

An orbit's monodromy is a product ``M = J_m ... J_2 J_1`` of segment
Jacobians (one per base period, or per multiple-shooting segment).  Forming
``M`` and calling ``eig`` loses every multiplier below ``eps ||M||``: for the
fault-period orbit of the gearbox (18 base periods, each contracting some
directions by 1e-2 or more) the small multipliers are 1e-30 and smaller, and
the naive product returns rounding noise for them (``tests/test_floquet.py``
shows it).  :func:`multipliers` works on the factors instead.

Method: the block-cyclic lift
-----------------------------
The ``(m n) x (m n)`` matrix

.. code-block:: text

        [ 0              J_m ]
    C = [ J_1  0             ]
        [      J_2  0        ]
        [           ...   0  ]

satisfies ``C^m = diag(J_m...J_1, J_1 J_m...J_2, ...)``: its eigenvalues are
the ``m``-th roots of the multipliers, each root of every multiplier once
(``m n`` values).  A backward-stable ``eig`` of ``C`` perturbs them by about
``kappa eps ||C||`` absolutely, i.e. a multiplier ``mu`` by a *relative*
``m kappa eps ||C|| / |mu|^(1/m)``: for ``mu = 1e-36`` over 18 factors of norm
1, ``|mu|^(1/18) = 0.01``, about 1e-12.  The naive product's error is
``eps ||M|| / |mu|``, 1e20 here.  This is the eigenvalue problem the
periodic Schur decomposition (Bojanczyk, Golub & Van Dooren 1992; SLICOT
MB03WD) solves with the structure kept; the unstructured ``eig`` of the lift
is the cheaper equivalent we use (``O((m n)^3)``: 72 x 72 for the fault
orbit, pairs of factors multiplied first, :data:`MAX_LIFT`), with two
safeguards:

* every factor is scaled to unit norm first (the scales multiply back in,
  in logarithms), so factors of very different size do not swamp each
  other in ``C``;
* the ``m n`` eigenvalues ``lambda`` are mapped to ``nu = lambda^m`` in
  log-polar form (no underflow) and grouped greedily: the largest left,
  with its ``m - 1`` nearest (relative distance in ``log nu``); the group's
  mean is the multiplier.  Conjugate pairs of a real product stay pairs;
  values whose imaginary part is below ``1e-10 |mu|`` and have no partner
  are made real.

References
----------
A. Bojanczyk, G. Golub, P. Van Dooren, "The periodic Schur decomposition.
Algorithms and applications", Proc. SPIE 1770 (1992).
K. Lust, "Improved numerical Floquet multipliers", Int. J. Bifurcation and
Chaos 11 (2001) 2389-2410.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from casgear.errors import InputError
from casgear.orbits.orbit import sort_multipliers

__all__ = ["multipliers", "product", "log_det", "naive_multipliers", "liouville_defect"]

#: Largest lift (m n) solved by one dense eig; above it neighbouring
#: factors are multiplied in pairs first (see :func:`multipliers`).  The QR
#: algorithm converges slowly on the lift (its eigenvalues come in circles
#: of equal modulus) and multi-threaded OpenBLAS makes that far worse on a
#: loaded machine: measured 1.8 s for 144 x 144 against 15 ms for 72 x 72.
MAX_LIFT = 96


def _check(jacobians) -> list[np.ndarray]:
    Js = [np.asarray(J, dtype=float) for J in jacobians]
    if not Js:
        raise InputError("jacobians: an empty list; give at least one segment Jacobian (n x n)")
    n = Js[0].shape[0] if Js[0].ndim == 2 else -1
    for i, J in enumerate(Js):
        if J.ndim != 2 or J.shape != (n, n):
            raise InputError(f"jacobians[{i}]: shape {J.shape}, every segment Jacobian must be square ({n} x {n})")
        if not np.isfinite(J).all():
            raise InputError(f"jacobians[{i}]: non-finite entries")
    return Js


def product(jacobians: Sequence[np.ndarray]) -> np.ndarray:
    """``M = J_m ... J_1`` (the first factor applied first)."""
    Js = _check(jacobians)
    M = Js[0].copy()
    for J in Js[1:]:
        M = J @ M
    return M


def naive_multipliers(jacobians: Sequence[np.ndarray]) -> np.ndarray:
    """``eig(J_m ... J_1)``, sorted: loses the multipliers below ``eps ||M||``
    (for comparison and tests only)."""
    return sort_multipliers(np.linalg.eigvals(product(jacobians)))


def log_det(jacobians: Sequence[np.ndarray]) -> tuple[float, float]:
    """``(sign, log|det M|)`` of the product from the factors' determinants
    (accurate whatever the size of ``det M``)."""
    sign, total = 1.0, 0.0
    for J in _check(jacobians):
        s, ld = np.linalg.slogdet(J)
        sign *= s
        total += ld
    return sign, total


def multipliers(jacobians: Sequence[np.ndarray], *, max_lift: int = MAX_LIFT) -> np.ndarray:
    """Eigenvalues of ``J_m ... J_1`` from the factors, small ones accurate.

    Parameters
    ----------
    jacobians : sequence of (n, n) arrays
        Segment Jacobians in the order they act (``J_1`` first).
    max_lift : int
        When ``m n`` exceeds it, neighbouring factors are multiplied in
        pairs (halving ``m``) until it does not: each pair product loses
        only what two factors can, far less than the whole product.

    Returns
    -------
    complex ndarray (n,)
        Sorted by modulus, largest first (:func:`casgear.orbits.sort_multipliers`).
        Multipliers too small for a float are 0.

    Raises
    ------
    InputError
        An empty list, factors of different or non-square shapes,
        non-finite entries.

    Notes
    -----
    Module docstring: eigenvalues of the scaled block-cyclic lift, raised to
    the ``m``-th power in log-polar form and grouped.
    """
    Js = _check(jacobians)
    n = Js[0].shape[0]
    while len(Js) > 1 and len(Js) * n > max_lift:
        Js = [Js[i + 1] @ Js[i] if i + 1 < len(Js) else Js[i] for i in range(0, len(Js), 2)]
    m = len(Js)
    if m == 1:
        return sort_multipliers(np.linalg.eigvals(Js[0]))
    scales = np.array([np.linalg.norm(J, 2) for J in Js])
    if np.any(scales == 0):  # a zero factor: every multiplier is 0
        return np.zeros(n, dtype=complex)
    log_scale = float(np.sum(np.log(scales)))
    C = np.zeros((m * n, m * n))
    for i, J in enumerate(Js):
        r = (i + 1) % m
        C[r * n:(r + 1) * n, i * n:(i + 1) * n] = J / scales[i]
    lam = np.linalg.eigvals(C)
    with np.errstate(divide="ignore"):
        lr = m * np.log(np.abs(lam))  # log |nu|
    th = np.angle(lam) * m            # arg nu (mod 2 pi)
    th = np.angle(np.exp(1j * th))
    used = np.zeros(lam.size, bool)
    out = []
    for _ in range(n):
        idx = np.flatnonzero(~used)
        j = idx[np.argmax(lr[idx])]
        if not np.isfinite(lr[j]):  # exact zeros left
            out.extend([0.0] * (n - len(out)))
            break
        dth = np.angle(np.exp(1j * (th[idx] - th[j])))
        d = np.hypot(np.where(np.isfinite(lr[idx]), lr[idx] - lr[j], np.inf), dth)
        sel = idx[np.argsort(d, kind="stable")[:m]]
        used[sel] = True
        r = float(np.mean(lr[sel])) + log_scale
        t = float(np.angle(np.mean(np.exp(1j * (th[sel] - th[j]))))) + th[j]
        out.append(np.exp(r) * np.exp(1j * t) if r > -745.0 else 0.0)
    mu = np.asarray(out, dtype=complex)
    return sort_multipliers(_tidy_conjugates(mu))


def _tidy_conjugates(mu: np.ndarray, tol: float = 1e-10) -> np.ndarray:
    """Make near-real multipliers without a conjugate partner real, and
    partners exact conjugates (the product of real factors is real)."""
    mu = mu.copy()
    free = np.ones(mu.size, bool)
    for i in range(mu.size):
        if not free[i]:
            continue
        free[i] = False
        if abs(mu[i].imag) <= tol * abs(mu[i]):
            mu[i] = mu[i].real
            continue
        cand = np.flatnonzero(free)
        if cand.size == 0:
            continue
        d = np.abs(mu[cand] - np.conj(mu[i])) / max(abs(mu[i]), np.finfo(float).tiny)
        k = cand[np.argmin(d)]
        if d.min() < 1e-6:
            avg = 0.5 * (mu[i] + np.conj(mu[k]))
            mu[i], mu[k] = avg, np.conj(avg)
            free[k] = False
    return mu


def liouville_defect(mu: np.ndarray, trace_integral: float) -> float:
    """``|det M - exp(I)| / exp(I)`` with ``det M = prod(mu)`` and ``I =
    int_0^{kT} tr J dtau``; computed in logarithms (no underflow).

    ``det M`` is taken from the multipliers, so the defect checks the small
    ones too (their product is most of ``det M`` when it is tiny)."""
    mu = np.asarray(mu, dtype=complex)
    if mu.size == 0 or not np.isfinite(mu).all() or np.any(mu == 0):
        return float("nan")
    logdet = complex(np.sum(np.log(mu)))
    return float(abs(np.exp(logdet - trace_integral) - 1.0))
