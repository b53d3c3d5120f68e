"""The clamped linear spring–dashpot (``contact.model: hooke_clamped``; Schwager & Pöschel,
Granular Matter 9, 465 (2007)): its restitution e(b) against a direct integration of the
clamped ODE, the inverse used to calibrate γ_n, and head-on and oblique impacts of both
engines (Taichi and numba, CPU, f64)."""

import math

import numpy as np
import pytest

from dem_drum.config import ConfigError, load_config
from dem_drum.dem.timestep import (clamped_contact_time, clamped_damping_ratio, clamped_restitution,
                                   contact_parameters, contact_time, damping_ratio)

R0 = 145e-6
FREE = {"forces.gravity": False, "forces.drag": False, "forces.centrifugal_buoyancy": False,
        "tube.periodic": True, "tube.length": 0.004}
#: the wall's contact surface R − δ (default tube)
RC = 0.011865 - 1e-6


# -------------------------------------------------------------------- the law, in Python
def _ode(b, clamp=True):
    """δ̈ = −max(0, δ + 2b δ̇) (ω₀ = 1, v₀ = 1) from δ = 0 until the overlap is zero again:
    (e, time of the last positive force, ∫|F| dt / net impulse)."""
    from scipy.integrate import solve_ivp

    def rhs(t, y):
        f = y[0] + 2.0 * b * y[1]
        return [y[1], -(max(f, 0.0) if clamp else f)]

    def out(t, y):
        return y[0]
    out.terminal, out.direction = True, -1

    def zero_force(t, y):
        return y[0] + 2.0 * b * y[1]
    zero_force.direction = -1
    s = solve_ivp(rhs, (0.0, 50.0), [0.0, 1.0], events=[out, zero_force], rtol=1e-11, atol=1e-13,
                  dense_output=True, max_step=1e-3)
    t = np.linspace(0.0, s.t_events[0][0], 100001)
    y = s.sol(t)
    f = y[0] + 2.0 * b * y[1]
    if clamp:
        f = np.maximum(f, 0.0)
    tf = s.t_events[1][0] if len(s.t_events[1]) else s.t_events[0][0]
    return -s.y_events[0][0][1], tf, np.trapezoid(np.abs(f), t) / np.trapezoid(f, t)


@pytest.mark.parametrize("b", [0.02, 0.25, 0.7071, 0.95, 1.0, 1.05, 1.2431878510, 2.0, 6.0])
def test_restitution_formula_matches_the_clamped_ode(b):
    """e(b) and t_f(b) (under-, critically and overdamped) against solve_ivp to 1e-8."""
    e_ode, tf_ode, ratio = _ode(b)
    assert clamped_restitution(b) == pytest.approx(e_ode, rel=1e-8)
    assert clamped_contact_time(1.0, b) == pytest.approx(tf_ode, rel=1e-6)
    assert ratio == pytest.approx(1.0, abs=1e-9)     # never attractive: ∫|F| is the net impulse


def test_the_unclamped_law_pulls_at_the_end_of_an_impact():
    """∫|F_n| over the net impulse of the unclamped Hooke law: 1.28 at e = 0.1, 1.07 at e = 0.5
    (to 0.005); its restitution stays exp(−πζ/√(1−ζ²))."""
    for e, excess in ((0.1, 1.28), (0.5, 1.07)):
        e_ode, _, ratio = _ode(damping_ratio(e), clamp=False)
        assert e_ode == pytest.approx(e, rel=1e-8)
        assert ratio == pytest.approx(excess, abs=0.005)


def test_restitution_is_monotone_and_reaches_every_value():
    b = np.concatenate([np.linspace(0.0, 3.0, 3001), np.geomspace(3.0, 1e8, 200)[1:]])
    e = np.array([clamped_restitution(x) for x in b])
    assert e[0] == 1.0 and np.all(np.diff(e) < 0)
    assert clamped_restitution(1.0) == pytest.approx(math.exp(-2.0), rel=1e-15)
    # continuous across critical damping, and e ≈ (2b)^−2 for a strong dashpot
    assert clamped_restitution(1 - 1e-9) == pytest.approx(clamped_restitution(1 + 1e-9), rel=1e-8)
    assert clamped_restitution(1e6) * 4e12 == pytest.approx(1.0, rel=1e-4)


@pytest.mark.parametrize("e", [1.0, 0.97, 0.9, 0.5, 0.2, math.exp(-2.0), 0.1, 0.03, 1e-6])
def test_inverse_round_trips(e):
    b = clamped_damping_ratio(e)
    assert clamped_restitution(b) == pytest.approx(e, rel=1e-12)
    # clamping removes the pull, so the clamped law needs more damping than the unclamped one
    if e < 1.0:
        assert b > damping_ratio(e)


def test_contact_parameters_are_recalibrated():
    """γ_n = 2b(e)√(k_n/m*) for the pair (m* = m/2) and the wall (m* = m); γ_t = ½γ_n; with
    ``lammps_wall_damping`` the wall reuses γ_n; the contact time is the clamped t_f."""
    over = {"contact.model": "hooke_clamped", "contact.restitution": 0.3, "contact.stiffness": 7.0,
            "contact.tangential_damping_ratio": 0.4}
    cfg = load_config(None, over)
    p = contact_parameters(cfg)
    m = cfg.bead.density * 4 / 3 * math.pi * cfg.bead.radius ** 3
    b = clamped_damping_ratio(0.3)
    assert p.gamma_n == pytest.approx(2 * b * math.sqrt(7.0 / (m / 2)), rel=1e-14)
    assert p.gamma_n_wall == pytest.approx(2 * b * math.sqrt(7.0 / m), rel=1e-14)
    assert p.gamma_t == pytest.approx(0.4 * p.gamma_n, rel=1e-14)
    assert p.gamma_t_wall == pytest.approx(0.4 * p.gamma_n_wall, rel=1e-14)
    tc, _, name = contact_time(cfg)
    assert name == "bead-bead"
    assert tc == pytest.approx(clamped_contact_time(math.sqrt(7.0 / (m / 2)), p.gamma_n / 2), rel=1e-14)
    lw = contact_parameters(load_config(None, {**over, "contact.lammps_wall_damping": True}))
    assert lw.gamma_n_wall == p.gamma_n
    # the default Hooke law is untouched
    h = contact_parameters(load_config(None, {}))
    assert h.model == "hooke" and h.zeta == damping_ratio(0.1)


def test_bad_model_and_restitution_are_config_errors():
    with pytest.raises(ConfigError, match=r"contact\.model.*known: hooke, hooke_clamped, hertz") as ei:
        load_config(None, {"contact.model": "hooke_clamp"})
    assert "\n" not in str(ei.value)
    for bad in (0.0, -0.2, 1.5):
        with pytest.raises(ConfigError, match=r"contact\.restitution") as ei:
            load_config(None, {"contact.model": "hooke_clamped", "contact.restitution": bad})
        assert "\n" not in str(ei.value)


# -------------------------------------------------------------------- impacts, both engines
@pytest.fixture(params=["taichi", "numba"])
def Engine(request):
    if request.param == "numba":
        from dem_drum.dem.numba_engine import NumbaEngine

        return NumbaEngine
    pytest.importorskip("taichi")
    from dem_drum.dem.engine import Engine as TaichiEngine

    return TaichiEngine


def _engine(Engine, over, n):
    cfg = load_config(None, {**FREE, **over})
    return Engine(cfg, n)


def _set(eng, pos, vel):
    pos, vel = np.atleast_2d(pos), np.atleast_2d(vel)
    n = len(pos)
    eng.set_state(dict(position=pos, velocity=vel, angular_velocity=np.zeros((n, 3)), radius=np.full(n, R0)))


def _steps(eng, k):
    eng.advance(np.zeros(k), np.zeros(k))


def _apart(eng, tc, dt):
    """Step until the contact is over (a clamped contact ends force-free with an overlap left,
    which then closes at the rebound speed)."""
    _steps(eng, int(1.6 * tc / dt) + 10)
    for _ in range(100):
        if eng.observables()["contact_count"] == 0:
            return
        _steps(eng, int(tc / dt))
    raise AssertionError("the contact did not end")


#: onset phases of the impact within a step: the restitution of a soft-sphere DEM depends on
#: where in a step the contact begins (a first-order error, ±5 % at t_c/50 and e = 0.1 for
#: either linear law); their mean converges to e
PHASES = np.linspace(0.0, 1.0, 8, endpoint=False)


def _impacts(Engine, over, wall, v0=0.05):
    """Restitution of a head-on pair impact (or a bead–wall impact) for each onset phase, at
    dt = t_c/50, and the normal velocity step by step for the first phase."""
    cfg0 = load_config(None, {**FREE, **over})
    radius = np.full(1 if wall else 2, R0)
    tc = contact_time(cfg0, radius)[0]
    dt = tc / 50
    eng = _engine(Engine, {**over, "time.dt": dt}, len(radius))
    es, trace = [], []
    for k, ph in enumerate(PHASES):
        if wall:
            gap = (3 + ph) * dt * v0
            _set(eng, [[0, -(RC - R0 - gap), 0.002]], [[0, -v0, 0]])
        else:
            gap = (3 + ph) * dt * v0                       # both approach: 2 v0
            _set(eng, [[-R0 - gap, 0, 0.002], [R0 + gap, 0, 0.002]], [[v0, 0, 0], [-v0, 0, 0]])
        if k == 0:
            for _ in range(int(1.6 * tc / dt) + 10):
                _steps(eng, 1)
                v = eng.get_state()["velocity"]
                trace.append(v[0, 1] if wall else v[1, 0] - v[0, 0])
        _apart(eng, tc, dt)
        v = eng.get_state()["velocity"]
        es.append(v[0, 1] / v0 if wall else (v[1, 0] - v[0, 0]) / (2 * v0))
    return np.array(es), np.array(trace)


@pytest.mark.parametrize("wall", [False, True], ids=["pair", "wall"])
@pytest.mark.parametrize("e", [0.1, 0.5, 0.9])
def test_clamped_impacts_rebound_with_e_and_never_pull(Engine, e, wall):
    """Pair and wall impacts at dt = t_c/50 (k_n = 5 N/m for the wall, the default 3 N/m for
    pairs): the mean restitution over 8 onset phases within 1 % of e, each within 6 %; the
    normal relative velocity never decreases from one step to the next (F_n ≥ 0 at every
    step), where the unclamped law's does at the end of the contact."""
    over = {"contact.model": "hooke_clamped", "contact.restitution": e}
    if wall:
        over["contact.stiffness"] = 5.0
    es, trace = _impacts(Engine, over, wall)
    assert es.mean() == pytest.approx(e, rel=0.01)
    assert np.all(np.abs(es / e - 1) < 0.06), es
    dv = np.diff(trace)
    assert np.all(dv >= 0.0)
    assert dv.max() > 0
    if e == 0.5 and not wall:
        _, trace_h = _impacts(Engine, {**over, "contact.model": "hooke"}, wall)
        assert np.diff(trace_h).min() < -1e-3 * 0.1         # the unclamped law pulls


def _oblique(Engine, model, e, mu=0.3, vn=0.05, vt=0.3):
    """A bead hitting the (still) wall at vn while sliding along the axis at vt: (Δv_t /
    (μ(1 + e_meas) vn), the rebound's restitution), averaged over the onset phases."""
    over = {"contact.model": model, "contact.restitution": e, "contact.wall_friction": mu}
    cfg0 = load_config(None, {**FREE, **over})
    tc = contact_time(cfg0, np.array([R0]))[0]
    dt = tc / 50
    eng = _engine(Engine, {**over, "time.dt": dt}, 1)
    ratios, es = [], []
    for ph in PHASES:
        gap = (3 + ph) * dt * vn
        _set(eng, [[0, -(RC - R0 - gap), 0.002]], [[0, -vn, vt]])
        _apart(eng, tc, dt)
        st = eng.get_state()
        v, w = st["velocity"][0], st["angular_velocity"][0]
        assert v[2] - R0 * w[0] > 0.5 * vt               # it slid throughout (contact point at −r ŷ)
        en = v[1] / vn
        ratios.append((vt - v[2]) / (mu * (1 + en) * vn))
        es.append(en)
    return float(np.mean(ratios)), float(np.mean(es))


def test_oblique_wall_impact_loses_mu_times_the_normal_impulse(Engine):
    """e = 0.5, μ = 0.3, sliding throughout: Δv_t = μ(1 + e)v_n within 1 % with the clamped law
    (the measured e within 1 %); the unclamped law takes ∫μ|F_n| = 1.07× that (≥ 1.05×)."""
    r_c, e_c = _oblique(Engine, "hooke_clamped", 0.5)
    r_h, e_h = _oblique(Engine, "hooke", 0.5)
    assert e_c == pytest.approx(0.5, rel=0.01) and e_h == pytest.approx(0.5, rel=0.01)
    assert r_c == pytest.approx(1.0, abs=0.01)
    assert 1.05 < r_h < 1.09


def test_oblique_wet_impact_unclamped_excess(Engine):
    """The same at the wet default e = 0.1: 1.28× for the unclamped law (within 0.03), 1.00
    (within 0.02) clamped."""
    r_c, _ = _oblique(Engine, "hooke_clamped", 0.1)
    r_h, _ = _oblique(Engine, "hooke", 0.1)
    assert r_c == pytest.approx(1.0, abs=0.02)
    assert r_h == pytest.approx(1.28, abs=0.03)
