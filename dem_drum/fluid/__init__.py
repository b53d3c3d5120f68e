"""The water in the tube: the models of its motion that the DEM's kicks read through the engines'
fluid seam (:mod:`dem_drum.dem.api`).

* ``fluid.model: rigid`` — :class:`~dem_drum.fluid.rigid.RigidRotation`, solid-body rotation;
* ``fluid.model: navier_stokes`` — Navier–Stokes in the frame co-rotating with the tube
  (:class:`~dem_drum.fluid.solver.TubeFlow`), two-way coupled to the beads
  (:class:`~dem_drum.fluid.coupled.CoupledFluid`, transfer kernel :mod:`dem_drum.fluid.kernel`).

``to_lab``/``from_lab`` (:mod:`dem_drum.fluid.frames`): the lab ↔ tube transformation, stated
once; exact solutions in :mod:`dem_drum.fluid.theory`; validation runs in
:mod:`dem_drum.fluid.validation`.  The grid section of the config is
:class:`dem_drum.config.FluidGrid`.
"""

from ..config import FluidGrid  # noqa: F401
from .frames import cart_to_cyl, cyl_to_cart, from_lab, rotation_matrix, to_lab  # noqa: F401
from .rigid import RigidRotation  # noqa: F401
from .solver import TubeFlow, auto_dt, stable_dt  # noqa: F401

__all__ = ["RigidRotation", "TubeFlow", "FluidGrid", "auto_dt", "stable_dt", "to_lab", "from_lab",
           "rotation_matrix", "cyl_to_cart", "cart_to_cyl"]
