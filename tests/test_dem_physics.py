"""Physics of the DEM on small scenes (1–200 beads), CPU, f64 — every test runs on both
engines (the ``Engine`` fixture: the Taichi engine, then the numba engine), except those
marked ``taichi_only`` (Taichi's own options: the atomic half list, f32, CUDA).  Without
Taichi installed the numba runs still run."""

import math

import numpy as np
import pytest

from dem_drum.config import load_config
from dem_drum.errors import UnstableError

taichi_only = pytest.mark.taichi_only


@pytest.fixture(params=["taichi", "numba"])
def Engine(request):
    """The engine class under test (``dem_drum.dem.engine.Engine`` or
    ``dem_drum.dem.numba_engine.NumbaEngine``): a test taking it runs once with each."""
    if request.param == "numba":
        if request.node.get_closest_marker("taichi_only"):
            pytest.skip("an option of the Taichi engine")
        from dem_drum.dem.numba_engine import NumbaEngine

        return NumbaEngine
    pytest.importorskip("taichi")
    from dem_drum.dem.engine import Engine as TaichiEngine

    return TaichiEngine


R0 = 145e-6
M0 = 2450.0 * 4.0 / 3.0 * math.pi * R0 ** 3

FREE = {  # no body forces, no drag: contacts only
    "forces.gravity": False, "forces.drag": False, "forces.centrifugal_buoyancy": False,
    "tube.periodic": True, "tube.length": 0.004,
}


def make(Engine, over, pos, vel=None, angv=None, radius=None, debug=False):
    cfg = load_config(None, over)
    pos = np.atleast_2d(np.asarray(pos, dtype=float))
    n = len(pos)
    eng = Engine(cfg, n, debug=debug)
    eng.set_state(dict(
        position=pos,
        velocity=np.zeros((n, 3)) if vel is None else np.atleast_2d(np.asarray(vel, float)),
        angular_velocity=np.zeros((n, 3)) if angv is None else np.atleast_2d(np.asarray(angv, float)),
        radius=np.full(n, R0) if radius is None else np.asarray(radius, float)))
    return eng


def run(eng, steps, f_hz=0.0, f_fluid=None):
    w = np.full(steps, 2 * math.pi * f_hz)
    wf = w if f_fluid is None else np.full(steps, 2 * math.pi * f_fluid)
    eng.advance(w, wf)


def vel(eng):
    return eng.get_state()["velocity"]


# -------------------------------------------------------------------- collisions
@pytest.mark.parametrize("e", [0.1, pytest.param(0.5, marks=pytest.mark.slow), pytest.param(0.9, marks=pytest.mark.slow)])
def test_head_on_collision_restitution(Engine, e):
    v0 = 0.05
    eng = make(Engine, {**FREE, "contact.restitution": e},
               [[-R0 - 1e-6, 0, 0.002], [R0 + 1e-6, 0, 0.002]], vel=[[v0, 0, 0], [-v0, 0, 0]])
    run(eng, 400)
    v = vel(eng)
    assert eng.observables()["contact_count"] == 0
    e_meas = (v[1, 0] - v[0, 0]) / (2 * v0)
    assert e_meas == pytest.approx(e, rel=0.02)
    # momentum of the pair exactly opposite, no spin from a head-on impact
    assert v[0, 0] == pytest.approx(-v[1, 0], rel=1e-12)
    assert np.abs(eng.get_state()["angular_velocity"]).max() < 1e-12


def test_wall_impact_restitution_default_damping(Engine):
    v0 = 0.05
    y0 = -(0.011865 - 1e-6 - R0) + 1e-6
    eng = make(Engine, {**FREE, "contact.restitution": 0.5}, [[0, y0, 0.002]], vel=[[0, -v0, 0]])
    run(eng, 400)
    assert vel(eng)[0, 1] / v0 == pytest.approx(0.5, rel=0.02)


@pytest.mark.slow
def test_hertz_collision_restitution(Engine):
    v0 = 0.05
    over = {**FREE, "contact.model": "hertz", "contact.restitution": 0.5, "time.impact_velocity": 2 * v0}
    eng = make(Engine, over, [[-R0 - 1e-8, 0, 0.002], [R0 + 1e-8, 0, 0.002]], vel=[[v0, 0, 0], [-v0, 0, 0]])
    tc = 2.87 * ((M0 / 2) ** 2 / (R0 / 2 * (6.3e10 / (2 * (1 - 0.22 ** 2))) ** 2 * 2 * v0)) ** 0.2
    run(eng, int(3 * tc / eng.dt))
    v = vel(eng)
    assert eng.observables()["contact_count"] == 0
    assert (v[1, 0] - v[0, 0]) / (2 * v0) == pytest.approx(0.5, rel=0.05)


@pytest.mark.slow
def test_newton_third_law_momentum_conserved(Engine):
    rng = np.random.default_rng(5)
    pos = np.array([[0.0, 0.0, 0.002], [2 * R0 - 2e-6, 0.0, 0.002], [R0, 1.7 * R0, 0.002], [-R0, 1.8 * R0, 0.0021]])
    v = rng.normal(size=(4, 3)) * 0.02
    eng = make(Engine, {**FREE, "contact.restitution": 0.3}, pos, vel=v, angv=rng.normal(size=(4, 3)) * 50)
    p0 = M0 * v.sum(axis=0)
    run(eng, 300)
    p1 = M0 * vel(eng).sum(axis=0)
    assert np.abs(p1 - p0).max() < 1e-12 * M0 * np.abs(v).sum()


HALF = {"neighbor.list": "half"}


@taichi_only
@pytest.mark.parametrize("prec", ["f64", "f32"])
def test_half_list_restitution_and_momentum(Engine, prec):
    """``neighbor.list: half`` (each pair once, atomic adds to the partner): the head-on
    restitution and the total momentum of a colliding cluster as with the full list."""
    v0, e = 0.05, 0.5
    eng = make(Engine, {**FREE, **HALF, "precision": prec, "contact.restitution": e},
               [[-R0 - 1e-6, 0, 0.002], [R0 + 1e-6, 0, 0.002]], vel=[[v0, 0, 0], [-v0, 0, 0]])
    assert eng.half_list and eng.vlist.ncnt.to_numpy().sum() == 1    # the pair is listed once
    run(eng, 400)
    v = vel(eng)
    assert (v[1, 0] - v[0, 0]) / (2 * v0) == pytest.approx(e, rel=0.02)
    assert v[0, 0] == pytest.approx(-v[1, 0], rel=1e-5 if prec == "f32" else 1e-12)

    rng = np.random.default_rng(5)
    pos = np.array([[0.0, 0.0, 0.002], [2 * R0 - 2e-6, 0.0, 0.002], [R0, 1.7 * R0, 0.002], [-R0, 1.8 * R0, 0.0021]])
    v = rng.normal(size=(4, 3)) * 0.02
    eng = make(Engine, {**FREE, **HALF, "precision": prec, "contact.restitution": 0.3}, pos, vel=v,
               angv=rng.normal(size=(4, 3)) * 50)
    p0 = M0 * v.sum(axis=0)
    run(eng, 300)
    p1 = M0 * vel(eng).sum(axis=0)
    assert np.abs(vel(eng) - v).max() > 0.1 * np.abs(v).max()    # they collided
    tol = 1e-6 if prec == "f32" else 1e-12
    assert np.abs(p1 - p0).max() < tol * M0 * np.abs(v).sum()


@taichi_only
def test_half_list_bed_matches_full_list(Engine):
    """A colliding packed cluster (re-sorts, rebuilds, springs carried over): the half list
    gives the full list's trajectories to round-off (the summation order differs)."""
    a = 2.02 * R0 * math.sqrt(2.0)
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]]) * a
    g = np.arange(-3, 4) * a
    pts = (np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 1, 3) + basis).reshape(-1, 3)
    pts = pts[np.linalg.norm(pts, axis=1) < 2.6 * 2 * R0]
    pos = pts + np.array([0.0, -0.006, 0.0015])
    over = {"tube.periodic": True, "tube.length": 0.003, "neighbor.sort_every": 1}
    v = np.random.default_rng(2).normal(size=pos.shape) * 0.02
    full = make(Engine, over, pos, vel=v)
    half = make(Engine, {**over, **HALF}, pos, vel=v)
    assert half.vlist.ncnt.to_numpy().sum() * 2 == full.vlist.ncnt.to_numpy().sum()
    run(full, 300)
    run(half, 300)
    assert half.vlist.rebuilds > 2 and half.vlist.sorts > 2
    assert half.observables()["contact_count"] == full.observables()["contact_count"]
    assert np.abs(half.positions() - full.positions()).max() < 1e-9 * R0
    assert np.abs(vel(half) - vel(full)).max() < 1e-7 * np.abs(v).max()


# -------------------------------------------------------------------- friction
def test_sliding_bead_starts_rolling_at_five_sevenths(Engine):
    """A bead launched without spin sliding on a flat wall (the bottom generator of a 5 m tube,
    moving along z) rolls after t = 2v0/(7 μ g) at 5/7 v0."""
    Rt, v0, mu, g = 5.0, 0.05, 0.5, 9.81
    over = {"tube.radius": Rt, "tube.periodic": True, "tube.length": 1.0, "fluid.density": 1e-3,
            "forces.drag": False, "forces.centrifugal_buoyancy": False, "contact.wall_friction": mu,
            "gravity": g}
    ov_eq = M0 * g / 3.0  # static overlap m g / k_n
    eng = make(Engine, over, [[0, -(Rt - 1e-6 - R0 + ov_eq), 0.5]], vel=[[0, 0, v0]])
    t_roll = 2 * v0 / (7 * mu * g)
    ts, slips, vz = [], [], []
    nstep = int(2.5 * t_roll / eng.dt)
    for s in range(nstep):
        run(eng, 1)
        st = eng.get_state()
        v, w = st["velocity"][0], st["angular_velocity"][0]
        slip = v[2] - R0 * w[0]   # contact point at −r ŷ: v + ω × (−r ŷ)
        ts.append((s + 1) * eng.dt)
        slips.append(slip)
        vz.append(v[2])
    slips, ts, vz = np.array(slips), np.array(ts), np.array(vz)
    # sliding phase: the slip falls linearly (deceleration μg of v, spin-up 5μg/(2r) of ω);
    # its extrapolated zero is the onset of rolling
    sl = (ts < 0.6 * t_roll) & (ts > 0.1 * t_roll)
    a, b = np.polyfit(ts[sl], slips[sl], 1)
    assert -b / a == pytest.approx(t_roll, rel=0.01)
    assert np.polyfit(ts[sl], vz[sl], 1)[0] == pytest.approx(-mu * g, rel=0.01)
    # then it rolls without slipping at 5/7 of the launch speed
    assert np.all(np.abs(slips[ts > 1.3 * t_roll]) < 1e-3 * v0)
    assert vz[-1] == pytest.approx(5 / 7 * v0, rel=1e-3)


# -------------------------------------------------------------------- energy
def _random_gas(n, R, L, rng):
    pos = []
    while len(pos) < n:
        p = np.array([rng.uniform(-R, R), rng.uniform(-R, R), rng.uniform(0, L)])
        if np.hypot(p[0], p[1]) > R - 1.5 * R0:
            continue
        if all(np.linalg.norm(p - q) > 2.2 * R0 for q in pos):
            pos.append(p)
    return np.array(pos)


def _elastic_energy(eng, kn, Rc, L):
    st = eng.get_state()
    x, v, r = st["position"], st["velocity"], st["radius"]
    e = 0.5 * M0 * np.sum(v * v)
    d = x[:, None, :] - x[None, :, :]
    d[..., 2] -= L * np.round(d[..., 2] / L)
    dist = np.sqrt((d ** 2).sum(-1)) + np.eye(len(x)) * 1e9
    ov = np.clip(2 * R0 - dist, 0, None)
    e += 0.5 * kn * 0.5 * np.sum(ov ** 2)
    wov = np.clip(np.hypot(x[:, 0], x[:, 1]) + r - Rc, 0, None)
    return e + 0.5 * kn * np.sum(wov ** 2)


def test_energy_conserved_without_damping_and_drag(Engine):
    """e = 1, no friction, no drag or body forces: kinetic + spring energy is conserved to the
    O(dt²) accuracy of velocity Verlet (halving dt cuts the error by > 3)."""
    rng = np.random.default_rng(11)
    Rt, L = 1.2e-3, 2.0e-3
    pos = _random_gas(40, Rt, L, rng)
    v = rng.normal(size=(40, 3)) * 0.05
    errs = []
    for safety in (0.05, 0.025):
        over = {**FREE, "tube.radius": Rt, "tube.length": L, "contact.restitution": 1.0,
                "contact.friction": 0.0, "contact.wall_friction": 0.0, "time.safety": safety}
        eng = make(Engine, over, pos, vel=v)
        e0 = _elastic_energy(eng, 3.0, Rt - 1e-6, L)
        err = 0.0
        for k in range(4):
            run(eng, int(0.005 / eng.dt))
            err = max(err, abs(_elastic_energy(eng, 3.0, Rt - 1e-6, L) / e0 - 1))
        assert eng.vlist.rebuilds > 10       # the beads did move about (many collisions)
        errs.append(err)
    assert errs[0] < 5e-3
    assert errs[1] < errs[0] / 3


# -------------------------------------------------------------------- beds and walls
def _bed_cfg(n=150, **kw):
    over = {"tube.periodic": True, "tube.length": 0.003, "initial.kind": "bed", "initial.n_beads": n,
            "rotation.frequency": 0.0, "initial.co_rotating": False}
    over.update(kw)
    return load_config(None, over)


def _engine_from_initial(Engine, cfg, debug=False):
    from dem_drum.dem.initial import initial_state

    st = initial_state(cfg)
    eng = Engine(cfg, len(st["radius"]), debug=debug)
    eng.set_state(st)
    return eng


def _strip_bed(rows=5, per_row=10):
    """A bed of ``rows`` touching rows of beads along the bottom of the tube (periodic z,
    ``per_row`` beads per row): the outer rows lean on the inner ones."""
    Rt, delta = 0.011865, 1e-6
    rt = Rt - delta - R0
    pitch = 2 * R0 * 1.0001
    dth = 2 * math.asin(pitch / 2 / rt)
    L = per_row * pitch
    pos = []
    for k in range(rows):
        th = (k - (rows - 1) / 2) * dth
        for j in range(per_row):
            pos.append([rt * math.sin(th), -rt * math.cos(th), (j + 0.5) * pitch])
    return np.array(pos), L


def test_bed_at_zero_hz_stays_at_rest(Engine):
    pos, L = _strip_bed()
    eng = make(Engine, {"tube.periodic": True, "tube.length": L}, pos)
    run(eng, int(0.02 / eng.dt))
    x1 = eng.positions()
    ke1 = eng.observables()["kinetic_energy"]
    run(eng, int(0.02 / eng.dt))
    x2 = eng.positions()
    obs = eng.observables()
    d = x2 - x1
    d[:, 2] -= L * np.round(d[:, 2] / L)
    assert np.abs(d).max() < 1e-4 * R0
    # kinetic energy ≪ the potential energy of lifting one bead by one radius, not growing
    assert obs["kinetic_energy"] < 1e-9 * len(x2) * M0 * 9.81 * R0
    assert obs["kinetic_energy"] <= max(ke1, 1e-30)
    assert obs["contact_count"] == 40   # each row leans on its neighbour rows
    assert obs["wall_contact_count"] == 50
    assert obs["max_overlap"] < 1e-3 * R0


@pytest.mark.slow
def test_stiffness_times_1000_with_auto_dt_stays_stable(Engine):
    cfg = _bed_cfg(80, **{"contact.stiffness": 3000.0, "rotation.frequency": 3.5})
    eng = _engine_from_initial(Engine, cfg, debug=True)
    assert eng.dt == pytest.approx(_engine_dt(_bed_cfg(80)) / math.sqrt(1000), rel=1e-9)
    run(eng, 4000, f_hz=3.5)
    obs = eng.observables()
    assert np.isfinite(obs["kinetic_energy"])
    assert obs["max_overlap"] < 1e-3 * R0


def _engine_dt(cfg):
    from dem_drum.dem.timestep import choose_dt

    return choose_dt(cfg, np.full(cfg.initial.n_beads, cfg.bead.radius))


@pytest.mark.slow
def test_tiny_roughness_with_brenner_stays_stable(Engine):
    """δ = 1e-9 m: Brenner's λ ≈ r/δ ≈ 1.5e5, drag relaxation ≈ 0.1 µs ≪ dt, integrated exactly."""
    over = {"tube.roughness": 1e-9, "tube.periodic": True, "tube.length": 0.003}
    Rt = 0.011865
    y = -(Rt - 1e-9 - R0)
    w = 2 * math.pi * 3.5
    eng = make(Engine, over, [[0, y, 0.001]], vel=[[-w * y, 0, 0]], debug=True)
    run(eng, int(0.3 / eng.dt), f_hz=3.5)
    st = eng.get_state()
    gap = Rt - np.hypot(*st["position"][0, :2]) - R0
    assert np.all(np.isfinite(st["velocity"]))
    # landing overlap ≈ v √(m/k) ≈ 5 % of r for the soft default contact; never through the wall
    assert gap > -0.1 * R0


def _monolayer_cfg(f, n=120):
    return load_config(None, {"tube.periodic": True, "tube.length": 0.004, "initial.kind": "monolayer",
                              "initial.n_beads": n, "rotation.frequency": f})


@pytest.mark.slow
def test_50_hz_monolayer_stays_on_the_wall_and_corotates(Engine):
    cfg = _monolayer_cfg(50.0)
    eng = _engine_from_initial(Engine, cfg, debug=True)
    run(eng, int(0.02 / eng.dt), f_hz=50.0)
    st = eng.get_state()
    x, v = st["position"], st["velocity"]
    w = 2 * math.pi * 50
    gap = cfg.tube.radius - np.hypot(x[:, 0], x[:, 1]) - R0
    assert gap.max() < 2e-6
    vrig = w * np.stack([-x[:, 1], x[:, 0], np.zeros(len(x))], axis=1)
    assert np.abs(v - vrig).max() < 1e-3 * w * cfg.tube.radius


@pytest.mark.slow
def test_0_hz_monolayer_falls_to_the_bottom(Engine):
    cfg = _monolayer_cfg(0.0, n=60)
    eng = _engine_from_initial(Engine, cfg, debug=True)
    x0 = eng.positions()
    top = x0[:, 1] > 0.7 * cfg.tube.radius
    assert top.sum() >= 3
    run(eng, int(0.12 / eng.dt), f_hz=0.0)
    x = eng.positions()
    assert np.all(np.isfinite(x))
    # the beads at the ceiling detach and settle (Stokes speed ≈ 6.7 cm/s) towards the bottom
    assert np.all(x[top, 1] < x0[top, 1] - 5e-3)
    assert x[:, 1].mean() < x0[:, 1].mean() - 1e-3


def test_debug_mode_catches_a_bead_leaving_the_tube(Engine):
    over = {**FREE}
    y = -(0.011865 - 1e-6 - R0) + 1e-6
    eng = make(Engine, over, [[0, y, 0.001]], vel=[[0, -20.0, 0]], debug=True)
    with pytest.raises(UnstableError) as ei:
        run(eng, 200)
    assert "bead 0 left the tube at step" in str(ei.value)


@pytest.mark.slow
def test_no_bead_leaves_the_tube_in_debug_mode(Engine):
    cfg = _bed_cfg(100, **{"rotation.frequency": 3.5, "initial.co_rotating": True})
    eng = _engine_from_initial(Engine, cfg, debug=True)
    run(eng, 3000, f_hz=3.5)    # raises UnstableError on the first bead outside
    x = eng.positions()
    assert np.all(np.hypot(x[:, 0], x[:, 1]) + R0 <= cfg.tube.radius + 0.2 * R0)


# -------------------------------------------------------------------- periodic axis and end plugs
def test_periodic_wrap_and_contact_across_the_boundary(Engine):
    L = 0.004
    # beads 0, 1 overlap through z = 0 ≡ L; bead 2 (elsewhere) crosses z = L
    pos = [[0, 0, 0.2 * R0], [0, 0, L - 1.7 * R0], [3e-3, 0, L - 0.5 * R0]]
    eng = make(Engine, {**FREE, "tube.length": L}, pos, vel=[[0, 0, 0], [0, 0, 0], [0, 0, 0.1]])
    run(eng, 100)
    z = eng.positions()[2, 2]
    assert 0 <= z < L
    assert z == pytest.approx((L - 0.5 * R0 + 100 * eng.dt * 0.1) % L, rel=1e-9)
    v = vel(eng)
    assert v[0, 2] > 0 and v[1, 2] < 0     # pushed apart along z, across the boundary
    assert v[0, 2] == pytest.approx(-v[1, 2], rel=1e-12)


def test_end_plugs_reflect_beads(Engine):
    L = 0.004
    over = {**FREE, "tube.periodic": False, "tube.length": L, "contact.restitution": 0.5}
    # beads 0, 1 on the axis fly into the plugs; bead 2 off-axis is pressed onto the z = 0 plug
    pos = [[0, 0, R0 + 1e-6], [0, 0, L - R0 - 1e-6], [5e-3, 0, R0 - 1e-6]]
    eng = make(Engine, over, pos, vel=[[0, 0, -0.05], [0, 0, 0.05], [0, 0, -0.01]], debug=True)
    run(eng, 400, f_hz=2.0)
    v = vel(eng)
    # the dashpot switches on within a step: an O(dt/t_c) error, ≈ 4 % at this dt (t_c/28)
    assert v[0, 2] / 0.05 == pytest.approx(0.5, rel=0.05)
    assert v[1, 2] / 0.05 == pytest.approx(-0.5, rel=0.05)
    # the plugs turn with the tube: the off-axis bead is dragged round by friction (+y at x > 0)
    assert v[2, 1] > 0
    x = eng.positions()
    assert np.all((x[:, 2] >= 0) & (x[:, 2] <= L))


# -------------------------------------------------------------------- exact resume
def test_exact_resume_via_get_set_state(Engine):
    cfg = _bed_cfg(30, **{"rotation.frequency": 3.5, "initial.co_rotating": True, "neighbor.skin": 0.02})
    n1, n2 = 300, 300

    def sched(n, s0):
        t = (np.arange(n) + s0) * 1.0
        return 2 * math.pi * (3.5 + 0.1 * np.sin(t / 50.0))

    a = _engine_from_initial(Engine, cfg)           # uninterrupted, in chunks of 150 steps
    for s0 in range(0, n1 + n2, 150):
        a.advance(sched(150, s0), sched(150, s0))
    b = _engine_from_initial(Engine, cfg)           # n1 steps in one call, then stopped
    b.advance(sched(n1, 0), sched(n1, 0))
    st = b.get_state()
    r0 = b.vlist.rebuilds
    c = Engine(cfg, len(st["radius"]))      # a fresh engine resumes
    c.set_state(st)
    c.advance(sched(n2, n1), sched(n2, n1))
    assert c.vlist.rebuilds > 1 and r0 > 1  # the window spans neighbour rebuilds
    assert c.vlist.sorts > 0                # … and spatial re-sorts of the bead arrays
    sa, sc = a.get_state(), c.get_state()
    assert set(sa) == set(sc)
    for k in sa:
        assert np.array_equal(np.asarray(sa[k]), np.asarray(sc[k])), k


def test_dt_beyond_limit_raises_at_construction(Engine):
    from dem_drum.dem.timestep import stable_limit

    cfg = load_config(None, FREE)
    lim = stable_limit(cfg)
    with pytest.raises(UnstableError, match="stable limit"):
        Engine(cfg.replace(**{"time.dt": 2 * lim}), 10)


# -------------------------------------------------------------------- list growth and precision
def test_neighbour_slots_grow_instead_of_dropping_neighbours(Engine):
    """4 initial slots for a packed bed: the list grows, and the run is bit-identical to one
    that had enough slots from the start (no neighbour, no spring lost)."""
    a = 2.02 * R0 * math.sqrt(2.0)      # fcc, nearest neighbours 1.01 d apart: 12 within the cutoff
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]]) * a
    g = np.arange(-3, 4) * a
    pts = (np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 1, 3) + basis).reshape(-1, 3)
    pts = pts[np.linalg.norm(pts, axis=1) < 2.6 * 2 * R0]
    pos = pts + np.array([0.0, -0.006, 0.0015])
    over = {"tube.periodic": True, "tube.length": 0.003}
    v = np.random.default_rng(2).normal(size=pos.shape) * 0.02
    small = make(Engine, {**over, "neighbor.max_neighbors": 4}, pos, vel=v)
    big = make(Engine, {**over, "neighbor.max_neighbors": 32}, pos, vel=v)
    assert small.vlist.cap > 6 and small.vlist.grows >= 1
    assert np.array_equal(small.get_state()["nbr_count"], big.get_state()["nbr_count"])
    run(small, 30)
    run(big, 30)
    assert small.observables()["contact_count"] > 10          # colliding
    run(small, 270)
    run(big, 270)
    assert np.array_equal(small.positions(), big.positions())
    assert np.array_equal(vel(small), vel(big))


@taichi_only
def test_single_precision_collision(Engine):
    v0 = 0.05
    pos = [[-R0 - 1e-6, 0, 0.002], [R0 + 1e-6, 0, 0.002]]
    eng = make(Engine, {**FREE, "precision": "f32"}, pos, vel=[[v0, 0, 0], [-v0, 0, 0]])
    assert eng.get_state()["force"].dtype == np.float32
    run(eng, 400)
    v = vel(eng)
    assert (v[1, 0] - v[0, 0]) / (2 * v0) == pytest.approx(0.1, rel=0.02)


# -------------------------------------------------------------------- drag laws in the engine
def _free_fall(Engine, over, steps):
    """One bead released from rest on the axis of a wide tube (walls far), fluid at rest."""
    base = {"tube.radius": 0.05, "tube.periodic": True, "tube.length": 0.01, "forces.brenner": False,
            "forces.centrifugal_buoyancy": False, "rotation.frequency": 0.0}
    eng = make(Engine, {**base, **over}, [[0, 0.03, 0.005]])
    ts, vs = [], []
    for k in range(steps):
        run(eng, 10)
        ts.append((k + 1) * 10 * eng.dt)
        vs.append(vel(eng)[0, 1])
    return np.array(ts), np.array(vs)


def test_stokes_settling_exact_and_added_mass_inertia(Engine):
    """Linear drag, gravity less buoyancy: v(t) = −v_s(1 − e^{−t/τ}) with v_s = V Δρ g/(6πηr) and
    τ = m/(6πηr) — or (m + ½ρ_f V)/(6πηr) with added mass.  The exponential integrator is exact
    here (forces frozen over a step are exact for this linear ODE)."""
    V = 4 / 3 * math.pi * R0 ** 3
    c = 6 * math.pi * 1.0016e-3 * R0
    vs_ = V * (2450 - 998.2) * 9.81 / c
    for am, m_in in ((False, M0), (True, M0 + 0.5 * 998.2 * V)):
        ts, v = _free_fall(Engine, {"forces.added_mass": am}, 150)
        tau = m_in / c
        np.testing.assert_allclose(v, -vs_ * (1 - np.exp(-ts / tau)), rtol=1e-9)


def test_schiller_naumann_terminal_velocity(Engine):
    """Re_p ≈ 10 for these beads: the terminal speed solves V Δρ g = 6πηr v (1 + 0.15 Re^0.687)."""
    from scipy.optimize import brentq

    ts, v = _free_fall(Engine, {"forces.schiller_naumann": True}, 300)
    V = 4 / 3 * math.pi * R0 ** 3
    eta, rho_f = 1.0016e-3, 998.2

    def bal(u):
        re = 2 * R0 * rho_f * u / eta
        return V * (2450 - rho_f) * 9.81 - 6 * math.pi * eta * R0 * u * (1 + 0.15 * re ** 0.687)

    vt = brentq(bal, 1e-4, 1.0)
    assert -v[-1] == pytest.approx(vt, rel=1e-4)
    assert 0.03 < vt < 0.05           # ≈ 3.8 cm/s (physics notes), vs 6.7 cm/s for Stokes


# -------------------------------------------------------------------- cross-check with LAMMPS
#: LAMMPS 22 Jul 2025 (gran/hooke/history + fix wall/gran/region on a region cylinder rotating
#: at 3.14159 rad/s, fix viscous 3πηd, gravity 9.81, dt 1e-5; input deck in docs/dem.md):
#: one bead released at rest on the bottom of the benchmark tube; (step, v_x, v_y, ω_z)
LAMMPS_ONE_BEAD = [(400, 0.00874965768, -0.0001101429955, 191.952887),
                   (1000, 0.005932852816, 3.965013662e-05, 213.6288168),
                   (2000, 0.00278056139, 2.673249288e-05, 236.4254549)]


@pytest.mark.parametrize("spring, tol", [(True, 0.03), (False, 1e-3)])
def test_single_bead_on_rotating_wall_matches_lammps(Engine, spring, tol):
    """With the wall's tangential spring (our law) within 3 %; without it
    (``contact.wall_tangential_spring: false``, how LAMMPS' granular walls act) within 0.1 %."""
    cfg = load_config(None, {"tube.periodic": True, "tube.length": 0.003, "tube.roughness": 1e-9,
                             "fluid.density": 1e-3, "fluid.viscosity": 1e-3, "contact.restitution": 0.9,
                             "contact.lammps_wall_damping": True, "contact.half_step_damping": True,
                             "contact.wall_tangential_spring": spring,
                             "forces.brenner": False, "forces.centrifugal_buoyancy": False, "time.dt": 1e-5})
    eng = Engine(cfg, 1)
    eng.set_state(dict(position=np.array([[0, -0.01172, 0.0015]]), velocity=np.zeros((1, 3)),
                       angular_velocity=np.zeros((1, 3)), radius=np.array([R0])))
    done = 0
    for step, vx, vy, wz in LAMMPS_ONE_BEAD:
        eng.advance(np.full(step - done, 3.14159), np.zeros(step - done))
        done = step
        st = eng.get_state()
        assert st["velocity"][0, 0] == pytest.approx(vx, rel=tol)
        assert st["angular_velocity"][0, 2] == pytest.approx(wz, rel=tol)
        assert abs(st["velocity"][0, 1] - vy) < max(tol, 0.01) * abs(vx)


@taichi_only
# -------------------------------------------------------------------- GPU (skipped without --rungpu)
@pytest.mark.gpu
def test_gpu_engine_matches_cpu(Engine):
    """The same small bed on CUDA and on the CPU: equal to rounding (no bitwise equality across
    devices: fused multiply-adds and math libraries differ)."""
    cfg = _bed_cfg(80, **{"rotation.frequency": 3.5, "initial.co_rotating": True})
    from dem_drum.dem.initial import initial_state

    st = initial_state(cfg)
    w = np.full(500, 2 * math.pi * 3.5)
    cpu = Engine(cfg, len(st["radius"]), arch="cpu")
    cpu.set_state(st)
    cpu.advance(w, w)
    x_cpu = cpu.positions()
    gpu = Engine(cfg, len(st["radius"]), arch="gpu")   # re-initialises taichi on CUDA
    gpu.set_state(st)
    gpu.advance(w, w)
    np.testing.assert_allclose(gpu.positions(), x_cpu, atol=1e-3 * R0)
    state = gpu.get_state()
    resumed = Engine(cfg, len(st["radius"]), arch="gpu")
    resumed.set_state(state)
    gpu.advance(w[:100], w[:100])
    resumed.advance(w[:100], w[:100])
    assert np.array_equal(gpu.positions(), resumed.positions())   # exact resume on the device


def test_resume_into_an_engine_with_other_slot_count(Engine):
    """A checkpoint written with 16 neighbour slots resumes bit-identically in an engine
    configured with 24 (rows padded) — and one with 24 in an engine with 16 (rows grown)."""
    cfg = _bed_cfg(30, **{"rotation.frequency": 3.5, "initial.co_rotating": True})
    w = np.full(200, 2 * math.pi * 3.5)
    a = _engine_from_initial(Engine, cfg)
    a.advance(w, w)
    st = a.get_state()
    a.advance(w, w)
    b = Engine(cfg.replace(**{"neighbor.max_neighbors": 24}), len(st["radius"]))
    b.set_state(st)
    b.advance(w, w)
    assert np.array_equal(a.positions(), b.positions())
    c = Engine(cfg, len(st["radius"]))
    c.set_state(b.get_state())
    assert c.vlist.cap == 24


def test_monolayer_gets_fewer_slots_same_result_and_under_500_bytes(Engine):
    """A wall monolayer starts with 8 neighbour slots instead of 16 (< 500 B per bead in f64),
    runs bit-identically to the same engine with 16 slots, and a resume keeps the 8."""
    cfg = load_config(None, {"tube.periodic": True, "tube.length": 0.001, "initial.kind": "monolayer",
                             "initial.packing_fraction": 0.7, "rotation.frequency": 2.0})
    a = _engine_from_initial(Engine, cfg)
    b = _engine_from_initial(Engine, cfg)
    assert a.vlist.cap == 8 and cfg.neighbor.max_neighbors == 16
    assert a.bytes_per_bead() < 500
    b.vlist.resize(16)
    b._ensure_kernels()
    assert b.bytes_per_bead() - a.bytes_per_bead() == pytest.approx(8 * 16)
    w = np.full(200, 2 * math.pi * 2.0)
    a.advance(w, w)
    b.advance(w, w)
    st = a.get_state()
    assert np.array_equal(st["position"], b.get_state()["position"])
    assert np.array_equal(st["velocity"], b.get_state()["velocity"])
    c = Engine(cfg, len(st["radius"]))
    c.set_state(st)
    assert c.vlist.cap == a.vlist.cap
    a.advance(w, w)
    c.advance(w, w)
    sa, sc = a.get_state(), c.get_state()
    for k in sa:
        assert np.array_equal(np.asarray(sa[k]), np.asarray(sc[k])), k


def test_corotating_monolayer_keeps_its_list_and_misses_no_contact(Engine):
    """Beads riding the wall at 4 Hz barely move relative to the wall: the skin test in the
    rotating frame spares the rebuilds that the lab frame would need every few steps, and the
    list still holds every pair that touches."""
    cfg = load_config(None, {"tube.periodic": True, "tube.length": 0.002, "initial.kind": "monolayer",
                             "initial.packing_fraction": 0.85, "rotation.frequency": 4.0})
    eng = _engine_from_initial(Engine, cfg)
    assert eng.n > 1000
    w = np.full(1500, 2 * math.pi * 4.0)
    r0 = eng.vlist.rebuilds
    eng.advance(w, w)
    # lab-frame displacement ≈ ωR·t = 0.55 m/s · 1500·dt ≫ skin/2: the lab test alone would rebuild ≳ 20×
    assert 2 * math.pi * 4 * cfg.tube.radius * 1500 * eng.dt > 20 * 0.5 * eng.vlist.skin
    assert eng.vlist.rebuilds - r0 <= 3
    st = eng.get_state()
    x = st["position"][st["slot_bead"]]          # slot order, as the list
    r = st["radius"][st["slot_bead"]]
    d = x[:, None, :] - x[None, :, :]
    d[..., 2] -= cfg.tube.length * np.round(d[..., 2] / cfg.tube.length)
    dist = np.sqrt((d ** 2).sum(-1)) + np.eye(len(x)) * 1e9
    # the lattice neighbours (1 % clearance) are all still listed
    touching = np.argwhere(dist < r[:, None] + r[None, :] + 0.04 * R0)
    assert len(touching) > len(x)
    for i, j in touching:    # in i's row (full list), or in the row of the lower slot (half list)
        assert j in st["nbr_index"][i, : st["nbr_count"][i]] or i in st["nbr_index"][j, : st["nbr_count"][j]]


def test_set_state_refuses_beads_outside_and_wraps_periodic_z(Engine):
    from dem_drum.errors import DemDrumError

    cfg = load_config(None, {**FREE, "tube.periodic": False})
    eng = Engine(cfg, 1)
    st = dict(position=np.array([[0.0, 0.0118, 0.002]]), velocity=np.zeros((1, 3)),
              angular_velocity=np.zeros((1, 3)), radius=np.array([R0]))
    with pytest.raises(DemDrumError, match="outside the tube wall"):
        eng.set_state(st)
    with pytest.raises(DemDrumError, match="beyond an end plug"):
        eng.set_state({**st, "position": np.array([[0.0, 0.0, -1e-4]])})
    with pytest.raises(DemDrumError, match="shape"):
        eng.set_state({**st, "radius": np.array([R0, R0])})
    per = Engine(load_config(None, FREE), 1)
    per.set_state({**st, "position": np.array([[0.0, 0.0, 0.004 + 1e-4]])})
    assert per.positions()[0, 2] == pytest.approx(1e-4, rel=1e-9)


def test_resume_accepts_a_bead_pressed_into_the_wall(Engine):
    """A checkpoint may hold a bead whose soft contact overlaps the wall beyond R (found resuming
    a 36k-bead run at 3.5 Hz): a full state loads, a starting state with it is refused."""
    from dem_drum.errors import DemDrumError

    cfg = load_config(None, {**FREE, "rotation.frequency": 3.5})
    R = cfg.tube.radius
    eng = Engine(cfg, 1)
    eng.set_state(dict(position=np.array([[0.0, -(R - R0 - 1e-6), 0.002]]), velocity=np.zeros((1, 3)),
                       angular_velocity=np.zeros((1, 3)), radius=np.array([R0])))
    st = eng.get_state()
    st["position"] = np.array([[0.0, -(R - R0 + 4e-7), 0.002]])    # 0.4 µm beyond R
    Engine(cfg, 1).set_state(st)                                     # full state: accepted
    with pytest.raises(DemDrumError, match="outside the tube wall"):
        Engine(cfg, 1).set_state({k: st[k] for k in ("position", "velocity", "angular_velocity", "radius")})
    st["position"] = np.array([[0.0, -(R + 1e-6), 0.002]])          # centre beyond the wall
    with pytest.raises(DemDrumError, match="outside the tube wall"):
        Engine(cfg, 1).set_state(st)
