r"""How much of a periodic section's mean lead survives between end walls (SI units).

Why
---
In a coupled run the beads lifted past the top of the tube drive the water ahead of the wall: a
mean azimuthal flow U(r) relative to rigid rotation (docs/fluid.md §12.1). In a periodic section
only the side wall holds it back, and the core settles on the viscous time R²/(j₁,₁²ν)
(:func:`dem_drum.fluid.theory.viscous_spinup_time`, 9.6 s in the seed's tube). The seed's tube is
closed: its end plugs turn with it, and their Ekman layers pull the interior back towards the
tube's rotation at the rate 2√(νΩ)/H (Greenspan & Howard, J. Fluid Mech. 17, 385 (1963);
:func:`dem_drum.fluid.plugs.ekman_spinup_time`), H the distance between them: 0.024 s⁻¹ for the
seed's 400 mm at 3.75 Hz against the side wall's ≈ 0.105 s⁻¹. Adding the two rates suggests that
the closed tube keeps k_s/(k_s + 2√(νΩ)/H) of the periodic lead; this module computes it instead.

What is computed
----------------
:func:`end_wall_lead`: the water alone (no beads), at rest in the tube's frame at t = 0, under the
steady axisymmetric body force that holds U(r) in the periodic tube,
f_θ(r) = −ν(∂_r² + ∂_r/r − 1/r²)U (the solver's own discrete operator, as in
:func:`dem_drum.fluid.response.forced_response` with ``mean_flow``; U is then an exact steady
state of the periodic scheme), the same force at every z.  Periodic (``length=None``) or between
the closed tube's no-slip end plugs (:class:`~dem_drum.fluid.plugs.PluggedTubeFlow`, implicit end
walls) a distance ``length`` apart.  It records, every ``sample`` seconds, the lead ū_θ/(Ωr) at the
radial node nearest ``core``·R, averaged over θ and over the water's length and at mid-length,
and at the end the z-mean lead profile.  Assumptions: the beads' drive is held at the periodic
section's (in a closed tube a smaller lead may lift more beads and drive more); the linear,
axisymmetric problem (the force is weak: the lead is a few per cent); the end-wall Ekman layers
need Δz ≤ δ/2, δ = √(ν/Ω) (docs/fluid.md §11), which sets the grid: ``nz`` from
``dz_over_delta``.
"""

from __future__ import annotations

import math
import time
from typing import Optional

import numpy as np

from .plugs import PluggedTubeFlow, ekman_spinup_time
from .solver import tube_flow
from .theory import viscous_spinup_time

__all__ = ["holding_force", "end_wall_lead"]


def holding_force(radius: float, nu: float, rho: float, nr: int, r, U) -> tuple:
    """(U_nodes, f_θ) on the solver's radial nodes for ``nr`` radii: the flow U(r) [m/s] as the
    solver holds it (interpolated onto the nodes, zero at the wall) and the azimuthal body force
    [m/s²] that holds it steady in a periodic tube, −ν𝓛U with the solver's discrete operator."""
    from .response import _hold_mean_flow

    probe = tube_flow(radius, 1.0, nu, rho, nr, 8, 4, 1e-3, workers=1)
    f = _hold_mean_flow(probe, r, U)
    return probe.uh[1, :, 0, 0].real.copy(), f


def end_wall_lead(radius: float, nu: float, rho: float, frequency: float, r, U, *, length: Optional[float] = None,
                  nr: int = 24, ntheta: int = 8, dz_over_delta: float = 0.5, nz: Optional[int] = None,
                  dt: float = 0.01, duration: float = 40.0, sample: float = 0.5, core: float = 0.5,
                  shell: float = 0.9, plug_cells: int = 8) -> dict:
    """The lead of the water under the force holding U(r) (module text), periodic (``length``
    None: a section of 4 spacings, the problem being z-independent) or closed between end walls
    ``length`` apart [m].  Returns a JSON-ready dict: ``t_s`` and ``core_lead`` (the θ- and z-mean
    ū_θ/(Ωr) at ``core_radius_m``) and ``core_lead_mid`` (at mid-length) per sample,
    ``final_profile`` (the z-mean ū_θ/(Ωr) per radial node ``r_m`` at the end), ``target_profile``
    (U/(Ωr) on the nodes: the periodic steady state), ``ratio`` (final core lead over the target's;
    ``ratio_mid`` at mid-length), ``shell_ratio`` (the same at the node nearest ``shell``·R, beside
    the layer, where the lifted beads fly),
    ``rate_estimate`` (the additive-rate guess k_s/(k_s + 2√(νΩ)/H), k_s = 1/viscous_spinup_time),
    the torques on the water over the last step [N m] (``torque_force_n_m`` ρ∫r f_θ dV, the side
    wall's and the end walls'; their sum is the rate of change of the water's angular momentum,
    ``torque_residual`` it over the force's, → 0 as the water settles) and ``end_wall_share`` (the
    part of the force's torque the end walls take), the grid, step and ``wall_s``."""
    if not (radius > 0 and nu > 0 and rho > 0 and frequency > 0 and duration > 0 and dt > 0):
        raise ValueError("end_wall_lead: radius, nu, rho, frequency, duration and dt must be > 0")
    omega = 2.0 * math.pi * frequency
    target, f_theta = holding_force(radius, nu, rho, nr, r, U)      # U on the nodes, the periodic steady state
    delta = math.sqrt(nu / omega)
    if length is None:
        n_z = 4
        fl = tube_flow(radius, 4 * delta, nu, rho, nr, ntheta, n_z, dt, omega_max=omega, workers=1)
        shape = (3, fl.nr, fl.ntheta, fl.nz)
    else:
        if not length > 0:
            raise ValueError(f"end_wall_lead: length must be > 0, got {length!r}")
        n_z = int(nz) if nz is not None else int(math.ceil(length / (dz_over_delta * delta)))
        fl = PluggedTubeFlow(radius, length, nu, rho, nr, ntheta, n_z, dt, plug_cells=plug_cells, omega_max=omega,
                             workers=1)
        shape = (3, fl.nr, fl.ntheta, fl.nz)
    force = np.zeros(shape)
    force[1] = f_theta[:, None, None]
    j = int(np.argmin(np.abs(fl.r - core * radius)))
    js = int(np.argmin(np.abs(fl.r - shell * radius)))
    every = max(1, int(round(sample / dt)))
    n = max(1, int(round(duration / dt)))
    ts, lead, mid = [0.0], [0.0], [0.0]
    t0 = time.perf_counter()
    for s in range(1, n + 1):
        fl.step(omega, 0.0, force)
        if s % every == 0 or s == n:
            ut = fl.velocity()[1].mean(axis=1)            # (nr, nz): θ-mean
            ts.append(s * dt)
            lead.append(float(ut[j].mean() / (omega * fl.r[j])))
            mid.append(float(ut[j, ut.shape[1] // 2] / (omega * fl.r[j])))
            if not np.isfinite(lead[-1]):
                raise FloatingPointError("end_wall_lead: the water's velocity became non-finite")
    wall = time.perf_counter() - t0
    # the torques on the water over the last step [N m]: the force's (on the fl.nz water nodes,
    # one spacing each: the closed tube's nz − 1 nodes lie strictly between its nz spacings' ends),
    # the side wall's, the end walls'
    dz = fl.length / (fl.nz if length is None else fl.nz + 1)
    t_force = float(rho * 2.0 * math.pi * dz * fl.nz * ((fl._wr * fl.r) @ f_theta))
    t_side = float(fl.wall_shear_force()[1])
    t_ends = float(fl.plug_force()[1]) if length is not None else 0.0
    ut = fl.velocity()[1].mean(axis=1).mean(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        prof = np.where(fl.r > 0, ut / (omega * fl.r), 0.0)
        tprof = np.where(fl.r > 0, target / (omega * fl.r), 0.0)
    k_s = 1.0 / viscous_spinup_time(radius, nu)
    k_e = 0.0 if length is None else 1.0 / ekman_spinup_time(length, nu, omega)
    return {"length_m": length, "closed": length is not None, "frequency_hz": frequency, "radius_m": radius,
            "nu_m2_s": nu, "core_radius_m": float(fl.r[j]), "t_s": ts, "core_lead": lead, "core_lead_mid": mid,
            "r_m": fl.r.tolist(), "final_profile": prof.tolist(), "target_profile": tprof.tolist(),
            "ratio": lead[-1] / float(tprof[j]) if tprof[j] != 0 else None,
            "ratio_mid": mid[-1] / float(tprof[j]) if tprof[j] != 0 else None,
            "shell_radius_m": float(fl.r[js]), "shell_ratio": float(prof[js] / tprof[js]) if tprof[js] != 0 else None,
            "rate_estimate": k_s / (k_s + k_e), "ekman_rate_per_s": k_e, "side_wall_rate_per_s": k_s,
            "torque_force_n_m": t_force, "torque_side_wall_n_m": t_side, "torque_end_walls_n_m": t_ends,
            "end_wall_share": -t_ends / t_force if t_force != 0 else None,
            "torque_residual": (t_force + t_side + t_ends) / t_force if t_force != 0 else None,
            "grid": [nr, ntheta, n_z], "dz_m": (length / n_z if length is not None else None), "delta_m": delta,
            "dt_s": dt, "steps": n, "wall_s": wall}
