"""Contact laws, force terms and the time-step rule of the DEM as scalar functions."""

import math

import numpy as np
import pytest

from dem_drum.config import Config, load_config
from dem_drum.errors import UnstableError

ti = pytest.importorskip("taichi")

from dem_drum.dem.backend import init_taichi  # noqa: E402
from dem_drum.dem.timestep import (  # noqa: E402
    choose_dt, contact_parameters, contact_time, damping_ratio, stable_limit)


@pytest.fixture(scope="module", autouse=True)
def _taichi():
    init_taichi("cpu", "f64")


def _laws():
    from dem_drum.dem import laws, terms
    return laws, terms


def test_hooke_normal_force_matches_law():
    laws, _ = _laws()
    kn, cn = 3.0, 2.0e-4
    ov = np.linspace(0.0, 1e-5, 7)
    vn = np.linspace(-0.1, 0.1, 7)
    out = ti.ndarray(ti.f64, shape=7)

    @ti.kernel
    def k(o: ti.types.ndarray(), v: ti.types.ndarray(), out: ti.types.ndarray()):
        for i in range(7):
            out[i] = laws.hooke_normal(o[i], v[i], kn, cn)

    k(ov, vn, out)
    np.testing.assert_allclose(out.to_numpy(), kn * ov - cn * vn, rtol=1e-14, atol=1e-20)


def test_hertz_normal_force_matches_law():
    laws, _ = _laws()
    E, nu, r = 6.3e10, 0.22, 145e-6
    es = E / (2 * (1 - nu * nu))
    rstar = r / 2
    ov = np.geomspace(1e-9, 1e-6, 9)
    out = ti.ndarray(ti.f64, shape=(9, 2))

    @ti.kernel
    def k(o: ti.types.ndarray(), out: ti.types.ndarray()):
        for i in range(9):
            fn, sn = laws.hertz_normal(o[i], 0.0, es, rstar, 1e-8, 0.3)
            out[i, 0] = fn
            out[i, 1] = sn

    k(ov, out)
    res = out.to_numpy()
    np.testing.assert_allclose(res[:, 0], 4.0 / 3.0 * es * np.sqrt(rstar) * ov ** 1.5, rtol=1e-13)
    np.testing.assert_allclose(res[:, 1], 2 * es * np.sqrt(rstar * ov), rtol=1e-13)
    # the tangent stiffness dF/dδ equals S_n (numerically)
    dfd = np.gradient(res[:, 0], ov)
    np.testing.assert_allclose(dfd[3:-3], res[3:-3, 1], rtol=0.05)


def _tangential(xi, vtr, n, kt, ct, fnmax, dt, upd=True):
    laws, _ = _laws()
    out = ti.ndarray(ti.f64, shape=6)

    @ti.kernel
    def k(a: ti.types.ndarray(), out: ti.types.ndarray()):
        x = ti.Vector([a[0], a[1], a[2]])
        v = ti.Vector([a[3], a[4], a[5]])
        nn = ti.Vector([a[6], a[7], a[8]])
        fs, xn = laws.tangential_history(x, v, v, nn, a[9], a[10], a[11], a[12], a[13] > 0.5)
        for c in ti.static(range(3)):
            out[c] = fs[c]
            out[3 + c] = xn[c]

    k(np.array([*xi, *vtr, *n, kt, ct, fnmax, dt, 1.0 if upd else 0.0]), out)
    o = out.to_numpy()
    return o[:3], o[3:]


def test_tangential_spring_below_coulomb_limit():
    xi, v, n = np.array([1e-7, 0, 0]), np.array([0.0, 2e-3, 0]), np.array([0, 0, 1.0])
    fs, xn = _tangential(xi, v, n, kt=1.0, ct=1e-5, fnmax=1.0, dt=1e-5)
    np.testing.assert_allclose(xn, xi + v * 1e-5, rtol=1e-14)
    np.testing.assert_allclose(fs, -(1.0 * xn + 1e-5 * v), rtol=1e-14)


def test_tangential_spring_projected_onto_tangent_plane():
    fs, xn = _tangential([1e-7, 0, 3e-8], [0, 0, 0], [0, 0, 1.0], kt=1.0, ct=0.0, fnmax=1.0, dt=1e-5)
    assert xn[2] == 0.0 and xn[0] == 1e-7


def test_coulomb_limit_caps_force_and_rescales_history():
    kt, ct, fnmax = 2.0, 1e-4, 1e-7
    fs, xn = _tangential([1e-6, 0, 0], [3e-3, 0, 0], [0, 1.0, 0], kt=kt, ct=ct, fnmax=fnmax, dt=1e-5)
    assert np.linalg.norm(fs) == pytest.approx(fnmax, rel=1e-12)
    # the spring now holds exactly the sliding force: −(kt ξ + ct v) = F_t
    np.testing.assert_allclose(-(kt * xn + ct * np.array([3e-3, 0, 0])), fs, rtol=1e-10)


def test_pair_law_is_exactly_antisymmetric():
    laws, _ = _laws()
    rng = np.random.default_rng(3)
    out = ti.ndarray(ti.f64, shape=(2, 6))

    @ti.kernel
    def k(a: ti.types.ndarray(), out: ti.types.ndarray()):
        for s in range(2):
            sg = 1.0 - 2.0 * s
            n = sg * ti.Vector([a[0], a[1], a[2]])
            dv = sg * ti.Vector([a[3], a[4], a[5]])
            w = ti.Vector([a[6], a[7], a[8]]) if s == 0 else ti.Vector([a[6], a[7], a[8]])
            xi = sg * ti.Vector([a[9], a[10], a[11]])
            vn, vtr = laws.contact_velocity(n, dv, w)
            fn = laws.hooke_normal(2e-7, vn, 3.0, 1e-4)
            fs, xn = laws.tangential_history(xi, vtr, vtr, n, 0.857, 5e-5, 0.5 * ti.abs(fn), 1e-5, True)
            f = fn * n + fs
            for c in ti.static(range(3)):
                out[s, c] = f[c]
                out[s, 3 + c] = xn[c]

    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    a = np.concatenate([n, rng.normal(size=3) * 1e-2, rng.normal(size=3) * 1e-5, rng.normal(size=3) * 1e-8])
    k(a, out)
    o = out.to_numpy()
    assert np.array_equal(o[0], -o[1])


def test_exponential_kick_is_exact_for_linear_drag():
    _, terms = _laws()
    m, c, F, vf, v0 = 3e-8, 2.7e-6, 1e-7, 0.2, -0.05
    hs = np.array([1e-9, 1e-6, 1e-4, 1e-2, 1.0])
    out = ti.ndarray(ti.f64, shape=5)

    @ti.kernel
    def k(h: ti.types.ndarray(), out: ti.types.ndarray()):
        for i in range(5):
            v = terms.exponential_kick(ti.Vector([v0, 0.0, 0.0]), ti.Vector([vf, 0.0, 0.0]),
                                       ti.Vector([F, 0.0, 0.0]), c, m, h[i])
            out[i] = v[0]

    k(hs, out)
    vinf = vf + F / c
    exact = vinf + (v0 - vinf) * np.exp(-hs * c / m)
    np.testing.assert_allclose(out.to_numpy(), exact, rtol=1e-13)


def test_body_force_terms():
    _, terms = _laws()
    out = ti.ndarray(ti.f64, shape=(4, 3))
    r, rp, rf, g, om = 145e-6, 2450.0, 998.2, 9.81, 22.0

    @ti.kernel
    def k(out: ti.types.ndarray()):
        x = ti.Vector([3e-3, -4e-3, 0.1])
        vol = terms.bead_volume(r)
        fg = terms.gravity_buoyancy(vol, rp, rf, g)
        fc = terms.centrifugal_buoyancy(x, vol, rf, om)
        vf = terms.fluid_velocity(x, om)
        fa = terms.added_mass_force(x, vol, rf, om, 0.0, 0.5)
        for c in ti.static(range(3)):
            out[0, c] = fg[c]
            out[1, c] = fc[c]
            out[2, c] = vf[c]
            out[3, c] = fa[c]

    k(out)
    o = out.to_numpy()
    V = 4 / 3 * math.pi * r ** 3
    np.testing.assert_allclose(o[0], [0, -V * (rp - rf) * g, 0], rtol=1e-14)
    np.testing.assert_allclose(o[1], -V * rf * om ** 2 * np.array([3e-3, -4e-3, 0]), rtol=1e-14)
    np.testing.assert_allclose(o[2], om * np.array([4e-3, 3e-3, 0]), rtol=1e-14)
    np.testing.assert_allclose(o[3], 0.5 * o[1], rtol=1e-14)  # C_m ρ_f V(−ω² x_⊥) at ω̇ = 0


def test_damping_ratio_gives_restitution():
    for e in (0.05, 0.1, 0.5, 0.9, 1.0):
        z = damping_ratio(e)
        # underdamped oscillator: e = exp(−πζ/√(1−ζ²))
        assert math.exp(-math.pi * z / math.sqrt(1 - z * z)) == pytest.approx(e, rel=1e-12)


def test_lammps_gamma_convention():
    cfg = load_config(None, {"contact.restitution": 0.9, "contact.lammps_wall_damping": True})
    p = contact_parameters(cfg)
    d = 2 * cfg.bead.radius
    meff = cfg.bead.density * math.pi / 6 * d ** 3 / 2
    zeta = -math.log(0.9) / math.sqrt(math.pi ** 2 + math.log(0.9) ** 2)
    assert p.gamma_n == pytest.approx(2 * zeta * math.sqrt(3.0 / meff), rel=1e-12)  # in.drum_bench
    assert p.gamma_t == pytest.approx(0.5 * p.gamma_n, rel=1e-14)
    assert p.gamma_n_wall == p.gamma_n


def test_default_dt_is_a_twentieth_of_the_contact_time():
    cfg = Config()
    tc, w0, name = contact_time(cfg)
    assert name == "bead-bead"
    p = contact_parameters(cfg)
    meff = 0.5 * cfg.bead.density * 4 / 3 * math.pi * cfg.bead.radius ** 3
    assert tc == pytest.approx(math.pi / math.sqrt(p.kn / meff - (p.gamma_n / 2) ** 2), rel=1e-12)
    assert choose_dt(cfg) == pytest.approx(tc / 20, rel=1e-12)


def test_dt_beyond_stable_limit_is_refused():
    cfg = Config()
    lim = stable_limit(cfg)
    ok = cfg.replace(**{"time.dt": 0.99 * lim})
    assert choose_dt(ok) == pytest.approx(0.99 * lim)
    bad = cfg.replace(**{"time.dt": 1.01 * lim})
    with pytest.raises(UnstableError) as ei:
        choose_dt(bad)
    msg = str(ei.value)
    assert "time.dt" in msg and "stable limit" in msg and "\n" not in msg


def test_hertz_dt_rule_scales_with_stiffness():
    cfg = load_config(None, {"contact.model": "hertz", "time.impact_velocity": 0.1})
    dt1 = choose_dt(cfg)
    dt2 = choose_dt(cfg.replace(**{"contact.youngs_modulus": 6.3e10 * 1000}))
    # t_c ∝ E*^(−2/5)
    assert dt2 / dt1 == pytest.approx(1000 ** -0.4, rel=1e-6)
    assert dt1 < 1e-6  # glass beads: a microsecond-scale contact


def test_single_bead_has_only_wall_contacts_in_dt_rule():
    cfg = Config()
    tc1, _, name = contact_time(cfg, np.array([cfg.bead.radius]))
    assert name == "bead-wall"
    tc2, _, _ = contact_time(cfg, np.full(2, cfg.bead.radius))
    assert tc1 > tc2


def test_gpu_without_cuda_is_a_clear_error():
    from dem_drum.dem.backend import init_taichi as init
    from dem_drum.errors import DemDrumError

    if ti.lang.misc.is_arch_supported(ti.cuda):
        pytest.skip("CUDA is available here")
    with pytest.raises(DemDrumError, match="needs CUDA"):
        init("gpu", "f64")
    with pytest.raises(DemDrumError, match="unknown arch"):
        init("tpu", "f64")
    init("cpu", "f64")   # still usable, nothing was re-initialised
