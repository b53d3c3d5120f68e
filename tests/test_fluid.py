"""Navier–Stokes tube flow (dem_drum.fluid): exact solutions, conservation, constraints, API."""

import itertools
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dem_drum.config import ConfigError, load_config
from dem_drum.errors import InputError, UnstableError
from dem_drum.fluid import TubeFlow, cart_to_cyl, cyl_to_cart, from_lab, to_lab
from dem_drum.fluid.solver import auto_dt
from dem_drum.fluid.theory import kelvin_retrograde, kelvin_viscous, resonant_roots, resonant_wavelengths
from dem_drum.fluid.validation import kelvin, spinup

ROOT = Path(__file__).resolve().parents[1]
R0 = 0.011865
OM = 2 * math.pi * 3.5


def _random_field(fl, scale, seed=0):
    """A smooth random relative velocity (low modes only), projected by set_velocity."""
    rng = np.random.default_rng(seed)
    r = fl.r[:, None, None] / fl.radius
    th = fl.theta[None, :, None]
    z = fl.z[None, None, :]
    u = np.zeros((3, fl.nr, fl.ntheta, fl.nz))
    for c in range(3):
        for m in range(0, min(fl.M, 2) + 1):
            for n in range(-min(fl.K, 1), min(fl.K, 1) + 1):
                a, b = rng.standard_normal(2)
                u[c] += scale * (1 - r ** 2) * r * (a * np.cos(m * th + 2 * np.pi * n * z / fl.length)
                                                    + b * np.sin(m * th + 2 * np.pi * n * z / fl.length))
    fl.set_velocity(u)
    return fl


def test_resonance_roots_and_wavelengths():
    from scipy.special import jv, jvp
    xi = resonant_roots(3)
    assert np.all(np.abs(xi * jvp(1, xi) + 2 * jv(1, xi)) < 1e-12)
    # literature: Kelvin modes m = 1 at ω = −Ω, kR = ξ/√3 → λ = 3.98 R, 1.91 R, 1.24 R
    assert np.allclose(resonant_wavelengths(3), [3.98, 1.91, 1.24], atol=0.005)
    # the retrograde relation reproduces ω = −Ω at kR = ξ₁/√3
    ratio, xi1 = kelvin_retrograde(1, xi[0] / math.sqrt(3))
    assert abs(ratio + 1.0) < 1e-10 and abs(xi1 - xi[0]) < 1e-9


def test_resonances_at_other_frequencies_and_the_radial_orders_agree():
    """resonant_wavelengths at ω = sΩ and retrograde_orders at that wavelength are inverse to each
    other for the first two radial orders (s = −0.7, −1.1, −1.5), the first order is
    kelvin_retrograde's, and the orders' ξ are those roots."""
    from dem_drum.fluid.theory import retrograde_orders
    for s in (-0.7, -1.1, -1.5):
        lam = resonant_wavelengths(2, s)
        xi = resonant_roots(2, s)
        for order in range(2):
            kR = 2.0 * math.pi / lam[order]
            modes = retrograde_orders(1, kR, 3)
            assert abs(modes[order][0] - s) < 1e-9 and abs(modes[order][1] - xi[order]) < 1e-8
            ratio, x1 = kelvin_retrograde(1, kR)
            assert abs(modes[0][0] - ratio) < 1e-9 and abs(modes[0][1] - x1) < 1e-8
            assert [m[1] for m in modes] == sorted(m[1] for m in modes)
    assert np.allclose(resonant_wavelengths(2, -1.0), resonant_wavelengths(2))
    with pytest.raises(ValueError, match="omega_ratio"):
        resonant_roots(2, -2.5)


def test_rest_with_gradient_force_stays_at_rest():
    """A uniform force g x̂′ (a gradient) is balanced by pressure: u stays 0 to round-off."""
    fl = TubeFlow(R0, 0.02, 1e-6, 998.0, 10, 8, 4, 0.01, omega_max=OM)
    g = 9.81
    th = fl.theta[None, :, None]
    f = np.zeros((3, fl.nr, fl.ntheta, fl.nz))
    f[0] = g * np.cos(th)
    f[1] = -g * np.sin(th)
    for _ in range(300):
        fl.step(OM, 0.0, f)
    assert np.abs(fl.velocity()).max() < 1e-12 * g * fl.time


@pytest.mark.slow
def test_rest_stays_at_rest_10k_steps():
    fl = TubeFlow(R0, 0.02, 1e-6, 998.0, 6, 4, 4, 0.01, omega_max=OM)
    for _ in range(10000):
        fl.step(OM)
    assert np.abs(fl.velocity()).max() == 0.0


@pytest.mark.parametrize("over", [
    {},
    {"tube.radius": 0.005, "fluid.viscosity": 3.0e-3, "rotation.frequency": 4.0, "rotation.final_frequency": 2.5,
     "time.duration": 0.5, "fluid.grid.nr": 20},
])
def test_spinup_matches_bessel_series(over):
    cfg = load_config(ROOT / "configs" / "fluid_spinup.yaml", {"time.duration": 0.6, "fluid.grid.nr": 24, **over})
    out = spinup(cfg, samples=3)
    # tolerance: 1e-3 of ΔωR (the validation target is 1e-2)
    assert out["max_rel_error"] < 1e-3, out["rel_error_per_time"]
    assert out["max_divergence_1_s"] < 1e-8


def _staircase_cfg(levels, wait, **over):
    return load_config(ROOT / "configs" / "fluid_spinup.yaml",
                       {"rotation.kind": "steps", "rotation.frequency": levels[0],
                        "rotation.steps": [[f, wait] for f in levels], **over})


def test_auto_dt_takes_the_largest_single_change():
    """dt: auto sizes u_ref by the largest change between consecutive levels, not by the range."""
    levels = [3.9, 3.6, 3.3, 3.0, 3.3, 3.6, 3.9]
    dt, om = TubeFlow.config_dt(_staircase_cfg(levels, 1.0))
    one, om1 = TubeFlow.config_dt(load_config(ROOT / "configs" / "fluid_spinup.yaml",
                                              {"rotation.frequency": 3.9, "rotation.final_frequency": 3.6}))
    assert om == om1 == pytest.approx(2 * math.pi * 3.9)
    assert dt == pytest.approx(one, rel=1e-12)           # one 0.3 Hz change, like the quench
    cfg = _staircase_cfg(levels, 1.0)
    g = cfg.fluid.grid
    rng = auto_dt(R0, cfg.tube.length, g.ntheta, g.nz, om, 2 * math.pi * 0.9 * R0, g.cfl)
    assert dt == pytest.approx(auto_dt(R0, cfg.tube.length, g.ntheta, g.nz, om, 2 * math.pi * 0.3 * R0, g.cfl),
                               rel=1e-12)
    assert dt > 1.3 * rng                                # the range (0.9 Hz) gives a shorter step
    # two levels: the single change is the range, as before
    dt2, _ = TubeFlow.config_dt(_staircase_cfg([3.3, 3.9], 1.0))
    assert dt2 == pytest.approx(auto_dt(R0, cfg.tube.length, g.ntheta, g.nz, 2 * math.pi * 3.9,
                                        2 * math.pi * 0.6 * R0, g.cfl), rel=1e-12)


@pytest.mark.parametrize("over", [{}, {"tube.radius": 0.006, "fluid.viscosity": 3.0e-3}])
def test_staircase_spinup_matches_superposed_series(over):
    """A sweep down and up in 0.3 Hz levels (0.15 s each, far shorter than the spin-up time, so
    the lags add up) on the step of dt: auto: the azimuthal flow is linear, so the exact answer is
    the sum of one Bessel series per change; within 1e-3 of the largest ΔωR at every level's end."""
    from dem_drum.fluid.theory import spinup_profile

    levels, wait = [3.9, 3.6, 3.3, 3.6, 3.9], 0.15
    cfg = _staircase_cfg(levels, wait, **{"fluid.grid.nr": 24, **over})
    fl = TubeFlow.from_config(cfg)
    per = int(math.ceil(wait / fl.dt))
    fl = TubeFlow(fl.radius, fl.length, fl.nu, fl.rho, fl.nr, fl.ntheta, fl.nz, wait / per,
                  omega_max=2 * math.pi * max(levels))
    R = fl.radius
    fl.set_velocity(np.zeros((3, fl.nr, fl.ntheta, fl.nz)))
    jumps, worst = [], 0.0
    for i, f in enumerate(levels):
        if i:
            dw = 2 * math.pi * (f - levels[i - 1])
            u = fl.velocity().copy()
            u[1] -= dw * fl.r[:, None, None]          # the wall jumps: the water lags by −Δω r
            fl.set_velocity(u)
            jumps.append((fl.time, dw))
        for _ in range(per):
            fl.step(2 * math.pi * f)
        v = 2 * math.pi * (f - levels[0]) * fl.r + fl.velocity()[1].mean(axis=(1, 2))
        ex = sum((spinup_profile(fl.r, fl.time - t0, R, fl.nu, dw) for t0, dw in jumps), np.zeros(fl.nr))
        worst = max(worst, float(np.max(np.abs(v - ex))))
    assert worst < 1e-3 * 2 * math.pi * 0.3 * R, worst


@pytest.mark.parametrize("over", [
    {},
    {"tube.radius": 0.008, "tube.length": 0.03, "rotation.frequency": 3.0},
])
def test_kelvin_frequency_and_decay(over):
    cfg = load_config(ROOT / "configs" / "fluid_kelvin.yaml", {"time.duration": 0.6, **over})
    out = kelvin(cfg)
    # frequency against the viscous theory (Stokes layer + interior): 0.1 %; against the
    # inviscid value: within E^{1/2} (the size of the viscous shift)
    assert abs(out["rel_error_vs_viscous"]) < 1e-3
    assert abs(out["rel_error_vs_inviscid"]) < math.sqrt(out["ekman"])
    # decay rate against the boundary-layer theory: 5 %
    assert abs(out["decay_rate_per_s"] / out["decay_rate_theory_per_s"] - 1) < 0.05


def test_kelvin_frequency_inviscid_limit():
    """At E ≈ 3e-6 the viscous shift is < 0.1 %: the measured ω matches Kelvin's within 0.3 %."""
    cfg = load_config(ROOT / "configs" / "fluid_kelvin.yaml",
                      {"time.duration": 0.5, "fluid.viscosity": 1.0e-5, "fluid.grid.nr": 40})
    out = kelvin(cfg)
    assert abs(out["rel_error_vs_inviscid"]) < 3e-3


def test_divergence_free_and_no_slip_after_random_forcing():
    fl = TubeFlow(R0, 0.03, 1e-6, 998.0, 14, 16, 8, 0.005, omega_max=OM)
    rng = np.random.default_rng(3)
    f = rng.standard_normal((3, fl.nr, fl.ntheta, fl.nz))
    fl.step(OM, 2.0, f)
    u = fl.velocity()
    umax = np.abs(u).max()
    assert umax > 1e-4
    assert np.all(u[:, -1] == 0.0)                        # no-slip, exactly
    hmin = fl.r[-1] - fl.r[-2]
    assert fl.max_divergence() < 1e-10 * umax / hmin      # round-off relative to the largest gradient


@pytest.mark.parametrize("nt,nz", [(7, 1), (12, 8)])
def test_set_velocity_is_a_projection(nt, nz):
    """set_velocity projects: a second projection changes nothing (1e-13, the factored mode
    solve's round-off), the result is solenoidal and no-slip; odd n_θ and a 2-D section (n_z = 1)
    work."""
    fl = TubeFlow(0.01, 0.02, 1e-6, 998.0, 10, nt, nz, 0.005, omega_max=OM)
    fl.set_velocity(1e-3 * np.random.default_rng(0).standard_normal((3, fl.nr, nt, nz)))
    v = fl.velocity()
    fl.set_velocity(v)
    assert np.abs(fl.velocity() - v).max() < 1e-13 * np.abs(v).max()
    assert np.all(v[:, -1] == 0.0) and fl.max_divergence() < 1e-12 * np.abs(v).max() / (fl.r[-1] - fl.r[-2])


def test_axial_momentum_and_torque_balance_one_step():
    """From rest under a uniform axial force and an angular acceleration: the discrete momentum
    and angular momentum change by Δt(body force + wall force) to round-off, and before the wall
    layer has spread (νΔt ≪ R²) the gain is within 1 % of ρ f V Δt."""
    fl = TubeFlow(R0, 0.02, 1e-6, 998.0, 24, 8, 4, 0.002, omega_max=OM)
    fz, alpha = 0.37, 5.0
    f = np.zeros((3, fl.nr, fl.ntheta, fl.nz))
    f[2] = fz
    fl.step(OM, alpha, f)
    V = math.pi * R0 ** 2 * fl.length
    Fz, Tz = fl.wall_shear_force()
    P = fl.momentum()
    assert abs(P[2] - fl.dt * (fl.rho * fz * V + Fz)) < 1e-12 * fl.rho * fz * V * fl.dt
    # ∫ρ r(−αr) dV = −ρα π R⁴ L/2
    body_t = -fl.rho * alpha * math.pi * R0 ** 4 * fl.length / 2
    assert abs(fl.angular_momentum() - fl.dt * (body_t + Tz)) < 1e-12 * abs(body_t) * fl.dt
    assert Fz < 0 and abs(P[2] / (fl.rho * fz * V * fl.dt) - 1) < 0.01
    # the quadrature weights are the solver's: Σ w ρ u_z = P_z
    assert abs((fl.cell_volume * fl.velocity()[2]).sum() * fl.rho - P[2]) < 1e-12 * abs(P[2])


def test_poiseuille_under_axial_force():
    """Steady axial flow under a constant force: u_z = f(R² − r²)/(4ν), rotation irrelevant."""
    R, nu, fz = 0.002, 1e-6, 0.01
    fl = TubeFlow(R, 0.01, nu, 998.0, 12, 8, 4, 0.02, omega_max=OM)
    f = np.zeros((3, fl.nr, fl.ntheta, fl.nz))
    f[2] = fz
    tau = R ** 2 / (2.405 ** 2 * nu)          # slowest decay time of the transient
    nsteps = int(20 * tau / fl.dt)
    for _ in range(nsteps):
        fl.step(OM, 0.0, f)
    u = fl.velocity()
    ex = fz * (R ** 2 - fl.r ** 2) / (4 * nu)
    assert np.abs(u[2] - ex[:, None, None]).max() < 1e-6 * ex.max()
    assert np.abs(u[:2]).max() < 1e-9 * ex.max()


def test_exact_resume():
    fl = _random_field(TubeFlow(R0, 0.03, 1e-6, 998.0, 12, 12, 8, 0.005, omega_max=OM), 0.01)
    for _ in range(3):
        fl.step(OM, 1.0)
    st = fl.get_state()
    for _ in range(4):
        fl.step(OM, 1.0)
    a = fl.velocity()
    fl2 = TubeFlow(R0, 0.03, 1e-6, 998.0, 12, 12, 8, 0.005, omega_max=OM)
    fl2.set_state(st)
    for _ in range(4):
        fl2.step(OM, 1.0)
    assert np.array_equal(a, fl2.velocity()) and fl2.time == fl.time


def test_temporal_order():
    """Nonlinear 3-D flow with rotation: halving Δt divides the error by ≥ 3.6 (order ≥ 1.85;
    the scheme is second order, Crank–Nicolson viscous part, third-order explicit part).  The
    viscosity is small so that the initial wall transient (an incompatible initial field is
    projected) does not mask the asymptotic order of Crank–Nicolson."""
    def run(dt):
        fl = _random_field(TubeFlow(0.005, 0.02, 2e-7, 998.0, 10, 8, 8, dt, omega_max=OM), 0.005, seed=5)
        for _ in range(int(round(0.08 / dt))):
            fl.step(OM, 0.0)
        return fl.velocity()
    ref = run(0.08 / 512)
    e = [np.abs(run(0.08 / n) - ref).max() for n in (8, 16, 32)]
    assert e[0] > 0 and e[0] / e[1] > 3.6 and e[1] / e[2] > 3.6, e


@pytest.mark.parametrize("grid,length,scale", [((10, 8, 8), 0.02, 0.005), ((14, 16, 12), 0.0422, 0.02)])
def test_single_precision_advection_is_far_below_the_step_error(grid, length, scale):
    """``advection_precision: f32`` forms u × ω in single precision (the state, the linear terms
    and the solve stay double).  On a nonlinear rotating flow with a wall-shell force, over 0.08 s
    the change it makes to the field is below 1e-6 of the field and below 1e-3 of the time step's
    own error (the field at Δt against Δt/2), on two grids and flow strengths; the field stays
    divergence-free to 1e-9 and zero at the wall, its state double; a bad value is an error
    naming the key."""
    nr, nt, nz = grid
    dt = 0.08 / 16
    rng = np.random.default_rng(2)
    f = np.zeros((3, nr, nt, nz))
    f[:, -3:] = rng.standard_normal((3, 3, nt, nz)) * 0.02

    def run(prec, n):
        fl = _random_field(TubeFlow(0.005, length, 1e-6, 998.0, nr, nt, nz, 0.08 / n, omega_max=OM,
                                    advection_precision=prec), scale, seed=5)
        for _ in range(n):
            fl.step(OM, 0.3, force=f)
        return fl
    a, b, c = run("f64", 16), run("f32", 16), run("f64", 32)
    u = a.velocity()
    d_prec = np.abs(b.velocity() - u).max()
    d_step = np.abs(c.velocity() - u).max()
    assert 0 < d_prec < 1e-6 * np.abs(u).max() and d_prec < 1e-3 * d_step, (d_prec, d_step)
    assert b.uh.dtype == np.complex128 and b.velocity().dtype == np.float64
    assert b.max_divergence() < 1e-9 * np.abs(u).max() / 0.005 and np.all(b.uh[:, -1] == 0.0)
    assert b.last_lambda == pytest.approx(a.last_lambda, rel=1e-5)
    assert dt == a.dt
    with pytest.raises(InputError, match="advection_precision"):
        TubeFlow(0.005, length, 1e-6, 998.0, nr, nt, nz, dt, advection_precision="f16")


def test_energy_and_quadrature_consistent():
    fl = _random_field(TubeFlow(R0, 0.03, 1e-6, 998.0, 12, 12, 8, 0.005, omega_max=OM), 0.01)
    u = fl.velocity()
    ek = 0.5 * fl.rho * (fl.cell_volume * (u ** 2).sum(axis=0)).sum()
    assert abs(ek - fl.kinetic_energy()) < 1e-12 * ek
    th = fl.theta[None, :, None]
    px = fl.rho * (fl.cell_volume * (u[0] * np.cos(th) - u[1] * np.sin(th))).sum()
    pz = fl.rho * (fl.cell_volume * u[2]).sum()
    P = fl.momentum()
    assert abs(pz - P[2]) < 1e-12 * abs(pz)
    # a solenoidal field with u·n = 0 at the wall carries no transverse momentum
    # (∫u dV = ∮x(u·n)dA): zero to round-off, as the discrete divergence is
    scale = fl.rho * np.abs(u).max() * math.pi * fl.radius ** 2 * fl.length
    assert abs(px - P[0]) < 1e-13 * scale and abs(P[0]) < 1e-13 * scale and abs(P[1]) < 1e-13 * scale


def test_unstable_dt_is_an_error():
    with pytest.raises(UnstableError, match="stability limit"):
        TubeFlow(R0, 0.02, 1e-6, 998.0, 8, 8, 4, 0.05, omega_max=OM)
    fl = TubeFlow(R0, 0.02, 1e-6, 998.0, 8, 8, 4, 0.045, omega_max=1.0)   # 2Ω·dt = 1.98 > √3 at OM
    with pytest.raises(UnstableError, match="stable limit"):
        fl.step(OM)
    cfg = load_config(ROOT / "configs" / "fluid_kelvin.yaml", {"fluid.grid.dt": 0.1})
    with pytest.raises(UnstableError):
        TubeFlow.from_config(cfg)


def test_a_step_over_the_bound_leaves_the_state_and_may_be_retaken_shorter():
    """A finite field too fast for Δt: StepLimitError (an UnstableError) before anything changes —
    the spectral state, time and step count as they were — so the step can be retaken at a
    shorter Δt, which then gives bit for bit what a flow built at that Δt gives; a non-finite
    field is not a step-limit failure."""
    from dem_drum.errors import StepLimitError

    def flow(dt):
        return _random_field(TubeFlow(R0, 0.03, 1e-6, 998.0, 12, 16, 12, dt, omega_max=OM), 0.5, seed=4)

    fl = flow(4e-3)
    uh0, t0, n0 = fl.uh.copy(), fl.time, fl.nstep
    with pytest.raises(StepLimitError, match="stable limit"):
        fl.step(OM)
    assert np.array_equal(fl.uh, uh0) and fl.time == t0 and fl.nstep == n0
    assert (2 * OM + fl.last_lambda) * 4e-3 > math.sqrt(3)
    dt = 0.4 * math.sqrt(3) / (2 * OM + fl.last_lambda)
    fl.change_dt(dt)
    fl.step(OM)
    ref = flow(dt)
    ref.step(OM)
    assert np.array_equal(fl.uh, ref.uh) and fl.nstep == 1
    bad = ref.uh.copy()
    bad[0, 2, 1, 1] = np.inf
    ref.uh = bad
    with pytest.raises(UnstableError, match="non-finite") as e:
        ref.step(OM)
    assert not isinstance(e.value, StepLimitError)


def test_non_finite_velocity_is_an_error_and_lambda_is_the_bound():
    """The step's check: λ_adv = max |u_r|/h_r + |u_θ| min(M, m_f, m*)/r + |u_z| min(2πK/L, k*) on
    the grid, m* = 1 + √3 r/(0.6√(νΔt)), k* = √3/(0.6√(νΔt)), m_f = max(1, ⌈4Mr/R⌉) with the axis
    filter and M without, as written out with numpy (on a grid where the viscous cap binds at the
    inner nodes and one where it does not); one NaN node anywhere (followed by finite ones) stops
    the step."""
    for (nr, nt, dt), filt in itertools.product(((12, 16, 1e-3), (24, 64, 4e-3)), (True, False)):
        fl = _random_field(TubeFlow(R0, 0.03, 1e-6, 998.0, nr, nt, 12, dt, omega_max=OM, axis_filter=filt),
                           1e-3, seed=3)
        fl.step(OM)
        u = fl.velocity()
        fl2 = _random_field(TubeFlow(R0, 0.03, 1e-6, 998.0, nr, nt, 12, dt, omega_max=OM, axis_filter=filt),
                            1e-3, seed=3)
        u0 = fl2.velocity()
        lv = math.sqrt(1e-6 * dt)
        mf = np.clip(np.ceil(4 * fl.M * fl.r / R0 - 1e-9), 1, fl.M) if filt else fl.M
        mth = np.minimum(mf, 1 + math.sqrt(3) * fl.r / (0.6 * lv)) / fl.r
        kz = min(2 * np.pi * fl.K / fl.length, math.sqrt(3) / (0.6 * lv))
        lam = np.max(np.abs(u0[0]) / fl._hr[:, None, None] + np.abs(u0[1]) * mth[:, None, None]
                     + np.abs(u0[2]) * kz)
        assert lam > 0 and abs(fl.last_lambda - lam) <= 1e-12 * lam
        if nr == 24 and not filt:        # the cap binds near the axis here
            assert mth[0] < fl.M / fl.r[0]
    assert np.all(np.isfinite(u))
    bad = fl2.uh.copy()
    bad[2, 3, 1, 2] = np.nan
    fl2.uh = bad
    with pytest.raises(UnstableError, match="non-finite"):
        fl2.step(OM)


@pytest.mark.parametrize("grid,nu,tol", [((10, 12, 10), 1e-6, 1e-12), ((9, 16, 1), 1e-6, 1e-12),
                                         ((40, 12, 4), 1e-6, 1e-11), ((24, 10, 7), 1e-2, 1e-12)])
def test_mode_solve_against_dense_solve(grid, nu, tol):
    """The factored mode solve (u_±, diagonalised Helmholtz operators, the pressure's Schur
    complement) through the gather/scatter of the modes equals a direct dense solve of each
    mode's coupled system (velocity, pressure) to 1e-12: the scaling u_θ = ib, u_z = i sgn(k) c,
    the columns ±k, the wall rows and the mean mode; stiff too (ν = 10⁻² m²/s: βΔtν times the
    largest radial eigenvalue ≈ 10⁴).  On 40 radii the two agree to 1e-11 (measured 2.6·10⁻¹²,
    at the nodes next to the axis, where the 1/r² terms make the systems' condition largest and
    either solution carries that round-off)."""
    nr, nt, nz = grid
    fl = TubeFlow(R0, 0.02, nu, 998.0, nr, nt, nz, 2e-3, omega_max=OM)
    rng = np.random.default_rng(5)
    rhs = rng.standard_normal(fl.uh.shape) + 1j * rng.standard_normal(fl.uh.shape)
    got = fl._solve(1, rhs)
    n, K = fl.nr, fl.K
    c = 1.0 / 15.0 * fl.dt * fl.nu                     # β_2 Δt ν
    want = np.zeros_like(rhs)
    qs = 2 * np.pi * np.arange(K + 1) / fl.length
    for m in range(fl.M + 1):
        A = fl._mode_matrices(m, qs, c)
        for col, k in enumerate(fl.kn):
            sg = 1.0 if k >= 0 else -1.0
            y = np.zeros(4 * n, dtype=complex)
            y[:n], y[n:2 * n], y[2 * n:3 * n] = rhs[0, :, m, col], -1j * rhs[1, :, m, col], -1j * sg * rhs[2, :, m, col]
            y[[n - 1, 2 * n - 1, 3 * n - 1]] = 0.0                 # the wall rows
            x = np.linalg.solve(A[abs(k)], y)
            if m == 0 and k == 0:
                x[:n] = 0.0                                        # u_r ≡ 0 in the mean mode
            x[[n - 1, 2 * n - 1, 3 * n - 1]] = 0.0
            want[0, :, m, col], want[1, :, m, col], want[2, :, m, col] = x[:n], 1j * x[n:2 * n], 1j * sg * x[2 * n:3 * n]
    assert np.max(np.abs(got - want)) <= tol * np.max(np.abs(want))


@pytest.mark.parametrize("nr", [4, 7, 16, 33, 56, 96])
def test_mode_solver_eigenbases(nr):
    """The radial Helmholtz operators of every order the modes need (m ∓ 1, m for m ≤ 40) have
    real negative eigenvalues and well-conditioned eigenbases (cond ≤ 20) on grids from 4 to 96
    radii, and the factored inverse (1 + Cq² − CL)⁻¹ = V diag(1/(1 + Cq² − Cμ)) V⁻¹ equals a
    dense solve to 1e-12 from C = 0 to stiff C (C|μ|max ≈ 10⁸)."""
    from dem_drum.fluid.modesolve import ModeSolver
    from dem_drum.fluid.radial import half_grid
    x, d1, d2 = half_grid(nr)
    r = R0 * x
    r[-1] = R0
    D1 = {s: d1[s] / R0 for s in (1, -1)}
    D2 = {s: d2[s] / R0 ** 2 for s in (1, -1)}
    ms = ModeSolver(r, D1, D2, 40, 2, 0.02)
    assert np.all(ms.mu < 0.0)
    conds = [np.linalg.cond(ms.V[m, j]) for m in range(41) for j in range(3)]
    assert max(conds) <= 20.0
    rng = np.random.default_rng(nr)
    f = rng.standard_normal(nr - 1)
    q = ms.q[2]
    for m, j in ((0, 0), (1, 0), (7, 1), (40, 2)):
        sv = -1 if m % 2 == 0 else 1
        par, order = ((sv, m - 1), (sv, m + 1), (-sv, m))[j]
        L = (D2[par] + D1[par] / r[:, None])[:-1, :-1] - np.diag(order ** 2 / r[:-1] ** 2)
        for C in (0.0, 1e-9, 1e8 / np.abs(ms.mu[m, j]).max()):
            want = np.linalg.solve(np.eye(nr - 1) * (1 + C * q * q) - C * L, f)
            got = ms.V[m, j] @ ((ms.Vinv[m, j] @ f) / (1 + C * q * q - C * ms.mu[m, j]))
            assert np.max(np.abs(got - want)) <= 1e-12 * np.max(np.abs(want))


@pytest.mark.parametrize("grid", [(5, 12, 10), (4, 15, 7), (4, 16, 1)])
def test_transforms_against_the_direct_sum(grid):
    """The inverse transform equals the direct sum u = Σ_{m ≥ 0, k} c_m Re(û e^{i(mθ + kz)})
    (c_0 = 1, c_m = 2) over the retained modes to 1e-13, odd n_θ and a single axial plane
    included, and the forward transform returns the retained modes."""
    nr, nt, nz = grid
    fl = TubeFlow(R0, 0.02, 1e-6, 998.0, nr, nt, nz, 2e-3, omega_max=OM)
    rng = np.random.default_rng(7)
    fh = rng.standard_normal((2,) + fl.uh.shape[1:]) + 1j * rng.standard_normal((2,) + fl.uh.shape[1:])
    fh[:, :, 0, 0] = fh[:, :, 0, 0].real                 # a real field's mean mode is real
    for n in range(1, fl.K + 1):                           # … and its m = 0 modes pair ±k
        fh[:, :, 0, len(fl.kn) - n] = np.conj(fh[:, :, 0, n])
    th, z = fl.theta[:, None], fl.z[None, :]
    want = np.zeros((2, nr, nt, nz))
    for m in range(fl.M + 1):
        for col, k in enumerate(fl.kwave):
            e = np.exp(1j * (m * th + k * z))
            want += (1.0 if m == 0 else 2.0) * np.real(fh[:, :, m, col][..., None, None] * e)
    got = fl._to_phys(fh)
    assert np.max(np.abs(got - want)) <= 1e-13 * np.max(np.abs(want))
    assert np.max(np.abs(fl._to_spec(got) - fh)) <= 1e-13 * np.max(np.abs(fh))


@pytest.mark.parametrize("prec", ["f64", "f32"])
def test_cached_velocity_and_shell_force_change_nothing(prec):
    """The physical velocity kept with the state (read-only, recomputed after each step) and the
    body force transformed only from its first non-zero radial node: two runs, one reading
    the velocity before each step (so its steps reuse it in double; in single precision the
    velocity is transformed with ω either way) and one not, agree bit for bit, and the shell's
    spectrum is that of the whole force."""
    mk = lambda: _random_field(TubeFlow(R0, 0.03, 1e-6, 998.0, 12, 16, 12, 1e-3, omega_max=OM,
                                        advection_precision=prec), 1e-3, seed=4)
    a, b = mk(), mk()
    rng = np.random.default_rng(8)
    force = 1e-2 * rng.standard_normal((3, 12, 16, 12))
    force[:, :7] = 0.0
    force[:, -1] = 0.0
    assert np.array_equal(a._force_spec(force), a._to_spec(force))
    assert np.array_equal(a._force_spec(np.zeros_like(force)), np.zeros_like(a.uh))
    full = 1e-2 * rng.standard_normal((3, 12, 16, 12))
    assert np.array_equal(a._force_spec(full), a._to_spec(full))
    for i in range(6):
        v = a.velocity()
        assert not v.flags.writeable and v is a.velocity()
        a.step(OM, 0.2 if i < 2 else 0.0, force if i % 2 == 0 else None)
        b.step(OM, 0.2 if i < 2 else 0.0, force if i % 2 == 0 else None)
        assert a.velocity() is not v
    assert np.array_equal(a.uh, b.uh)
    assert np.array_equal(a.velocity(), b._to_phys(b.uh))
    with pytest.raises(ValueError):
        a.velocity()[0, 0, 0, 0] = 1.0


def test_frames_roundtrip():
    rng = np.random.default_rng(1)
    x = rng.standard_normal((5, 3)) * 0.01
    u = rng.standard_normal((5, 3)) * 0.1
    phi, om = 0.7, 21.0
    xt, ut = from_lab(x, to_lab(x, u, phi, om), phi, om)
    assert np.allclose(ut, u, atol=1e-15)
    assert np.allclose(np.linalg.norm(xt, axis=1), np.linalg.norm(x, axis=1))
    # u = 0 is rigid rotation: v = Ω ẑ×x
    v = to_lab(x, np.zeros_like(x), phi, om)
    assert np.allclose(v[:, 0], -om * x[:, 1]) and np.allclose(v[:, 1], om * x[:, 0])
    th = np.arctan2(x[:, 1], x[:, 0])
    assert np.allclose(cyl_to_cart(th, cart_to_cyl(x, u)), u)


@pytest.mark.parametrize("over,key", [
    ({"fluid.grid.nr": 2}, "fluid.grid.nr"),
    ({"fluid.grid.dt": "fast"}, "fluid.grid.dt"),
    ({"fluid.grid.dt": -1.0}, "fluid.grid.dt"),
    ({"fluid.grid.cfl": 0}, "fluid.grid.cfl"),
    ({"fluid.grid.ntheta": 3}, "fluid.grid.ntheta"),
    ({"fluid.grid.velocity_scale": -1}, "fluid.grid.velocity_scale"),
    ({"fluid.grid.axis_filter": "yes"}, "fluid.grid.axis_filter"),
    ({"fluid.grid.advection_precision": "f16"}, "fluid.grid.advection_precision"),
    ({"fluid.grid.bogus": 1}, "fluid.grid.bogus"),
    ({"fluid.model": "stokes"}, "fluid.model"),
])
def test_fluid_config_errors_name_the_key(over, key):
    with pytest.raises(ConfigError) as e:
        load_config(ROOT / "configs" / "fluid_spinup.yaml", over)
    assert e.value.key == key and key in str(e.value)


def test_config_accepts_navier_stokes_and_rigid_stays_default():
    assert load_config(None).fluid.model == "rigid"
    cfg = load_config(None, {"fluid.model": "navier_stokes", "fluid.grid.dt": 0.001, "tube.periodic": True})
    assert cfg.fluid.grid.dt == 0.001
    # the closed tube takes it too (end plugs: tests/test_fluid_plugs.py), with enough axial spacings
    assert load_config(None, {"fluid.model": "navier_stokes"}).tube.periodic is False
    with pytest.raises(ConfigError, match="fluid.grid.nz"):
        load_config(None, {"fluid.model": "navier_stokes", "fluid.grid.nz": 2})
    with pytest.raises(ConfigError, match="fluid.spinup_time"):
        load_config(None, {"fluid.model": "navier_stokes", "tube.periodic": True, "fluid.spinup_time": 1.0})
    for key, val in (("fluid.coupling.kernel_width", 0.0), ("fluid.coupling.substeps", 0),
                     ("fluid.coupling.substeps", "many"), ("fluid.coupling.kernel_width_radial", -1.0)):
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
            load_config(None, {"fluid.model": "navier_stokes", "tube.periodic": True, key: val})


def test_script_bad_input_exits_nonzero():
    p = subprocess.run([sys.executable, str(ROOT / "scripts" / "fluid_validation.py"), "spinup",
                        str(ROOT / "configs" / "fluid_spinup.yaml"), "--set", "fluid.grid.nr=1"],
                       capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 2 and "fluid.grid.nr" in p.stderr and len(p.stderr.strip().splitlines()) == 1


def _rk3_cn_amplification(w, mu):
    """|G| of one low-storage RK3/Crank–Nicolson step (the solver's coefficients) on
    u' = iωu − μu, the oscillation explicit and the damping implicit, w = ωΔt, mu = μΔt."""
    from dem_drum.fluid.solver import _ALPHA, _BETA, _GAMMA, _ZETA
    u, up = np.ones_like(w, dtype=complex), 0.0
    for j in range(3):
        rhs = u - _ALPHA[j] * mu * u + _GAMMA[j] * 1j * w * u + _ZETA[j] * 1j * w * up
        up, u = u, rhs / (1.0 + _BETA[j] * mu)
    return np.abs(u)


def test_viscous_envelope_lies_in_the_stability_region():
    """The envelope of the advective bound, |ω|Δt ≤ max(√3, 0.6√(μΔt)), lies inside the step's
    stability region for μΔt from 0 to 10⁶, and is within 10 % of its edge at large μΔt (the edge
    is at 0.652√(μΔt)): the cap is neither unsafe nor needlessly tight."""
    from dem_drum.fluid.solver import VISCOUS_STABLE
    for x in np.concatenate([[0.0], np.logspace(-3, 6, 60)]):
        edge = max(math.sqrt(3.0), VISCOUS_STABLE * math.sqrt(x))
        w = np.linspace(0.0, edge, 2001)
        assert _rk3_cn_amplification(w, x).max() <= 1.0 + 1e-13, x
        if x >= 1e3:
            assert _rk3_cn_amplification(np.array([1.1 * edge]), x)[0] > 1.0
    assert _rk3_cn_amplification(np.array([1.001 * math.sqrt(3.0)]), 0.0)[0] > 1.0


def _cross_axis_stream(fl, U):
    """Water streaming across the axis at U on the solver's grid: the stream function
    U r sinθ g(r), g = (1 − r²/R²)² (no-slip, solenoidal)."""
    th, r = fl.theta[None, :, None], fl.r[:, None, None]
    R = fl.radius
    g = (1 - (r / R) ** 2) ** 2
    rg = -4 * (r / R) ** 2 * (1 - (r / R) ** 2)
    u = np.zeros((3, fl.nr, fl.ntheta, fl.nz))
    u[0] = U * np.cos(th) * g
    u[1] = -U * np.sin(th) * (g + rg)
    return u


def test_flow_across_the_axis_at_the_capped_step_stays_stable():
    """Water streaming across the axis at 5 mm/s (with small random eddies) on a grid whose
    innermost node is 0.24 mm from the axis (arc 15 µm): at 0.6 of the capped bound the step is
    2.2× the plain bound's (|u_θ|M/r) at the same margin, and beyond that bound's stability limit; over 400 such steps under rotation the
    kinetic energy only decays (Coriolis does no work, advection conserves it), the finest
    azimuthal modes at the inner nodes stay at the level of their neighbours' decay, and the
    field agrees with a run at a quarter of the step to its second-order error."""
    R, L, nu = R0, 0.02, 1.0e-6
    def make(dt):
        fl = TubeFlow(R, L, nu, 998.0, 40, 96, 8, dt, omega_max=OM, axis_filter=False)
        u = _cross_axis_stream(fl, 5e-3)
        rng = np.random.default_rng(7)
        u += 2e-4 * rng.standard_normal(u.shape) * (1 - (fl.r[:, None, None] / R) ** 2)
        fl.set_velocity(u)
        return fl
    from dem_drum.fluid.solver import advective_wavenumbers
    fl = make(1e-3)
    u0 = np.asarray(fl.velocity())
    plain = np.max(np.abs(u0[1]) * fl.M / fl.r[:, None, None])
    dt = 1e-3
    for _ in range(20):          # the step at q = 0.6 of the capped bound (it depends on Δt)
        mr, kz = advective_wavenumbers(fl.r, fl.M, fl.K, L, nu, dt)
        lam = np.max(np.abs(u0[0]) / fl._hr[:, None, None] + np.abs(u0[1]) * mr[:, None, None]
                     + np.abs(u0[2]) * kz)
        dt = 0.6 * math.sqrt(3.0) / (2 * OM + lam)
    assert (2 * OM + plain) * dt > 1.25 * math.sqrt(3.0)       # beyond the plain bound's limit
    a, b = make(dt), make(dt / 4)
    e0 = a.kinetic_energy()
    hi0 = np.abs(a.uh[:, :3, -4:, :]).max()
    e_prev = e0
    for i in range(400):
        a.step(OM)
        for _ in range(4):
            b.step(OM)
        e = a.kinetic_energy()
        assert e <= e_prev * (1 + 1e-9)
        e_prev = e
    assert np.all(np.isfinite(a.uh))
    assert np.abs(a.uh[:, :3, -4:, :]).max() <= 2 * hi0
    err = np.abs(a.velocity() - b.velocity()).max() / 5e-3
    assert err < 1e-4, err           # measured 4.8e-6 (second order: 4.9e-7 at 1.47 ms)


def _axis_crossing_flow(dt, axis_filter, R=0.0119, L=0.02, nu=1.0e-6, U=5e-3):
    """Water streaming across the axis at U (stream function U r sinθ (1 − r²/R²)², no-slip and
    solenoidal) with smooth eddies: twelve Cartesian plane waves of 0.4 mm/s times (1 − r²/R²),
    regular on the axis (a field's mode m there goes as r^m), projected by the solver."""
    fl = TubeFlow(R, L, nu, 998.0, 40, 96, 8, dt, omega_max=OM, axis_filter=axis_filter)
    th, r, z = fl.theta[None, :, None], fl.r[:, None, None], fl.z[None, None, :]
    x, y = r * np.cos(th), r * np.sin(th)
    u = _cross_axis_stream(fl, U)
    rng = np.random.default_rng(7)
    ux, uy, uz = (np.zeros(np.broadcast(x, z).shape) for _ in range(3))
    for _ in range(12):
        kx, ky = rng.uniform(-3, 3, 2) * math.pi / R
        ph = kx * x + ky * y + 2 * math.pi * rng.integers(0, 3) / L * z + rng.uniform(0, 2 * math.pi)
        a = 4e-4 * rng.standard_normal(3)
        ux, uy, uz = ux + a[0] * np.cos(ph), uy + a[1] * np.cos(ph), uz + a[2] * np.cos(ph)
    w = 1 - (r / R) ** 2
    u[0] += w * (ux * np.cos(th) + uy * np.sin(th))
    u[1] += w * (-ux * np.sin(th) + uy * np.cos(th))
    u[2] += w * uz
    fl.set_velocity(u)
    return fl


def test_axis_filter_keeps_the_wall_resolution_and_the_low_modes():
    """m_f(r) = min(M, max(1, ⌈4Mr/R⌉)): every mode at r ≥ R/4, m = 0 and 1 everywhere, the
    bound's azimuthal wavenumber m_f/r at most 4M/R + 1/r (the axis no longer sets it), and the
    advective term of a random field is zero exactly in the filtered modes and only there."""
    from dem_drum.fluid.solver import advective_wavenumbers, axis_modes
    rng = np.random.default_rng(3)
    for nr, nth, R in ((40, 96, 0.0119), (56, 96, 0.011865), (24, 48, 0.005)):
        fl = TubeFlow(R, 0.02, 1e-6, 998.0, nr, nth, 4, 1e-3, omega_max=OM)
        mf = axis_modes(fl.r, fl.M, R)
        assert np.array_equal(mf, np.clip(np.ceil(4 * fl.M * fl.r / R - 1e-9), 1, fl.M).astype(int))
        assert np.all(mf[fl.r >= R / 4] == fl.M) and np.all(mf >= 1) and np.any(mf < fl.M)
        mr, _ = advective_wavenumbers(fl.r, fl.M, fl.K, 0.02, 0.0, 1e-3, mf)
        assert np.all(mr <= 4 * fl.M / R + 1 / fl.r + 1e-9)
        u = 1e-3 * rng.standard_normal((3, fl.nr, fl.ntheta, fl.nz))
        fl.set_velocity(u)
        N = fl._explicit(fl.uh, 0.0, 0.0, None, check=False)        # no rotation: u × ω only
        off = fl.m[None, :] > mf[:, None]
        assert np.all(N[:, off] == 0.0)
        raw = TubeFlow(R, 0.02, 1e-6, 998.0, nr, nth, 4, 1e-3, omega_max=OM, axis_filter=False)
        raw.set_spectral(fl.uh, project=False)
        N0 = raw._explicit(raw.uh, 0.0, 0.0, None, check=False)
        assert np.array_equal(N0[:, ~off], N[:, ~off])
        assert np.abs(N0[:, off]).max() > 1e-3 * np.abs(N0).max()      # there was something to drop


def test_axis_filter_runs_flow_across_the_axis_at_the_wall_bound():
    """With the axis filter the step follows the flow away from the axis: at 0.6 of the filtered
    bound the step is more than 3× the capped bound's at the same margin and beyond that bound's
    stability limit; over 400 such steps under rotation the kinetic energy only decays, the finest
    azimuthal modes near the axis decay, and the filter itself changes the field by less than
    10⁻⁶ of the stream speed (filtered against unfiltered, both at a quarter of the step, 1600 steps:
    measured 2·10⁻⁸; the step's own error at 0.6 of the bound is 8.5·10⁻³)."""
    from dem_drum.fluid.solver import advective_wavenumbers
    R, L, nu = 0.0119, 0.02, 1.0e-6
    fl = _axis_crossing_flow(1e-3, True)
    u0 = np.asarray(fl.velocity())

    def step_at(keep):
        dt = 1e-3
        for _ in range(20):
            mr, kz = advective_wavenumbers(fl.r, fl.M, fl.K, L, nu, dt, keep)
            lam = np.max(np.abs(u0[0]) / fl._hr[:, None, None] + np.abs(u0[1]) * mr[:, None, None]
                         + np.abs(u0[2]) * kz)
            dt = 0.6 * math.sqrt(3.0) / (2 * OM + lam)
        return dt
    dt, dt_capped = step_at(fl._m_keep), step_at(None)
    assert dt > 3 * dt_capped
    mr, kz = advective_wavenumbers(fl.r, fl.M, fl.K, L, nu, dt)
    lam_c = np.max(np.abs(u0[0]) / fl._hr[:, None, None] + np.abs(u0[1]) * mr[:, None, None] + np.abs(u0[2]) * kz)
    assert (2 * OM + lam_c) * dt > 1.2 * math.sqrt(3.0)          # beyond the capped bound's limit
    a, b, c = _axis_crossing_flow(dt, True), _axis_crossing_flow(dt / 4, True), _axis_crossing_flow(dt / 4, False)
    hi0 = np.abs(a.uh[:, :3, 3:, :]).max()
    e_prev = a.kinetic_energy()
    for _ in range(400):
        a.step(OM)
        for _ in range(4):
            b.step(OM)
            c.step(OM)
        e = a.kinetic_energy()
        assert e <= e_prev * (1 + 1e-9)
        e_prev = e
    assert np.all(np.isfinite(a.uh))
    assert np.abs(a.uh[:, :3, 3:, :]).max() < 0.5 * hi0
    assert np.abs(a.velocity() - b.velocity()).max() / 5e-3 < 2e-2
    assert np.abs(b.velocity() - c.velocity()).max() / 5e-3 < 1e-6
