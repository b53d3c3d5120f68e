"""Choosing the DEM backend for a scene: ``make_engine(cfg, n, arch, debug)``.

* ``engine: numba`` — :class:`dem_drum.dem.numba_engine.NumbaEngine`: CPU, float64; half
  neighbour list with two-colour chunks (bit-reproducible, no atomics), every step of an
  ``advance`` call in one compiled loop.  The fast path on a CPU.
* ``engine: taichi`` — :class:`dem_drum.dem.engine.Engine`: CPU or CUDA (``--arch gpu``), f32 or
  f64, full or half list.
* ``engine: auto`` (default) — numba for ``--arch cpu`` with ``precision: f64``, Taichi otherwise.

Both implement the same physics in the same order of operations (tests/test_numba_engine.py
compares them) and the same interface.
"""

from __future__ import annotations

__all__ = ["resolve_engine", "make_engine"]


def resolve_engine(cfg, arch: str = "cpu") -> str:
    """'numba' or 'taichi' for ``cfg.engine`` on ``arch``."""
    choice = cfg.engine
    if choice != "auto":
        return choice
    return "numba" if arch == "cpu" and cfg.precision == "f64" else "taichi"


def make_engine(cfg, n_beads: int, arch: str = "cpu", debug: bool = False):
    """The engine that ``cfg.engine`` and ``arch`` select (see the module docstring)."""
    if resolve_engine(cfg, arch) == "numba":
        from .numba_engine import NumbaEngine

        return NumbaEngine(cfg, n_beads, arch=arch, debug=debug)
    from .engine import Engine

    return Engine(cfg, n_beads, arch=arch, debug=debug)
