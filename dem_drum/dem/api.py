r"""The DEM engines' interface, and the helpers both engines share.

Two engines implement :class:`DemEngine`: :class:`dem_drum.dem.numba_engine.NumbaEngine` (CPU,
float64, the default) and :class:`dem_drum.dem.engine.Engine` (Taichi: CUDA or f32);
:func:`dem_drum.dem.factory.make_engine` picks one.  The run loop
(:mod:`dem_drum.dem.runner`), the protocols and the tests use nothing else of an engine.

The fluid enters through one narrow seam, the arguments of :meth:`DemEngine.advance`:

* ``omega_fluid[s]`` — the angular velocity ω_f of the fluid's solid-body rotation during step
  s; the fluid's velocity at a bead is v_f(x) = ω_f ẑ × x + u(x), with
* ``fluid_velocity`` — optional (N, 3) array, u at each bead [m/s] in the lab frame and in the
  original bead order: the fluid's velocity beyond that rotation, held over the ``advance`` call
  (a coupled fluid hands it over once per fluid step).  ``None``: u = 0 (rigid rotation; the
  engines then read no per-bead fluid array at all);
* ``drag_impulse`` — optional (N, 3) float64 array, original bead order: each bead's drag
  impulse ∫ c (v_f − v) dt over the call [N·s] is *added* to it — exactly what the exponential
  kicks applied (Brenner's factor, Schiller–Naumann included), computed per half kick h as
  m*(v(h) − v(0)) − F h with F the non-drag force and m* the inertia (bead mass + added mass),
  which is the exact solution's drag integral.  A two-way coupling hands the negated impulse to
  the fluid, so momentum is exchanged exactly (to round-off);
* ``drag_resistance`` — optional (N,) array β ≥ 0, original bead order: an extra resistance of
  each bead in units of its Stokes drag, held over the call: the drag coefficient becomes
  c = 6πηr(λ(x) + β) (λ Brenner's factor, recomputed at every step; Schiller–Naumann's factor,
  when on, multiplies the whole).  A coupled fluid's hindered-settling correction hands it
  (:mod:`dem_drum.fluid.coupled`); ``None``: β = 0, and no array is read.

Rigid rotation with the tube (or relaxing towards it) is :class:`dem_drum.fluid.rigid.RigidRotation`:
it supplies ``omega_fluid`` and leaves both arrays ``None``.
"""

from __future__ import annotations

import math
from typing import Optional, Protocol, runtime_checkable

import numpy as np

from ..errors import DemDrumError, UnstableError

__all__ = ["DemEngine", "STATE_KEYS", "checked_state", "checked_omegas", "checked_exchange", "left_tube_error",
           "nonfinite_error", "observables_of", "check_inside"]

#: keys of ``get_state()``; the first four are all ``set_state`` needs
STATE_KEYS = ("position", "velocity", "angular_velocity", "radius",
              "slot_bead", "force", "torque", "wall_history", "plug_history",
              "nbr_count", "nbr_index", "nbr_history", "x_ref",
              "rebuilds", "frame_angle", "rebuild_flag", "step", "last_omega_fluid", "dt")


@runtime_checkable
class DemEngine(Protocol):
    """What every DEM engine offers (SI units; arrays in the original bead order).

    Attributes: ``n`` (beads), ``dt`` [s] (chosen by :func:`dem_drum.dem.timestep.choose_dt`),
    ``step`` (steps taken), ``arch`` ('cpu' or 'gpu'), ``cfg`` (the scene)."""

    n: int
    dt: float
    arch: str

    @property
    def step(self) -> int: ...

    def set_state(self, state: dict) -> None:
        """Start from ``position``, ``velocity``, ``angular_velocity`` (N, 3) and ``radius``
        (N,), or continue bit-identically from a full state of :meth:`get_state`."""

    def get_state(self) -> dict:
        """The full state (:data:`STATE_KEYS` and the engine's own keys) as numpy arrays."""

    def advance(self, omega_wall, omega_fluid, fluid_velocity: Optional[np.ndarray] = None,
                drag_impulse: Optional[np.ndarray] = None, drag_resistance: Optional[np.ndarray] = None) -> None:
        """len(omega_wall) steps of ``dt``: ``omega_wall[s]``, ``omega_fluid[s]`` [rad/s] during
        step s; the fluid seam as in the module docstring."""

    def observables(self, omega_wall: Optional[float] = None) -> dict:
        """kinetic_energy, translational_energy [J], max_overlap [m], contact_count,
        wall_contact_count, mean_wall_gap [m] (:func:`observables_of`)."""

    def positions(self) -> np.ndarray:
        """(N, 3) positions [m]."""

    def check_finite(self) -> None:
        """UnstableError if any position or velocity is not finite."""

    def bytes_per_bead(self) -> float:
        """Memory per bead [bytes]."""

    def close(self) -> None:
        """Release the engine's memory."""


def checked_exchange(n: int, fluid_velocity, drag_impulse, drag_resistance=None):
    """The fluid seam's arrays of ``advance`` (module docstring) as C-contiguous float64 arrays
    ((N, 3), (N, 3), (N,)) or None; a one-line DemDrumError for a wrong shape, dtype, a
    non-finite velocity or a resistance that is negative or not finite.  ``drag_impulse`` must
    be the caller's own float64 array (it is written in place).  Returns (u, j, β)."""
    u = None
    if fluid_velocity is not None:
        u = np.ascontiguousarray(fluid_velocity, dtype=np.float64)
        if u.shape != (n, 3):
            raise DemDrumError(f"advance: fluid_velocity has shape {u.shape}, expected {(n, 3)}")
        if not np.all(np.isfinite(u)):
            raise DemDrumError("advance: fluid_velocity has non-finite values")
    j = None
    if drag_impulse is not None:
        j = drag_impulse
        if not (isinstance(j, np.ndarray) and j.dtype == np.float64 and j.shape == (n, 3) and j.flags.c_contiguous):
            raise DemDrumError(f"advance: drag_impulse must be a C-contiguous float64 array of shape {(n, 3)}")
    if drag_resistance is None:
        return u, j, None
    b = np.ascontiguousarray(drag_resistance, dtype=np.float64)
    if b.shape != (n,):
        raise DemDrumError(f"advance: drag_resistance has shape {b.shape}, expected {(n,)}")
    if not np.all(np.isfinite(b) & (b >= 0.0)):
        raise DemDrumError("advance: drag_resistance must be finite and >= 0")
    return u, j, b


def checked_state(state: dict, n: int):
    """The four public arrays of a state as float64 (``position``, ``velocity``,
    ``angular_velocity`` (n,3), ``radius`` (n,)), whether it is a full state (has ``slot_bead``)
    and its slot → bead map; a one-line DemDrumError for a missing key, a wrong shape, a
    non-finite value, a non-positive radius or a slot map that is not a permutation.  (Both
    engines' ``set_state``.)"""
    arrs = {}
    for key, shape in (("position", (n, 3)), ("velocity", (n, 3)), ("angular_velocity", (n, 3)), ("radius", (n,))):
        if key not in state:
            raise DemDrumError(f"set_state: missing '{key}'")
        a = np.asarray(state[key], dtype=np.float64)
        if a.shape != shape:
            raise DemDrumError(f"set_state: '{key}' has shape {a.shape}, expected {shape}")
        if not np.all(np.isfinite(a)):
            raise DemDrumError(f"set_state: '{key}' has non-finite values")
        arrs[key] = a
    if np.any(arrs["radius"] <= 0):
        raise DemDrumError("set_state: radii must be positive")
    full = "slot_bead" in state
    slot = np.asarray(state["slot_bead"], dtype=np.int64) if full else np.arange(n)
    if full and (slot.shape != (n,) or not np.array_equal(np.sort(slot), np.arange(n))):
        raise DemDrumError("set_state: 'slot_bead' is not a permutation of the beads")
    return arrs, full, slot


def checked_omegas(omega_wall, omega_fluid):
    """The per-step angular velocities of ``advance`` as contiguous float64 arrays; a one-line
    DemDrumError when their lengths differ or a value is not finite.  (Both engines.)"""
    ow = np.ascontiguousarray(omega_wall, dtype=np.float64).reshape(-1)
    of = np.ascontiguousarray(omega_fluid, dtype=np.float64).reshape(-1)
    if ow.shape != of.shape:
        raise DemDrumError(f"advance: omega_wall and omega_fluid differ in length ({ow.size} vs {of.size})")
    if not (np.all(np.isfinite(ow)) and np.all(np.isfinite(of))):
        raise DemDrumError("advance: non-finite angular velocity")
    return ow, of


def left_tube_error(bead: int, step: int, x) -> UnstableError:
    """Debug mode: bead ``bead`` is outside the tube after ``step``."""
    return UnstableError(
        f"bead {bead} left the tube at step {step} (x = ({x[0]:.4g}, {x[1]:.4g}, {x[2]:.4g}) m): "
        f"reduce time.dt or raise contact.stiffness")


def nonfinite_error(bead: int, step: int) -> UnstableError:
    return UnstableError(
        f"non-finite state of bead {bead} at step {step}: the integration blew up; "
        f"use time.dt: auto (or a smaller dt) and check contact.stiffness / the initial overlaps")


def observables_of(cfg, x, v, w, r, max_overlap: float, contact_count: int) -> dict:
    """``observables()`` from slot-order arrays [SI] and the engine's overlap/contact reduction:
    kinetic_energy (translational + rotational, I = 2/5 m r²), translational_energy,
    max_overlap, contact_count, wall_contact_count, mean_wall_gap ⟨R − |x_⊥| − r⟩."""
    m = cfg.bead.density * 4.0 / 3.0 * math.pi * r ** 3
    et = 0.5 * float(np.sum(m * np.sum(v * v, axis=1)))
    er = 0.5 * float(np.sum(0.4 * m * r * r * np.sum(w * w, axis=1)))
    rho = np.hypot(x[:, 0], x[:, 1])
    gap = cfg.tube.radius - rho - r
    wall_touch = int(np.count_nonzero(r + rho - (cfg.tube.radius - cfg.tube.roughness) > 0))
    return {
        "kinetic_energy": et + er,
        "translational_energy": et,
        "max_overlap": max_overlap,
        "contact_count": contact_count,
        "wall_contact_count": wall_touch,
        "mean_wall_gap": float(gap.mean()),
    }


def check_inside(cfg, x, r, full: bool = False) -> None:
    """Refuse beads outside the tube: a starting state must lie within the wall
    (|x_⊥| + r ≤ R); a full state (a checkpoint) may hold the soft overlaps of a running
    contact, so there only a bead whose overlap with the wall exceeds its radius (centre
    beyond R) is refused.  Beyond an end plug: the centre outside [0, L]."""
    R, L = cfg.tube.radius, cfg.tube.length
    rho = np.hypot(x[:, 0], x[:, 1])
    bad = np.nonzero((rho > R) if full else (rho + r > R + 1e-12))[0]
    if bad.size:
        what = "|x_perp|" if full else "|x_perp| + r"
        val = rho[bad[0]] + (0.0 if full else r[bad[0]])
        raise DemDrumError(f"set_state: bead {int(bad[0])} lies outside the tube wall ({what} = "
                           f"{val:.6g} m > R = {R:.6g} m)")
    if not cfg.tube.periodic:
        bad = np.nonzero((x[:, 2] < 0) | (x[:, 2] > L))[0]
        if bad.size:
            raise DemDrumError(f"set_state: bead {int(bad[0])} lies beyond an end plug (z = {x[bad[0], 2]:.6g} m, L = {L:.6g} m)")
    else:
        # periodic axis: the same physical state, wrapped into [0, L)
        out = (x[:, 2] < 0) | (x[:, 2] >= L)
        if np.any(out):
            z = np.mod(x[out, 2], L)
            z[z >= L] = 0.0
            x[out, 2] = z
