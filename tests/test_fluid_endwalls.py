"""The water's mean lead under the beads' steady drive, periodic and between end walls
(dem_drum.fluid.endwalls): the periodic tube settles on the run's flow in the slowest viscous
spin-up time, the closed tube keeps less of it, and the torques balance once the water settles."""

import math

import numpy as np
import pytest

from dem_drum.dispersion import relaxation_fit
from dem_drum.fluid.endwalls import end_wall_lead, holding_force
from dem_drum.fluid.theory import viscous_spinup_time

R = 0.0118625
RHO = 998.2


def lead_profile():
    """A lead like the coupled runs' (a shell a few per cent ahead, zero at the wall) [m/s]."""
    r = R * np.linspace(0.0, 1.0, 60)
    om = 2 * math.pi * 3.75
    return r, 0.025 * om * r * (1.0 - (r / R) ** 8)


@pytest.mark.parametrize("nu", [1e-5, 2e-5])
def test_periodic_water_settles_on_the_held_flow_in_the_viscous_spinup_time(nu):
    """From rest under the force that holds U: after 8.4 (16.9) slowest decay times the core's lead
    is U's within 0.1 %, the torques of the force and the side wall cancel to 1e-3 of the force's,
    and the relaxation fitted from 2τ₁ on has τ = R²/(j₁,₁²ν) within 2 % (for two viscosities)."""
    r, U = lead_profile()
    tau = viscous_spinup_time(R, nu)
    p = end_wall_lead(R, nu, RHO, 3.75, r, U, length=None, nr=16, duration=8.0, dt=0.01, sample=0.1)
    assert p["ratio"] == pytest.approx(1.0, abs=1e-3)
    assert abs(p["torque_residual"]) < 1e-3 and p["end_wall_share"] == 0.0
    t, y = np.asarray(p["t_s"]), np.asarray(p["core_lead"])
    sel = t >= 2 * tau
    f = relaxation_fit(t[sel], y[sel])
    assert f["tau_s"] == pytest.approx(tau, rel=0.02)
    un, fth = holding_force(R, nu, RHO, 16, r, U)
    assert un.shape == fth.shape == (16,) and np.all(np.isfinite(fth))


def test_end_walls_keep_less_lead_the_closer_they_are():
    """Between end walls 20 and 40 mm apart (ν = 1e-5 m²/s, Ekman depth 0.65 mm, Δz = δ/2): the
    water settles (the torques of force, side wall and end walls cancel to 1e-3 of the force's),
    the end walls take a share of the force's torque, more when they are closer, and the core keeps
    less of the periodic lead the closer they are; a length ≤ 0 is an error."""
    r, U = lead_profile()
    out = [end_wall_lead(R, 1e-5, RHO, 3.75, r, U, length=L, nr=12, ntheta=4, duration=6.0, dt=0.02)
           for L in (0.02, 0.04)]
    for c in out:
        assert abs(c["torque_residual"]) < 1e-3
        assert 0.0 < c["ratio"] < 1.0 and 0.0 < c["end_wall_share"] < 1.0
        assert c["dz_m"] <= 0.5 * c["delta_m"] * (1 + 1e-12)
    assert out[0]["ratio"] < out[1]["ratio"] and out[0]["end_wall_share"] > out[1]["end_wall_share"]
    with pytest.raises(ValueError, match="length"):
        end_wall_lead(R, 1e-5, RHO, 3.75, r, U, length=-0.01, duration=1.0)
    with pytest.raises(ValueError, match="mean_flow"):
        holding_force(R, 1e-5, RHO, 12, r[::-1], U)
