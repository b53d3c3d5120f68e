"""Brenner's wall factor (seed eq. 6–7): exact series, closed form, Taichi form."""

import math
import warnings
from decimal import Decimal, getcontext

import numpy as np
import pytest

from dem_drum.brenner import (
    NEAR_C0,
    NEAR_COEFFS,
    brenner_factor,
    brenner_factor_nb,
    brenner_series,
    fit_closed_form,
)


def brenner_decimal(eps: float, prec: int = 50) -> float:
    """Seed eq. 6 literally (no rearrangement), in ``prec``-digit decimal arithmetic, which
    resolves the near-wall cancellation by brute precision."""
    getcontext().prec = prec
    e = Decimal(repr(float(eps)))
    c = 1 + e
    a = (c + (c * c - 1).sqrt()).ln()

    def sinh(x):
        ex = x.exp()
        return (ex - 1 / ex) / 2

    sa, s2a = sinh(a), sinh(2 * a)
    tol = Decimal(10) ** (-(prec - 10))
    tot, n = Decimal(0), 1
    while True:
        k = 2 * n + 1
        num = 2 * sinh(k * a) + k * s2a
        den = 4 * sinh((Decimal(n) + Decimal(1) / 2) * a) ** 2 - k * k * sa * sa
        t = Decimal(n * (n + 1)) / Decimal((2 * n - 1) * (2 * n + 3)) * (num / den - 1)
        tot += t
        if n > 3 and t < tol * tot:
            return float(Decimal(4) / Decimal(3) * sa * tot)
        n += 1


@pytest.mark.parametrize("eps", [1e-4, 1e-3, 1e-2, 0.1, 0.5, 1.0, 2.0, 10.0, 1e2, 1e4])
def test_series_matches_literal_formula_in_high_precision(eps):
    ref = brenner_decimal(eps)
    assert brenner_series(eps, 1.0) == pytest.approx(ref, rel=1e-12)
    assert brenner_factor(eps, 1.0) == pytest.approx(ref, rel=1e-12)


def test_closed_form_against_series_over_full_range():
    eps = np.logspace(-7, 4, 3001)
    r = 145e-6
    ref = brenner_series(eps * r, r)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lam = brenner_factor(eps * r, r)
    rel = np.abs(lam / ref - 1)
    assert rel.max() < 1e-6  # the required accuracy
    assert rel.max() < 1e-12  # what the fit actually achieves
    nb = np.array([brenner_factor_nb(e * r, r) for e in eps[::10]])
    assert np.abs(nb / ref[::10] - 1).max() < 1e-12


@pytest.mark.parametrize("eps, value, tol", [(0.1, 11.459, 5e-4), (0.01, 101.90, 5e-5), (1.0, 2.1255, 5e-5)])
def test_tabulated_values(eps, value, tol):
    # Brenner (1961) table / physics.md
    assert brenner_factor(eps * 1e-4, 1e-4) == pytest.approx(value, rel=tol)


def test_near_wall_asymptote_cox_brenner():
    eps = np.logspace(-7, -4, 20)
    lam = brenner_series(eps, 1.0)
    cb = 1 / eps + 0.2 * np.log(1 / eps) + 0.9713
    # λ − (Cox–Brenner) = O(ε ln ε): tiny in absolute terms
    assert np.all(np.abs(lam - cb) < 1e-4 + 0.1 * eps * np.log(1 / eps))
    assert NEAR_C0 == pytest.approx(0.9713, abs=1e-4)
    assert NEAR_COEFFS[0][0] == pytest.approx(-1.0 / 21.0, rel=1e-4)  # Cox & Brenner's ε ln ε term


def test_far_field_asymptote():
    h_over_r = np.logspace(2, 6, 9)  # centre distance / radius
    lam = brenner_series(h_over_r - 1.0, 1.0)
    u = 1 / h_over_r
    first = 1 + 9 / 8 * u
    assert np.all(np.abs(lam - first) < 2 * u**2)  # next term is (81/64) u²
    second = 1 + 9 / 8 * u + (9 / 8 * u) ** 2
    assert np.all(np.abs(lam - second) < u**3 + 1e-14)  # u³ coefficient (9/8)³ − 1/2 ≈ 0.92; + rounding


def test_limits_and_broadcasting():
    assert brenner_factor(0.0, 1.0) == math.inf
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert brenner_factor(5e-324, 1.0) == math.inf
        assert brenner_factor(1e300, 1.0) == 1.0
        big = brenner_series(np.array([9e5, 2e6, 1e300]), 1.0)
    assert np.all(np.isfinite(big))
    assert big[0] == pytest.approx(brenner_factor(9e5, 1.0), rel=1e-14)
    assert big[1] == pytest.approx(1 + 9 / 8 / (1 + 2e6), rel=1e-12)
    assert brenner_factor(math.inf, 1.0) == 1.0
    out = brenner_factor(np.array([[1e-3], [1.0]]), np.array([1.0, 2.0]))
    assert out.shape == (2, 2)
    assert out[0, 1] == pytest.approx(brenner_factor(1e-3, 2.0))
    assert isinstance(brenner_factor(1e-5, 1e-4), float)
    with pytest.raises(ValueError):
        brenner_factor(-1e-6, 1e-4)
    with pytest.raises(ValueError):
        brenner_factor(np.nan, 1e-4)
    with pytest.raises(ValueError):
        brenner_factor(1e-6, 0.0)
    # monotone: closer to the wall → larger drag
    eps = np.logspace(-7, 4, 2000)
    assert np.all(np.diff(brenner_factor(eps, 1.0)) < 0)


def test_million_gaps_finite_and_warning_free():
    rng = np.random.default_rng(0)
    gaps = 145e-6 * 10 ** rng.uniform(-7, 4, 1_000_000)
    brenner_factor(gaps[:10], 145e-6)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lam = brenner_factor(gaps, 145e-6)
    assert np.all(np.isfinite(lam)) and np.all(lam >= 1.0)
    # vectorised evaluation equals the scalar one, and drag falls monotonically with the gap
    for i in (0, 1, 999_999):
        assert lam[i] == pytest.approx(brenner_factor(float(gaps[i]), 145e-6), rel=1e-14)
    order = np.argsort(gaps)
    assert np.all(np.diff(lam[order]) <= 0)


def test_fit_reproduces_stored_coefficients():
    c0, near, far, err = fit_closed_form(n_near=200, n_far=200)
    assert err < 1e-11
    assert c0 == pytest.approx(NEAR_C0, abs=1e-8)
    assert near[0][0] == pytest.approx(NEAR_COEFFS[0][0], rel=1e-3)


@pytest.mark.parametrize("arch_name", ["cpu", pytest.param("cuda", marks=pytest.mark.gpu)])
@pytest.mark.parametrize("fp_name, tol", [("f64", 1e-12), ("f32", 1e-5)])
def test_taichi_form_against_numpy(fp_name, tol, arch_name):
    ti = pytest.importorskip("taichi")
    from dem_drum.brenner import brenner_factor_ti

    fp = getattr(ti, fp_name)
    ti.init(arch=getattr(ti, arch_name), default_fp=fp, offline_cache=False)
    if arch_name == "cuda" and ti.lang.impl.current_cfg().arch != ti.cuda:
        pytest.skip("no CUDA device")
    n = 2000
    gap = ti.field(fp, n)
    out = ti.field(fp, n)

    @ti.kernel
    def evaluate(r: fp):
        for i in gap:
            out[i] = brenner_factor_ti(gap[i], r)

    r = 145e-6
    eps = np.logspace(-7, 4, n)
    gap.from_numpy((eps * r).astype(np.float64 if fp_name == "f64" else np.float32))
    evaluate(r)
    g = gap.to_numpy().astype(np.float64)
    r_used = float(np.float32(r)) if fp_name == "f32" else r
    ref = brenner_factor(g, r_used)
    rel = np.abs(out.to_numpy().astype(np.float64) / ref - 1)
    assert rel.max() < tol


# ------------------------------------------------------------------ the table (numba engine)
def _table_at(T, t, col):
    import numba as nb

    from dem_drum.brenner import table_eval_nb

    @nb.njit
    def ev(T, t, out):
        for i in range(t.size):
            out[i] = table_eval_nb(T, t[i], col)

    out = np.empty(t.size)
    ev(T, np.ascontiguousarray(t), out)
    return out


def test_the_slopes_of_the_closed_form_are_its_derivative():
    """brenner_lambda_t's dλ/dt (the table's node slopes, differentiated by hand) against a
    central difference of λ(t) on both branches and at the axis (λ → 1 + 9t/8)."""
    from dem_drum.brenner import brenner_lambda_t

    t = np.concatenate([np.linspace(0.02, 3.0, 200), np.geomspace(3.0, 1e4, 200)])
    lam, dlam = brenner_lambda_t(t)
    e = 1e-5 * t
    fd = (brenner_lambda_t(t + e)[0] - brenner_lambda_t(t - e)[0]) / (2 * e)
    assert np.max(np.abs(fd / dlam - 1)) < 1e-6
    lam0, d0 = brenner_lambda_t(np.array([0.0, 1e-6]))
    assert lam0[0] == 1.0 and d0[0] == 9.0 / 8.0
    assert abs(lam0[1] - (1 + 9e-6 / 8)) < 1e-12 and abs(d0[1] / (9 / 8) - 1) < 1e-5


@pytest.mark.parametrize("t_max", [3.0, 145.0, 1450.0, 1.0e4])
@pytest.mark.parametrize("kick", [1e-4, 1e-2, 1.0])
def test_table_within_its_stated_error(t_max, kick):
    """λ and ome = 1 − e^{−kλ} from the table against the closed form on 3·10⁵ points (uniform
    and log-spaced in t = r/d, the nodes and the ends included): relative error below
    TABLE_REL_ERROR for every table size and kick factor."""
    from dem_drum.brenner import TABLE_REL_ERROR, brenner_lambda_t, brenner_table

    T = brenner_table(t_max, kick)
    t = np.concatenate([np.linspace(0.0, t_max, 100_001), np.geomspace(1e-4, t_max, 200_001), [2.0, 50.0, t_max]])
    lam = brenner_lambda_t(t)[0]
    assert np.max(np.abs(_table_at(T, t, 0) / lam - 1)) < TABLE_REL_ERROR
    ome = -np.expm1(-kick * lam)
    assert np.max(np.abs(_table_at(T, t, 4) / ome - 1)) < TABLE_REL_ERROR
    # the paired look-up gives the same bits as the single ones
    import numba as nb

    from dem_drum.brenner import table_eval2_nb

    @nb.njit
    def both(T, t, a, b):
        for i in range(t.size):
            a[i], b[i] = table_eval2_nb(T, t[i])

    a, b = np.empty(t.size), np.empty(t.size)
    both(T, t, a, b)
    assert np.array_equal(a, _table_at(T, t, 0)) and np.array_equal(b, _table_at(T, t, 4))
    # and λ against the gap form the engines use: t = r/d
    r = 1.45e-4
    g = r / t[t > 0]
    assert np.max(np.abs(_table_at(T, t[t > 0], 0) / brenner_factor(g, r) - 1)) < TABLE_REL_ERROR


def test_table_refuses_a_roughness_it_was_not_made_for():
    from dem_drum.brenner import TABLE_T_MAX, brenner_table

    with pytest.raises(ValueError, match="t_max"):
        brenner_table(2 * TABLE_T_MAX)
    with pytest.raises(ValueError, match="t_max"):
        brenner_table(0.0)
