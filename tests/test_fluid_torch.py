"""The tube flow on PyTorch tensors (dem_drum/fluid/torchflow.py), on the CPU: the same step as the
reference solver to round-off on several grids, the exact spin-up and Kelvin-mode validations
through it, the closed tube, the coupled DEM, exact resume, and the config's errors.  The same
code runs on a CUDA device (``fluid.grid.device: cuda``)."""

import math
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from dem_drum.config import ConfigError, load_config  # noqa: E402
from dem_drum.errors import InputError, UnstableError  # noqa: E402
from dem_drum.fluid.plugs import PluggedTubeFlow  # noqa: E402
from dem_drum.fluid.solver import TubeFlow  # noqa: E402
from dem_drum.fluid.torchflow import TorchTubeFlow  # noqa: E402
from dem_drum.fluid.validation import kelvin, spinup  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
OM = 2 * math.pi * 3.5


def _pair(*args, **kw):
    return TubeFlow(*args, **kw), TorchTubeFlow(*args, **kw)


def _rel(a, b):
    return float(np.abs(a - b).max() / np.abs(a).max())


@pytest.mark.parametrize("grid,axis_filter", [((24, 16, 24), True), ((13, 15, 1), True), ((20, 12, 9), False)])
def test_same_step_as_the_reference_solver(grid, axis_filter):
    """Random divergence-free field, a wall-shell body force, Coriolis and an Euler force, 15
    steps: the spectral state, the velocity, the wall impulse and the stability bound agree to
    1e-13 relative (round-off of the FFTs and products; a scheme difference would show at 1e-3)."""
    nr, nt, nz = grid
    a, b = _pair(0.011865, 0.0422, 1e-6, 998.2, nr, nt, nz, 2e-3, omega_max=OM, axis_filter=axis_filter)
    rng = np.random.default_rng(3)
    u = rng.standard_normal((3, nr, nt, nz)) * 1e-3
    a.set_velocity(u)
    b.set_velocity(u)
    assert np.array_equal(a.uh, b.uh)                   # set on the host by the same projection
    f = np.zeros((3, nr, nt, nz))
    f[:, -4:] = rng.standard_normal((3, 4, nt, nz)) * 1e-2
    for _ in range(15):
        a.step(OM, 0.4, force=f)
        b.step(OM, 0.4, force=f)
    assert _rel(a.uh, b.uh) < 1e-13
    assert _rel(a.velocity(), b.velocity()) < 1e-13
    assert np.allclose(b.wall_shear_force(), a.wall_shear_force(), rtol=1e-12, atol=0)
    assert b.last_lambda == pytest.approx(a.last_lambda, rel=1e-13)
    assert b.kinetic_energy() == pytest.approx(a.kinetic_energy(), rel=1e-13)
    assert b.max_divergence() < 1e-9 and np.all(b.uh[:, -1] == 0.0)


def test_single_precision_advection_as_the_reference_solver():
    """``advection_precision: f32`` on tensors: the same step as the reference solver's f32 path
    to single-precision round-off (1e-6 relative after 15 steps; the two FFT libraries round
    differently), and both within 1e-6 of the double-precision step."""
    nr, nt, nz = 16, 16, 12
    a, b = _pair(0.011865, 0.0422, 1e-6, 998.2, nr, nt, nz, 2e-3, omega_max=OM, advection_precision="f32")
    ref = TubeFlow(0.011865, 0.0422, 1e-6, 998.2, nr, nt, nz, 2e-3, omega_max=OM)
    rng = np.random.default_rng(4)
    u = rng.standard_normal((3, nr, nt, nz)) * 1e-2
    f = np.zeros((3, nr, nt, nz))
    f[:, -4:] = rng.standard_normal((3, 4, nt, nz)) * 1e-2
    for fl in (a, b, ref):
        fl.set_velocity(u)
        for _ in range(15):
            fl.step(OM, 0.4, force=f)
    assert 0 < _rel(a.velocity(), b.velocity()) < 1e-6
    assert _rel(ref.velocity(), a.velocity()) < 1e-6 and _rel(ref.velocity(), b.velocity()) < 1e-6
    assert b.max_divergence() < 1e-9 and b.uh.dtype == np.complex128


def test_change_of_step_and_exact_resume():
    a, b = _pair(0.01, 0.03, 1e-6, 998.0, 12, 12, 8, 0.004, omega_max=OM)
    rng = np.random.default_rng(4)
    u = rng.standard_normal((3, 12, 12, 8)) * 1e-3
    for fl in (a, b):
        fl.set_velocity(u)
        for _ in range(3):
            fl.step(OM, 1.0)
        fl.change_dt(0.002)
        for _ in range(3):
            fl.step(OM, 1.0)
    assert _rel(a.uh, b.uh) < 1e-13
    st = b.get_state()
    for _ in range(4):
        b.step(OM)
    ref = b.velocity().copy()
    c = TorchTubeFlow(0.01, 0.03, 1e-6, 998.0, 12, 12, 8, 0.004, omega_max=OM)
    c.set_state(st)
    assert c.dt == 0.002
    for _ in range(4):
        c.step(OM)
    assert np.array_equal(ref, c.velocity()) and c.time == b.time


def test_host_copies_are_read_only_and_setting_the_state_reaches_the_device():
    fl = TorchTubeFlow(0.01, 0.02, 1e-6, 998.0, 10, 8, 4, 0.004, omega_max=OM)
    with pytest.raises(ValueError):
        fl.uh[0, 0, 0, 0] = 1.0
    with pytest.raises(ValueError):
        fl.velocity()[0, 0, 0, 0] = 1.0
    uh = np.zeros_like(fl.uh)
    uh[2, :-1, 0, 0] = 1e-3 * (1.0 - (fl.r[:-1] / fl.radius) ** 2)     # an axial stream
    fl.uh = uh
    assert np.array_equal(fl.velocity()[2, :, 0, 0], uh[2, :, 0, 0].real)
    fl.step(0.0)
    assert 0.0 < fl.velocity()[2, 0, 0, 0] < 1e-3                     # it decays on the device


def test_non_finite_and_unstable_fields_fail_clearly():
    fl = TorchTubeFlow(0.01, 0.02, 1e-6, 998.0, 10, 8, 4, 0.004, omega_max=OM)
    uh = np.zeros_like(fl.uh)
    uh[0, 2, 1, 1] = np.nan
    fl.uh = uh
    with pytest.raises(UnstableError, match="non-finite"):
        fl.step(OM)
    uh[0, 2, 1, 1] = 50.0
    fl.uh = uh
    with pytest.raises(UnstableError, match="stable limit"):
        fl.step(OM)


@pytest.mark.parametrize("over", [{}, {"tube.radius": 0.005, "fluid.viscosity": 3.0e-3, "rotation.frequency": 4.0,
                                       "rotation.final_frequency": 2.5, "time.duration": 0.5, "fluid.grid.nr": 20}])
def test_spinup_validation_through_the_torch_backend(over):
    """The exact spin-up (Bessel series) at the validation's tolerance, and the same profile as
    the reference solver to 1e-12 of ΔωR."""
    base = {"time.duration": 0.6, "fluid.grid.nr": 24, **over}
    cfg = load_config(ROOT / "configs" / "fluid_spinup.yaml", base)
    ref = spinup(cfg, samples=3)
    out = spinup(cfg.replace(**{"fluid.grid.backend": "torch"}), samples=3)
    assert out["max_rel_error"] < 1e-3
    dw = 2 * math.pi * (cfg.rotation.final_frequency - cfg.rotation.frequency)
    assert np.abs(np.array(out["u_theta_m_s"]) - np.array(ref["u_theta_m_s"])).max() < 1e-12 * abs(dw) * cfg.tube.radius


def test_kelvin_validation_through_the_torch_backend():
    cfg = load_config(ROOT / "configs" / "fluid_kelvin.yaml", {"time.duration": 0.6, "tube.radius": 0.008,
                                                               "tube.length": 0.03, "rotation.frequency": 3.0,
                                                               "fluid.grid.backend": "torch"})
    out = kelvin(cfg)
    assert abs(out["rel_error_vs_viscous"]) < 1e-3
    assert abs(out["decay_rate_per_s"] / out["decay_rate_theory_per_s"] - 1) < 0.05


def test_closed_tube_on_the_torch_backend():
    """The end walls (applied on the host after each substep) give the same flow: a spun-up
    closed cylinder's velocity and plug impulse agree with the reference to 1e-12."""
    kw = dict(plug_cells=4, omega_max=25.0)
    a = PluggedTubeFlow(0.01, 0.01, 1e-6, 998.2, 10, 8, 12, 0.01, **kw)
    b = PluggedTubeFlow(0.01, 0.01, 1e-6, 998.2, 10, 8, 12, 0.01, backend="torch", **kw)
    assert isinstance(b.base, TorchTubeFlow)
    u = np.zeros((3, 10, 8, 11))
    u[1] = -0.2 * a.r[:, None, None]                      # counter-rotation after a step of the wall
    for fl in (a, b):
        fl.set_velocity(u)
        for _ in range(5):
            fl.step(25.0)
    assert _rel(a.velocity(), b.velocity()) < 1e-12
    assert b.plug_torque_impulse == pytest.approx(a.plug_torque_impulse, rel=1e-12)


def test_coupled_dem_on_the_torch_backend():
    """Beads streaming along the axis through the water, 3 fluid steps of 40 DEM steps: the beads
    and the water agree with the reference backend to 1e-12 (the kicks read the same velocity)."""
    from dem_drum.dem.numba_engine import NumbaEngine
    from dem_drum.dem.schedule import RotationSchedule
    from dem_drum.fluid.factory import make_fluid

    out = {}
    for backend in ("numpy", "torch"):
        cfg = load_config(None, {"tube.periodic": True, "tube.length": 0.004, "rotation.frequency": 2.0,
                                 "forces.gravity": True, "fluid.model": "navier_stokes", "fluid.grid.nr": 16,
                                 "fluid.grid.ntheta": 16, "fluid.grid.nz": 8, "fluid.coupling.substeps": 40,
                                 "fluid.grid.backend": backend})
        g = np.random.default_rng(2)
        n = 12
        rr = 0.006 * np.sqrt(g.uniform(0, 1, n))
        th = g.uniform(0, 2 * math.pi, n)
        x = np.column_stack([rr * np.cos(th), rr * np.sin(th), 0.0002 + 0.0003 * np.arange(n)])
        w = 4 * math.pi
        v = np.column_stack([-w * x[:, 1], w * x[:, 0], np.full(n, 0.02)])
        eng = NumbaEngine(cfg, n)
        eng.set_state(dict(position=x, velocity=v, angular_velocity=np.zeros((n, 3)),
                           radius=np.full(n, cfg.bead.radius)))
        fl = make_fluid(cfg, RotationSchedule.from_config(cfg.rotation), eng.dt)
        assert isinstance(fl.flow, TorchTubeFlow) == (backend == "torch")
        fl.advance(eng, 0, 120)
        out[backend] = (eng.get_state()["velocity"], fl.flow.velocity())
    assert _rel(out["numpy"][0], out["torch"][0]) < 1e-12
    assert _rel(out["numpy"][1], out["torch"][1]) < 1e-12
    assert np.abs(out["torch"][1]).max() > 1e-6               # the beads did move the water


@pytest.mark.parametrize("over,key", [
    ({"fluid.grid.backend": "jax"}, "fluid.grid.backend"),
    ({"fluid.grid.device": "tpu"}, "fluid.grid.device"),
    ({"fluid.grid.device": "cuda"}, "fluid.grid.device"),             # numpy backend on a GPU
])
def test_config_errors_name_the_key(over, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_config(None, {"fluid.model": "navier_stokes", **over})


@pytest.mark.skipif(torch.cuda.is_available(), reason="a CUDA device is present")
def test_a_missing_cuda_device_is_a_clear_error():
    cfg = load_config(ROOT / "configs" / "fluid_kelvin.yaml", {"fluid.grid.backend": "torch",
                                                               "fluid.grid.device": "cuda"})
    with pytest.raises(InputError, match=r"fluid\.grid\.device.*no CUDA device"):
        TubeFlow.from_config(cfg)


@pytest.mark.gpu
def test_same_step_on_a_cuda_device():
    """On a CUDA device: the reference solver's step to 1e-12 (cuFFT and cuBLAS round-off), and
    the spin-up validation at its tolerance."""
    args = (0.011865, 0.0422, 1e-6, 998.2, 56, 96, 64, 2e-3)
    a = TubeFlow(*args, omega_max=OM)
    b = TorchTubeFlow(*args, omega_max=OM, device="cuda")
    rng = np.random.default_rng(5)
    u = rng.standard_normal((3, 56, 96, 64)) * 1e-3
    a.set_velocity(u)
    b.set_velocity(u)
    f = np.zeros((3, 56, 96, 64))
    f[:, -4:] = rng.standard_normal((3, 4, 96, 64)) * 1e-2
    for _ in range(10):
        a.step(OM, 0.4, force=f)
        b.step(OM, 0.4, force=f)
    assert _rel(a.uh, b.uh) < 1e-12 and _rel(a.velocity(), b.velocity()) < 1e-12
    cfg = load_config(ROOT / "configs" / "fluid_spinup.yaml", {"time.duration": 0.6, "fluid.grid.nr": 24,
                                                               "fluid.grid.backend": "torch",
                                                               "fluid.grid.device": "cuda"})
    assert spinup(cfg, samples=3)["max_rel_error"] < 1e-3


def test_forced_response_through_the_torch_backend():
    """The water's forced response (dem_drum.fluid.response) on either backend: the same gain."""
    from dem_drum.fluid.response import forced_response

    kw = dict(nr=12, ntheta=8, nz=8, duration=1.0, profile="wall")
    a = forced_response(0.011865, 0.0466, 1.0e-6, 998.2, 3.5, **kw)
    b = forced_response(0.011865, 0.0466, 1.0e-6, 998.2, 3.5, backend="torch", **kw)
    assert a["gain"] > 0 and b["gain"] == pytest.approx(a["gain"], rel=1e-11)
