"""The closed tube's water (dem_drum/fluid/plugs.py): rest stays at rest, an exact Stokes decay
mode between the no-slip end plugs, the momentum balance of water + side wall + plugs, and the
coupled DEM in the closed tube (momentum of beads + water + walls, exact resume)."""

import math

import numpy as np
import pytest
from scipy.special import jn_zeros

from dem_drum.config import load_config
from dem_drum.dem.numba_engine import NumbaEngine
from dem_drum.dem.schedule import RotationSchedule
from dem_drum.errors import InputError
from dem_drum.fluid.plugs import PluggedTubeFlow


@pytest.mark.parametrize("forcing", ["implicit", "direct"])
def test_water_at_rest_between_the_plugs_stays_at_rest(forcing):
    fl = PluggedTubeFlow(0.01, 0.02, 1e-6, 998.2, 12, 8, 16, 0.01, omega_max=25.0, forcing=forcing)
    for _ in range(300):
        fl.step(25.0)
    assert np.all(fl.velocity() == 0.0) and fl.plug_impulse == 0.0 and fl.plug_torque_impulse == 0.0
    assert fl.z.shape == (15,) and fl.z[0] > 0 and fl.z[-1] < 0.02 and fl.length == 0.02


@pytest.mark.parametrize("R,H,nu,nz,dt", [(0.01, 0.005, 1e-6, 48, 0.0025), (0.008, 0.004, 2e-6, 48, 0.001),
                                          (0.01, 0.01, 1e-6, 48, 0.005)])
def test_stokes_decay_mode_between_no_slip_plugs(R, H, nu, nz, dt):
    """u_θ = J₁(j₁r/R) sin(πz/H) vanishes on the side wall and on both end walls and decays in
    Stokes flow (no rotation, small amplitude) as exp(−ν(j₁²/R² + π²/H²)t) exactly.  The implicit
    end walls leave the grid's error only (+0.8, +0.4, +0.2 % at Δz = H/32, H/64, H/128,
    docs/fluid.md §11): within 1 % at Δz ≤ H/32 for any step."""
    from dem_drum.fluid.validation import closed_stokes_mode

    a = closed_stokes_mode(PluggedTubeFlow(R, H, nu, 1000.0, 16, 4, nz, dt))
    assert a["initial_amplitude_rel"] == pytest.approx(1.0, rel=2e-3)
    assert a["exact_per_s"] == pytest.approx(nu * ((jn_zeros(1, 1)[0] / R) ** 2 + (math.pi / H) ** 2), rel=1e-12)
    assert a["rate_per_s"] == pytest.approx(a["exact_per_s"], rel=0.01)
    assert a["max_divergence_1_s"] < 1e-9 * 1e-6 / (H / nz)


def test_implicit_end_walls_have_no_splitting_error():
    """With the implicit end walls the Stokes mode's rate does not depend on the step (the RK3/CN
    error of this slow mode is ~10⁻⁸): Δt and Δt/4 agree to 10⁻⁶, the direct forcing's splitting
    moves it by more than 0.1 % (a slip of ≈ 0.45√(νΔt) into the slab)."""
    from dem_drum.fluid.validation import closed_stokes_mode

    rates = {}
    for forcing in ("implicit", "direct"):
        for dt in (0.004, 0.001):
            a = closed_stokes_mode(PluggedTubeFlow(0.01, 0.005, 1e-6, 1000.0, 12, 4, 48, dt, forcing=forcing))
            rates[forcing, dt] = a["rate_per_s"] / a["exact_per_s"]
    assert rates["implicit", 0.004] == pytest.approx(rates["implicit", 0.001], rel=1e-6)
    assert abs(rates["implicit", 0.001] - 1.0) < 0.01
    assert abs(rates["direct", 0.004] / rates["direct", 0.001] - 1.0) > 1e-3


def test_ekman_spinup_of_the_closed_cylinder_against_greenspan_and_howard():
    """The linear spin-up of a closed cylinder (R = H = 10 mm, 4.0 → 4.04 Hz, E = 1.6·10⁻³): the
    interior relaxes at Greenspan & Howard's 2√(νΩ)/H, itself exact to O(E^{1/2}) ≈ 4 %.  With the
    implicit end walls, 64 spacings over H (Δz = 0.78 δ): within 4 % (measured −1.5 %), the
    same with a slab of 4 or 8 cells to 0.5 %, and the same at half the step to 10⁻³ (the
    grid converges to +5 % at Δz = δ/5, docs/fluid.md §11)."""
    from dem_drum.fluid.validation import closed

    over = {"fluid.grid.nz": 64, "fluid.grid.nr": 12}
    cfg = load_config("configs/fluid_closed.yaml", over)
    a = closed(cfg)
    b = closed(cfg.replace(**{"fluid.grid.plug_cells": 4}))
    assert a["plug_forcing"] == "implicit"
    assert abs(a["spinup_ratio"] - 1.0) < 0.04
    assert b["spinup_ratio"] == pytest.approx(a["spinup_ratio"], rel=5e-3)
    with pytest.raises(InputError, match="fluid.grid.plug_cells"):
        PluggedTubeFlow(0.01, 0.01, 1e-6, 1000.0, 8, 4, 16, 0.002, plug_cells=2)


def test_face_responses_are_kept_across_a_change_of_step():
    """A step halved and doubled back reuses the face responses it built (no rebuild), and the
    water is bit-identical to a run that built them afresh; at most FACE_CACHE are kept."""
    from dem_drum.fluid import plugs

    def go(fl, reuse):
        g = np.random.default_rng(3)
        fl.set_velocity(1e-4 * g.standard_normal((3, fl.nr, fl.ntheta, fl.nz)))
        for dt in (0.004, 0.002, 0.004, 0.001, 0.0005, 0.004):
            if not reuse:
                fl._faces._cache.clear()
            fl.change_dt(dt)
            fl.step(20.0)
        return fl

    a = go(PluggedTubeFlow(0.01, 0.01, 1e-6, 998.2, 10, 8, 16, 0.004, omega_max=20.0), True)
    b = go(PluggedTubeFlow(0.01, 0.01, 1e-6, 998.2, 10, 8, 16, 0.004, omega_max=20.0), False)
    assert np.array_equal(a.base.uh, b.base.uh) and a.plug_impulse == b.plug_impulse
    assert len(a._faces._cache) == plugs.FACE_CACHE
    built = []
    orig = a._faces._response
    a._faces._response = lambda ops: built.append(ops.c) or orig(ops)
    a.change_dt(0.0005)
    a.step(20.0)
    assert built == []                                   # the step before the last is still kept
    kept = set(a._faces._cache)
    a.change_dt(0.002)
    a.step(20.0)
    need = {float(o.c) for o in a.base._ops} - kept      # what was dropped is built again, once
    assert need and sorted(built) == sorted(need)


@pytest.mark.parametrize("forcing", ["implicit", "direct"])
def test_water_plus_side_wall_plus_plugs_balance_momentum_exactly(forcing):
    """A body force in one part of the water of a rotating closed tube: in every step the water's
    axial momentum and angular momentum change by the force's impulse plus the side wall's plus
    the plugs' (small amplitude: advection, which the discrete sums do not conserve exactly, is
    negligible), to round-off."""
    R, L, rho = 0.01, 0.012, 998.2
    fl = PluggedTubeFlow(R, L, 1e-6, rho, 14, 8, 24, 0.01, omega_max=20.0, forcing=forcing)
    nr, nt, nz = fl.nr, fl.ntheta, fl.nz
    rr, zz = np.meshgrid(fl.r, fl.z, indexing="ij")
    blob = np.exp(-((rr - 0.5 * R) ** 2 + (zz - 0.3 * L) ** 2) / (2 * 0.002 ** 2))[:, None, :] * np.ones((1, nt, 1))
    f = np.zeros((3, nr, nt, nz))
    f[1] = 1e-6 * blob
    f[2] = 2e-6 * blob
    f[:, -1] = 0.0                                       # nothing on the wall node
    vol = fl.radial_weights[:, None, None] * (2 * math.pi / nt) * (fl.z[1] - fl.z[0])
    Fz = rho * float((f[2] * vol).sum())
    Tz = rho * float((f[1] * fl.r[:, None, None] * vol).sum())
    plugs_z = plugs_t = 0.0
    for _ in range(40):
        p0, l0 = fl.momentum()[2], fl.angular_momentum()
        pp0, pt0 = fl.plug_impulse, fl.plug_torque_impulse
        fl.step(20.0, 0.0, force=f)
        dp, dl = fl.momentum()[2] - p0, fl.angular_momentum() - l0
        wz, wt = fl.wall_shear_force()
        plz, plt = fl.plug_impulse - pp0, fl.plug_torque_impulse - pt0
        assert plz == pytest.approx(fl.plug_force()[0] * fl.dt, rel=1e-12)
        assert dp == pytest.approx(fl.dt * (Fz + wz) + plz, rel=1e-9, abs=1e-9 * fl.dt * Fz)
        assert dl == pytest.approx(fl.dt * (Tz + wt) + plt, rel=1e-9, abs=1e-9 * fl.dt * Tz)
        plugs_z += plz
        plugs_t += plt
        if forcing == "implicit":                        # the faces at rest exactly, after every step
            ub = fl.base.velocity()
            assert np.abs(ub[..., [0, fl.nw]]).max() < 1e-12 * np.abs(ub).max()
    assert plugs_z < 0 and plugs_t < 0                   # the plugs hold the water back
    assert fl.max_divergence() < 1e-6


def test_the_closed_tube_configs():
    cfg = load_config(None, {"tube.periodic": False, "fluid.model": "navier_stokes", "fluid.grid.plug_cells": 4})
    assert cfg.fluid.grid.plug_cells == 4
    with pytest.raises(Exception, match="fluid.grid.plug_cells"):
        load_config(None, {"fluid.grid.plug_cells": 1})
    with pytest.raises(Exception, match="fluid.grid.plug_cells"):
        load_config(None, {"fluid.grid.plug_cells": 3})
    assert load_config(None, {"fluid.grid.plug_cells": 3, "fluid.grid.plug_forcing": "direct"}).fluid.grid.plug_cells == 3
    with pytest.raises(Exception, match="fluid.grid.plug_forcing"):
        load_config(None, {"fluid.grid.plug_forcing": "masked"})
    with pytest.raises(Exception, match="fluid.grid.nz"):
        load_config(None, {"tube.periodic": False, "fluid.model": "navier_stokes", "fluid.grid.nz": 2})
    fl = PluggedTubeFlow(0.01, 0.02, 1e-6, 998.2, 8, 8, 8, 0.01)
    with pytest.raises(InputError, match="another tube length"):
        PluggedTubeFlow(0.01, 0.03, 1e-6, 998.2, 8, 8, 8, 0.01).set_state(fl.get_state())
    with pytest.raises(InputError, match="without end plugs"):
        fl.set_state(fl.base.get_state())


def _closed_scene():
    """12 beads in the bulk of a closed 4 mm tube at 2 Hz, moving along the axis."""
    from dem_drum.fluid.factory import make_fluid

    cfg = load_config(None, {"tube.periodic": False, "tube.length": 0.004, "rotation.frequency": 2.0,
                             "forces.gravity": False, "fluid.model": "navier_stokes", "fluid.grid.nr": 16,
                             "fluid.grid.ntheta": 16, "fluid.grid.nz": 16, "fluid.coupling.substeps": 40})
    g = np.random.default_rng(2)
    n = 12
    rr = 0.006 * np.sqrt(g.uniform(0, 1, n))
    th = g.uniform(0, 2 * math.pi, n)
    x = np.column_stack([rr * np.cos(th), rr * np.sin(th), 0.0004 + 0.0003 * np.arange(n)])
    w = 4 * math.pi
    v = np.column_stack([-w * x[:, 1], w * x[:, 0], np.full(n, 0.02)])
    eng = NumbaEngine(cfg, n)
    eng.set_state(dict(position=x, velocity=v, angular_velocity=np.zeros((n, 3)), radius=np.full(n, cfg.bead.radius)))
    return cfg, eng, make_fluid(cfg, RotationSchedule.from_config(cfg.rotation), eng.dt)


def test_beads_water_side_wall_and_plugs_balance_axial_momentum():
    """Beads streaming along the axis of the closed tube, the real solver and DEM: in every fluid
    step the water's axial momentum changes by −(the beads' drag impulses less the films' share)
    plus the side wall's and the plugs' impulses, to round-off."""
    cfg, eng, fl = _closed_scene()
    from dem_drum.fluid.plugs import PluggedTubeFlow as P

    assert isinstance(fl.flow, P) and not fl.grid.periodic
    m = cfg.bead.density * 4.0 / 3.0 * math.pi * cfg.bead.radius ** 3
    for step in range(3):
        p0 = fl.flow.momentum()[2]
        b0 = m * eng.get_state()["velocity"][:, 2].sum()
        w0, q0 = fl.wall_impulse[2], fl.flow.plug_impulse
        fl.advance(eng, 40 * step, 40)
        gain = m * eng.get_state()["velocity"][:, 2].sum() - b0
        film = fl.wall_impulse[2] - w0
        dp = fl.flow.momentum()[2] - p0
        wall = fl.flow.wall_shear_force()[0] * fl.flow.dt
        plug = fl.flow.plug_impulse - q0
        assert abs(gain) > 1e-10
        assert dp - wall - plug == pytest.approx(-(gain - film), rel=1e-9, abs=1e-18)


def test_coupled_run_in_the_closed_tube_resumes_exactly(tmp_path):
    """dem-drum's run loop in the closed tube with the coupled water: stopped at a checkpoint inside
    a fluid step and resumed, bit-identical to the uninterrupted run (beads, water, plug impulse)."""
    from dem_drum.dem.io import read_checkpoint, read_output
    from dem_drum.dem.runner import run

    over = {"tube.periodic": False, "tube.length": 0.003, "rotation.frequency": 3.0, "initial.kind": "bed",
            "initial.n_beads": 150, "fluid.model": "navier_stokes", "fluid.grid.nr": 12, "fluid.grid.ntheta": 12,
            "fluid.grid.nz": 8, "fluid.grid.plug_cells": 4, "fluid.coupling.substeps": 30, "output.cadence": 0.001,
            "output.snapshot_cadence": 0.004, "output.checkpoint_cadence": 0.0035, "time.duration": 0.006}
    cfg = load_config(None, over)
    a = run(cfg, tmp_path / "a.h5")
    run(cfg.replace(**{"time.duration": 0.0035}), tmp_path / "b.h5")
    ck = read_checkpoint(tmp_path / "b.ckpt.h5")
    assert ck["step"] % 30 != 0 and "plugs" in ck["state"]["fluid"]["flow"]
    b = run(cfg, tmp_path / "b.h5", resume=True)
    ca, cb = read_checkpoint(tmp_path / "a.ckpt.h5"), read_checkpoint(b.with_name("b.ckpt.h5"))
    for k in ("position", "velocity", "angular_velocity"):
        assert np.array_equal(ca["state"][k], cb["state"][k]), k
    for k in ("uh", "plugs"):
        assert np.array_equal(ca["state"]["fluid"]["flow"][k], cb["state"]["fluid"]["flow"][k]), k
    assert np.abs(ca["state"]["fluid"]["flow"]["uh"]).max() > 0
    d = read_output(a)
    assert d["fluid_snapshots"]["velocity"].shape[-1] == 7            # the water's nodes only
    assert np.all(np.isfinite(d["fluid_series"]["kinetic_energy"])) and d["fluid_series"]["kinetic_energy"][-1] > 0
