r"""The force model of a scene, resolved once from its config: what both engines compile.

:func:`force_model` turns a :class:`dem_drum.config.Config` into a frozen :class:`ForceModel` —
the contact constants (:class:`dem_drum.dem.timestep.ContactParameters`), which body and fluid
terms are on (seed eqs. 4–8: gravity less buoyancy, Stokes drag with Brenner's factor,
centrifugal buoyancy; Schiller–Naumann and added mass as options), the contact-law options, and
the material and tube constants they use (SI).  Both engines read this object and nothing else
of ``cfg.forces`` / ``cfg.contact``, so a term is switched in one place.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .timestep import ContactParameters, contact_parameters

__all__ = ["ForceModel", "force_model", "ADDED_MASS_COEFFICIENT"]

#: C_m of a sphere in an unbounded inviscid fluid (Maxey & Riley 1983)
ADDED_MASS_COEFFICIENT = 0.5


@dataclass(frozen=True)
class ForceModel:
    """The terms and constants one engine step applies (SI units)."""

    contact: ContactParameters
    #: bead–bead contacts (``forces.contacts``); an engine of one bead has none anyway
    contacts: bool
    gravity: bool
    drag: bool
    #: Brenner's wall factor on the drag (seed eqs. 6–7), only with drag
    brenner: bool
    #: λ (and the drag kick's factor) from ``dem_drum.brenner.brenner_table`` in the numba
    #: engine (relative error ≤ 2e-9); the Taichi engine evaluates the closed form
    brenner_table: bool
    centrifugal_buoyancy: bool
    #: Schiller–Naumann's finite-Re correction of the drag, only with drag
    schiller_naumann: bool
    added_mass: bool
    #: the dashpots see the velocity predicted for the end of the step (else the half-step one)
    predicted_damping: bool
    #: a tangential spring at the wall (else a purely viscous, capped wall friction)
    wall_tangential_spring: bool
    #: ζ of the Hertz wall contact: ζ, or √2 ζ as LAMMPS' wall would have it
    zeta_wall: float
    tube_radius: float
    roughness: float
    tube_length: float
    periodic: bool
    bead_density: float
    fluid_density: float
    viscosity: float
    gravity_acceleration: float
    added_mass_coefficient: float
    #: ``fluid.model``: "rigid" (solid-body rotation) or a fluid solved for
    fluid_model: str


def force_model(cfg) -> ForceModel:
    """The :class:`ForceModel` of ``cfg``."""
    F, c = cfg.forces, cfg.contact
    p = contact_parameters(cfg)
    return ForceModel(
        contact=p,
        contacts=bool(F.contacts),
        gravity=bool(F.gravity),
        drag=bool(F.drag),
        brenner=bool(F.drag and F.brenner),
        brenner_table=bool(F.drag and F.brenner and F.brenner_table),
        centrifugal_buoyancy=bool(F.centrifugal_buoyancy),
        schiller_naumann=bool(F.drag and F.schiller_naumann),
        added_mass=bool(F.added_mass),
        predicted_damping=not c.half_step_damping,
        wall_tangential_spring=bool(c.wall_tangential_spring),
        zeta_wall=p.zeta * (math.sqrt(2.0) if c.lammps_wall_damping else 1.0),
        tube_radius=cfg.tube.radius,
        roughness=cfg.tube.roughness,
        tube_length=cfg.tube.length,
        periodic=bool(cfg.tube.periodic),
        bead_density=cfg.bead.density,
        fluid_density=cfg.fluid.density,
        viscosity=cfg.fluid.viscosity,
        gravity_acceleration=cfg.gravity,
        added_mass_coefficient=ADDED_MASS_COEFFICIENT,
        fluid_model=cfg.fluid.model,
    )
