"""The many-bead DEM (issue 3): Taichi soft spheres in the rotating, water-filled tube.

Modules: ``backend`` (idempotent ``ti.init``), ``laws`` (contact laws), ``terms`` (body and
fluid forces), ``neighbor`` (cell + Verlet lists), ``timestep`` (contact parameters, dt rule),
``engine`` (:class:`Engine`); the run infrastructure (schedules, initial states, HDF5 I/O,
runner) sits beside them.  Nothing here imports taichi at package import time.
"""
