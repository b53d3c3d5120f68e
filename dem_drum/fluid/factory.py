"""The fluid of a run from its config: ``make_fluid(cfg, schedule, dem_dt)``.

* ``fluid.model: rigid`` → :class:`~dem_drum.fluid.rigid.RigidRotation` (no grid, no solver);
* ``fluid.model: navier_stokes`` → :class:`~dem_drum.fluid.coupled.CoupledFluid` on a
  :class:`~dem_drum.fluid.solver.TubeFlow` (periodic section) or a
  :class:`~dem_drum.fluid.plugs.PluggedTubeFlow` (closed tube).  Sub-cycling rule: the fluid step is N DEM steps,
  N = ``fluid.coupling.substeps`` or, with ``auto``, the largest N with N·dt_DEM ≤ the fluid's
  step of ``fluid.grid`` (its CFL rule, :meth:`TubeFlow.config_dt`), at least 1; an explicit N
  whose fluid step exceeds the fluid's stability limit is refused by the solver
  (UnstableError).  The transfer kernel works on the solver's own nodes and quadrature weights.

Both objects offer ``advance(eng, step0, nsteps)``, ``step_arrays``, ``omega(t)`` and (coupled)
``get_state``/``set_state``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["make_fluid", "substeps_for", "hindered_exponent"]


def substeps_for(cfg, dem_dt: float) -> int:
    """N of the sub-cycling rule (module docstring)."""
    n = cfg.fluid.coupling.substeps
    if not isinstance(n, str):
        return int(n)
    from .solver import TubeFlow

    dt_f, _ = TubeFlow.config_dt(cfg)
    return max(1, int(math.floor(dt_f / dem_dt * (1.0 + 1e-12))))


def make_fluid(cfg, schedule, dem_dt: float):
    """The fluid object of ``cfg`` on the wall's ``schedule`` for a DEM step ``dem_dt`` [s]."""
    if cfg.fluid.model == "rigid":
        from .rigid import RigidRotation

        return RigidRotation(schedule, cfg.fluid.spinup_time)
    from .coupled import CoupledFluid
    from .kernel import TransferGrid
    from .plugs import PluggedTubeFlow
    from .solver import TubeFlow

    from threadpoolctl import threadpool_limits

    n = substeps_for(cfg, dem_dt)
    periodic = cfg.tube.periodic
    with threadpool_limits(limits=1, user_api="blas"):       # small inverses: threads only spin
        flow = (TubeFlow if periodic else PluggedTubeFlow).from_config(cfg, dt=n * dem_dt)
    c = cfg.fluid.coupling
    # the kernel's nodes: all but the wall node (held at rest by the wall, a force there would leave
    # through the wall at once); in the closed tube the water's nodes strictly between the end
    # plugs, the kernel cut at the plugs and renormalised (no momentum enters the plugs)
    grid = TransferGrid(flow.r[:-1], flow.ntheta, flow.z, cfg.tube.length, periodic, flow.radial_weights[:-1],
                        c.kernel_width, c.kernel_width_radial)
    mob = 0.0
    if c.self_correction == "stokes":
        sr = c.kernel_width if c.kernel_width_radial is None else c.kernel_width_radial
        a_k = (sr * c.kernel_width ** 2) ** (1.0 / 3.0) * math.sqrt(math.pi)
        mob = 1.0 / (6.0 * math.pi * cfg.fluid.viscosity * a_k)
    share = None
    if c.wall_lubrication == "wall" and cfg.forces.drag and cfg.forces.brenner:
        share = _stokes_share(cfg.tube.radius, cfg.tube.roughness, cfg.bead.radius)
    return CoupledFluid(flow, schedule, grid, n, cfg.fluid.density, self_mobility=mob, stokes_share=share,
                        viscosity=cfg.fluid.viscosity, hindered_exponent=hindered_exponent(cfg),
                        step_rule=c.step_rule, step_target=float(c.step_target))


def hindered_exponent(cfg):
    """Richardson–Zaki's n of the run (:mod:`.hindered`), or None when ``fluid.coupling.
    hindered_settling`` is ``none`` or the drag is off: ``fluid.coupling.hindered_exponent``, or
    n(Re_t) at the mean bead's terminal Reynolds number with the run's drag law."""
    c = cfg.fluid.coupling
    if c.hindered_settling == "none" or not cfg.forces.drag:
        return None
    if c.hindered_exponent is not None:
        return float(c.hindered_exponent)
    from .hindered import richardson_zaki_exponent, terminal_velocity

    r, rho_f, eta = cfg.bead.radius, cfg.fluid.density, cfg.fluid.viscosity
    u = terminal_velocity(r, cfg.bead.density, rho_f, eta, cfg.gravity, cfg.forces.schiller_naumann)
    return richardson_zaki_exponent(2.0 * r * rho_f * u / eta)


def _stokes_share(R: float, roughness: float, r: float):
    """x_lab (N, 3) → 1/λ(d) per bead, d = max(R − |x_⊥| − r, δ) as the engines floor it."""
    from ..brenner import brenner_factor

    def share(x):
        gap = np.maximum(R - np.hypot(x[:, 0], x[:, 1]) - r, roughness)
        return 1.0 / brenner_factor(gap, r)

    return share
