"""Navier–Stokes for the water in the rotating tube, in the frame co-rotating with the tube.

``TubeFlow`` (dem_drum.fluid.solver): the solver; ``to_lab``/``from_lab`` (dem_drum.fluid.frames):
the lab ↔ tube transformation; exact solutions in dem_drum.fluid.theory; validation runs in
dem_drum.fluid.validation.  The grid section of the config is dem_drum.config.FluidGrid.
"""

from ..config import FluidGrid  # noqa: F401
from .frames import cart_to_cyl, cyl_to_cart, from_lab, rotation_matrix, to_lab  # noqa: F401
from .solver import TubeFlow, auto_dt, stable_dt  # noqa: F401

__all__ = ["TubeFlow", "FluidGrid", "auto_dt", "stable_dt", "to_lab", "from_lab", "rotation_matrix",
           "cyl_to_cart", "cart_to_cyl"]
