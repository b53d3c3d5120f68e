"""Hindered settling (dem_drum/fluid/hindered.py, the coupled fluid's ``hindered_settling``): the
Richardson–Zaki exponent's limits, the single bead's terminal velocity, the kernel-smoothed
volume fraction of a uniform suspension, and a homogeneous suspension settling at
U_t(1 − φ)^n through the whole chain (volume fraction → hindrance → the engines' extra
resistance → the exponential kicks); the momentum balance with the film split stays exact."""

import math

import numpy as np
import pytest

from dem_drum.config import ConfigError, load_config
from dem_drum.dem.numba_engine import NumbaEngine
from dem_drum.dem.schedule import RotationSchedule
from dem_drum.fluid.coupled import CoupledFluid
from dem_drum.fluid.factory import hindered_exponent
from dem_drum.fluid.hindered import PHI_MAX, hindrance, richardson_zaki_exponent, terminal_velocity

from test_fluid_coupling import GivenFlow, _grid


def test_richardson_zaki_exponent_limits_and_monotone():
    assert richardson_zaki_exponent(0.0) == pytest.approx(5.1, rel=1e-15)
    assert richardson_zaki_exponent(1e9) == pytest.approx(2.7, rel=1e-6)
    re = np.logspace(-3, 4, 50)
    n = np.array([richardson_zaki_exponent(x) for x in re])
    assert np.all(np.diff(n) < 0)
    # Garside & Al-Dibouni's defining relation (5.1 − n)/(n − 2.7) = 0.1 Re^0.9
    assert np.allclose((5.1 - n) / (n - 2.7), 0.1 * re ** 0.9, rtol=1e-12)
    with pytest.raises(ValueError):
        richardson_zaki_exponent(-1.0)


@pytest.mark.parametrize("r,rho_p", [(145e-6, 2450.0), (50e-6, 8000.0), (1e-3, 1100.0)])
def test_terminal_velocity_stokes_and_schiller_naumann(r, rho_p):
    rho_f, eta, g = 998.2, 1.0016e-3, 9.81
    w = (rho_p - rho_f) * g * 4.0 / 3.0 * math.pi * r ** 3
    u = terminal_velocity(r, rho_p, rho_f, eta, g)
    assert u == pytest.approx(2.0 / 9.0 * (rho_p - rho_f) * g * r ** 2 / eta, rel=1e-14)
    us = terminal_velocity(r, rho_p, rho_f, eta, g, schiller_naumann=True)
    re = 2.0 * r * rho_f * us / eta
    assert 6.0 * math.pi * eta * r * us * (1.0 + 0.15 * re ** 0.687) == pytest.approx(w, rel=1e-10)
    assert us < u


def test_hindrance_is_capped_and_one_at_zero():
    chi = hindrance([0.0, -1e-18, 0.3, 0.9], 4.0)
    assert chi[0] == 1.0 and chi[1] == 1.0
    assert chi[2] == pytest.approx(0.7 ** -4.0, rel=1e-15)
    assert chi[3] == pytest.approx((1.0 - PHI_MAX) ** -4.0, rel=1e-15)


def test_exponent_from_the_config():
    base = {"fluid.model": "navier_stokes", "tube.periodic": True}
    assert hindered_exponent(load_config(None, base)) is None
    on = dict(base, **{"fluid.coupling.hindered_settling": "richardson_zaki"})
    cfg = load_config(None, on)
    u = terminal_velocity(cfg.bead.radius, cfg.bead.density, cfg.fluid.density, cfg.fluid.viscosity, cfg.gravity)
    assert hindered_exponent(cfg) == pytest.approx(
        richardson_zaki_exponent(2 * cfg.bead.radius * cfg.fluid.density * u / cfg.fluid.viscosity), rel=1e-15)
    assert 3.5 < hindered_exponent(cfg) < 3.9          # the seed's beads: Re_t ≈ 20 in Stokes drag
    assert hindered_exponent(load_config(None, dict(on, **{"fluid.coupling.hindered_exponent": 4.65}))) == 4.65
    with pytest.raises(ConfigError, match="fluid.coupling.hindered_settling"):
        load_config(None, dict(base, **{"fluid.coupling.hindered_settling": "ergun"}))
    with pytest.raises(ConfigError, match="fluid.coupling.hindered_exponent"):
        load_config(None, dict(on, **{"fluid.coupling.hindered_exponent": -1.0}))


def _suspension(spacing=0.5e-3, r_min=1.0e-3, r_max=10.5e-3, length=0.002, **over):
    """A cubic lattice of beads (no two touching) filling r_min < r < r_max of a periodic
    section (the kernel's arc weights are exact only away from the axis: docs/fluid.md); water
    10× as viscous as the seed's, so that a bead relaxes in ≈ 1 ms and settles ≈ 7 mm/s (the
    lattice keeps its shape while the transient dies)."""
    cfg = load_config(None, {"tube.periodic": True, "tube.length": length, "rotation.frequency": 0.0,
                             "forces.brenner": False, "forces.centrifugal_buoyancy": False,
                             "neighbor.sort_every": 1, "fluid.viscosity": 1.0e-2, **over})
    k = np.arange(-int(r_max / spacing), int(r_max / spacing) + 1) * spacing
    X, Y, Z = np.meshgrid(k, k, (np.arange(int(round(length / spacing))) + 0.5) * spacing, indexing="ij")
    x = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    rr = np.hypot(x[:, 0], x[:, 1])
    x = x[(rr > r_min) & (rr < r_max)]
    return cfg, x, (4.0 / 3.0 * math.pi * cfg.bead.radius ** 3) / spacing ** 3


@pytest.mark.parametrize("sigma", [0.8e-3, 1.2e-3])
def test_volume_fraction_of_a_uniform_suspension(sigma):
    """In the interior of a uniform lattice (4.5–7 mm from the axis: more than three kernel widths
    from the lattice's edges and from the axis) the kernel-smoothed volume fraction at the beads
    equals V_b/a³ within 2 % (measured ≤ 0.5 %); Σ φ V over the grid is Σ V_b exactly."""
    cfg, x, phi_true = _suspension()
    sched = RotationSchedule.from_config(cfg.rotation)
    grid = _grid(cfg, nr=40, nt=96, nz=16, sigma=sigma)
    fl = CoupledFluid(GivenFlow(grid, np.zeros(3), 1e-3), sched, grid, 10, cfg.fluid.density)
    rad = np.full(len(x), cfg.bead.radius)
    phi = fl.bead_volume_fraction(x, rad, 0.0)
    rr = np.hypot(x[:, 0], x[:, 1])
    inner = (rr > 4.5e-3) & (rr < 7.0e-3)
    assert inner.sum() > 100
    assert np.allclose(phi[inner], phi_true, rtol=0.02), (phi[inner].min() / phi_true, phi[inner].max() / phi_true)
    field = fl.volume_fraction(x, rad, 0.0)
    V = grid.volumes()
    assert float((field[:-1] * V).sum()) == pytest.approx(float((4.0 / 3.0 * math.pi * rad ** 3).sum()), rel=1e-12)


@pytest.mark.parametrize("n_rz", [None, 4.65])
def test_a_homogeneous_suspension_settles_at_richardson_zaki(n_rz):
    """A uniform suspension (φ ≈ 0.10) in water at rest — a closed section's mean flow is zero, so
    the water here is held still — settling under gravity: after the transient every interior
    bead falls at U_t(1 − φ_p)^n (φ_p its smoothed volume fraction in the last fluid step, n the
    config's or Garside & Al-Dibouni's), within 1e-3; and φ_p ≈ V_b/a³, so the suspension's speed is Richardson–Zaki's
    U_t(1 − φ)^n within 2 % (about 40 % below the single bead's: the correction matters).
    Water at rest, so every bead (the lattice's edges included) falls at exactly U_t/χ_p."""
    over = {"fluid.coupling.hindered_settling": "richardson_zaki"}
    if n_rz is not None:
        over["fluid.coupling.hindered_exponent"] = n_rz
    cfg, x, phi_true = _suspension(**over)
    n = hindered_exponent(cfg)
    eng = NumbaEngine(cfg, len(x))
    eng.set_state(dict(position=x, velocity=np.zeros_like(x), angular_velocity=np.zeros_like(x),
                       radius=np.full(len(x), cfg.bead.radius)))
    sched = RotationSchedule.from_config(cfg.rotation)
    grid = _grid(cfg, nr=40, nt=96, nz=16, sigma=1.0e-3)
    N = 20
    fl = CoupledFluid(GivenFlow(grid, np.zeros(3), N * eng.dt), sched, grid, N, cfg.fluid.density, hindered_exponent=n)
    m = cfg.bead.density * 4.0 / 3.0 * math.pi * cfg.bead.radius ** 3
    c_s = 6.0 * math.pi * cfg.fluid.viscosity * cfg.bead.radius
    steps = N * int(math.ceil(12.0 * m / c_s / eng.dt / N))     # 12 relaxation times of the single bead
    fl.advance(eng, 0, steps)
    u_t = terminal_velocity(cfg.bead.radius, cfg.bead.density, cfg.fluid.density, cfg.fluid.viscosity, cfg.gravity)
    chi = fl._chi                         # χ_p = (1 − φ_p)^{−n} of the last fluid step
    phi_p = fl.bead_volume_fraction(eng.positions(), np.full(len(x), cfg.bead.radius), steps * eng.dt)
    assert np.allclose(chi, (1.0 - phi_p) ** -n, rtol=1e-3)      # the beads moved ≪ σ in the last step
    vy = eng.get_state()["velocity"][:, 1]
    rr = np.hypot(x[:, 0], x[:, 1])
    inner = (rr > 4.5e-3) & (rr < 7.0e-3)
    # χ is held over each fluid step and shifts slightly as the lattice slides over the grid; the
    # velocities follow it with a lag (measured ≤ 2e-4 relative, 5e-5 inside)
    assert np.allclose(vy, -u_t / chi, rtol=1e-3, atol=0)
    assert np.allclose(-vy[inner] / u_t, (1.0 - phi_true) ** n, rtol=0.02)
    assert np.all(-vy[inner] / u_t < 0.7)


@pytest.mark.parametrize("n_rz", [None, 10.0])
def test_the_water_receives_the_hindered_stokes_part(n_rz):
    """One bead near the wall streaming along the axis through an axial flow U (the water given,
    no gravity, no rotation): λ (Brenner, at its fixed radius) and χ are constant, so the exact
    solution of m dv/dt = −c_s χ(v − U) − c_s(λ − 1)v is v = v∞ + (v0 − v∞)e^{−kt}, v∞ = χU/λ',
    k = c_s λ'/m, λ' = λ + χ − 1; the water must receive exactly the Stokes part
    ∫c_s χ (U − v) dt (the films' part goes to the wall), with and without the hindrance."""
    from dem_drum.brenner import brenner_factor
    from dem_drum.fluid.factory import _stokes_share

    over = {"tube.periodic": True, "tube.length": 0.004, "rotation.frequency": 0.0, "forces.gravity": False,
            "forces.centrifugal_buoyancy": False}
    cfg = load_config(None, over)
    r, R = cfg.bead.radius, cfg.tube.radius
    gap = 0.4 * r
    x = np.array([[0.0, -(R - r - gap), 0.002]])
    v0 = np.array([[0.0, 0.0, 0.004]])
    eng = NumbaEngine(cfg, 1)
    eng.set_state(dict(position=x, velocity=v0, angular_velocity=np.zeros((1, 3)), radius=np.array([r])))
    grid = _grid(cfg, nr=40, nt=96, nz=16, sigma=0.3e-3)
    N = 90                            # one fluid step: χ (from the bead's position at its start) is held
    U = 0.01
    flow = GivenFlow(grid, np.array([0.0, 0.0, U]), N * eng.dt)
    sched = RotationSchedule.from_config(cfg.rotation)
    fl = CoupledFluid(flow, sched, grid, N, cfg.fluid.density, stokes_share=_stokes_share(R, cfg.tube.roughness, r),
                      viscosity=cfg.fluid.viscosity, hindered_exponent=n_rz)
    fl.advance(eng, 0, N)
    assert flow.steps == 1
    chi = 1.0 if n_rz is None else float(fl._chi[0])
    if n_rz is not None:
        assert chi > 1.05
    lam = float(brenner_factor(gap, r))
    m = cfg.bead.density * 4.0 / 3.0 * math.pi * r ** 3
    cs = 6.0 * math.pi * cfg.fluid.viscosity * r
    lp = lam + chi - 1.0
    vinf, k, T = chi * U / lp, cs * lp / m, N * eng.dt
    assert eng.get_state()["velocity"][0, 2] == pytest.approx(vinf + (v0[0, 2] - vinf) * math.exp(-k * T), rel=1e-9)
    water = cs * chi * ((U - vinf) * T - (v0[0, 2] - vinf) * -math.expm1(-k * T) / k)
    V = grid.volumes()
    received = sum(float((f[2, :-1] * V).sum()) for f in flow.forces) * cfg.fluid.density * N * eng.dt
    assert received == pytest.approx(-water, rel=1e-9)      # the water gets the negative
