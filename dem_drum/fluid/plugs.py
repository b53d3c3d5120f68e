r"""The closed tube: water between two no-slip end plugs, on the periodic solver.

The water fills 0 ≤ z ≤ L between the plugs; the plugs turn with the tube, so in the tube's frame
(:mod:`.solver`) their velocity is zero.  The solver's periodic domain is extended by a solid
slab of ``plug_cells`` grid spacings, L_p = L + n_p Δz with Δz = L/n_w: the slab [L, L_p] is
both end plugs at once (its faces z = L and z = L_p ≡ 0 are the two end walls), and the water
nodes are z_n = nΔz, n = 1 … n_w − 1, strictly between the faces.

Each step is the periodic solver's step (:meth:`TubeFlow.step`, the forces acting on the water
nodes only), then the direct-forcing immersed boundary of the plugs (Mohd-Yusof, CTR Annual
Research Briefs 1997; Fadlun, Verzicco, Orlandi & Mohd-Yusof, J. Comput. Phys. 161, 35 (2000)):
the velocity is set to the plugs' (zero) on the face nodes and inside the slab, and the field is
projected again onto the solver's divergence-free, no-slip space (:meth:`TubeFlow.set_spectral`).
This is a first-order splitting: within a step the water diffuses a distance ~√(νΔt) into
the slab before it is stopped, and the 2/3-rule truncation of the masked field leaves a ripple
in the slab that the next step removes again.  The resulting error of the end walls is measured
on the Ekman spin-up of a closed cylinder against Greenspan & Howard (J. Fluid Mech. 17, 385
(1963)): the interior relaxes to the new rotation as exp(−t/τ_E), τ_E = H/(2√(νΩ)) with H the
distance between the end walls, to O(E^{1/2}) (:func:`ekman_spinup_time`; docs/fluid.md §11,
``scripts/fluid_validation.py closed``).

Momentum: what the masking removes is the impulse the end plugs exerted on the water,
accumulated in :attr:`PluggedTubeFlow.plug_impulse` (axial, N s) and
:attr:`PluggedTubeFlow.plug_torque_impulse` (about the axis, N m s), so that with the side wall's
(:meth:`TubeFlow.wall_shear_force`) the water's axial momentum and angular momentum balance.

The object presents the solver's interface over the water nodes only (``z``, ``nz``,
``velocity``, ``step``'s force), so that the coupling (:mod:`.coupled`) and the output see the
water and nothing of the slab.  SI units.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

from ..errors import InputError
from .solver import TubeFlow

__all__ = ["PluggedTubeFlow", "ekman_spinup_time"]


def ekman_spinup_time(height: float, nu: float, omega: float) -> float:
    """Greenspan & Howard's linear spin-up time of a closed rotating cylinder, τ_E = H/(2√(νΩ))
    [s], H the distance between the end walls [m], ν [m²/s], Ω [rad/s]."""
    return height / (2.0 * math.sqrt(nu * abs(omega)))


class PluggedTubeFlow:
    """Navier–Stokes in the closed tube (radius R, water length L between no-slip end plugs).

    ``nz`` grid spacings over the water, Δz = L/nz (nz − 1 water nodes strictly between the end
    walls), ``plug_cells`` spacings of solid slab (≥ 2); the other arguments as
    :class:`~dem_drum.fluid.solver.TubeFlow`, which runs on the extended periodic grid
    (nz + plug_cells points over L + plug_cells·Δz) and is :attr:`base`."""

    def __init__(self, radius: float, length: float, nu: float, rho: float, nr: int, ntheta: int,
                 nz: int, dt: float, plug_cells: int = 8, omega_max: float = 0.0,
                 workers: Optional[int] = None, axis_filter: bool = True):
        if int(nz) < 3:
            raise InputError(f"fluid.grid.nz: the closed tube needs at least 3 spacings over the water, got {nz!r}")
        if int(plug_cells) < 2:
            raise InputError(f"fluid.grid.plug_cells: must be at least 2, got {plug_cells!r}")
        if not (math.isfinite(length) and length > 0):
            raise InputError(f"fluid: length must be a positive finite number, got {length!r}")
        self.nw, self.plug_cells = int(nz), int(plug_cells)
        dz = float(length) / self.nw
        self.base = TubeFlow(radius, length + self.plug_cells * dz, nu, rho, nr, ntheta, self.nw + self.plug_cells,
                             dt, omega_max=omega_max, workers=workers, axis_filter=axis_filter)
        self.water_length = float(length)
        self._inner = slice(1, self.nw)
        keep = np.zeros(self.base.nz)
        keep[self._inner] = 1.0
        self._keep = keep            # 1 on the water nodes, 0 on the faces and in the slab
        self.plug_impulse = 0.0
        self.plug_torque_impulse = 0.0
        self._last_plug = (0.0, 0.0)

    # the solver's interface over the water nodes --------------------------------------------------
    @classmethod
    def from_config(cls, cfg, omega_max: Optional[float] = None, u_ref: Optional[float] = None,
                    workers: Optional[int] = None, dt: Optional[float] = None) -> "PluggedTubeFlow":
        """From a config with ``tube.periodic: false`` (``fluid.grid.nz`` spacings over the water,
        ``fluid.grid.plug_cells``), the step of :meth:`TubeFlow.config_dt` unless ``dt`` is given."""
        g = cfg.fluid.grid
        dt0, om = TubeFlow.config_dt(cfg, omega_max, u_ref)
        return cls(cfg.tube.radius, cfg.tube.length, cfg.fluid.viscosity / cfg.fluid.density, cfg.fluid.density,
                   g.nr, g.ntheta, g.nz, dt0 if dt is None else dt, plug_cells=g.plug_cells, omega_max=om,
                   workers=workers, axis_filter=g.axis_filter)

    def __getattr__(self, name):
        # radius, nu, rho, r, theta, nr, ntheta, M, K, dt, time, nstep, last_lambda, radial_weights …
        if name == "base":
            raise AttributeError(name)
        return getattr(self.base, name)

    @property
    def z(self) -> np.ndarray:
        """Axial positions of the water nodes (nz − 1,) [m], strictly between 0 and L."""
        return self.base.z[self._inner]

    @property
    def nz(self) -> int:
        return self.nw - 1

    @property
    def length(self) -> float:
        return self.water_length

    def velocity(self) -> np.ndarray:
        """(u_r, u_θ, u_z) [m/s] on the water nodes, (3, nr, ntheta, nz − 1)."""
        return self.base.velocity()[..., self._inner]

    def set_velocity(self, u: np.ndarray) -> None:
        """Set the water's velocity (3, nr, ntheta, nz − 1); zero on the faces and in the slab,
        then projected as :meth:`TubeFlow.set_velocity`."""
        u = np.asarray(u, dtype=float)
        b = self.base
        if u.shape != (3, b.nr, b.ntheta, self.nz):
            raise InputError(f"fluid velocity must have shape {(3, b.nr, b.ntheta, self.nz)}, got {u.shape}")
        full = np.zeros((3, b.nr, b.ntheta, b.nz))
        full[..., self._inner] = u
        b.set_velocity(full)
        self._mask()

    def set_spectral(self, uh: np.ndarray, project: bool = True) -> None:
        self.base.set_spectral(uh, project=project)
        self._mask()

    def step(self, omega: float, alpha: float = 0.0, force: Optional[np.ndarray] = None) -> None:
        """One Δt (as :meth:`TubeFlow.step`) with the body force [m/s²] on the water nodes
        (3, nr, ntheta, nz − 1), then the end plugs (module docstring)."""
        full = None
        b = self.base
        if force is not None:
            force = np.asarray(force, dtype=float)
            if force.shape != (3, b.nr, b.ntheta, self.nz):
                raise InputError(f"fluid force must have shape {(3, b.nr, b.ntheta, self.nz)}, got {force.shape}")
            full = np.zeros((3, b.nr, b.ntheta, b.nz))
            full[..., self._inner] = force
        b.step(omega, alpha, force=full)
        pz, lz = self._mask()
        self._last_plug = (pz / b.dt, lz / b.dt)

    def _mask(self):
        """u ← 0 on the faces and in the slab, projected; returns the (axial momentum, angular
        momentum) the water received [N s, N m s] (added to the plugs' accumulators)."""
        b = self.base
        p0, l0 = b.momentum()[2], b.angular_momentum()
        u = b.velocity() * self._keep
        b.set_velocity(u)
        dp, dl = b.momentum()[2] - p0, b.angular_momentum() - l0
        self.plug_impulse += dp
        self.plug_torque_impulse += dl
        return dp, dl

    def plug_force(self):
        """(F_z [N], T_z [N m]) the end plugs exerted on the water, averaged over the last step."""
        return self._last_plug

    def change_dt(self, dt: float) -> None:
        self.base.change_dt(dt)

    def get_state(self) -> dict:
        st = self.base.get_state()
        st["plugs"] = np.array([self.water_length, self.nw, self.plug_cells, self.plug_impulse, self.plug_torque_impulse,
                                self._last_plug[0], self._last_plug[1]])
        return st

    def set_state(self, d: dict) -> None:
        if "plugs" not in d:
            raise InputError("fluid state was saved without end plugs (a periodic section)")
        p = np.asarray(d["plugs"], dtype=float)
        if not np.array_equal(p[:3], [self.water_length, self.nw, self.plug_cells]):
            raise InputError("fluid state was saved with another tube length or plug grid")
        self.base.set_state({k: v for k, v in d.items() if k != "plugs"})
        self.plug_impulse, self.plug_torque_impulse = float(p[3]), float(p[4])
        self._last_plug = (float(p[5]), float(p[6]))
