"""The water in the tube: the models of its motion that the DEM's kicks read through the engines'
fluid seam (:mod:`dem_drum.dem.api`).

* :class:`~dem_drum.fluid.rigid.RigidRotation` — ``fluid.model: rigid``, solid-body rotation.
"""

from .rigid import RigidRotation

__all__ = ["RigidRotation"]
