"""The engines' fluid seam (dem_drum/dem/api.py): the fluid's velocity at each bead goes in, each
bead's drag impulse comes out.  Rigid rotation passes no arrays and is unchanged to the bit;
with arrays the C and numba kick loops agree to the bit; the impulses are exactly what the
exponential kicks applied (momentum balance to round-off); a uniform flow is followed as the
exact solution says."""

import math

import numpy as np
import pytest

from dem_drum.config import load_config
from dem_drum.dem import nb_kernels as K
from dem_drum.dem.ckernel import load_rows
from dem_drum.dem.initial import initial_state
from dem_drum.dem.numba_engine import NumbaEngine
from dem_drum.errors import DemDrumError

needs_c = pytest.mark.skipif(load_rows() != "c", reason="no C compiler: the C loops are not built")


def _bed(n=500, **over):
    cfg = load_config(None, {"initial.kind": "bed", "initial.n_beads": n, "rotation.frequency": 2.0,
                             "tube.periodic": True, "tube.length": 0.003, **over})
    st = initial_state(cfg)
    eng = NumbaEngine(cfg, len(st["radius"]))
    eng.set_state(st)
    return eng


def _random_flow(n, seed=3, scale=0.02):
    return np.random.default_rng(seed).normal(scale=scale, size=(n, 3))


@pytest.mark.parametrize("crows", [1, 0])
def test_zero_flow_arrays_give_the_bits_of_rigid_rotation(crows):
    if crows and load_rows() != "c":
        pytest.skip("no C compiler")
    states = []
    for arrays in (False, True):
        eng = _bed()
        eng._FL[K.F_CROWS] = crows
        w = np.full(400, 4.0 * math.pi)
        if arrays:
            jd = np.zeros((eng.n, 3))
            eng.advance(w, w, fluid_velocity=np.zeros((eng.n, 3)), drag_impulse=jd)
            assert np.abs(jd).max() > 0
        else:
            eng.advance(w, w)
        states.append(eng.get_state())
    for k, v in states[0].items():
        assert np.array_equal(np.asarray(v), np.asarray(states[1][k])), k


@needs_c
@pytest.mark.parametrize("resist", [False, True])
def test_coupled_kicks_c_and_numba_agree_to_the_bit(resist):
    """A flow field at the beads and the drag impulses [and an extra resistance per bead],
    through 600 steps with rebuilds and re-sorts (the arrays are indexed by bead id, so a re-sort
    must not scramble them)."""
    out = []
    for crows in (1, 0):
        eng = _bed(**{"neighbor.sort_every": 1})
        eng._FL[K.F_CROWS] = crows
        u = _random_flow(eng.n)
        jd = np.zeros((eng.n, 3))
        b = np.random.default_rng(5).uniform(0.0, 3.0, eng.n) if resist else None
        w = np.full(300, 4.0 * math.pi)
        eng.advance(w, w, fluid_velocity=u, drag_impulse=jd, drag_resistance=b)
        eng.advance(w, w, fluid_velocity=u, drag_impulse=jd, drag_resistance=b)
        assert eng.vlist.sorts > 1
        out.append((eng.get_state(), jd))
    for k, v in out[0][0].items():
        assert np.array_equal(np.asarray(v), np.asarray(out[1][0][k])), k
    assert np.array_equal(out[0][1], out[1][1])


@pytest.mark.parametrize("sn", [False, True])
def test_drag_impulses_close_the_momentum_balance(sn):
    """Beads settling and colliding far from the wall, no rotation: Σ m Δv = N m_b g' T + Σ J to
    round-off (contact forces are internal), with a flow field and with Schiller–Naumann drag."""
    cfg = load_config(None, {"tube.periodic": True, "tube.length": 0.004, "forces.schiller_naumann": sn,
                             "rotation.frequency": 0.0})
    r = cfg.bead.radius
    g = np.random.default_rng(1)
    # a loose cluster around the axis, 40 beads, some in contact
    pts = []
    while len(pts) < 40:
        p = g.uniform([-0.8e-3, -0.8e-3, 1.0e-3], [0.8e-3, 0.8e-3, 3.0e-3])
        if all(np.linalg.norm(p - q) >= 2.0 * r for q in pts):
            pts.append(p)
    x = np.array(pts)
    eng = NumbaEngine(cfg, len(x))
    v0 = g.normal(scale=0.01, size=x.shape)
    eng.set_state(dict(position=x, velocity=v0, angular_velocity=np.zeros_like(x), radius=np.full(len(x), r)))
    u = _random_flow(len(x), scale=0.01)
    jd = np.zeros_like(x)
    nsteps = 3000
    z = np.zeros(nsteps)
    eng.advance(z, z, fluid_velocity=u, drag_impulse=jd)
    assert eng.observables()["contact_count"] >= 0
    st = eng.get_state()
    m = cfg.bead.density * 4.0 / 3.0 * math.pi * r ** 3
    dp = m * (st["velocity"] - v0).sum(axis=0)
    weight = np.array([0.0, -len(x) * 4.0 / 3.0 * math.pi * r ** 3 * (cfg.bead.density - cfg.fluid.density)
                       * cfg.gravity, 0.0])
    expected = weight * nsteps * eng.dt + jd.sum(axis=0)
    scale = np.abs(weight).max() * nsteps * eng.dt
    assert np.all(np.abs(dp - expected) < 1e-11 * scale), (dp, expected)
    # the drag did work: the impulses are of the order of the weight's (settling)
    assert np.abs(jd.sum(axis=0)[1]) > 0.3 * scale
    assert np.hypot(st["position"][:, 0], st["position"][:, 1]).max() < cfg.tube.radius - 5 * r


@pytest.mark.parametrize("u,beta", [((0.01, -0.02, 0.03), None), ((-0.05, 0.0, 0.002), None),
                                    ((0.01, -0.02, 0.03), 2.5), ((-0.05, 0.0, 0.002), 0.37)])
def test_one_bead_follows_a_uniform_flow_exactly(u, beta):
    """One bead on the axis, drag only (no gravity, no wall factor, no rotation): v(t) = U + (v0 −
    U) e^{−c t/m}, c = 6πηr(1 + β) with the extra resistance β (none: 0), and the drag impulse is
    m (v(t) − v0)."""
    cfg = load_config(None, {"tube.periodic": True, "tube.length": 0.004, "forces.gravity": False,
                             "forces.brenner": False, "forces.centrifugal_buoyancy": False, "rotation.frequency": 0.0})
    r = cfg.bead.radius
    eng = NumbaEngine(cfg, 1)
    v0 = np.array([[0.02, 0.01, -0.01]])
    eng.set_state(dict(position=np.array([[0.0, 0.0, 0.002]]), velocity=v0, angular_velocity=np.zeros((1, 3)),
                       radius=np.array([r])))
    U = np.array([u])
    jd = np.zeros((1, 3))
    n = 500
    eng.advance(np.zeros(n), np.zeros(n), fluid_velocity=U, drag_impulse=jd,
                drag_resistance=None if beta is None else np.array([beta]))
    m = cfg.bead.density * 4.0 / 3.0 * math.pi * r ** 3
    t = n * eng.dt
    v_exact = U + (v0 - U) * math.exp(-6.0 * math.pi * cfg.fluid.viscosity * r * (1.0 + (beta or 0.0)) * t / m)
    v = eng.get_state()["velocity"]
    assert np.allclose(v, v_exact, rtol=0, atol=1e-12)
    assert np.allclose(jd, m * (v_exact - v0), rtol=1e-9, atol=0)


def test_seam_arrays_are_checked():
    from dem_drum.dem.api import DemEngine

    eng = _bed(50)
    assert isinstance(eng, DemEngine)
    w = np.full(5, 1.0)
    with pytest.raises(DemDrumError, match="fluid_velocity has shape"):
        eng.advance(w, w, fluid_velocity=np.zeros((3, 3)))
    with pytest.raises(DemDrumError, match="non-finite"):
        eng.advance(w, w, fluid_velocity=np.full((eng.n, 3), np.nan))
    with pytest.raises(DemDrumError, match="drag_impulse must be"):
        eng.advance(w, w, drag_impulse=np.zeros((eng.n, 3), np.float32))
    with pytest.raises(DemDrumError, match="drag_resistance has shape"):
        eng.advance(w, w, drag_resistance=np.zeros((eng.n, 1)))
    with pytest.raises(DemDrumError, match="drag_resistance must be finite and >= 0"):
        eng.advance(w, w, drag_resistance=np.full(eng.n, -0.1))


@pytest.mark.parametrize("brenner", [True, False])
def test_zero_resistance_gives_the_bits_of_none(brenner):
    """β = 0 handed through the seam changes nothing (c = 6πηr(λ + 0)), with and without
    Brenner's factor, through rebuilds and re-sorts."""
    states = []
    for b in (None, 0.0):
        eng = _bed(**{"neighbor.sort_every": 1, "forces.brenner": brenner})
        w = np.full(300, 4.0 * math.pi)
        u = _random_flow(eng.n)
        eng.advance(w, w, fluid_velocity=u, drag_resistance=None if b is None else np.zeros(eng.n))
        states.append(eng.get_state())
    for k, v in states[0].items():
        assert np.array_equal(np.asarray(v), np.asarray(states[1][k])), k


def test_taichi_and_numba_kicks_agree_with_a_flow_field():
    """The Taichi engine compiles the seam for a fluid that is not rigid: the same velocities and
    impulses as the numba engine under a flow field (a bed without bead–bead contacts, so that the
    comparison is of the kicks and the wall, not of a chaotic pile: 1e-11 relative; Brenner's
    factor from the closed form in both, since the numba engine's table differs by up to 1e-10)."""
    pytest.importorskip("taichi")
    from dem_drum.dem.engine import Engine

    over = {"initial.kind": "bed", "initial.n_beads": 300, "rotation.frequency": 2.0, "tube.periodic": True,
            "tube.length": 0.003, "fluid.model": "navier_stokes", "forces.contacts": False,
            "forces.brenner_table": False}
    cfg = load_config(None, over)
    st = initial_state(cfg)
    out = []
    for E in (NumbaEngine, Engine):
        eng = E(cfg, len(st["radius"]))
        eng.set_state(st)
        u = _random_flow(eng.n, scale=0.005)
        jd = np.zeros((eng.n, 3))
        w = np.full(200, 4.0 * math.pi)
        eng.advance(w, w, fluid_velocity=u, drag_impulse=jd)
        b = np.random.default_rng(8).uniform(0.0, 2.0, eng.n)      # and with an extra resistance
        eng.advance(w, w, fluid_velocity=u, drag_impulse=jd, drag_resistance=b)
        out.append((eng.get_state()["velocity"], jd))
    (v1, j1), (v2, j2) = out
    assert np.allclose(v2, v1, rtol=0, atol=1e-11 * np.abs(v1).max())
    assert np.allclose(j2, j1, rtol=0, atol=1e-11 * np.abs(j1).max())
    # a rigid-fluid Taichi engine refuses the arrays, naming the key
    from dem_drum.config import ConfigError

    rig = Engine(load_config(None, {k: v for k, v in over.items() if k != "fluid.model"}), len(st["radius"]))
    rig.set_state(st)
    with pytest.raises(ConfigError, match="fluid.model"):
        rig.advance(w[:2], w[:2], fluid_velocity=np.zeros((rig.n, 3)))


@pytest.mark.parametrize("crows", [1, 0])
def test_each_bead_keeps_its_resistance_through_re_sorts(crows):
    """Beads far apart carried along the axis by a uniform flow, each with its own extra
    resistance β_i, no wall factor (so the drag factors are not recomputed at every step): every
    re-sort moves the beads to other slots, and each bead still follows its own exact solution
    v = U + (v0 − U) e^{−6πηr(1 + β_i)t/m}."""
    if crows and load_rows() != "c":
        pytest.skip("no C compiler")
    cfg = load_config(None, {"tube.periodic": True, "tube.length": 0.004, "forces.gravity": False,
                             "forces.brenner": False, "forces.centrifugal_buoyancy": False, "rotation.frequency": 0.0,
                             "neighbor.sort_every": 1})
    r = cfg.bead.radius
    g = np.random.default_rng(4)
    xy = np.array([(i, j) for i in range(-3, 4) for j in range(-3, 4)], float) * 1.2e-3
    n = len(xy)
    x = np.column_stack([xy, g.uniform(0.0, 0.004, n)])
    eng = NumbaEngine(cfg, n)
    eng._FL[K.F_CROWS] = crows
    v0 = g.normal(scale=0.01, size=(n, 3))
    eng.set_state(dict(position=x, velocity=v0, angular_velocity=np.zeros((n, 3)), radius=np.full(n, r)))
    U = np.tile([0.0, 0.0, 0.08], (n, 1))
    beta = g.uniform(0.0, 4.0, n)
    steps = 800
    eng.advance(np.zeros(steps), np.zeros(steps), fluid_velocity=U, drag_resistance=beta)
    assert eng.vlist.sorts > 1
    m = cfg.bead.density * 4.0 / 3.0 * math.pi * r ** 3
    c = 6.0 * math.pi * cfg.fluid.viscosity * r * (1.0 + beta)
    v_exact = U + (v0 - U) * np.exp(-c * steps * eng.dt / m)[:, None]
    assert np.allclose(eng.get_state()["velocity"], v_exact, rtol=0, atol=1e-12)
