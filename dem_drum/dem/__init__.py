"""The many-bead DEM: soft spheres in the rotating, water-filled tube.

Two engines with the same physics and interface, chosen by ``factory.make_engine``:
``numba_engine`` (:class:`NumbaEngine`, the default on a CPU; its compiled loops in
``nb_kernels`` and the C loops of ``ckernel``/``csrc``) and ``engine`` (:class:`Engine`, Taichi:
CPU or CUDA, f32 or f64).  Modules: ``backend`` (idempotent ``ti.init``), ``laws`` (contact
laws), ``terms`` (body and fluid forces), ``neighbor`` (cell + Verlet lists), ``timestep``
(contact parameters, dt rule); the run infrastructure (schedules, initial states, HDF5 I/O,
runner) sits beside them.  Nothing here imports taichi at package import time.
"""
