"""A fresh run's water from another run's checkpoint (dem_drum/fluid/initial_water.py): the field
is turned to keep its place relative to gravity, its axially uniform part is kept exactly, the
run records where its water came from, and every mismatch is a one-line error naming the key
that leaves earlier output alone."""

import math

import numpy as np
import pytest

from dem_drum.config import ConfigError, load_config
from dem_drum.errors import InputError
from dem_drum.fluid.initial_water import turned_spectrum
from dem_drum.fluid.solver import TubeFlow

R0 = 0.011865


def _random_flow(nt=12, nz=6, seed=1):
    fl = TubeFlow(R0, 0.004, 1e-6, 998.0, 10, nt, nz, 1e-3, omega_max=20.0)
    rng = np.random.default_rng(seed)
    r = fl.r[:, None, None] / R0
    th, z = fl.theta[None, :, None], fl.z[None, None, :]
    u = np.zeros((3, fl.nr, nt, nz))
    for c in range(3):
        for m in range(3):
            for n in (-1, 0, 1):
                a, b = rng.standard_normal(2)
                ph = m * th + 2 * np.pi * n * z / fl.length
                u[c] += 1e-3 * (1 - r ** 2) * r * (a * np.cos(ph) + b * np.sin(ph))
    fl.set_velocity(u)
    return fl


@pytest.mark.parametrize("shift", [3, -5, 1])
def test_the_turned_water_is_the_same_field_in_the_lab(shift):
    """Turned by Δ = 2π·shift/n_θ (plus whole turns, as a long run's angle has), the new field on
    the grid is the old one moved by ``shift`` nodes: u′(θ′) = u(θ′ + Δ), to round-off; with
    ``mean`` it is the axial mean of the moved field, still divergence-free and zero at the wall."""
    fl = _random_flow()
    u = fl.velocity()
    angle = 2 * math.pi * shift / fl.ntheta + 2 * math.pi * 97
    new = _random_flow(seed=9)
    new.set_spectral(turned_spectrum(fl.uh, fl.m, angle, "all"), project=False)
    scale = np.abs(u).max()
    assert np.abs(new.velocity() - np.roll(u, -shift, axis=2)).max() < 1e-9 * scale
    new.set_spectral(turned_spectrum(fl.uh, fl.m, angle, "mean"), project=False)
    moved_mean = np.roll(u, -shift, axis=2).mean(axis=3, keepdims=True)
    assert np.abs(new.velocity() - moved_mean).max() < 1e-9 * scale
    assert np.abs(moved_mean).max() > 0.1 * scale               # the mean part is not trivially zero
    assert new.max_divergence() < 1e-9 * scale / R0 and np.all(new.velocity()[:, -1] == 0.0)
    # the energy of the mean part is the checkpoint's k = 0 energy (a turn keeps energy)
    ref = _random_flow(seed=9)
    only_mean = np.array(fl.uh)
    only_mean[..., 1:] = 0.0
    ref.set_spectral(only_mean, project=False)
    assert new.kinetic_energy() == pytest.approx(ref.kinetic_energy(), rel=1e-12)


def _over(**kw):
    base = {"tube.periodic": True, "tube.length": 0.003, "initial.kind": "bed", "initial.n_beads": 150,
            "fluid.model": "navier_stokes", "fluid.grid.nr": 12, "fluid.grid.ntheta": 12, "fluid.grid.nz": 6,
            "fluid.coupling.substeps": 30, "output.cadence": 0.001, "output.snapshot_cadence": 0.004,
            "output.checkpoint_cadence": 0.0035, "rotation.frequency": 3.0}
    base.update(kw)
    return load_config(None, base)


def test_a_fresh_run_starts_in_the_water_of_a_checkpoint(tmp_path):
    """A short coupled run's checkpoint (the beads have stirred its water) starts a new run's
    water: the new output records the file, its time, the axial choice and the turn; at t = 0 the
    new run's water has the energy of the checkpoint's axially uniform part (``mean``) or all of
    it (``all``), and it steps on finite and divergence-free."""
    import h5py

    from dem_drum.dem.io import read_checkpoint
    from dem_drum.dem.runner import run
    from dem_drum.dem.schedule import RotationSchedule
    from dem_drum.fluid.factory import make_fluid

    run(_over(**{"time.duration": 0.0035}), tmp_path / "p.h5")
    ck = read_checkpoint(tmp_path / "p.ckpt.h5")
    uh = ck["state"]["fluid"]["flow"]["uh"]
    assert np.abs(uh[..., 1:]).max() > 0 and np.abs(uh[..., 0]).max() > 0      # stirred, along z too
    energies = {}
    for axial in ("mean", "all"):
        cfg = _over(**{"time.duration": 0.002, "fluid.initial_water": str(tmp_path / "p.ckpt.h5"),
                       "fluid.initial_water_axial": axial})
        out = run(cfg, tmp_path / f"c_{axial}.h5")
        probe = make_fluid(cfg, RotationSchedule.from_config(cfg.rotation), ck["dt"])
        keep = np.array(uh)
        if axial == "mean":
            keep[..., 1:] = 0.0
        probe.flow.set_spectral(keep, project=False)
        energies[axial] = probe.flow.kinetic_energy()
        with h5py.File(out) as f:
            a = f.attrs
            assert a["initial_water"] == str(tmp_path / "p.ckpt.h5") and a["initial_water_axial"] == axial
            assert a["initial_water_t"] == pytest.approx(ck["t"], rel=1e-15)
            phi = 2 * math.pi * 3.0 * ck["t"]
            assert math.cos(a["initial_water_turn"]) == pytest.approx(math.cos(-phi), abs=1e-9)
            assert f["fluid_series/t"][0] == 0.0
            assert f["fluid_series/kinetic_energy"][0] == pytest.approx(energies[axial], rel=1e-12)
        end = read_checkpoint(tmp_path / f"c_{axial}.ckpt.h5")
        assert np.all(np.isfinite(end["state"]["fluid"]["flow"]["uh"]))
    assert 0 < energies["mean"] < energies["all"]


@pytest.mark.parametrize("length,nz", [(0.0042, 8), (0.0024, 4)])
def test_the_mean_water_starts_a_section_of_another_length(tmp_path, length, nz):
    """With ``mean`` only the axially uniform part is taken, which does not depend on the
    section's length: a checkpoint of a 3.0 mm section (n_z = 6) starts a longer or shorter one
    (another n_z).  Every axial plane of the new water is the checkpoint's turned axial mean, to
    round-off; its energy is that of the mean part times the ratio of the lengths; the run
    steps on finite."""
    import h5py

    from dem_drum.dem.io import read_checkpoint
    from dem_drum.dem.runner import run
    from dem_drum.dem.schedule import RotationSchedule
    from dem_drum.fluid.factory import make_fluid
    from dem_drum.fluid.initial_water import start_water

    run(_over(**{"time.duration": 0.0035}), tmp_path / "p.h5")
    ck = read_checkpoint(tmp_path / "p.ckpt.h5")
    src_cfg = _over()
    src = make_fluid(src_cfg, RotationSchedule.from_config(src_cfg.rotation), ck["dt"])
    cfg = _over(**{"time.duration": 0.002, "tube.length": length, "fluid.grid.nz": nz,
                   "fluid.initial_water": str(tmp_path / "p.ckpt.h5")})
    sched = RotationSchedule.from_config(cfg.rotation)
    new = make_fluid(cfg, sched, ck["dt"])
    prov = start_water(cfg, new, sched)
    src.flow.set_spectral(turned_spectrum(ck["state"]["fluid"]["flow"]["uh"], src.flow.m, prov["initial_water_turn"],
                                          "mean"), project=False)
    old_plane = src.flow.velocity()[..., :1]
    scale = np.abs(old_plane).max()
    assert scale > 0 and new.flow.velocity().shape[-1] == nz
    assert np.abs(new.flow.velocity() - old_plane).max() < 1e-12 * scale
    e_mean = src.flow.kinetic_energy()
    assert new.flow.kinetic_energy() == pytest.approx(e_mean * length / 0.003, rel=1e-12)
    out = run(cfg, tmp_path / "c.h5")
    with h5py.File(out) as f:
        assert f["fluid_series/kinetic_energy"][0] == pytest.approx(e_mean * length / 0.003, rel=1e-12)
    assert np.all(np.isfinite(read_checkpoint(tmp_path / "c.ckpt.h5")["state"]["fluid"]["flow"]["uh"]))


def test_bad_initial_water_is_a_one_line_error_that_keeps_earlier_output(tmp_path):
    from dem_drum.dem.runner import run

    with pytest.raises(ConfigError, match="fluid.initial_water"):
        load_config(None, {"fluid.initial_water": ""})
    with pytest.raises(ConfigError, match="fluid.initial_water_axial"):
        _over(**{"fluid.initial_water_axial": "median"})
    run(_over(**{"time.duration": 0.0035}), tmp_path / "p.h5")
    # rigid water has no state: the key is ignored there (a family may hold both waters)
    run(_over(**{"time.duration": 0.001, "fluid.model": "rigid", "fluid.initial_water": str(tmp_path / "p.ckpt.h5")}),
        tmp_path / "rigid.h5")
    keep = tmp_path / "c.h5"
    keep.write_bytes(b"earlier output")
    cases = [
        ({"fluid.initial_water": str(tmp_path / "missing.ckpt.h5")}, "fluid.initial_water: .*not found"),
        ({"fluid.initial_water": str(tmp_path / "p.ckpt.h5"), "fluid.grid.nz": 8,
          "fluid.initial_water_axial": "all"}, "another tube or grid"),
        ({"fluid.initial_water": str(tmp_path / "p.ckpt.h5"), "tube.length": 0.004,
          "fluid.initial_water_axial": "all"}, "another tube or grid"),
        ({"fluid.initial_water": str(tmp_path / "p.ckpt.h5"), "fluid.grid.ntheta": 16}, "cross-section grid"),
        ({"fluid.initial_water": str(tmp_path / "p.ckpt.h5"), "fluid.grid.nr": 10}, "cross-section grid"),
        ({"fluid.initial_water": str(tmp_path / "p.ckpt.h5"), "tube.radius": 0.0118}, "tube radius"),
        ({"fluid.initial_water": str(tmp_path / "p.ckpt.h5"), "fluid.viscosity": 1.2e-3}, "water"),
        ({"fluid.initial_water": str(tmp_path / "rigid.ckpt.h5")}, "holds no water"),
        ({"fluid.initial_water": str(tmp_path / "p.h5")}, "fluid.initial_water"),     # an output, not a checkpoint
        ({"fluid.initial_water": str(tmp_path / "p.ckpt.h5"), "tube.periodic": False}, "periodic sections only"),
    ]
    for kw, msg in cases:
        with pytest.raises(InputError, match=msg) as e:
            run(_over(**{"time.duration": 0.001, **kw}), keep, overwrite=True)
        assert "\n" not in str(e.value)
        assert keep.read_bytes() == b"earlier output"
