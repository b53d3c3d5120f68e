"""One law, every backend: the contact laws, the contact velocity and Brenner's factor of the
Taichi engine (dem_drum/dem/laws.py, dem_drum/brenner.py) and of the numba engine
(dem_drum/dem/nb_kernels/laws.py, the same functions its C loops reproduce bit for bit —
tests/test_ckernel.py) on the same random inputs.  Tolerance: 1e-12 relative (f64, the same
formulas; only the compilers' rounding may differ)."""

import math

import numba as nb
import numpy as np
import pytest

from dem_drum.brenner import brenner_factor, brenner_factor_nb
from dem_drum.dem import nb_kernels as K

ti = pytest.importorskip("taichi")

N = 2000
RTOL = 1e-12


@pytest.fixture(scope="module")
def taichi_cpu():
    from dem_drum.dem.backend import init_taichi

    init_taichi("cpu", "f64")
    return ti


def _close(a, b, scale=None):
    a, b = np.asarray(a), np.asarray(b)
    s = np.abs(b).max() if scale is None else scale
    assert np.all(np.abs(a - b) <= RTOL * max(s, 1e-300)), np.abs(a - b).max() / s


@nb.njit
def _nb_tangential(xi, t, d, n, kt, ct, fmax, dt, upd, out):
    for i in range(xi.shape[0]):
        r = K.tangential_history(xi[i, 0], xi[i, 1], xi[i, 2], t[i, 0], t[i, 1], t[i, 2], d[i, 0], d[i, 1], d[i, 2],
                                 n[i, 0], n[i, 1], n[i, 2], kt[i], ct[i], fmax[i], dt, upd)
        for k in range(6):
            out[i, k] = r[k]


@nb.njit
def _nb_velocity(n, dv, w, out):
    for i in range(n.shape[0]):
        r = K.contact_velocity(n[i, 0], n[i, 1], n[i, 2], dv[i, 0], dv[i, 1], dv[i, 2], w[i, 0], w[i, 1], w[i, 2])
        for k in range(4):
            out[i, k] = r[k]


@nb.njit
def _nb_normal(ov, vn, meff, rstar, gn, zeta, P, hertz, clamp, out):
    for i in range(ov.shape[0]):
        r = K.normal_law(ov[i], vn[i], meff[i], rstar[i], gn, zeta, P, hertz, clamp)
        for k in range(3):
            out[i, k] = r[k]


def _unit(g, n):
    v = g.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1)[:, None]


@pytest.mark.parametrize("upd", [0, 1])
def test_tangential_spring_and_coulomb_cap(taichi_cpu, upd):
    from dem_drum.dem import laws

    g = np.random.default_rng(11 + upd)
    n = _unit(g, N)
    xi, t, d = (g.normal(scale=1e-6, size=(N, 3)), g.normal(scale=0.01, size=(N, 3)),
                g.normal(scale=0.01, size=(N, 3)))
    kt, ct = g.uniform(0, 3, N), g.uniform(0, 1e-3, N)
    kt[:50] = 0.0                                       # a purely viscous tangential law
    fmax = g.uniform(0, 5e-6, N)                         # many contacts slide
    dt = 1.4e-5
    ref = np.empty((N, 6))
    _nb_tangential(xi, t, d, n, kt, ct, fmax, dt, upd, ref)

    @ti.kernel
    def k(xi: ti.types.ndarray(), t: ti.types.ndarray(), d: ti.types.ndarray(), n: ti.types.ndarray(),
          kt: ti.types.ndarray(), ct: ti.types.ndarray(), fmax: ti.types.ndarray(), out: ti.types.ndarray()):
        for i in range(N):
            fs, xn = laws.tangential_history(ti.Vector([xi[i, 0], xi[i, 1], xi[i, 2]]),
                                             ti.Vector([t[i, 0], t[i, 1], t[i, 2]]),
                                             ti.Vector([d[i, 0], d[i, 1], d[i, 2]]),
                                             ti.Vector([n[i, 0], n[i, 1], n[i, 2]]), kt[i], ct[i], fmax[i], dt, upd)
            for q in ti.static(range(3)):
                out[i, q] = fs[q]
                out[i, 3 + q] = xn[q]

    got = np.empty((N, 6))
    k(xi, t, d, n, kt, ct, fmax, got)
    slides = np.linalg.norm(ref[:, :3], axis=1) >= fmax * (1 - 1e-12)
    assert 0.2 < slides.mean() < 0.95                  # both branches are exercised
    _close(got[:, :3], ref[:, :3])
    _close(got[:, 3:], ref[:, 3:])


def test_contact_velocity(taichi_cpu):
    from dem_drum.dem import laws

    g = np.random.default_rng(5)
    n, dv, w = _unit(g, N), g.normal(size=(N, 3)), g.normal(scale=1e-4, size=(N, 3))
    ref = np.empty((N, 4))
    _nb_velocity(n, dv, w, ref)

    @ti.kernel
    def k(n: ti.types.ndarray(), dv: ti.types.ndarray(), w: ti.types.ndarray(), out: ti.types.ndarray()):
        for i in range(N):
            vn, vt = laws.contact_velocity(ti.Vector([n[i, 0], n[i, 1], n[i, 2]]),
                                           ti.Vector([dv[i, 0], dv[i, 1], dv[i, 2]]),
                                           ti.Vector([w[i, 0], w[i, 1], w[i, 2]]))
            out[i, 0] = vn
            for q in ti.static(range(3)):
                out[i, 1 + q] = vt[q]

    got = np.empty((N, 4))
    k(n, dv, w, got)
    _close(got, ref)


@pytest.mark.parametrize("model", ["hooke", "hooke_clamped", "hertz"])
def test_normal_laws(taichi_cpu, model):
    from dem_drum.config import load_config
    from dem_drum.dem import laws
    from dem_drum.dem.numba_engine import NumbaEngine

    hertz, clamp = model == "hertz", model == "hooke_clamped"
    cfg = load_config(None, {"contact.model": model})
    P = NumbaEngine(cfg, 1, _compile=False)._P
    p = NumbaEngine(cfg, 1, _compile=False).params
    g = np.random.default_rng(9)
    ov = g.uniform(0, 3e-6, N)
    vn = g.normal(scale=0.05, size=N)
    meff, rstar = g.uniform(1e-8, 4e-8, N), g.uniform(7e-5, 1.5e-4, N)
    ref = np.empty((N, 3))
    _nb_normal(ov, vn, meff, rstar, p.gamma_n, p.zeta, P, hertz, clamp, ref)
    KN, ES, GS, ZETA, GN, KT, GT = p.kn, p.e_star, p.g_star, p.zeta, p.gamma_n, p.kt, p.gamma_t

    @ti.kernel
    def k(ov: ti.types.ndarray(), vn: ti.types.ndarray(), meff: ti.types.ndarray(), rstar: ti.types.ndarray(),
          out: ti.types.ndarray()):
        for i in range(N):
            if ti.static(hertz):
                fn, sn = laws.hertz_normal(ov[i], vn[i], ES, rstar[i], meff[i], ZETA)
                kt = laws.hertz_tangential_stiffness(ov[i], GS, rstar[i])
                out[i, 0], out[i, 1], out[i, 2] = fn, kt, laws.hertz_damping(kt, meff[i], ZETA)
            elif ti.static(clamp):
                out[i, 0] = laws.hooke_clamped_normal(ov[i], vn[i], KN, meff[i] * GN)
                out[i, 1] = KT
                out[i, 2] = meff[i] * GT
            else:
                out[i, 0] = laws.hooke_normal(ov[i], vn[i], KN, meff[i] * GN)
                out[i, 1] = KT
                out[i, 2] = meff[i] * GT

    got = np.empty((N, 3))
    k(ov, vn, meff, rstar, got)
    # (Hooke's c_t = m* γ_t is the callers' in the numba engine: normal_law returns 0 there)
    for q in range(3 if hertz else 2):
        _close(got[:, q], ref[:, q])
    if clamp:      # the clamp acts on a good part of the inputs, and only there
        f = KN * ov - meff * GN * vn
        assert 0.2 < (f < 0).mean() < 0.8
        assert np.all(ref[f < 0, 0] == 0.0) and np.all(ref[:, 0] >= 0.0)
        np.testing.assert_array_equal(ref[f >= 0, 0], f[f >= 0])


def test_brenner_factor_on_every_backend(taichi_cpu):
    from dem_drum.brenner import brenner_factor_ti

    eps = np.logspace(-7, 4, N)
    r = 1.45e-4
    gap = eps * r
    ref = brenner_factor(gap, r)

    @nb.njit
    def nb_all(gap, r, out):
        for i in range(gap.size):
            out[i] = brenner_factor_nb(gap[i], r)

    got_nb = np.empty(N)
    nb_all(gap, r, got_nb)

    @ti.kernel
    def k(gap: ti.types.ndarray(), out: ti.types.ndarray()):
        for i in range(N):
            out[i] = brenner_factor_ti(gap[i], r)

    got_ti = np.empty(N)
    k(gap, got_ti)
    assert np.all(np.abs(got_nb / ref - 1) < 1e-13)
    assert np.all(np.abs(got_ti / ref - 1) < 1e-13)
    assert math.isclose(float(ref[0]), 1.0 / eps[0], rel_tol=1e-4)
