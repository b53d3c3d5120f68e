r"""The closed tube: water between two no-slip end plugs, on the periodic solver.

The water fills 0 ≤ z ≤ L between the plugs; the plugs turn with the tube, so in the tube's frame
(:mod:`.solver`) their velocity is zero.  The solver's periodic domain is extended by a solid
slab of ``plug_cells`` grid spacings, L_p = L + n_p Δz with Δz = L/n_w: the slab [L, L_p] is
both end plugs at once (its faces z = L and z = L_p ≡ 0 are the two end walls), and the water
nodes are z_n = nΔz, n = 1 … n_w − 1, strictly between the faces.

Two ways to hold the water at rest on the two faces (``forcing``, ``fluid.grid.plug_forcing``):

* ``implicit`` (the default): inside every Runge–Kutta substep, after the substep's mode solve
  gives u*, a force concentrated on the two face planes is added to the substep's momentum
  equation such that the new velocity vanishes on both faces *exactly*, u = u* + 𝒮_j(G F) with
  C F = −u*|_faces.  𝒮_j is the substep's own solve (:mod:`.modesolve`), so u stays
  divergence-free and no-slip on the side wall; per azimuthal mode m the face-to-face response
  C_m = Σ_k R_mk e^{ik(z_s′ − z_s)} (R_mk the mode (m, k)'s solution operator on the interior
  radial nodes, s, s′ the two faces) is built once per step size from 3(n_r − 1) solves of unit
  right-hand sides and stored as its pseudo-inverse (its null space — face forces that the
  pressure or the mean mode's u_r ≡ 0 absorb — moves nothing).  This is the capacitance-matrix
  (influence-matrix) form of an immersed boundary (Buzbee, Dorr, George & Golub, SIAM J. Numer.
  Anal. 8, 722 (1971); Kleiser & Schumann 1980 for the boundary conditions of a spectral
  Stokes solve): no splitting error, one extra mode solve per substep.  The solid slab's interior
  is then water sealed off by the two faces (nothing is forced there; its velocity stays small,
  docs/fluid.md §11, and its momentum is counted with the water's).
* ``direct``: after each step the velocity is set to the plugs' (zero) on the face nodes and in
  the slab, and the field is projected again onto the solver's divergence-free, no-slip space
  (:meth:`TubeFlow.set_spectral`): the direct-forcing immersed boundary of Mohd-Yusof (CTR
  Annual Research Briefs 1997) and Fadlun, Verzicco, Orlandi & Mohd-Yusof (J. Comput. Phys. 161,
  35 (2000)) applied once per step, a first-order splitting: within a step the water diffuses a
  distance ~√(νΔt) into the slab before it is stopped.

The error of the end walls is measured on the Ekman spin-up of a closed cylinder against
Greenspan & Howard (J. Fluid Mech. 17, 385 (1963)): the interior relaxes to the new rotation as
exp(−t/τ_E), τ_E = H/(2√(νΩ)) with H the distance between the end walls, to O(E^{1/2})
(:func:`ekman_spinup_time`; docs/fluid.md §11, ``scripts/fluid_validation.py closed``).  With
``direct`` the Ekman layers pump too much (+10 to +49 %); with ``implicit`` the rate does not
depend on the step.

Momentum: the face force's impulse (``implicit``: its mean mode, what enters the water's
momentum equation; ``direct``: what the masking removes) is the impulse the end plugs exerted on
the water, accumulated in :attr:`PluggedTubeFlow.plug_impulse` (axial, N s) and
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

from ..config import PLUG_FORCINGS
from ..errors import InputError
from .solver import TubeFlow, tube_flow

__all__ = ["PluggedTubeFlow", "FaceConstraint", "ekman_spinup_time", "PLUG_FORCINGS"]

#: singular values of a face response below this fraction of the largest are its null space
_NULL_RCOND = 1e-9

#: face responses kept (per implicit coefficient βΔtν: three substeps of two steps, and the
#: projection's), 56 MB each on 56 × 96 × 64
FACE_CACHE = 7


def ekman_spinup_time(height: float, nu: float, omega: float) -> float:
    """Greenspan & Howard's linear spin-up time of a closed rotating cylinder, τ_E = H/(2√(νΩ))
    [s], H the distance between the end walls [m], ν [m²/s], Ω [rad/s]."""
    return height / (2.0 * math.sqrt(nu * abs(omega)))


class FaceConstraint:
    """The implicit end walls: zero velocity on the axial planes ``planes`` (indices into the
    solver's z nodes) after every solve of :class:`~dem_drum.fluid.solver.TubeFlow` ``base``
    (module docstring).  Called as the solver's ``substep_constraint``; :attr:`impulse` holds the
    (axial, angular) momentum the face forces gave the water [N s, N m s] since the last
    :meth:`take_impulse`."""

    def __init__(self, base: TubeFlow, planes):
        self.base = base
        self.planes = np.asarray(planes, dtype=int)
        zs = base.z[self.planes]
        self._E = np.exp(1j * base.kwave[None, :] * zs[:, None])          # (P, nk): e^{ik z_s}
        self._cache = {}                                                   # c → C⁺, oldest first
        self.impulse = np.zeros(2)

    def _response(self, ops) -> np.ndarray:
        """C_m⁺ (M+1, 3P(n−1), 3P(n−1)): the pseudo-inverse of the face-to-face response of the
        solve with the operators ``ops``, from one solve per (component, interior radius)."""
        b = self.base
        n, M, nk, P = b.nr, b.M, 2 * b.K + 1, self.planes.size
        ni = n - 1
        C = np.empty((M + 1, P, 3, ni, P, 3, ni), dtype=complex)
        pair = self._E[:, None, :] * np.conj(self._E)[None, :, :]          # (P′, P, nk)
        rhs = np.zeros((3, n, M + 1, nk), dtype=complex)
        for comp in range(3):
            for i in range(ni):
                rhs[comp, i] = 1.0
                U = b._modes.solve(ops, rhs)[:, :ni]                       # (3, ni, M+1, nk)
                rhs[comp, i] = 0.0
                C[..., comp, i] = np.einsum("cimk,pqk->mpciq", U, pair)
        Cm = C.reshape(M + 1, P * 3 * ni, P * 3 * ni)
        U, sv, Vh = np.linalg.svd(Cm)
        rel = sv / sv[:, :1]
        if np.any((rel > 1e-3 * _NULL_RCOND) & (rel < 1e3 * _NULL_RCOND)):
            raise InputError("fluid.grid: the end walls' face response has no clear null space on this grid "
                             f"(singular values near {_NULL_RCOND:g} of the largest); choose another nr or nz")
        inv = np.where(rel > _NULL_RCOND, 1.0 / np.where(rel > _NULL_RCOND, sv, 1.0), 0.0)
        return np.matmul(np.conj(np.swapaxes(Vh, 1, 2)) * inv[:, None, :], np.conj(np.swapaxes(U, 1, 2)))

    def _inverse(self, ops) -> np.ndarray:
        """C⁺ for the operators ``ops``, kept for the last :data:`FACE_CACHE` implicit coefficients
        (a step halved and doubled back by the coupling finds its responses built)."""
        key = float(ops.c)
        hit = self._cache.pop(key, None)
        if hit is None:
            hit = self._response(ops)
        self._cache[key] = hit                      # the most recent last
        while len(self._cache) > FACE_CACHE:
            self._cache.pop(next(iter(self._cache)))
        return hit

    def apply(self, ops, u: np.ndarray) -> np.ndarray:
        """u + 𝒮(G F): the solution of the solve with operators ``ops`` whose right-hand side
        also holds the face force F that makes it vanish on the faces; the impulse is added."""
        b = self.base
        ni = b.nr - 1
        P = self.planes.size
        Ci = self._inverse(ops)
        v = np.einsum("cimk,pk->mpci", u[:, :ni], self._E).reshape(b.M + 1, -1)
        F = -np.einsum("mab,mb->ma", Ci, v).reshape(b.M + 1, P, 3, ni)
        F[0] = F[0].real                  # the axisymmetric part of a real force is real (round-off)
        d = np.zeros_like(u)
        d[:, :ni] = np.einsum("mpci,pk->cimk", F, np.conj(self._E))
        # the momentum equation's mean mode receives the face force's mean: ρ 2π L_p Σ w_i f_i
        vol = b.rho * 2.0 * np.pi * b.length
        w = b.radial_weights[:ni]
        self.impulse += vol * np.array([w @ d[2, :ni, 0, 0].real, (w * b.r[:ni]) @ d[1, :ni, 0, 0].real])
        return u + b._modes.solve(ops, d)

    def __call__(self, j: int, u: np.ndarray) -> np.ndarray:
        return self.apply(self.base._ops[j], u)

    def take_impulse(self) -> np.ndarray:
        out, self.impulse = self.impulse, np.zeros(2)
        return out


class PluggedTubeFlow:
    """Navier–Stokes in the closed tube (radius R, water length L between no-slip end plugs).

    ``nz`` grid spacings over the water, Δz = L/nz (nz − 1 water nodes strictly between the end
    walls), ``plug_cells`` spacings of solid slab (≥ 2; ≥ 4 with ``forcing="implicit"``),
    ``forcing`` one of :data:`PLUG_FORCINGS` (module docstring); the other arguments as
    :class:`~dem_drum.fluid.solver.TubeFlow`, which runs on the extended periodic grid
    (nz + plug_cells points over L + plug_cells·Δz) and is :attr:`base` — with ``backend="torch"``
    a :class:`~dem_drum.fluid.torchflow.TorchTubeFlow` on ``device``, the end walls applied on the
    host after each of its substeps."""

    def __init__(self, radius: float, length: float, nu: float, rho: float, nr: int, ntheta: int,
                 nz: int, dt: float, plug_cells: int = 8, omega_max: float = 0.0,
                 workers: Optional[int] = None, axis_filter: bool = True, forcing: str = "implicit",
                 advection_precision: str = "f64",
                 backend: str = "numpy", device: str = "cpu"):
        if int(nz) < 3:
            raise InputError(f"fluid.grid.nz: the closed tube needs at least 3 spacings over the water, got {nz!r}")
        if int(plug_cells) < 2:
            raise InputError(f"fluid.grid.plug_cells: must be at least 2, got {plug_cells!r}")
        if not (math.isfinite(length) and length > 0):
            raise InputError(f"fluid: length must be a positive finite number, got {length!r}")
        if forcing not in PLUG_FORCINGS:
            raise InputError(f"fluid.grid.plug_forcing: must be one of {', '.join(PLUG_FORCINGS)}, got {forcing!r}")
        if forcing == "implicit" and int(plug_cells) < 4:
            raise InputError(f"fluid.grid.plug_cells: the implicit end walls need at least 4 (a slab of one or two "
                             f"nodes disturbs the Ekman layers by 20 %, docs/fluid.md §11), got {plug_cells!r}")
        self.forcing = forcing
        self.nw, self.plug_cells = int(nz), int(plug_cells)
        dz = float(length) / self.nw
        self.base = tube_flow(radius, length + self.plug_cells * dz, nu, rho, nr, ntheta, self.nw + self.plug_cells,
                              dt, omega_max=omega_max, workers=workers, axis_filter=axis_filter,
                              advection_precision=advection_precision, backend=backend,
                              device=device)
        self.water_length = float(length)
        self._inner = slice(1, self.nw)
        keep = np.zeros(self.base.nz)
        keep[self._inner] = 1.0
        self._keep = keep            # 1 on the water nodes, 0 on the faces and in the slab
        self.plug_impulse = 0.0
        self.plug_torque_impulse = 0.0
        self._last_plug = (0.0, 0.0)
        self._faces = None
        if forcing == "implicit":
            self._faces = FaceConstraint(self.base, [0, self.nw])
            self.base.substep_constraint = self._faces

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
                   workers=workers, axis_filter=g.axis_filter, forcing=g.plug_forcing,
                   advection_precision=g.advection_precision, backend=g.backend,
                   device=g.device)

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
        if self._faces is not None:
            self._faces.take_impulse()
            b.step(omega, alpha, force=full)
            pz, lz = self._faces.take_impulse()
            self.plug_impulse += pz
            self.plug_torque_impulse += lz
        else:
            b.step(omega, alpha, force=full)
            pz, lz = self._mask()
        self._last_plug = (pz / b.dt, lz / b.dt)

    def _mask(self):
        """u ← 0 on the faces and in the slab, projected (with ``implicit``, the projection also
        holds the faces at zero exactly); returns the (axial momentum, angular momentum) the
        water received [N s, N m s] (added to the plugs' accumulators)."""
        b = self.base
        p0, l0 = b.momentum()[2], b.angular_momentum()
        u = b.velocity() * self._keep
        b.set_velocity(u)
        if self._faces is not None:
            b.uh = self._faces.apply(b._proj_ops, b.uh)
            self._faces.take_impulse()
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
