"""Floquet multipliers of products of segment Jacobians (casgear.orbits.floquet):
small multipliers exact where the naive product loses them."""
import numpy as np
import pytest

from casgear.errors import InputError
from casgear.orbits import floquet


def _rot(r, th):
    c, s = np.cos(th), np.sin(th)
    return r * np.array([[c, -s], [s, c]])


def _factors(rng, m, blocks):
    """``J_i = S_i D_i S_{i-1}^{-1}`` (``S_{-1} = S_{m-1}``): the product is
    similar to ``prod D_i``, block diagonal with known eigenvalues.

    ``blocks``: list of ("real", sequence of m values) or ("complex", m
    radii, m angles)."""
    n = sum(1 if b[0] == "real" else 2 for b in blocks)
    S = [np.eye(n) + 0.4 * rng.standard_normal((n, n)) for _ in range(m)]
    Ds = []
    for i in range(m):
        D = np.zeros((n, n))
        j = 0
        for b in blocks:
            if b[0] == "real":
                D[j, j] = b[1][i]
                j += 1
            else:
                D[j:j + 2, j:j + 2] = _rot(b[1][i], b[2][i])
                j += 2
        Ds.append(D)
    Js = [S[i] @ Ds[i] @ np.linalg.inv(S[i - 1]) for i in range(m)]
    _factors.last_bases = S
    exact = []
    for b in blocks:
        if b[0] == "real":
            exact.append(np.prod(b[1]))
        else:
            r, th = np.prod(b[1]), np.sum(b[2])
            exact += [r * np.exp(1j * th), r * np.exp(-1j * th)]
    return Js, floquet.sort_multipliers(np.array(exact))


def _error_bound(blocks, S, max_lift=floquet.MAX_LIFT):
    """First-order bound of the relative error of each multiplier, from the conditioning.

    A backward-stable method perturbs each factor by ``dJ_i`` with ``|dJ_i| <= c eps |J_i|``.  In
    the factors' own bases (``D_i = S_i^-1 J_i S_{i-1}``, diagonal blocks) that is
    ``|dD_i| <= c eps kappa(S_i) kappa(S_{i-1}) |D_i|``, and the multiplier ``prod_i d_{k,i}`` moves
    by the relative ``sum_i |dD_i| / |d_{k,i}|``.  ``c = q n^2``: ``n^2`` for the ``eig`` of the lift
    (and an ``n``-term inner product per entry), ``q`` for the products of ``q`` neighbouring
    factors :func:`floquet.multipliers` forms when the lift would exceed ``max_lift``.  This is the
    problem's conditioning times the method's backward error, not one machine's round-off."""
    m, n = len(S), S[0].shape[0]
    q, mm = 1, m
    while mm > 1 and mm * n > max_lift:
        mm, q = (mm + 1) // 2, 2 * q
    kappa = np.array([np.linalg.cond(Si, 2) for Si in S])
    dmax = np.max([np.abs(b[1]) for b in blocks], axis=0)
    out = []
    for b in blocks:
        total = q * n ** 2 * np.finfo(float).eps * np.sum(kappa * np.roll(kappa, 1) * dmax / np.abs(b[1]))
        out += [total] * (1 if b[0] == "real" else 2)
    return np.array(out)  # in the order of the blocks, which is the sorted order here


def _rel_err(mu, exact):
    return np.abs(mu - exact) / np.abs(exact)


@pytest.mark.parametrize("m", [6, 18, 40])
def test_small_multipliers_exact_where_naive_product_fails(m):
    rng = np.random.default_rng(m)
    blocks = [("real", np.exp(rng.uniform(-0.02, 0.03, m))),                      # ~1: the unstable one
              ("complex", np.exp(rng.uniform(-0.1, -0.05, m)), rng.uniform(0.2, 0.5, m)),
              ("real", -np.exp(rng.uniform(-2.0, -1.0, m))),                      # negative, small
              ("complex", np.exp(rng.uniform(-3.0, -2.0, m)), rng.uniform(0.5, 1.0, m)),
              ("real", np.exp(rng.uniform(-4.0, -3.0, m)))]                       # smallest: ~1e-60 at m = 40
    Js, exact = _factors(rng, m, blocks)
    mu = floquet.multipliers(Js)
    err = _rel_err(mu, exact)
    naive = _rel_err(floquet.naive_multipliers(Js), exact)
    bound = _error_bound(blocks, _factors.last_bases)
    print(f"\nm = {m}: |mu| {np.abs(exact)}\n  relative errors, lift: {err}\n  bound: {bound}\n  naive: {naive}")
    assert np.all(err < bound)
    assert bound.max() < 1e-6  # the bound is still 1e15 below what the naive product gets wrong
    # conjugate pairs exactly conjugate, real ones exactly real
    assert np.sum(mu.imag == 0) == 3
    if m >= 18:  # the naive product must fail there (the test can tell the two apart)
        assert naive.max() > 1e-3


def test_one_factor_is_plain_eig_and_sorted():
    rng = np.random.default_rng(1)
    J = rng.standard_normal((5, 5))
    mu = floquet.multipliers([J])
    np.testing.assert_allclose(np.sort_complex(mu), np.sort_complex(np.linalg.eigvals(J)), rtol=1e-13)
    assert np.all(np.diff(np.abs(mu)) <= 1e-15)


def test_product_order_and_log_det():
    rng = np.random.default_rng(2)
    Js = [rng.standard_normal((3, 3)) for _ in range(4)]
    M = Js[3] @ Js[2] @ Js[1] @ Js[0]
    np.testing.assert_allclose(floquet.product(Js), M, rtol=1e-13)
    s, ld = floquet.log_det(Js)
    np.testing.assert_allclose(s * np.exp(ld), np.linalg.det(M), rtol=1e-12)
    mu = floquet.multipliers(Js)
    np.testing.assert_allclose(np.prod(mu).real, np.linalg.det(M), rtol=1e-9)


def test_liouville_defect():
    mu = np.array([0.5 + 0.1j, 0.5 - 0.1j, 0.01])
    I = float(np.log(abs(np.prod(mu))))
    assert floquet.liouville_defect(mu, I) < 1e-14
    assert abs(floquet.liouville_defect(mu, I + 1e-3) - (np.exp(-1e-3) - 1) * -1) < 1e-12


def test_bad_input():
    with pytest.raises(InputError, match="empty"):
        floquet.multipliers([])
    with pytest.raises(InputError, match="square"):
        floquet.multipliers([np.eye(2), np.eye(3)])
    with pytest.raises(InputError, match="non-finite"):
        floquet.multipliers([np.full((2, 2), np.nan)])


def test_agrees_with_slicot_periodic_schur_if_installed():
    slycot = pytest.importorskip("slycot")
    rng = np.random.default_rng(5)
    m = 12
    Js, exact = _factors(rng, m, [("real", np.exp(rng.uniform(-3, 0, m))),
                                  ("complex", np.exp(rng.uniform(-2, -1, m)), rng.uniform(0, 1, m))])
    n = Js[0].shape[0]
    # MB03WD wants the factors in the order A_1 A_2 ... A_p (A_1 applied last)
    A = np.zeros((n, n, m), order="F")
    for i, J in enumerate(reversed(Js)):
        A[:, :, i] = J
    from slycot import mb03vd, mb03vy, mb03wd

    H, tau = mb03vd(n, 1, n, A)
    Q = mb03vy(n, 1, n, H, tau)
    out = mb03wd("E", "N", n, 1, n, 1, n, H, Q)
    W = out[-1]
    ref = floquet.sort_multipliers(np.asarray(W).ravel() if np.iscomplexobj(W) else W)
    np.testing.assert_allclose(floquet.multipliers(Js), ref, rtol=1e-8)
    np.testing.assert_allclose(ref, exact, rtol=1e-8)
