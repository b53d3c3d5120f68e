"""The seed's single-particle model: drag law, detachment, flights, f_c and extreme cases."""

import math
import os

import numpy as np
import pytest

from dem_drum.brenner import brenner_factor
from dem_drum.config import Config, load_config
from dem_drum.errors import DemDrumError
from dem_drum.single_particle import (
    Params,
    _accel,
    _hermite5,
    analyse,
    critical_frequency,
    d_max,
    detachment_angle,
    detachment_frequency,
    flight,
    normal_force,
    params_from_config,
)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SEED_CFG = os.path.join(ROOT, "configs", "breu2003_single.yaml")


@pytest.fixture(scope="module")
def p():
    return params_from_config(Config())


def _acc(p, t, y, w, omega):
    return _accel(t, complex(y), complex(w), p.R, p.r, p.delta, p.beta, p.k_stokes, omega, p.g)


def test_stokes_terminal_velocity_far_from_walls():
    # a bead on the axis of a 1 m tube, tube at rest: settling at v = 2(ρp−ρf) g r²/(9 η λ)
    p = Params(R=1.0, r=145e-6, delta=1e-6, rho_p=2450.0, rho_f=998.2, eta=1.0016e-3, g=9.81)
    v_stokes = 2 * (p.rho_p - p.rho_f) * p.g * p.r**2 / (9 * p.eta)
    assert p.v_stokes == pytest.approx(v_stokes, rel=1e-12)
    lam = brenner_factor(p.R - p.r, p.r)
    assert lam == pytest.approx(1 + 9 / 8 * p.r / p.R, rel=1e-6)
    v_term = -1j * v_stokes / lam  # downward
    assert abs(_acc(p, 0.0, 0.0, v_term, 0.0)) < 1e-12 * p.g
    # and integrating from rest reaches it with the Stokes relaxation v(t) = v∞ (1 − e^{−kt})
    from scipy.integrate import solve_ivp

    k = p.k_stokes * lam

    def rhs(t, s):
        a = _acc(p, t, complex(s[0], s[1]), complex(s[2], s[3]), 0.0)
        return [s[2], s[3], a.real, a.imag]

    t_end = 3.0 / k
    sol = solve_ivp(rhs, (0, t_end), [0, 0, 0, 0], method="DOP853", rtol=1e-11, atol=1e-14)
    # (rel 1e-6: λ changes by ~1e-7 as the bead sinks 2 mm towards the wall of the 1 m tube)
    assert sol.y[3, -1] == pytest.approx(-v_stokes / lam * (1 - math.exp(-k * t_end)), rel=1e-6)
    assert abs(sol.y[2, -1]) < 1e-12


def test_drag_uses_brenner_factor_near_the_wall(p):
    # at the wall the slip relaxes at k = 9ηλ(δ/r)/(2ρp r²): τ ≈ 80 µs (physics.md)
    y = complex(p.R_tilde, 0.0)
    w = 1e-3 + 0j
    a = _acc(p, 0.0, y, w, 0.0) - _acc(p, 0.0, y, 0.0, 0.0)
    k = -a.real / w.real
    assert k == pytest.approx(p.k_stokes * brenner_factor(p.delta, p.r), rel=1e-12)
    assert 60e-6 < 1 / k < 100e-6


@pytest.mark.parametrize("f", [0.5, 2.0, 3.642, 4.5])
def test_detachment_angle_formula_and_force_balance(p, f):
    omega = 2 * math.pi * f
    phi = detachment_angle(p, f)
    assert phi == pytest.approx(math.asin(omega**2 * p.R_tilde / p.g), rel=1e-14)
    assert 0 < phi < math.pi / 2
    V = 4 / 3 * math.pi * p.r**3
    scale = (p.rho_p - p.rho_f) * V * p.g
    assert abs(normal_force(p, f, phi)) < 1e-12 * scale
    assert normal_force(p, f, phi - 0.01) > 0 > normal_force(p, f, phi + 0.01)  # pushes before, would pull after
    assert normal_force(p, f, -math.pi / 2) == pytest.approx((p.rho_p - p.rho_f) * V * (omega**2 * p.R_tilde + p.g))
    # dynamics: co-rotating at φ_d, the radial acceleration (rotating frame) vanishes ...
    y = p.R_tilde * np.exp(1j * phi)
    a = _acc(p, 0.0, y, 0.0, omega)
    assert abs((np.conj(y) * a).real) / abs(y) < 1e-12 * p.g
    # ... and is outward (into the wall) before φ_d, inward after it
    for dphi, sign in ((-0.02, 1), (0.02, -1)):
        yy = p.R_tilde * np.exp(1j * (phi + dphi))
        assert sign * (np.conj(yy) * _acc(p, 0.0, yy, 0.0, omega)).real > 0


def test_no_detachment_above_limit_and_at_rest(p):
    f_det = detachment_frequency(p)
    assert (2 * math.pi * f_det) ** 2 * p.R_tilde == pytest.approx(p.g)
    for f in (f_det * 1.0001, 10.0, 50.0):
        assert detachment_angle(p, f) is None
        fl = flight(p, f)
        assert not fl.detached and fl.d_max == 0.0
    assert detachment_angle(p, 0.0) == 0.0
    assert d_max(p, 0.0) == 0.0
    with pytest.raises(DemDrumError):
        detachment_angle(p, -1.0)


def test_flight_is_the_lab_frame_equation_of_motion(p):
    # integrate seed eq. 3 directly in the lab frame with scipy and compare with the numba
    # co-rotating-frame integrator
    from scipy.integrate import solve_ivp

    f = 3.6
    omega = 2 * math.pi * f
    phi = detachment_angle(p, f)
    m = p.rho_p * 4 / 3 * math.pi * p.r**3
    V = 4 / 3 * math.pi * p.r**3

    def rhs(t, s):
        x, y, vx, vy = s
        rr = math.hypot(x, y)
        lam = brenner_factor(max(p.R - p.r - rr, p.delta), p.r)
        vfx, vfy = -omega * y, omega * x
        fx = -6 * math.pi * p.eta * p.r * lam * (vx - vfx) - V * p.rho_f * omega**2 * x
        fy = -6 * math.pi * p.eta * p.r * lam * (vy - vfy) - V * p.rho_f * omega**2 * y - V * (p.rho_p - p.rho_f) * p.g
        return [vx, vy, fx / m, fy / m]

    def land(t, s):
        return math.hypot(s[0], s[1]) - p.R_tilde + 1e-12 * p.r

    land.terminal, land.direction = True, 1
    x0 = p.R_tilde * np.exp(1j * phi)
    v0 = 1j * omega * x0
    sol = solve_ivp(rhs, (0, 1.0), [x0.real, x0.imag, v0.real, v0.imag], method="LSODA", rtol=1e-10,
                    atol=[1e-13, 1e-13, 1e-10, 1e-10], events=land, dense_output=True)
    tt = np.linspace(0, sol.t_events[0][0], 20001)
    xs = sol.sol(tt)
    dm_lab = np.max(p.R - p.r - np.hypot(xs[0], xs[1]))
    fl = flight(p, f, rtol=1e-10, record=True)
    assert fl.status == 0
    assert fl.d_max == pytest.approx(dm_lab, rel=1e-5)
    assert fl.t_end == pytest.approx(sol.t_events[0][0], rel=1e-5)
    # landing point in the lab frame
    xe = sol.y_events[0][0]
    assert abs(fl.x[-1] - complex(xe[0], xe[1])) < 1e-3 * p.r


def test_hermite_interpolant_is_exact_for_quintics():
    c = np.array([0.3, -1.2, 0.7, 2.0, -0.5, 1.1]) + 1j * np.array([1.0, 0.2, -0.3, 0.4, 0.9, -2.0])
    h = 0.37
    P = np.polynomial.polynomial

    def val(tt, der=0):
        return P.polyval(tt, P.polyder(c, der) if der else c)

    for th in (0.0, 0.21, 0.5, 0.83, 1.0):
        pos, vel = _hermite5(th, h, val(0), val(0, 1), val(0, 2), val(h), val(h, 1), val(h, 2))
        assert abs(pos - val(th * h)) < 1e-13
        assert abs(vel - val(th * h, 1)) < 1e-12


def test_dmax_converges_with_tolerance_and_matches_scipy(p):
    ref = d_max(p, 3.6, rtol=1e-11)
    errs = [abs(d_max(p, 3.6, rtol=rt) / ref - 1) for rt in (1e-5, 1e-7, 1e-9)]
    assert errs[2] < 1e-6
    assert errs[2] <= errs[0]
    assert d_max(p, 3.6, method="dop853", rtol=1e-10) == pytest.approx(ref, rel=1e-7)
    assert d_max(p, 3.6, method="radau", rtol=1e-9) == pytest.approx(ref, rel=1e-5)


def test_dmax_curve_shape(p):
    f = np.linspace(3.0, 4.6, 17)
    dm = np.array([d_max(p, x) for x in f])
    assert np.all(np.diff(dm) < 0)  # the seed's branch: the faster, the closer to the wall
    assert dm[0] > 2 * p.r > dm[-1]
    # just below the detachment limit the bead barely leaves the wall: d_max → δ
    fd = detachment_frequency(p)
    assert d_max(p, fd * (1 - 1e-6)) == pytest.approx(p.delta, rel=1e-3)


def test_critical_frequency_at_seed_parameters_in_paper_band():
    cfg = load_config(SEED_CFG)
    out = analyse(cfg)
    fc = out["critical_frequency_hz"]
    assert abs(fc - 3.642) < 0.060
    p = params_from_config(cfg)
    assert d_max(p, fc) == pytest.approx(2 * p.r, rel=1e-6)
    assert out["detachment_angle_deg"] == pytest.approx(math.degrees(detachment_angle(p, fc)))
    # bead-size and temperature ranges give an uncertainty of the paper's size
    assert 0.01 < out["critical_frequency_uncertainty_hz"] < 0.2
    lo, hi = out["critical_frequency_range_hz"]
    assert lo < fc < hi
    assert len(out["curve"]) == cfg.single_particle.n_frequencies


def test_roughness_and_viscosity_trends(p):
    # a rougher wall (larger δ) weakens the lubrication drag: the bead flies further → higher f_c
    fc = critical_frequency(p, 3.0, 4.6, 9)["f_c"]
    fc_rough = critical_frequency(p.replace(delta=5e-6), 3.0, 4.6, 9)["f_c"]
    fc_visc = critical_frequency(p.replace(eta=2 * p.eta), 2.0, 4.6, 14)["f_c"]
    assert fc_rough > fc > fc_visc


def test_extreme_tiny_roughness_is_finite_and_fast(p):
    q = p.replace(delta=1e-9)  # λ(δ/r) ≈ 1.5e5: very stiff
    assert brenner_factor(q.delta, q.r) > 1e5
    fl = flight(q, 3.6)
    assert fl.status == 0 and math.isfinite(fl.d_max) and q.delta < fl.d_max < 2 * q.r
    assert fl.d_max < d_max(p, 3.6)  # stronger lubrication, smaller jump


@pytest.mark.parametrize("f", [1e-6, 1e-3, 0.05, 0.5])
def test_extreme_low_frequency(p, f):
    fl = flight(p, f)
    assert fl.status in (0, 4)
    assert math.isfinite(fl.d_max) and 0.0 <= fl.d_max < 2 * p.R
    assert fl.t_end < 5.0


def test_extreme_bead_almost_as_large_as_tube():
    q = Params(R=1.0e-3, r=0.95e-3, delta=1e-6, rho_p=2450.0, rho_f=998.2, eta=1e-3, g=9.81)
    for f in (0.5, 2.0, 10.0, 50.0):
        fl = flight(q, f)
        assert math.isfinite(fl.d_max) and 0 <= fl.d_max <= 2 * (q.R - q.r)
    res = critical_frequency(q, 0.5, 30.0, 12)
    assert res["f_c"] is None  # it cannot jump its own diameter in a 50 µm gap
    assert np.all(res["d_max"] < 2 * (q.R - q.r))


def test_bad_parameters_are_clear_errors(p):
    with pytest.raises(DemDrumError):
        p.replace(rho_p=900.0).check()
    with pytest.raises(DemDrumError):
        p.replace(delta=p.R).check()
    with pytest.raises(DemDrumError):
        flight(p, 3.6, method="euler")
    with pytest.raises(DemDrumError):
        flight(p, 3.6, rtol=0.5)


def test_exponential_integrator_agrees(p):
    ref = d_max(p, 3.6, rtol=1e-11)
    assert d_max(p, 3.6, method="etd4", rtol=1e-9) == pytest.approx(ref, rel=1e-6)
    q = p.replace(delta=1e-9)
    fl = flight(q, 3.6, method="etd4", rtol=1e-8)
    assert fl.status == 0 and fl.n_steps < 20_000  # not bound by the 1/k ≈ 80 ns stability limit
    assert fl.d_max == pytest.approx(d_max(q, 3.6, rtol=1e-10), rel=1e-3)


def test_phi_functions_match_their_definitions():
    from math import factorial

    from dem_drum.single_particle import _phi123

    for z in (0.999 + 0.0j, 1.001 + 0.0j, -0.7 + 0.7j, -0.71 - 0.71j, -3.0 + 40.0j, -50.0 + 3.0j, 1e-8 + 0j):
        got = _phi123(z)
        # φ_k(z) = Σ_j z^j/(j+k)!, summed far enough
        want = [sum(z**j / factorial(j + k) for j in range(60)) if abs(z) < 5 else None for k in (1, 2, 3)]
        if abs(z) >= 5:
            ez = np.exp(z)
            want = [(ez - 1) / z, (ez - 1 - z) / z**2, (ez - 1 - z - z * z / 2) / z**3]
        for g_, w_ in zip(got, want):
            assert abs(g_ - w_) <= 1e-13 * abs(w_)


def test_auto_method_picks_exponential_integrator_when_overdamped(p):
    from dem_drum.single_particle import resolve_method

    assert resolve_method(p, 3.6, "auto") == "dopri5"  # the seed: k_Stokes ≈ 88/s ≈ 4 ω
    thick = p.replace(eta=1.0)  # glycerol-like: overdamped everywhere, k_Stokes ≈ 3800 ω
    assert resolve_method(thick, 3.6, "auto") == "etd4"
    fl = flight(thick, 2.0)
    assert fl.status == 0 and fl.n_steps < 5000
    ref = flight(thick, 2.0, method="lsoda", rtol=1e-9).d_max  # agrees with dopri5 (1.4e6 steps) to 2e-11
    assert fl.d_max - thick.delta == pytest.approx(ref - thick.delta, rel=1e-4)  # the lift-off above δ
