"""An axial mode imposed on a checkpoint (dem_drum.dem.reseed, ``dem-drum reseed``): the map's
density law (R2), the relaxation's guarantees, what the new checkpoint keeps, the branch that
continues it, and bad input."""

import math
import subprocess
import sys

import h5py
import numpy as np
import pytest

from dem_drum.config import load_config
from dem_drum.dem.io import read_checkpoint
from dem_drum.dem.reseed import max_pair_overlap, mode_of, relax_overlaps, reseed_checkpoint, seed_map
from dem_drum.errors import InputError

#: a thin tube (R = 3 mm) so that a wall monolayer has a few hundred beads
LAYER = {"tube.periodic": True, "tube.length": 0.004, "tube.radius": 0.003, "initial.kind": "monolayer",
         "initial.arrangement": "helical", "rotation.frequency": 3.5, "time.duration": 0.004,
         "output.cadence": 0.001, "output.snapshot_cadence": 0.002, "output.checkpoint_cadence": 0.002}


def _layer_checkpoint(tmp_path, **over):
    from dem_drum.dem.runner import run

    cfg = load_config(None, {**LAYER, **over})
    run(cfg, tmp_path / "p.h5")
    return cfg, tmp_path / "p.ckpt.h5"


@pytest.mark.parametrize("n,a,phi", [(3, 0.2, 0.7), (1, 0.05, -2.0), (5, 0.6, 3.0)])
def test_the_map_multiplies_a_uniform_density_by_the_seed(n, a, phi):
    """(R1)–(R2): a uniform comb of 20,000 points mapped carries exactly the mode a at phase φ
    (to the comb's sampling, 1e-3), no other mode, never moves a point by more than a/q, and
    solves z = ζ + (a/q) sin(qζ + φ) to 1e-12 L."""
    L, N = 0.0422, 20000
    q = 2 * math.pi * n / L
    z = (np.arange(N) + 0.5) * (L / N)
    zeta = seed_map(z, L, q, a, phi)
    assert np.all((zeta >= 0) & (zeta < L))
    A, psi = mode_of(zeta, q)
    assert A == pytest.approx(a, abs=1e-3)
    assert math.remainder(psi - phi, 2 * math.pi) == pytest.approx(0.0, abs=1e-3 / a)
    for m in (n + 1, 2 * n + 1):
        assert mode_of(zeta, 2 * math.pi * m / L)[0] < 1e-3
    back = zeta + (a / q) * np.sin(q * zeta + phi)
    assert np.max(np.abs(np.remainder(back - z + L / 2, L) - L / 2)) < 1e-12 * L
    shift = np.remainder(zeta - z + L / 2, L) - L / 2
    assert np.max(np.abs(shift)) <= a / q * (1 + 1e-9)


def test_the_seed_adds_to_a_mode_of_the_same_phase():
    """A density 1 + A₀cos(qz + ψ) times the seed 1 + a cos(qz + ψ) holds the mode q with
    relative amplitude (A₀ + a)/(1 + A₀a/2) (the cos² term feeds the mean and 2q)."""
    L, N, n, A0, a, psi = 0.0422, 40000, 2, 0.15, 0.1, 1.1
    q = 2 * math.pi * n / L
    z = seed_map((np.arange(N) + 0.5) * (L / N), L, q, A0, psi)
    assert mode_of(z, q)[0] == pytest.approx(A0, abs=1e-3)
    z2 = seed_map(z, L, q, a, mode_of(z, q)[1])
    assert mode_of(z2, q)[0] == pytest.approx((A0 + a) / (1 + A0 * a / 2), abs=1.5e-3)


def test_relaxation_removes_overlaps_and_keeps_wall_beads_on_their_radius():
    """Beads squeezed along the axis (a ring of touching pairs pushed 30 % together) are pulled
    apart until no pair overlaps by more than the tolerance; the beads in wall contact keep
    their distance from the axis to round-off, the others stay inside the wall."""
    R, L, r = 0.003, 0.004, 1.45e-4
    rho_c = R - r
    n_ring, n_z = 40, 10
    th = np.repeat(np.arange(n_ring) * 2 * math.pi / n_ring, n_z)
    z = np.tile(np.arange(n_z) * 2 * r * 0.7, n_ring) + 1e-4
    pos = np.column_stack([rho_c * np.cos(th), rho_c * np.sin(th), z])
    lifted = np.array([[0.0, 0.0, 1e-3], [1.5 * r, 0.0, 1e-3]])      # two bulk beads, overlapping
    pos = np.vstack([pos, lifted])
    rad = np.full(len(pos), r)
    assert max_pair_overlap(pos, rad, R, L) > 0.5 * r
    tol = 1e-3 * r
    x, sweeps, worst = relax_overlaps(pos, rad, R=R, L=L, roughness=0.0, tolerance=tol)
    assert worst <= tol and max_pair_overlap(x, rad, R, L) <= tol and sweeps > 1
    rho0, rho = np.hypot(pos[:, 0], pos[:, 1]), np.hypot(x[:, 0], x[:, 1])
    assert np.allclose(rho[:-2], rho0[:-2], rtol=1e-13)
    assert np.all(rho[-2:] <= rho_c * (1 + 1e-12))
    assert np.all((x[:, 2] >= 0) & (x[:, 2] < L))
    with pytest.raises(InputError, match="--amplitude") as err:
        relax_overlaps(pos, rad, R=R, L=L, roughness=0.0, tolerance=tol, max_sweeps=1)
    assert "--max-sweeps" in str(err.value)


def test_a_bead_pressed_beyond_the_wall_is_held_at_its_deepest_starting_contact(tmp_path):
    """A running contact can press a bead beyond R (found reseeding a 36k-bead state at 3.5 Hz,
    0.4 µm); the seeded state starts a run, so that bead is put at ρ = R − r (to 1e-12 R), the
    record counts it, the run's engine accepts the state, and every other wall bead keeps its
    radius."""
    cfg, src = _layer_checkpoint(tmp_path, **{"initial.packing_fraction": 0.5})
    R = cfg.tube.radius
    with h5py.File(src, "r+") as f:
        x = f["state/position"][()]
        r = f["state/radius"][()]
        rho = np.hypot(x[:, 0], x[:, 1])
        k = int(np.argmax(rho + r))
        x[k, :2] *= (R - r[k] + 4e-7) / rho[k]
        f["state/position"][...] = x
    rec = reseed_checkpoint(src, tmp_path / "s.ckpt.h5", mode=1, amplitude=0.1)
    assert rec["reseed_pressed_beads"] == 1
    sb = read_checkpoint(tmp_path / "s.ckpt.h5")["state"]
    rho_b = np.hypot(sb["position"][:, 0], sb["position"][:, 1])
    assert rho_b[k] + r[k] <= R * (1 + 1e-12) and rho_b[k] + r[k] >= R * (1 - 1e-12)
    wall = rho >= R - cfg.tube.roughness - r * (1 + 1e-3)
    wall[k] = False
    assert np.allclose(rho_b[wall], rho[wall], rtol=1e-12)
    x2 = x.copy()                                   # the relaxation alone, no overlaps to undo
    out, sweeps, _ = relax_overlaps(x2[[k]], r[[k]], R=R, L=cfg.tube.length, roughness=cfg.tube.roughness,
                                    tolerance=1e-3 * r[k])
    assert sweeps == 0 and np.hypot(*out[0, :2]) == pytest.approx(R - r[k], rel=1e-13)


def test_reseed_checkpoint_keeps_the_state_but_the_axial_positions(tmp_path):
    """On a dilute wall layer (50 % of close packing, where the relaxation has little to undo)
    the imposed a = 0.1 at the state's own phase raises the mode by a within 0.015; the new
    checkpoint is the same run, step and time, with the same velocities, radii, wall springs
    (bead by bead), the wall beads' distances from the axis; no pair overlaps beyond the old state's largest."""
    cfg, src = _layer_checkpoint(tmp_path, **{"initial.packing_fraction": 0.5})
    rec = reseed_checkpoint(src, tmp_path / "s.ckpt.h5", mode=1, amplitude=0.1)
    a, b = read_checkpoint(src), read_checkpoint(tmp_path / "s.ckpt.h5")
    sa, sb = a["state"], b["state"]
    q = 2 * math.pi / cfg.tube.length
    assert rec["reseed_amplitude_before"] == pytest.approx(mode_of(sa["position"][:, 2], q)[0])
    assert rec["reseed_amplitude_after"] == pytest.approx(mode_of(sb["position"][:, 2], q)[0])
    A0, A1 = rec["reseed_amplitude_before"], rec["reseed_amplitude_after"]
    assert A1 == pytest.approx((A0 + 0.1) / (1 + A0 * 0.05), abs=0.015)
    assert (b["step"], b["t"], b["dt"]) == (a["step"], a["t"], a["dt"])
    assert b["attrs"]["reseed_amplitude"] == 0.1 and b["attrs"]["reseed_mode"] == 1
    for k in ("velocity", "angular_velocity", "radius"):
        assert np.array_equal(sa[k], sb[k]), k
    for k in ("step", "last_omega_fluid"):
        assert sb[k] == sa[k]
    hw_a, hw_b = np.empty_like(sa["wall_history"]), np.empty_like(sb["wall_history"])
    hw_a[sa["slot_bead"]], hw_b[sb["slot_bead"]] = sa["wall_history"], sb["wall_history"]
    assert np.array_equal(hw_a, hw_b) and np.any(hw_a != 0)
    rho_a, rho_b = np.hypot(*sa["position"][:, :2].T), np.hypot(*sb["position"][:, :2].T)
    wall = rho_a >= cfg.tube.radius - cfg.tube.roughness - sa["radius"] * (1 + 1e-3)
    assert wall.sum() > 0.5 * len(wall)
    assert np.allclose(rho_b[wall], rho_a[wall], rtol=1e-12)
    assert np.all(rho_b <= np.maximum(rho_a, cfg.tube.radius - cfg.tube.roughness - sa["radius"]) * (1 + 1e-12))
    assert np.max(np.abs(sb["nbr_history"])) == 0.0                   # the pairs' springs dropped
    R, L = cfg.tube.radius, cfg.tube.length
    assert max_pair_overlap(sb["position"], sb["radius"], R, L) <= rec["reseed_overlap_tolerance_m"]
    assert rec["reseed_max_shift_m"] <= 0.1 / q * 1.0001 + 1e-3 * cfg.bead.radius * 10


def test_a_branch_continues_the_reseeded_state_and_records_it(tmp_path):
    """``dem-drum run CONFIG --branch-from`` accepts the seeded checkpoint: its output starts at
    the checkpoint's step with the mode the reseed reported (binned profile against bead
    positions, 0.01), records the seed in its attributes, and stays finite with the largest
    overlap of an ordinary run; on the dense default layer the relaxation gives back part of
    the imposed amplitude and the record says how much."""
    from dem_drum.analysis import mode_amplitude
    from dem_drum.dem.runner import run

    cfg, src = _layer_checkpoint(tmp_path)
    r = subprocess.run([sys.executable, "-m", "dem_drum.cli", "reseed", str(src), "--mode", "1", "--amplitude",
                        "0.08", "-o", str(tmp_path / "s.ckpt.h5"), "--json"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    import json

    rec = json.loads(r.stdout.strip().splitlines()[-1])
    A0, A1 = rec["reseed_amplitude_before"], rec["reseed_amplitude_after"]
    assert A0 < A1 < A0 + 0.08 + 0.01
    run(cfg.replace(**{"time.duration": 0.008}), tmp_path / "b.h5", branch_from=tmp_path / "s.ckpt.h5")
    with h5py.File(tmp_path / "b.h5") as f:
        assert f.attrs["branched_at_step"] == rec["reseed_step"]
        assert f.attrs["reseed_amplitude"] == pytest.approx(0.08)
        assert f.attrs["reseed_amplitude_after"] == pytest.approx(A1)
        prof = f["timeseries/profile"][()]
        ov = f["timeseries/max_overlap"][()]
        step = f["timeseries/step"][()]
    with h5py.File(tmp_path / "p.h5") as f:
        ov_parent = f["timeseries/max_overlap"][()]
    assert step[0] == rec["reseed_step"]
    q = 2 * math.pi / cfg.tube.length
    assert mode_amplitude(prof[0], cfg.tube.length, q, relative=True) == pytest.approx(A1, abs=0.01)
    assert np.all(np.isfinite(ov)) and ov.max() < 3 * ov_parent.max() + 1e-7


def test_the_coupled_water_is_carried_unchanged(tmp_path):
    """A coupled checkpoint's water (spectral state and the open fluid step's impulses) goes
    into the seeded checkpoint untouched."""
    from dem_drum.dem.runner import run

    over = {"tube.periodic": True, "tube.length": 0.003, "initial.kind": "bed", "initial.n_beads": 150,
            "fluid.model": "navier_stokes", "fluid.grid.nr": 12, "fluid.grid.ntheta": 12, "fluid.grid.nz": 6,
            "fluid.coupling.substeps": 30, "output.cadence": 0.001, "output.snapshot_cadence": 0.004,
            "output.checkpoint_cadence": 0.0035, "rotation.frequency": 3.0, "time.duration": 0.0035}
    run(load_config(None, over), tmp_path / "p.h5")
    rec = reseed_checkpoint(tmp_path / "p.ckpt.h5", tmp_path / "s.ckpt.h5", q=2 * math.pi / 0.003, amplitude=0.1)
    assert rec["reseed_mode"] == 1
    fa, fb = read_checkpoint(tmp_path / "p.ckpt.h5")["state"]["fluid"], read_checkpoint(tmp_path / "s.ckpt.h5")["state"]["fluid"]
    assert np.array_equal(fa["flow"]["uh"], fb["flow"]["uh"])
    assert np.array_equal(fa["drag_impulse"], fb["drag_impulse"])


def test_bad_input_is_one_line_and_destroys_nothing(tmp_path):
    cfg, src = _layer_checkpoint(tmp_path, **{"initial.packing_fraction": 0.5})
    before = src.read_bytes()
    out = tmp_path / "s.ckpt.h5"
    for kw, match in (({"mode": 1, "amplitude": 0.0}, "--amplitude"), ({"mode": 1, "amplitude": 1.0}, "--amplitude"),
                      ({"mode": 0, "amplitude": 0.1}, "--mode"), ({"q": 100.0, "amplitude": 0.1}, "--q"),
                      ({"amplitude": 0.1}, "--mode/--q")):
        with pytest.raises(InputError, match=match):
            reseed_checkpoint(src, out, amplitude=kw.pop("amplitude"), **kw)
        assert not out.exists()
    with pytest.raises(InputError, match="source"):
        reseed_checkpoint(src, src, mode=1, amplitude=0.1)
    with pytest.raises(InputError, match="no such checkpoint"):
        reseed_checkpoint(tmp_path / "none.ckpt.h5", out, mode=1, amplitude=0.1)
    out.write_bytes(b"keep")
    r = subprocess.run([sys.executable, "-m", "dem_drum.cli", "reseed", str(src), "--mode", "1", "--amplitude", "0.1",
                        "-o", str(out)], capture_output=True, text=True)
    assert r.returncode == 2 and "--overwrite" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert out.read_bytes() == b"keep" and src.read_bytes() == before
    from dem_drum.dem.runner import run

    closed = load_config(None, {**LAYER, "tube.periodic": False, "initial.packing_fraction": 0.5})
    run(closed, tmp_path / "c.h5")
    with pytest.raises(InputError, match="tube.periodic"):
        reseed_checkpoint(tmp_path / "c.ckpt.h5", tmp_path / "c2.ckpt.h5", mode=1, amplitude=0.1)
