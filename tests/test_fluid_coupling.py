"""The coupling driver (dem_drum/fluid/coupled.py) on the real DEM engine with a stand-in flow
whose velocity field is given: the beads feel the field (in the lab frame, turned by the wall's
angle), the fluid receives exactly the negated drag impulses, the sub-cycling is independent of
how the DEM steps are chunked, and the driver's state resumes exactly."""

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from dem_drum.config import load_config
from dem_drum.dem.numba_engine import NumbaEngine
from dem_drum.dem.schedule import RotationSchedule
from dem_drum.fluid.coupled import CoupledFluid
from dem_drum.fluid.kernel import TransferGrid

ROOT = Path(__file__).resolve().parents[1]


class GivenFlow:
    """A tube-frame flow with a fixed velocity field; records the forcing it receives."""

    def __init__(self, grid, u_cart, dt):
        nr, nt, nz = grid.shape
        nr += 1                                           # the flow's wall node, outside the kernel's grid
        th = np.arange(nt) * grid.dtheta
        self.u = np.empty((3, nr, nt, nz))
        self.u[0] = (u_cart[0] * np.cos(th) + u_cart[1] * np.sin(th))[None, :, None]
        self.u[1] = (-u_cart[0] * np.sin(th) + u_cart[1] * np.cos(th))[None, :, None]
        self.u[2] = u_cart[2]
        self.dt = dt
        self.forces = []
        self.steps = 0
        self.last_lambda = 0.0

    def change_dt(self, dt):
        self.dt = dt

    def velocity(self):
        return self.u

    def step(self, omega, alpha, force=None):
        self.forces.append(force.copy())
        self.steps += 1

    def get_state(self):
        return {"u": self.u.copy(), "steps": np.int64(self.steps)}

    def set_state(self, st):
        self.u = st["u"].copy()
        self.steps = int(st["steps"])


def _grid(cfg, nr=20, nt=24, nz=16, sigma=1.0e-3):
    R, L = cfg.tube.radius, cfg.tube.length
    k = np.arange(nr) + 0.5
    r = R * np.sin(0.5 * math.pi * k / nr)
    edges = np.concatenate(([0.0], 0.5 * (r[1:] + r[:-1]), [R]))
    return TransferGrid(r, nt, (np.arange(nz) + 0.5) * L / nz, L, True, 0.5 * (edges[1:] ** 2 - edges[:-1] ** 2),
                        sigma)


def _scene(freq=2.0):
    cfg = load_config(None, {"tube.periodic": True, "tube.length": 0.004, "rotation.frequency": freq,
                             "forces.gravity": False, "forces.brenner": False})
    g = np.random.default_rng(2)
    n = 12                                            # 0.3 mm apart along z: no contacts
    rr = 0.006 * np.sqrt(g.uniform(0, 1, n))
    th = g.uniform(0, 2 * math.pi, n)
    x = np.column_stack([rr * np.cos(th), rr * np.sin(th), 0.0002 + 0.0003 * np.arange(n)])
    w = 2 * math.pi * freq
    v = np.column_stack([-w * x[:, 1], w * x[:, 0], np.zeros(n)])
    eng = NumbaEngine(cfg, n)
    eng.set_state(dict(position=x, velocity=v, angular_velocity=np.zeros((n, 3)), radius=np.full(n, cfg.bead.radius)))
    return cfg, eng


def test_fluid_receives_exactly_the_negated_drag_impulses():
    cfg, eng = _scene()
    sched = RotationSchedule.from_config(cfg.rotation)
    grid = _grid(cfg)
    N = 25
    U = np.array([0.0, 0.0, 0.01])                    # an axial stream in the tube's frame
    flow = GivenFlow(grid, U, N * eng.dt)
    fl = CoupledFluid(flow, sched, grid, N, cfg.fluid.density)
    v0 = eng.get_state()["velocity"]
    fl.advance(eng, 0, 4 * N)
    assert flow.steps == 4
    # the beads were dragged along z towards U as the exact solution says (they start at rest
    # axially; drag is the only axial force): v_z = U (1 − e^{−6πηr T/m})
    vz = eng.get_state()["velocity"][:, 2]
    m = cfg.bead.density * 4.0 / 3.0 * math.pi * cfg.bead.radius ** 3
    T = 4 * N * eng.dt
    assert np.allclose(vz, U[2] * -math.expm1(-6 * math.pi * cfg.fluid.viscosity * cfg.bead.radius * T / m),
                       rtol=1e-9, atol=0)
    # momentum: the fluid received, over the 4 fluid steps, what the beads gained
    V = grid.volumes()
    assert all(np.all(f[:, -1] == 0.0) for f in flow.forces)     # nothing put on the wall node
    pz_fluid = sum(float((f[2, :-1] * V).sum()) for f in flow.forces) * cfg.fluid.density * N * eng.dt
    pz_beads = m * float((eng.get_state()["velocity"][:, 2] - v0[:, 2]).sum())
    assert pz_fluid == pytest.approx(-pz_beads, rel=1e-10)


def test_chunking_of_the_dem_steps_does_not_change_the_result():
    results = []
    for chunks in ([100], [7, 18, 40, 35], [25, 25, 50]):
        cfg, eng = _scene()
        sched = RotationSchedule.from_config(cfg.rotation)
        grid = _grid(cfg)
        flow = GivenFlow(grid, np.array([0.002, -0.001, 0.01]), 25 * eng.dt)
        fl = CoupledFluid(flow, sched, grid, 25, cfg.fluid.density)
        k = 0
        for c in chunks:
            fl.advance(eng, k, c)
            k += c
        results.append((eng.get_state()["velocity"], np.array(flow.forces)))
    for v, f in results[1:]:
        assert np.array_equal(v, results[0][0]) and np.array_equal(f, results[0][1])


def test_branch_state_keeps_the_step_the_parent_allowed():
    """A state handed to a fluid whose own CFL rule is smaller (a branch into a schedule with a
    frequency step): the step it carries becomes the ceiling of the doubling rule, so after the
    rule halves it the step can return there once the water calms; a state within the rule
    leaves the ceiling alone (a plain resume)."""
    cfg, eng = _scene()
    sched = RotationSchedule.from_config(cfg.rotation)
    grid = _grid(cfg)
    parent = CoupledFluid(GivenFlow(grid, np.zeros(3), 40 * eng.dt), sched, grid, 40, cfg.fluid.density)
    st = parent.get_state()
    child = CoupledFluid(GivenFlow(grid, np.zeros(3), 10 * eng.dt), sched, grid, 10, cfg.fluid.density)
    child.set_state(st)
    assert child.substeps == 40 and child.max_substeps == 40
    child.substeps = 20                          # halved on the way, the water calm again (λ = 0)
    child._adapt(0.1, eng.dt)
    assert child.substeps == 40 and child.flow.dt == pytest.approx(40 * eng.dt)
    child._adapt(0.1, eng.dt)
    assert child.substeps == 40                  # not beyond the step it was handed
    small = CoupledFluid(GivenFlow(grid, np.zeros(3), 10 * eng.dt), sched, grid, 10, cfg.fluid.density)
    resumed = CoupledFluid(GivenFlow(grid, np.zeros(3), 40 * eng.dt), sched, grid, 40, cfg.fluid.density)
    resumed.set_state(small.get_state())
    assert resumed.substeps == 10 and resumed.max_substeps == 40


def test_state_round_trip_mid_fluid_step():
    cfg, eng = _scene()
    sched = RotationSchedule.from_config(cfg.rotation)
    grid = _grid(cfg)
    flow = GivenFlow(grid, np.array([0.0, 0.0, 0.01]), 25 * eng.dt)
    fl = CoupledFluid(flow, sched, grid, 25, cfg.fluid.density)
    fl.advance(eng, 0, 40)                            # stops 15 steps into the second fluid step
    st, est = fl.get_state(), eng.get_state()
    fl.advance(eng, 40, 60)
    ref_v, ref_f = eng.get_state()["velocity"], flow.forces[-1]
    cfg2, eng2 = _scene()
    eng2.set_state(est)
    flow2 = GivenFlow(grid, np.zeros(3), 25 * eng.dt)
    fl2 = CoupledFluid(flow2, sched, grid, 25, cfg.fluid.density)
    fl2.set_state(st)
    fl2.advance(eng2, 40, 60)
    assert np.array_equal(eng2.get_state()["velocity"], ref_v)
    assert np.array_equal(flow2.forces[-1], ref_f)


def test_coupled_axial_momentum_balance_with_the_navier_stokes_fluid():
    """Beads moving along the axis in the bulk, the real solver: in every fluid step the water's
    axial momentum changes by −Σ J_z (the beads' drag impulses) plus the wall's shear impulse, to
    round-off; the beads' axial momentum changes by +Σ J_z.  Beads + water + wall: exact."""
    from dem_drum.fluid.factory import make_fluid

    cfg = load_config(None, {"tube.periodic": True, "tube.length": 0.004, "rotation.frequency": 2.0,
                             "fluid.model": "navier_stokes", "fluid.grid.nr": 16, "fluid.grid.ntheta": 16,
                             "fluid.grid.nz": 8, "fluid.coupling.substeps": 40})
    cfg0, eng = _scene()
    st = eng.get_state()
    st["velocity"][:, 2] = 0.02                         # an axial stream of beads through the water
    eng = NumbaEngine(cfg, eng.n)
    eng.set_state({k: st[k] for k in ("position", "velocity", "angular_velocity", "radius")})
    sched = RotationSchedule.from_config(cfg.rotation)
    fl = make_fluid(cfg, sched, eng.dt)
    assert fl.substeps == 40 and fl.flow.dt == pytest.approx(40 * eng.dt, rel=1e-15)
    m = cfg.bead.density * 4.0 / 3.0 * math.pi * cfg.bead.radius ** 3
    assert fl.stokes_share is not None                  # Brenner's excess goes to the wall (default)
    for step in range(3):
        p0 = fl.flow.momentum()[2]
        b0 = m * eng.get_state()["velocity"][:, 2].sum()
        w0 = fl.wall_impulse[2]
        fl.advance(eng, 40 * step, 40)
        gain = m * eng.get_state()["velocity"][:, 2].sum() - b0      # the beads' (drag is all they feel axially)
        film = fl.wall_impulse[2] - w0                              # of it, from the wall through the films
        dp = fl.flow.momentum()[2] - p0
        wall = fl.flow.wall_shear_force()[0] * fl.flow.dt
        assert abs(gain) > 1e-10 and 0 < film / gain < 0.1       # λ ≈ 1.03–1.1 in the bulk
        assert dp - wall == pytest.approx(-(gain - film), rel=1e-9, abs=1e-18)
        assert fl.flow.max_divergence() < 1e-8


def test_coupled_branch_continues_the_water(tmp_path):
    """A coupled run branched at a checkpoint (inside a fluid step) into a schedule that holds its
    frequency to that time and then steps up ends bit-identical to that schedule's run from
    t = 0: the beads, the water, the impulses of the unfinished fluid step.  A branch into the
    rigid water is refused, naming the key; one without the water's axis filter runs."""
    from dem_drum.dem.io import read_checkpoint
    from dem_drum.dem.runner import run
    from dem_drum.errors import InputError

    over = {"tube.periodic": True, "tube.length": 0.003, "initial.kind": "bed", "initial.n_beads": 150,
            "fluid.model": "navier_stokes", "fluid.grid.nr": 12, "fluid.grid.ntheta": 12, "fluid.grid.nz": 6,
            "fluid.coupling.substeps": 30, "output.cadence": 0.001, "output.snapshot_cadence": 0.004,
            "output.checkpoint_cadence": 0.0035}
    child = load_config(None, {**over, "rotation.kind": "steps", "rotation.steps": [[3.0, 0.0036], [3.4, 0.0034]],
                               "time.duration": 0.007})
    parent = load_config(None, {**over, "rotation.frequency": 3.0, "time.duration": 0.0035})
    a = run(child, tmp_path / "a.h5")
    run(parent, tmp_path / "p.h5")
    ck = read_checkpoint(tmp_path / "p.ckpt.h5")
    assert ck["step"] % 30 != 0                                     # inside a fluid step
    b = run(child, tmp_path / "b.h5", branch_from=tmp_path / "p.ckpt.h5")
    ca, cb = read_checkpoint(tmp_path / "a.ckpt.h5"), read_checkpoint(tmp_path / "b.ckpt.h5")
    assert ca["step"] == cb["step"]
    for k in ("position", "velocity", "angular_velocity"):
        assert np.array_equal(ca["state"][k], cb["state"][k]), k
    for k in ("uh",):
        assert np.array_equal(ca["state"]["fluid"]["flow"][k], cb["state"]["fluid"]["flow"][k])
    assert np.array_equal(ca["state"]["fluid"]["drag_impulse"], cb["state"]["fluid"]["drag_impulse"])
    import h5py

    with h5py.File(a) as fa, h5py.File(b) as fb:
        sa, sb = fa["timeseries/step"][()], fb["timeseries/step"][()]
        assert sb[0] == ck["step"] and set(sb[1:]) == set(sa[sa > ck["step"]])     # + the branch's first row
        assert np.array_equal(fa["fluid_series/kinetic_energy"][()][sa > ck["step"]],
                              fb["fluid_series/kinetic_energy"][()][1:])
        assert fb["timeseries/frequency"][-1] == pytest.approx(3.4)
    with pytest.raises(InputError, match="fluid.model"):
        run(child.replace(**{"fluid.model": "rigid"}), tmp_path / "c.h5", branch_from=tmp_path / "p.ckpt.h5")
    # the axis filter is the water's numerics, not its state: a branch may switch it
    d = run(child.replace(**{"fluid.grid.axis_filter": False}), tmp_path / "d.h5", branch_from=tmp_path / "p.ckpt.h5")
    cd = read_checkpoint(tmp_path / "d.ckpt.h5")
    assert cd["step"] == ca["step"] and np.all(np.isfinite(cd["state"]["fluid"]["flow"]["uh"]))


@pytest.mark.parametrize("hindered", ["none", "richardson_zaki"])
def test_coupled_run_resumes_exactly(tmp_path, hindered):
    """dem-drum's run loop with the coupled fluid: a run stopped at a checkpoint that falls inside a
    fluid step and resumed ends bit-identical to the uninterrupted run (beads and water), with and
    without the hindered-settling correction (its χ of the fluid step is part of the state)."""
    from dem_drum.dem.io import read_checkpoint
    from dem_drum.dem.runner import run

    over = {"tube.periodic": True, "tube.length": 0.003, "rotation.frequency": 3.0, "initial.kind": "bed",
            "initial.n_beads": 150, "fluid.model": "navier_stokes", "fluid.grid.nr": 12, "fluid.grid.ntheta": 12,
            "fluid.grid.nz": 6, "fluid.coupling.substeps": 30, "output.cadence": 0.001,
            "output.snapshot_cadence": 0.004, "output.checkpoint_cadence": 0.0035, "time.duration": 0.006,
            "fluid.coupling.hindered_settling": hindered}
    cfg = load_config(None, over)
    a = run(cfg, tmp_path / "a.h5")
    run(cfg.replace(**{"time.duration": 0.0035}), tmp_path / "b.h5")
    ck = read_checkpoint(tmp_path / "b.ckpt.h5")
    assert ck["step"] % 30 != 0 and "fluid" in ck["state"]         # inside a fluid step
    assert ("hindrance" in ck["state"]["fluid"]) == (hindered != "none")
    if hindered == "none":      # a file from before the step's column: resumed, its old rows say NaN
        import h5py

        shutil.copy(tmp_path / "b.h5", tmp_path / "old.h5")
        shutil.copy(tmp_path / "b.ckpt.h5", tmp_path / "old.ckpt.h5")
        with h5py.File(tmp_path / "old.h5", "r+") as fo:
            n_old = fo["fluid_series/t"].shape[0]
            del fo["fluid_series/fluid_dt"]
        old = run(cfg, tmp_path / "old.h5", resume=True)
        with h5py.File(old) as fo:
            col = fo["fluid_series/fluid_dt"][()]
            assert col.shape == fo["fluid_series/t"].shape
            k = int(np.searchsorted(fo["fluid_series/step"][()], ck["step"], side="right"))
            assert k < n_old + 1 and np.all(np.isnan(col[:k])) and np.all(col[k:] == 30 * fo.attrs["dt"])
    b = run(cfg, tmp_path / "b.h5", resume=True)
    ca, cb = read_checkpoint(tmp_path / "a.ckpt.h5"), read_checkpoint(b.with_name("b.ckpt.h5"))
    assert ca["step"] == cb["step"]
    for k in ("position", "velocity", "angular_velocity"):
        assert np.array_equal(ca["state"][k], cb["state"][k]), k
    assert np.array_equal(ca["state"]["fluid"]["flow"]["uh"], cb["state"]["fluid"]["flow"]["uh"])
    assert np.abs(ca["state"]["fluid"]["flow"]["uh"]).max() > 0       # the beads stirred the water
    import h5py

    with h5py.File(a) as fa, h5py.File(b) as fb:
        for g in ("fluid_series", "fluid_snapshots"):
            for k in fa[g]:
                assert np.array_equal(fa[g][k][()], fb[g][k][()]), (g, k)
        assert fa["fluid_series/t"].shape == fa["timeseries/t"].shape
        assert fa["fluid_series/kinetic_energy"][-1] > 0
        # the run says what the water cost and the step it ended with (30 DEM steps here)
        assert 0 < fa.attrs["fluid_share"] < 1
        assert fa.attrs["fluid_dt_final"] == pytest.approx(30 * fa.attrs["dt"], rel=1e-12)
        assert np.allclose(fa["fluid_series/fluid_dt"][()], 30 * fa.attrs["dt"], rtol=1e-12, atol=0)
        phi = fa["fluid_snapshots/volume_fraction"][-1]
        assert phi.shape == (12, 12, 6) and 0 < phi.max() < 1 and np.all(phi[-1] == 0)
    # what carries the axial mode: the beads' fluxes add up, the water they see is interpolated
    from dem_drum import analysis as an
    from dem_drum.dispersion import transport_analysis

    ta = transport_analysis(an.read_output(a), q=2 * math.pi / cfg.tube.length)
    assert len(ta["t"]) == 3 and ta["t"][0] == 0.0         # 0, 4 ms and the end
    assert np.allclose(np.add(ta["sigma_wall"], ta["sigma_lifted"]), ta["sigma_inst"], rtol=1e-12, atol=1e-15)
    assert all(s is not None and math.isfinite(s) for s in ta["sigma_seen"] + ta["sigma_seen_film"])
    assert ta["sigma_seen"][1] != 0.0            # the stirred water moves the beads' mode
    # ParaView files of the water beside the beads'
    import meshio

    from dem_drum.dem.io import export_vtk

    res = export_vtk(a, tmp_path / "vtk")
    m = meshio.read(res["water_vtu"][-1])
    assert m.points.shape == (12 * 12 * 6, 3) and np.all(np.isfinite(m.point_data["velocity"]))
    assert res["water_pvd"].exists()


def _settle(correction, t_end=0.6, sigma=2.0e-3):
    """One bead settling (−y) far from the wall of a wide, still tube in a viscous fluid
    (ν = 1e-4 m²/s: Re_p ≈ 1e-3, the kernel's viscous time σ²/ν = 0.04 s); returns v_y/U_Stokes
    averaged over the last 0.1 s."""
    from dem_drum.fluid.factory import make_fluid

    R = 0.02
    cfg = load_config(None, {"tube.radius": R, "tube.length": 0.024, "tube.periodic": True, "rotation.frequency": 0.0,
                             "fluid.viscosity": 0.1, "fluid.density": 1000.0, "forces.brenner": False,
                             "fluid.model": "navier_stokes", "fluid.grid.nr": 32, "fluid.grid.ntheta": 32,
                             "fluid.grid.nz": 16, "fluid.grid.velocity_scale": 0.01,
                             "fluid.coupling.kernel_width": sigma, "fluid.coupling.substeps": 100,
                             "fluid.coupling.self_correction": correction})
    r = cfg.bead.radius
    eng = NumbaEngine(cfg, 1)
    eng.set_state(dict(position=np.array([[0.0, 0.004, 0.012]]), velocity=np.zeros((1, 3)),
                       angular_velocity=np.zeros((1, 3)), radius=np.array([r])))
    fl = make_fluid(cfg, RotationSchedule.from_config(cfg.rotation), eng.dt)
    U = 2.0 * (cfg.bead.density - cfg.fluid.density) * cfg.gravity * r * r / (9.0 * cfg.fluid.viscosity)
    n = int(round(t_end / (100 * eng.dt))) * 100
    vs = []
    for k in range(0, n, 100):
        fl.advance(eng, k, 100)
        if k * eng.dt > t_end - 0.1:
            vs.append(-eng.get_state()["velocity"][0, 1])
    return float(np.mean(vs)) / U, r / (sigma * math.sqrt(math.pi))


@pytest.mark.slow
def test_one_bead_settles_at_its_stokes_velocity():
    """Self-interaction: without the correction the bead is dragged along by its own smeared
    disturbance and settles faster by ≈ r/(σ√π) (4 % here); with the Stokes correction it keeps
    its Stokes velocity, less the tube wall's slowing 1 − 2.104 r/R (Haberman & Sayre 1958, the
    sphere on the axis of a cylinder: 1.5 % here), within 1.5 % (the rest is the unsteady
    approach, ∝ √(σ²/νt), and the bead's offset from the axis)."""
    plain, excess = _settle("none")
    corrected, _ = _settle("stokes")
    wall = 2.104 * 145e-6 / 0.02          # the tube's own slowing of a settling sphere (Haberman & Sayre)
    assert plain - 1.0 == pytest.approx(excess - wall, rel=0.3)
    assert abs(corrected - (1.0 - wall)) < 0.015


def _monolayer_water(where, correction, steps=30):
    """A wall monolayer (seed packing, 3.3 Hz, beads raining off the top) on a 5 mm section with a
    0.4 ms fluid step; returns the largest |u| of the water after ``steps`` fluid steps."""
    from dem_drum.dem.initial import initial_state
    from dem_drum.fluid.factory import make_fluid

    cfg = load_config(ROOT / "configs" / "dispersion_section.yaml",
                      {"fluid.model": "navier_stokes", "rotation.frequency": 3.3, "tube.length": 0.0053,
                       "initial.modulation.amplitude": 0.0, "fluid.grid.nz": 8, "fluid.grid.dt": 0.0004,
                       "fluid.coupling.wall_lubrication": where, "fluid.coupling.self_correction": correction})
    sched = RotationSchedule.from_config(cfg.rotation)
    st = initial_state(cfg, sched)
    eng = NumbaEngine(cfg, len(st["radius"]))
    eng.set_state(st)
    fl = make_fluid(cfg, sched, eng.dt)
    k = 0
    for _ in range(steps):
        fl.advance(eng, k, fl.substeps)
        k += fl.substeps
    u = fl.flow.velocity()
    assert np.all(np.isfinite(u))
    return float(np.abs(u).max())


def test_where_the_lubrication_drag_goes():
    """Brenner's excess carried to the wall (default): the raining beads stir the water to
    ≈ 0.1 mm/s in 12 ms.  Handed to the water instead, the monolayer sliding on the wall drags the
    near-wall water along as if the lubrication film were water: 30× faster (measured 13 vs
    0.13 mm/s) — that is the film's resistance, which belongs to the wall."""
    wall = _monolayer_water("wall", "none")
    water = _monolayer_water("fluid", "none")
    assert 1e-5 < wall < 1e-3
    assert water > 10 * wall


def test_self_correction_with_the_lubrication_drag_fails_clearly():
    """The steady-Stokes self-correction applied to the Brenner-enhanced impulses feeds back and
    diverges within a few 0.4 ms steps: it must stop with UnstableError naming the fluid's step,
    never with NaNs."""
    from dem_drum.errors import UnstableError

    with pytest.raises(UnstableError, match="fluid dt"):
        _monolayer_water("fluid", "stokes")


def _swirl_fluid(rule, q_adv=0.75, step_target=0.45):
    """A coupled fluid whose water swirls with λ_adv = q_adv √3/Δt_f at the CFL rule's 64 DEM steps
    (u_θ M/r the same at every r), decaying at ≈ 13 1/s (ν = 2e-4 m²/s), under step rule ``rule``."""
    from dem_drum.fluid.factory import make_fluid

    cfg = load_config(None, {"tube.periodic": True, "tube.length": 0.004, "rotation.frequency": 0.5,
                             "fluid.model": "navier_stokes", "fluid.grid.nr": 12, "fluid.grid.ntheta": 16,
                             "fluid.grid.nz": 4, "fluid.coupling.substeps": 64, "fluid.viscosity": 0.2,
                             "fluid.density": 1000.0, "fluid.coupling.step_rule": rule,
                             "fluid.coupling.step_target": step_target})
    _, eng0 = _scene(0.5)
    eng = NumbaEngine(cfg, eng0.n)
    eng.set_state({k: v for k, v in eng0.get_state().items() if k in ("position", "velocity", "angular_velocity",
                                                                       "radius")})
    fl = make_fluid(cfg, RotationSchedule.from_config(cfg.rotation), eng.dt)
    assert fl.step_rule == rule
    M = fl.flow.M
    dtf = 64 * eng.dt
    U = q_adv * 1.7320508 / dtf * cfg.tube.radius / M         # u_θ M/r = q_adv √3/Δt_f at every r
    u = np.zeros((3, fl.flow.nr, fl.flow.ntheta, fl.flow.nz))
    rr = fl.flow.r[:, None, None] / cfg.tube.radius
    u[1] = U * rr * (1.0 - rr ** 2)                          # no-slip swirl
    fl.flow.set_velocity(u)
    return fl, eng


def test_fluid_step_halves_when_the_water_moves_fast_and_returns():
    """The doubling rule: a swirl with λ_adv Δt_f near the stability limit (q > 0.6) halves the
    fluid step at once; as the swirl decays the step doubles back to the CFL rule's."""
    fl, eng = _swirl_fluid("doubling")
    fl.advance(eng, 0, 64)
    assert fl.substeps == 32 and fl.flow.dt == pytest.approx(32 * eng.dt, rel=1e-15)
    k = 64
    lam = []
    for _ in range(400):                                     # ν = 2e-4 m²/s: the swirl decays at ≈ 13 1/s
        lam.append(fl.flow.last_lambda)
        fl.advance(eng, k, fl.substeps)
        k += fl.substeps
        if fl.substeps == 64:
            break
    assert fl.substeps == 64 and np.all(np.isfinite(fl.flow.velocity()))
    # it came back when q at the halved step fell below 0.2, not before
    two_omega = 2.0 * 2.0 * math.pi * 0.5
    assert (two_omega + fl.flow.last_lambda) * 32 * eng.dt / 1.7320508 < 0.2
    assert (two_omega + lam[-2]) * 32 * eng.dt / 1.7320508 >= 0.2


def test_fluid_step_follows_the_water_on_the_target_ladder():
    """The target rule at q* = 0.45 on the same swirl: the first step (q ≈ 0.76 at 64 DEM steps) goes at once
    to the ladder's level 38 = ⌊64·2^(−3/4)⌋, where q ≈ 0.45; as the swirl decays the step climbs
    the ladder back to 64, each change made only when q has left [0.3, 0.6] and landing within
    (0.378, 0.45]; every step taken is a ladder level."""
    from dem_drum.fluid.coupled import target_substeps
    from dem_drum.fluid.solver import RK3_SQRT3

    fl, eng = _swirl_fluid("target")
    two_omega = 2.0 * 2.0 * math.pi * 0.5
    ladder = {int(math.floor(64 * 2.0 ** (-k / 4) * (1 + 1e-12))) for k in range(30)} | {1}
    k, seen, changes = 0, [], 0
    for _ in range(400):
        n = fl.substeps
        fl.advance(eng, k, n)
        k += n
        q = (two_omega + fl.flow.last_lambda) * n * eng.dt / RK3_SQRT3
        seen.append(fl.substeps)
        assert fl.substeps == target_substeps(n, q, 64, 0.45) and fl.flow.dt == pytest.approx(fl.substeps * eng.dt)
        if fl.substeps != n:
            changes += 1
            assert not 0.3 <= q <= 0.6
            assert 0.378 < q * fl.substeps / n <= 0.45 or fl.substeps == 64
        if fl.substeps == 64 and changes > 1:
            break
    assert seen[0] == 38 and fl.substeps == 64 and np.all(np.isfinite(fl.flow.velocity()))
    assert set(seen) <= ladder and changes >= 2


@pytest.mark.parametrize("n_max,qt", [(1, 0.7), (7, 0.7), (64, 0.7), (397, 0.7), (1000, 0.7),
                                       (64, 0.45), (397, 0.6), (1000, 0.2), (7, 0.75)])
def test_target_step_rule_lands_inside_its_band(n_max, qt):
    """coupled.target_substeps over q from 10⁻³ to 10 and every N up to N_max, for q* = ``qt``: N
    is kept while q ∈ [2q*/3, 4q*/3] ([0.467, 0.933] at the default 0.7); otherwise the new N is the
    largest ladder level ⌊N_max 2^(−k/4)⌋ (or 1) that puts q·N′/N at or below q*, at most N_max,
    moved in the direction q asks for; q·N′/N then exceeds q*/2^(1/4) but for the floors'
    coarsening, (1 − 1/N′), unless N_max binds."""
    from dem_drum.fluid.coupled import TARGET_BAND, TARGET_Q, target_substeps

    assert TARGET_Q == 0.7 and TARGET_BAND == pytest.approx((0.7 * 2 / 3, 0.7 * 4 / 3), rel=1e-15)
    lo, hi = 2.0 * qt / 3.0, 4.0 * qt / 3.0
    ladder = {max(1, int(math.floor(n_max * 2.0 ** (-k / 4) * (1 + 1e-12)))) for k in range(80)}
    for n in sorted(n for n in {1, 2, 3, n_max // 3, n_max // 2, n_max - 1, n_max} if 1 <= n <= n_max):
        for q in np.geomspace(1e-3, 10.0, 157):
            m = target_substeps(n, q, n_max, qt) if qt != TARGET_Q else target_substeps(n, q, n_max)
            if lo <= q <= hi:
                assert m == n
                continue
            assert 1 <= m <= n_max
            if (q < lo and n == n_max) or (q > hi and n == 1):
                assert m == n
                continue
            assert m in ladder
            assert (m >= n) if q < lo else (m < n)
            q2 = q * m / n
            assert q2 <= qt + 1e-12 or m == 1
            above = [L for L in ladder if L > m]
            assert not above or q * min(above) / n > qt - 1e-12          # the largest level that fits
            if m < n_max:                                                 # the floors coarsen low rungs only
                assert q2 > qt / 2 ** 0.25 * (1.0 - 1.0 / m) - 1e-12


class LimitedFlow(GivenFlow):
    """A stand-in flow with the solver's stability check: λ_adv fixed, a step with
    (2|Ω| + λ_adv)Δt > √3 refused with StepLimitError before anything changes."""

    def __init__(self, grid, lam, dt):
        super().__init__(grid, np.zeros(3), dt)
        self.lam = lam
        self.dts, self.refused = [], 0

    def step(self, omega, alpha, force=None):
        from dem_drum.errors import StepLimitError

        self.last_lambda = self.lam
        if (2.0 * abs(omega) + self.lam) * self.dt > math.sqrt(3.0):
            self.refused += 1
            raise StepLimitError("over the limit")
        self.dts.append(self.dt)
        super().step(omega, alpha, force)


@pytest.mark.parametrize("rule,qt", [("target", 0.7), ("doubling", 0.7), ("target", 0.45)])
def test_a_fluid_step_over_its_limit_is_taken_in_pieces(rule, qt):
    """A fluid step whose field fails the stability check (q = 1.37 at 50 DEM steps) is taken in
    n = ⌈q/q*⌉ pieces of Δt_f/n (q* = 0.7, the default: 2; 0.45: 4; with the doubling rule too),
    each with the same force (so the water receives the beads' impulse whole), and the rule then
    shortens N so that the next steps pass the check unsplit."""
    cfg, eng = _scene()
    sched = RotationSchedule.from_config(cfg.rotation)
    grid = _grid(cfg)
    N = 50
    dtf = N * eng.dt
    two_omega = 2.0 * 2.0 * math.pi * cfg.rotation.frequency
    lam = 1.37 * math.sqrt(3.0) / dtf - two_omega               # q = 1.37 at N
    flow = LimitedFlow(grid, lam, dtf)
    kw = {} if qt == 0.7 else {"step_target": qt}
    fl = CoupledFluid(flow, sched, grid, N, cfg.fluid.density, step_rule=rule, **kw)
    fl.advance(eng, 0, N)
    pieces = 2 if qt == 0.7 else 4
    assert flow.refused == 1 and fl.split_steps == 1 and flow.steps == pieces
    assert flow.dts == [dtf / pieces] * pieces and sum(flow.dts) == pytest.approx(dtf, rel=1e-14)
    assert all(np.array_equal(f, flow.forces[0]) for f in flow.forces[1:]) and np.abs(flow.forces[0]).max() > 0
    # target: the largest level ⌊50·2^(−k/4)⌋ ≤ 50·q*/1.37 (25.5; 16.4) is 25 (14); doubling: halved once
    assert fl.substeps == ((25 if qt == 0.7 else 14) if rule == "target" else 25) and flow.dt == fl.substeps * eng.dt
    k = N
    for _ in range(3):                                        # the shortened step passes the check
        n = fl.substeps
        fl.advance(eng, k, n)
        k += n
    assert flow.refused == 1 and fl.split_steps == 1 and flow.steps == pieces + 3


def test_swirl_over_the_limit_is_split_and_followed_down_the_ladder():
    """The real solver: a swirl at q ≈ 1.3 at the CFL rule's 64 DEM steps fails the check in the
    first fluid step, which is taken in ⌈q/0.45⌉ = 3 pieces; the step rule then moves to the
    ladder level that brings q to ≤ 0.45, and the swirl decays on, the water finite and
    divergence-free, with no further split."""
    from dem_drum.fluid.solver import RK3_SQRT3

    fl, eng = _swirl_fluid("target", q_adv=1.3)
    two_omega = 2.0 * 2.0 * math.pi * 0.5
    e0 = fl.flow.kinetic_energy()
    fl.advance(eng, 0, 64)
    assert fl.split_steps == 1 and fl.flow.nstep == 3
    assert fl.flow.time == pytest.approx(64 * eng.dt, rel=1e-14)
    q = (two_omega + fl.flow.last_lambda) * 64 * eng.dt / RK3_SQRT3
    assert q > 1.0 and fl.substeps < 64 and q * fl.substeps / 64 <= 0.45
    k, e = 64, [fl.flow.kinetic_energy()]
    for _ in range(20):
        n = fl.substeps
        fl.advance(eng, k, n)
        k += n
        e.append(fl.flow.kinetic_energy())
    assert fl.split_steps == 1 and e[0] < e0 and np.all(np.diff(e) < 0)
    assert np.all(np.isfinite(fl.flow.velocity())) and fl.flow.max_divergence() < 1e-8


def test_a_higher_step_target_keeps_the_step_in_its_wider_band():
    """q* = 0.7 (the default): the band is [0.467, 0.933], so the swirl at q ≈ 0.76 keeps the CFL
    rule's 64 DEM steps that q* = 0.45 cuts to 38 at once."""
    fl, eng = _swirl_fluid("target", step_target=0.7)
    fl.advance(eng, 0, 64)
    assert fl.substeps == 64 and fl.step_target == 0.7
    fl45, eng45 = _swirl_fluid("target")
    fl45.advance(eng45, 0, 64)
    assert fl45.substeps == 38


def test_step_rule_is_validated_and_may_change_on_resume():
    from dem_drum.config import ConfigError
    from dem_drum.dem.runner import RESUME_MUTABLE

    assert "fluid.coupling.step_rule" in RESUME_MUTABLE and "fluid.coupling.step_target" in RESUME_MUTABLE
    with pytest.raises(ConfigError, match="fluid.coupling.step_rule"):
        load_config(None, {"fluid.coupling.step_rule": "halving"})
    for bad in (0.0, -0.1, 0.76, float("nan"), "fast"):
        with pytest.raises(ConfigError, match="fluid.coupling.step_target"):
            load_config(None, {"fluid.coupling.step_target": bad})
    assert load_config(None, {"fluid.coupling.step_target": 0.75}).fluid.coupling.step_target == 0.75


@pytest.mark.parametrize("g", [0.05, 0.48, 3.0])
def test_exchange_map_conserves_momentum_and_is_stable_below_coth(g):
    """The one-step map of a bead and its water (coupled.exchange_map): at λ = 1 the pair's
    momentum m_p v + m_f u is kept exactly and the relative mode is multiplied by E − μ(1 − E),
    so the map's spectral radius crosses 1 at μ = coth(h/2) (to 1e-9 in μ); with a wall film
    (λ > 1) the water gets only the Stokes part, and for the ring runs' fluid step (Δt_f/τ_p ≈
    0.48) every loading up to 3 and every λ from 1 to 150 is stable."""
    from dem_drum.fluid.coupled import exchange_map

    for mu in (0.3, 1.4, 2.5):
        A = exchange_map(mu, g)
        assert np.allclose(np.array([1.0, 1.0 / mu]) @ A, [1.0, 1.0 / mu], rtol=0, atol=1e-14)
        E = math.exp(-g)
        assert sorted(np.linalg.eigvals(A).real) == pytest.approx(sorted([1.0, E - mu * (1 - E)]), abs=1e-13)
    mu_c = 1.0 / math.tanh(g / 2)

    def worst(mu):
        return max(abs(np.linalg.eigvals(exchange_map(mu, g))))

    assert worst(mu_c * (1 - 1e-9)) <= 1.0 + 1e-12 and worst(mu_c * (1 + 1e-6)) > 1.0
    if g == 0.48:
        for mu in (0.5, 1.4, 3.0):
            for lam in (1.0, 1.5, 3.0, 10.0, 150.0):
                assert max(abs(np.linalg.eigvals(exchange_map(mu, g, lam)))) <= 1.0 + 1e-12


def test_bench_from_a_coupled_checkpoint(tmp_path, capsys):
    """dem-drum bench --from CKPT times a run's late state: with the run's config the water's
    state comes along (fluid share, the checkpoint's water step and time), with
    --set fluid.model=rigid the same beads in rigid water, with --phases the DEM's phases of
    either (within the timed wall time); another bead config, another water
    grid and a missing file are one-line errors (exit 2)."""
    import json

    from dem_drum.cli import main
    from dem_drum.config import dump_config
    from dem_drum.dem.io import read_checkpoint
    from dem_drum.dem.runner import run

    over = {"tube.periodic": True, "tube.length": 0.003, "rotation.frequency": 3.0, "initial.kind": "bed",
            "initial.n_beads": 150, "fluid.model": "navier_stokes", "fluid.grid.nr": 12, "fluid.grid.ntheta": 12,
            "fluid.grid.nz": 6, "fluid.coupling.substeps": 30, "output.cadence": 0.001,
            "output.snapshot_cadence": 0.004, "output.checkpoint_cadence": 0.0035, "time.duration": 0.0035}
    cfg = load_config(None, over)
    run(cfg, tmp_path / "a.h5")
    ck = read_checkpoint(tmp_path / "a.ckpt.h5")
    yml = tmp_path / "a.yaml"
    yml.write_text(dump_config(cfg))

    def bench(*extra):
        rc = main(["bench", str(yml), "--steps", "40", "--warmup", "10", "--json", "--from",
                   str(tmp_path / "a.ckpt.h5"), *extra])
        out, err = capsys.readouterr()
        return rc, (json.loads(out.strip().splitlines()[-1]) if rc == 0 else err)

    rc, res = bench()
    assert rc == 0 and res["start_t_s"] == pytest.approx(ck["t"], rel=1e-12) and res["n"] == 150
    assert 0 < res["fluid_share"] < 1 and res["fluid_grid"] == [12, 12, 6]
    from dem_drum.fluid.solver import TubeFlow

    water = TubeFlow.from_config(cfg)
    water.set_state(ck["state"]["fluid"]["flow"])
    assert res["fluid_energy_start_J"] == water.kinetic_energy() > 0          # the run's water, not at rest
    assert main(["bench", str(yml), "--steps", "5", "--warmup", "0", "--json"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["fluid_energy_start_J"] == 0.0
    rc, rig = bench("--set", "fluid.model=rigid")
    assert rc == 0 and rig["fluid"] == "rigid" and "fluid_share" not in rig and rig["start_t_s"] == res["start_t_s"]
    for extra in ((), ("--set", "fluid.model=rigid")):            # the DEM's phases, either water
        rc, ph = bench("--phases", *extra)
        ms = ph["dem_ms_per_step"]
        assert rc == 0 and set(ms) == {"kick_drift", "neighbour_rebuild", "contacts", "final_kick"}
        assert ms["kick_drift"] > 0 and ms["contacts"] > 0
        assert 0 < sum(ms.values()) * 1e-3 * ph["steps"] <= ph["seconds"]
        assert isinstance(ph["dem_rebuilds"], int) and 0 <= ph["dem_rebuilds"] <= ph["steps"]
    for extra, key in ((("--set", "bead.radius=1.4e-4"), "bead.radius"), (("--set", "fluid.grid.nz=8"), "fluid.grid.nz")):
        rc, err = bench(*extra)
        assert rc == 2 and key in err and len(err.strip().splitlines()) == 1, err
    rc = main(["bench", str(yml), "--steps", "5", "--from", str(tmp_path / "nope.ckpt.h5")])
    assert rc == 2 and "not found" in capsys.readouterr().err
