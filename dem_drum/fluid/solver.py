r"""Incompressible Navier–Stokes in a periodic section of the rotating tube, in the tube's frame.

Equations (SI)
--------------
Tube axis ẑ, tube angular velocity Ω(t) ẑ, α = dΩ/dt.  In the frame co-rotating with the tube,
u is the water's velocity *relative to rigid rotation with the tube* (rigid rotation is u = 0):

.. math::

    ∂u/∂t + (u·∇)u + 2Ω ẑ×u = −∇p/ρ + ν∇²u − α ẑ×x + f,\qquad ∇·u = 0,\qquad u(r = R) = 0,

(Greenspan, *The Theory of Rotating Fluids*, 1968, §1.2, with the Euler force −α ẑ×x of a
non-uniform rotation).  Centrifugal force −Ω ẑ×(Ω ẑ×x) and gravity are gradients and live in the
reduced pressure p (which this solver does not report).  f [m/s²] is a body force per unit mass
(the beads' reaction, later).  In cylindrical components (r, θ, z): ẑ×u = (−u_θ, u_r, 0),
ẑ×x = (0, r, 0), and

* (u·∇)u = (u·∇u_r − u_θ²/r,  u·∇u_θ + u_r u_θ/r,  u·∇u_z),  u·∇ = u_r∂_r + (u_θ/r)∂_θ + u_z∂_z;
* ∇²u = (Lu_r − u_r/r² − (2/r²)∂_θu_θ,  Lu_θ − u_θ/r² + (2/r²)∂_θu_r,  Lu_z),
  L = ∂_r² + (1/r)∂_r + (1/r²)∂_θ² + ∂_z²;
* ∇·u = ∂_r u_r + u_r/r + (1/r)∂_θ u_θ + ∂_z u_z.

The lab-frame velocity is v_lab = Ω ẑ×x_lab + Q(φ)u (φ the tube angle): :mod:`dem_drum.fluid.frames`.

Discretisation
--------------
* θ and z: Fourier, u = Σ û_{mk}(r) e^{i(mθ + kz)}, k = 2πn/L (periodic section of length L),
  real fields (m ≥ 0 stored), 2/3 rule: only |m| ≤ M = ⌊(n_θ − 1)/3⌋ and |n| ≤ K = ⌊(n_z − 1)/3⌋
  are kept, so that the quadratic products evaluated on the n_θ × n_z grid alias only into
  discarded modes (Orszag, J. Atmos. Sci. 28 (1971) 1074; Canuto et al., *Spectral Methods*, §3.2).
* r: Chebyshev collocation on [−R, R] with parity, nodes in (0, R] only (:mod:`.radial`).
* Per Fourier mode the velocity (u_r, u_θ, u_z) and the pressure are solved together ("coupled
  direct solve"): the momentum equations are collocated at the interior nodes, the no-slip
  conditions at the wall node, and ∇·u = 0 at *every* node, wall included.  The discrete velocity
  is therefore divergence-free and no-slip to round-off after every substep.  With the scaling
  u_θ = i b, u_z = i sgn(k) c the operator of mode (m, k) is real and depends on (m, |k|) only.
  It is solved exactly in factored form (:mod:`.modesolve`): u_± = u_r ∓ iu_θ decouple the
  viscous part into scalar Helmholtz operators, each diagonalised once per grid, and the
  pressure comes from its n_r × n_r Schur complement, stored inverted per substep coefficient.
  The mean mode (m, k) = (0, 0) has u_r ≡ 0 (continuity and regularity) and u_θ, u_z obey
  scalar diffusion equations (Bessel operators of order 1 and 0).
* Time: the low-storage third-order Runge–Kutta / Crank–Nicolson scheme of Spalart, Moser &
  Rogers, J. Comput. Phys. 96 (1991) 297, App. A: per substep j = 1, 2, 3

  .. math::  u^j − β_j Δt ν∇²u^j + Δt(α_j+β_j)∇p^j = u^{j−1} + α_j Δt ν∇²u^{j−1}
             + Δt(γ_j N^{j−1} + ζ_j N^{j−2}),

  α = β = (4/15, 1/15, 1/6), γ = (8/15, 5/12, 3/4), ζ = (0, −17/60, −5/12), with the explicit
  N = u×(∇×u) − 2Ω ẑ×u − α ẑ×x + f (Ω, α and f held over the step).  Viscosity is implicit
  (Crank–Nicolson, no viscous limit); the scheme is third order for the explicit terms and second
  order overall; Coriolis and advection (in rotational form, u×ω, the gradient ∇(|u|²/2) going
  into the pressure) are explicit with the imaginary-axis stability bound of
  third-order Runge–Kutta |λΔt| ≤ √3.

Time-step rule (:func:`stable_dt`, :func:`auto_dt`)
--------------------------------------------------
The explicit operator's largest imaginary eigenvalue is bounded by λ = 2|Ω| + λ_adv with
λ_adv = max over the grid of |u_r|/h_r + |u_θ| m_r + |u_z| k_z (h_r: the distance from a node to
its nearest radial neighbour, the mirror node at −r included; m_r = M/r and k_z = 2πK/L, the
largest retained modes, capped where the implicit viscosity damps the modes faster than the
explicit part can destabilise them: :func:`advective_wavenumbers`; with the axis filter the
advective term keeps near the axis only m ≤ 4Mr/R, :func:`axis_modes`, and m_r counts only
those).  Stable: λΔt ≤ √3.  ``auto_dt``
gives Δt = cfl·√3/(2|Ω|_max + u_ref(2M/R + 2πK/L)) for flows with relative speed ≤ u_ref
(azimuthal speed ≤ u_ref at mid-radius).  A Δt above √3/(2|Ω|) is refused at construction, and
every step checks λΔt ≤ √3 on the actual field: either raises :class:`UnstableError`.
"""

from __future__ import annotations

import math
from typing import Optional

import numba as nb
import numpy as np
import scipy.fft as sfft

from ..config import ADVECTION_PRECISIONS
from ..errors import InputError, StepLimitError, UnstableError
from .modesolve import ModeOperators, ModeSolver
from .radial import half_grid, radial_weights

__all__ = ["TubeFlow", "tube_flow", "stable_dt", "auto_dt", "advective_wavenumbers", "RK3_SQRT3"]

#: imaginary-axis stability bound of 3-stage third-order Runge–Kutta
RK3_SQRT3 = math.sqrt(3.0)

_ALPHA = (4.0 / 15.0, 1.0 / 15.0, 1.0 / 6.0)
_BETA = _ALPHA
_GAMMA = (8.0 / 15.0, 5.0 / 12.0, 3.0 / 4.0)
_ZETA = (0.0, -17.0 / 60.0, -5.0 / 12.0)


_JIT = dict(cache=True, fastmath=False, error_model="numpy", boundscheck=False)


@nb.njit(**_JIT)
def _cross_lambda(U, W, hr, mr, kz, check, nl):
    """nl = u × ω on the grid from U = (u_r, u_θ, u_z) and W = (ω_r, ω_θ, ω_z), each
    (3, nr, ntheta, nz), and,
    when ``check``, the advective rate λ_adv = max |u_r|/h_r + |u_θ| m_r + |u_z| k_z (returned;
    NaN if any velocity is not finite, 0 when not ``check``), with the azimuthal and axial
    wavenumbers per node ``mr`` (nr,) and ``kz`` of :func:`advective_wavenumbers`."""
    lam = 0.0
    bad = False
    for i in range(U.shape[1]):
        for l in range(U.shape[2]):
            for n in range(U.shape[3]):
                ur = U[0, i, l, n]
                ut = U[1, i, l, n]
                uz = U[2, i, l, n]
                wr = W[0, i, l, n]
                wt = W[1, i, l, n]
                wz = W[2, i, l, n]
                nl[0, i, l, n] = ut * wz - uz * wt
                nl[1, i, l, n] = uz * wr - ur * wz
                nl[2, i, l, n] = ur * wt - ut * wr
                if check:
                    v = abs(ur) / hr[i] + abs(ut) * mr[i] + abs(uz) * kz
                    if v > lam:
                        lam = v
                    elif v != v:
                        bad = True
    if bad:
        return math.nan
    return lam


@nb.njit(**_JIT)
def _first_nonzero_row(f):
    """The first radial index j at which f (C, nr, ntheta, nz) is not zero everywhere (nr when f
    is zero); reads only up to that row."""
    for j in range(f.shape[1]):
        for c in range(f.shape[0]):
            for l in range(f.shape[2]):
                for n in range(f.shape[3]):
                    if f[c, j, l, n] != 0.0:
                        return j
    return f.shape[1]


def _retained(ntheta: int, nz: int):
    return (ntheta - 1) // 3, (nz - 1) // 3


#: the explicit RK3's stable frequency |ω|Δt on a mode that the Crank–Nicolson part damps at the
#: rate μ is at least max(√3, VISCOUS_STABLE·√(μΔt)) (the scheme's amplification factor over
#: μΔt ∈ [0, 10⁶]: asymptotically 0.652√(μΔt); tests/test_fluid.py)
VISCOUS_STABLE = 0.6


#: the axis filter keeps the azimuthal modes m ≤ AXIS_FILTER_REACH·M r/R of the advective term
AXIS_FILTER_REACH = 4.0


def axis_modes(r, M: int, radius: float) -> np.ndarray:
    """The azimuthal modes that the advective term keeps at each radial node with the axis
    filter (nr,): m_f(r) = min(M, max(1, ⌈c M r/R⌉)), c = :data:`AXIS_FILTER_REACH` — arcs 2πr/m
    no finer than 1/c of the wall's resolution 2πR/M, and always the mean (m = 0) and the
    cross-axis (m = 1) modes.  It acts only inside r < R/c."""
    r = np.asarray(r, dtype=np.float64)
    mf = np.ceil(AXIS_FILTER_REACH * M * r / radius * (1.0 - 1e-12))
    return np.minimum(M, np.maximum(1, mf)).astype(np.int64)


def advective_wavenumbers(r, M: int, K: int, length: float, nu: float, dt: float,
                          m_max: Optional[np.ndarray] = None):
    """The azimuthal wavenumber per node m_r (nr,) [1/m] and the axial one k_z [1/m] of the
    advective bound λ_adv = max |u_r|/h_r + |u_θ| m_r + |u_z| k_z at the step Δt.

    Without viscosity these are M/r and 2πK/L, the largest retained modes.  But the implicit
    viscosity damps mode m at radius r at least at μ = ν(m − 1)²/r² (the vector Laplacian's
    −(m ∓ 1)²/r² on u_r ± iu_θ; νk² for the axial mode k), and the low-storage RK3/Crank–Nicolson
    step of such a mode is stable for |ω|Δt ≤ max(√3, c√(μΔt)), c = :data:`VISCOUS_STABLE`
    (its amplification factor |G(iωΔt, μΔt)| ≤ 1; frozen coefficients, like the bound itself).
    With ω = C + |u_θ|m/r (C the Coriolis and the other directions' rates, added) the worst m is
    where the two branches meet, m* = 1 + √3 r/(c√(νΔt)): modes finer than the distance the
    water diffuses in a step, √(νΔt), do not limit the step.  So m_r = min(M, m*)/r and
    k_z = min(2πK/L, √3/(c√(νΔt))).  It matters near the axis, where the arc between the θ nodes
    r·2π/n_θ is far below √(νΔt) (the pole problem of cylindrical grids: on the seed's tube with
    56 radii the innermost node lies 0.17 mm from the axis, its arc 11 µm against √(νΔt) ≈ 75 µm).
    With the axis filter the advective term holds at node r only the modes m ≤ ``m_max[r]``
    (:func:`axis_modes`), and M is replaced by them: m_r = min(m_max, m*)/r."""
    r = np.asarray(r, dtype=np.float64)
    mm = np.full(r.shape, float(M)) if m_max is None else np.asarray(m_max, dtype=np.float64)
    lv = math.sqrt(nu * dt) if nu > 0.0 and dt > 0.0 else 0.0
    if lv == 0.0:
        return mm / r, 2.0 * math.pi * K / length
    ms = 1.0 + RK3_SQRT3 * r / (VISCOUS_STABLE * lv)
    return np.minimum(mm, ms) / r, min(2.0 * math.pi * K / length, RK3_SQRT3 / (VISCOUS_STABLE * lv))


def stable_dt(omega: float, lam_adv: float = 0.0) -> float:
    """Largest stable Δt of the explicit part: √3 / (2|Ω| + λ_adv) [s]."""
    lam = 2.0 * abs(omega) + lam_adv
    return math.inf if lam == 0.0 else RK3_SQRT3 / lam


def auto_dt(radius: float, length: float, ntheta: int, nz: int, omega_max: float, u_ref: float,
            cfl: float = 0.5) -> float:
    """The documented automatic step: cfl·√3/(2|Ω|_max + u_ref(2M/R + 2πK/L))."""
    M, K = _retained(ntheta, nz)
    lam = 2.0 * abs(omega_max) + abs(u_ref) * (2.0 * M / radius + 2.0 * math.pi * K / length)
    if lam == 0.0:
        raise UnstableError("fluid.grid.dt: 'auto' needs a rotation rate or a velocity scale > 0")
    return cfl * RK3_SQRT3 / lam


def tube_flow(*args, backend: str = "numpy", device: str = "cpu", **kw) -> "TubeFlow":
    """A tube flow on ``backend`` (``fluid.grid.backend``): :class:`TubeFlow` for ``numpy``, or
    :class:`~dem_drum.fluid.torchflow.TorchTubeFlow` on ``device`` for ``torch``; the other
    arguments are :class:`TubeFlow`'s."""
    if backend == "torch":
        from .torchflow import TorchTubeFlow

        return TorchTubeFlow(*args, device=device, **kw)
    return TubeFlow(*args, **kw)


class TubeFlow:
    """Navier–Stokes solver for a periodic section (length L) of the tube (radius R).

    Parameters: ``radius`` R [m], ``length`` L [m], ``nu`` ν [m²/s], ``rho`` ρ [kg/m³],
    ``nr`` radial nodes in (0, R] (the last one the wall), ``ntheta``, ``nz`` physical grid points,
    ``dt`` [s], ``omega_max`` the largest |Ω| [rad/s] the run will see (checked against the
    Coriolis limit now; every step checks again), ``workers`` for scipy.fft, ``axis_filter``: the
    advective term u × ω keeps at radius r only the azimuthal modes of :func:`axis_modes` (the
    polar filter; docs/fluid.md §2), and the step's bound counts only those; ``advection_precision``
    ``"f64"`` or ``"f32"``: the precision in which u × ω is formed on the grid (the vorticity and the
    velocity rounded to single precision, their transforms and product in it; the result returned
    to double before the linear terms and the solve).

    Grid: ``r`` ascending with r[-1] = R (the wall, where u = 0), ``theta`` = 2πj/n_θ,
    ``z`` = Lj/n_z.  Arrays of physical values are (3, nr, ntheta, nz), components (r, θ, z).
    """

    def __init__(self, radius: float, length: float, nu: float, rho: float, nr: int, ntheta: int,
                 nz: int, dt: float, omega_max: float = 0.0, workers: Optional[int] = None,
                 axis_filter: bool = True, advection_precision: str = "f64"):
        if advection_precision not in ADVECTION_PRECISIONS:
            raise InputError(f"fluid.grid.advection_precision: must be one of {', '.join(ADVECTION_PRECISIONS)}, "
                             f"got {advection_precision!r}")
        for name, v in (("radius", radius), ("length", length), ("nu", nu), ("rho", rho), ("dt", dt)):
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"fluid: {name} must be a positive finite number, got {v!r}")
        if nr < 4 or ntheta < 4 or nz < 1:
            raise InputError(f"fluid: grid too small (nr={nr} ≥ 4, ntheta={ntheta} ≥ 4, nz={nz} ≥ 1)")
        lim = stable_dt(omega_max)
        if dt > lim:
            raise UnstableError(
                f"fluid dt = {dt:.4g} s exceeds the Coriolis stability limit √3/(2|Ω|) = {lim:.4g} s "
                f"at |Ω| = {abs(omega_max):.4g} rad/s; use a smaller dt or dt: auto")
        self.radius, self.length, self.nu, self.rho = float(radius), float(length), float(nu), float(rho)
        self.nr, self.ntheta, self.nz = int(nr), int(ntheta), int(nz)
        self.dt = float(dt)
        self.workers = workers
        self.time = 0.0
        self.nstep = 0
        self.M, self.K = _retained(self.ntheta, self.nz)
        M, K = self.M, self.K
        x, d1, d2 = half_grid(self.nr)
        R = self.radius
        self.r = R * x
        self.r[-1] = R
        self.theta = 2.0 * np.pi * np.arange(self.ntheta) / self.ntheta
        self.z = self.length * np.arange(self.nz) / self.nz
        self._D1 = {s: d1[s] / R for s in (1, -1)}
        self._D2 = {s: d2[s] / R ** 2 for s in (1, -1)}
        # the radial part of the Laplacian, ∂_r² + (1/r)∂_r, one matrix per parity
        self._Lr = {s: self._D2[s] + self._D1[s] / self.r[:, None] for s in (1, -1)}
        self._wr = radial_weights(x) * R ** 2          # Σ w g(r_i) = ∫_0^R g r dr
        self._wint = self._wr.copy()                   # the interior nodes' weights (the wall's zero)
        self._wint[-1] = 0.0
        self._wint_r = self._wint * self.r
        self.cell_volume = (self._wr[:, None, None] * (2.0 * np.pi / self.ntheta)
                            * (self.length / self.nz)) * np.ones((1, 1, 1))
        # radial spacing for the advective bound (mirror node −r_0 included)
        xr = np.concatenate([[-self.r[0]], self.r])
        gaps = np.diff(xr)
        self._hr = np.minimum(gaps, np.concatenate([gaps[1:], [np.inf]]))
        self.m = np.arange(M + 1)
        self.kn = np.concatenate([np.arange(K + 1), np.arange(-K, 0)])   # compact fft order
        self.kwave = 2.0 * np.pi * self.kn / self.length
        self.axis_filter = bool(axis_filter)
        self.advection_precision = advection_precision
        #: (complex, real) dtypes of the advective term's grid work
        self._adv_dtypes = (np.complex64, np.float32) if advection_precision == "f32" else (np.complex128, np.float64)
        self._m_keep = axis_modes(self.r, M, R) if self.axis_filter else None
        self._axis_mask = ((self.m[None, :] <= self._m_keep[:, None]).astype(float)[None, :, :, None]
                           if self.axis_filter else None)
        self.uh = np.zeros((3, self.nr, M + 1, 2 * K + 1), dtype=complex)
        self._modes = ModeSolver(self.r, self._D1, self._D2, M, K, self.length)
        self._step_operators()
        self._proj_ops = None                # the projection's operators (c = 0), built when first needed
        self._last_wall = (0.0, 0.0)
        self._lap_cache = (None, None)
        self._phys_cache = (None, None)      # (the spectral state, its physical velocity)
        #: λ_adv of the field at the start of the last step [1/s] (the advective part of the bound)
        self.last_lambda = 0.0
        #: None, or a callable (j, u) → u applied to each substep's solution (the closed tube's
        #: end walls, :class:`~dem_drum.fluid.plugs.PluggedTubeFlow`); it must keep u in the
        #: solver's divergence-free, no-slip space (a combination of the substep's own solves)
        self.substep_constraint = None

    # ------------------------------------------------------------------ construction
    @staticmethod
    def config_dt(cfg, omega_max: Optional[float] = None, u_ref: Optional[float] = None):
        """(Δt, |Ω|_max) that :meth:`from_config` uses: ``fluid.grid.dt``, or with ``auto``
        :func:`auto_dt` with |Ω|_max the schedule's largest rotation rate and u_ref =
        ``fluid.grid.velocity_scale`` (or, when 0, the largest single change of wall speed
        2π|Δf|R in the schedule — between ``rotation.frequency`` and the next level, and between
        consecutive levels —, at least 1 % of the largest wall speed).

        Why one change and not the schedule's whole range: a change Δf of the wall (over its
        ramp of a few ms) sets the water, in the tube's frame, into solid-body counter-rotation
        at 2πΔf, |u| ≤ 2πΔfR, which then relaxes towards the wall (spin-up: R²/(j₁²ν) ≈ 10 s in
        the seed's periodic section); the levels of a sweep are single steps apart, and a lag
        left over from earlier steps builds up only over many fluid steps, which the adaptive
        rule of :class:`dem_drum.fluid.coupled.CoupledFluid` (halve at 0.6 of the stability
        limit; every step checked, UnstableError above it) follows.  A sweep in steps of 0.1 Hz
        thus gets about the step of a constant run instead of one sized for the range 2.4 → 4 Hz."""
        g = cfg.fluid.grid
        rot = cfg.rotation
        fr = [rot.frequency] + ([rot.final_frequency] if rot.kind == "quench" else []) \
            + ([s[0] for s in rot.steps] if rot.kind == "steps" else [])
        om = omega_max if omega_max is not None else 2.0 * math.pi * max(abs(f) for f in fr)
        if u_ref is None:
            u_ref = g.velocity_scale
            if u_ref == 0.0:
                df = max([abs(b - a) for a, b in zip(fr[:-1], fr[1:])], default=0.0)
                u_ref = max(2.0 * math.pi * df * cfg.tube.radius, 0.01 * om * cfg.tube.radius)
        dt = g.dt if not isinstance(g.dt, str) else auto_dt(cfg.tube.radius, cfg.tube.length, g.ntheta,
                                                              g.nz, om, u_ref, g.cfl)
        return dt, om

    @classmethod
    def from_config(cls, cfg, omega_max: Optional[float] = None, u_ref: Optional[float] = None,
                    workers: Optional[int] = None, dt: Optional[float] = None) -> "TubeFlow":
        """From a :class:`dem_drum.config.Config` (``tube``, ``fluid``, ``fluid.grid``), with the
        step of :meth:`config_dt` unless ``dt`` is given; with ``fluid.grid.backend: torch`` a
        :class:`~dem_drum.fluid.torchflow.TorchTubeFlow` on ``fluid.grid.device``."""
        g = cfg.fluid.grid
        if g.backend == "torch" and cls is TubeFlow:
            from .torchflow import TorchTubeFlow

            return TorchTubeFlow.from_config(cfg, omega_max, u_ref, workers, dt)
        dt0, om = cls.config_dt(cfg, omega_max, u_ref)
        return cls(cfg.tube.radius, cfg.tube.length, cfg.fluid.viscosity / cfg.fluid.density,
                   cfg.fluid.density, g.nr, g.ntheta, g.nz, dt0 if dt is None else dt, omega_max=om,
                   workers=workers, axis_filter=g.axis_filter, advection_precision=g.advection_precision,
                   **cls._backend_options(g))

    @staticmethod
    def _backend_options(grid) -> dict:
        """The constructor's arguments from ``fluid.grid`` that only a backend has (none here)."""
        return {}

    def _parities(self, m: int):
        sv = -1 if m % 2 == 0 else 1      # u_r, u_θ: (−1)^{m+1}
        return sv, -sv                    # u_z, p: (−1)^m

    def _mode_matrices(self, m: int, qs: np.ndarray, c: float) -> np.ndarray:
        """The real (4nr)² matrices of modes (m, |k| = q) for all q in ``qs`` and implicit
        coefficient c = βΔtν (unknowns a = u_r, b = −iu_θ, c = −i sgn(k) u_z, d = (α+β)Δt p): the
        discretisation's definition, written out densely; the step solves it in factored form
        (:mod:`.modesolve`), and the tests compare the two."""
        n = self.nr
        r = self.r
        sv, sp = self._parities(m)
        I = np.eye(n)
        ir = np.diag(1.0 / r)
        ir2 = np.diag(1.0 / r ** 2)
        Lv = self._D2[sv] + ir @ self._D1[sv] - np.diag(m * m / r ** 2)
        Lp = self._D2[sp] + ir @ self._D1[sp] - np.diag(m * m / r ** 2)
        a, b, cc, d = (slice(j * n, (j + 1) * n) for j in range(4))
        base = np.zeros((4 * n, 4 * n))
        Q2 = np.zeros((4 * n, 4 * n))      # coefficient of q²
        Q1 = np.zeros((4 * n, 4 * n))      # coefficient of q
        base[a, a] = I - c * (Lv - ir2)
        base[a, b] = -c * 2.0 * m * ir2
        base[a, d] = self._D1[sp]
        base[b, b] = I - c * (Lv - ir2)
        base[b, a] = -c * 2.0 * m * ir2
        base[b, d] = m * ir
        base[cc, cc] = I - c * Lp
        base[d, a] = self._D1[sv] + ir
        base[d, b] = -m * ir
        for blk in (a, b, cc):
            Q2[blk, blk] = c * I
        Q1[cc, d] = I
        Q1[d, cc] = -I
        qs = np.asarray(qs, dtype=float)
        A = base[None] + qs[:, None, None] ** 2 * Q2[None] + qs[:, None, None] * Q1[None]
        if m == 0 and qs[0] == 0.0:
            # mean mode: u_r ≡ 0, pressure not needed: scalar diffusion of u_θ, u_z
            A0 = np.zeros((4 * n, 4 * n))
            A0[a, a] = I
            A0[b, b] = I - c * (Lv - ir2)
            A0[cc, cc] = I - c * Lp
            A0[d, d] = I
            A[0] = A0
        for j in range(3):                 # no-slip rows at the wall node
            row = j * n + n - 1
            A[:, row, :] = 0.0
            A[:, row, row] = 1.0
        return A

    # ------------------------------------------------------------------ transforms
    def _to_spec(self, f: np.ndarray) -> np.ndarray:
        """Physical (…, ntheta, nz) → compact spectral (…, M+1, 2K+1), u = Σ û e^{i(mθ+kz)}: the
        z transform is done on the retained m only."""
        F = sfft.rfft(f, axis=-2, norm="forward", workers=self.workers)[..., : self.M + 1, :]
        F = sfft.fft(F, axis=-1, norm="forward", workers=self.workers, overwrite_x=True)
        K = self.K
        out = np.empty(F.shape[:-1] + (2 * K + 1,), dtype=complex)   # the retained k by two slices
        out[..., : K + 1] = F[..., : K + 1]
        out[..., K + 1:] = F[..., self.nz - K:]
        return out

    def _to_phys(self, fh: np.ndarray) -> np.ndarray:
        """Compact spectral (…, M+1, 2K+1) → physical (…, ntheta, nz).  The z transform is done
        on the retained m only, in place in the θ-padded array that the θ transform takes whole
        (n_θ/2 + 1 rows, the modes m > M zero)."""
        K, M = self.K, self.M
        G = np.zeros(fh.shape[:-2] + (self.ntheta // 2 + 1, self.nz), dtype=np.result_type(fh.dtype, np.complex64))
        Gm = G[..., : M + 1, :]
        Gm[..., : K + 1] = fh[..., : K + 1]                         # the retained k by two slices
        Gm[..., self.nz - K:] = fh[..., K + 1:]
        H = sfft.ifft(Gm, axis=-1, norm="forward", workers=self.workers, overwrite_x=True)
        if not np.shares_memory(H, G):                             # not done in place: copy it in
            Gm[...] = H
        return sfft.irfft(G, n=self.ntheta, axis=-2, norm="forward", workers=self.workers, overwrite_x=True)

    def _force_spec(self, force: np.ndarray) -> np.ndarray:
        """The body force's spectrum: transformed on the radial nodes from the first one where it
        is not zero (the beads' reaction reaches only the nodes near them: at the wall a thin
        shell); zero inside (exactly what the transform of zeros gives)."""
        j0 = _first_nonzero_row(force)
        if j0 == 0:
            return self._to_spec(force)
        fh = np.zeros((3, self.nr, self.M + 1, 2 * self.K + 1), dtype=complex)
        if j0 < self.nr:
            fh[:, j0:] = self._to_spec(force[:, j0:])
        return fh

    def _apply_r(self, mats: dict, fh: np.ndarray, comp: int) -> np.ndarray:
        """Apply a parity-reduced real radial matrix (mats[s]) to one component's profiles
        (nr, M+1, nk); comp 0, 1 (u_r, u_θ: parity (−1)^{m+1}) or 2 (u_z, p: (−1)^m).  The
        complex profiles are multiplied as their real and imaginary parts side by side."""
        out = np.empty_like(fh)
        n = self.nr
        for par in (0, 1):
            sv = -1 if par == 0 else 1
            s = sv if comp < 2 else -sv
            blk = np.ascontiguousarray(fh[:, par::2, :])
            out[:, par::2, :] = (mats[s] @ blk.reshape(n, -1).view(np.float64)).view(complex).reshape(blk.shape)
        return out

    def _apply_r3(self, mats: dict, uh: np.ndarray) -> np.ndarray:
        """Apply a parity-reduced real radial matrix to all three components (3, nr, M+1, nk) at
        once: one product per parity, u_r and u_θ of even m sharing D[−1] with u_z of odd m (the
        complex profiles multiplied as their real and imaginary parts side by side)."""
        out = np.empty_like(uh)
        n = self.nr
        for s, vp, zp in ((-1, 0, 1), (1, 1, 0)):
            A = uh[0:2, :, vp::2, :]
            B = uh[2, :, zp::2, :]
            na = A.size // n
            X = np.concatenate([A.transpose(1, 0, 2, 3).reshape(n, -1), B.reshape(n, -1)], axis=1)
            Y = (mats[s] @ X.view(np.float64)).view(complex)
            out[0:2, :, vp::2, :] = Y[:, :na].reshape((n, 2) + A.shape[2:]).transpose(1, 0, 2, 3)
            out[2, :, zp::2, :] = Y[:, na:].reshape(B.shape)
        return out

    def _dr(self, fh: np.ndarray, comp: int) -> np.ndarray:
        """∂_r of one component's spectral profiles."""
        return self._apply_r(self._D1, fh, comp)

    # ------------------------------------------------------------------ operators
    def _laplacian(self, uh: np.ndarray) -> np.ndarray:
        r = self.r[:, None, None]
        m = self.m[None, :, None]
        k2 = (self.kwave ** 2)[None, None, :]
        out = self._apply_r3(self._Lr, uh) - (m * m / r ** 2 + k2) * uh
        ur, ut = uh[0], uh[1]
        out[0] += -ur / r ** 2 - 2j * m * ut / r ** 2
        out[1] += -ut / r ** 2 + 2j * m * ur / r ** 2
        return out

    def _divergence_spec(self, uh: np.ndarray) -> np.ndarray:
        r = self.r[:, None, None]
        im = 1j * self.m[None, :, None]
        ik = 1j * self.kwave[None, None, :]
        return self._dr(uh[0], 0) + uh[0] / r + im * uh[1] / r + ik * uh[2]

    def _explicit(self, uh: np.ndarray, omega: float, alpha: float, fh, check: bool) -> np.ndarray:
        """N = u×ω − 2Ωẑ×u − αẑ×x + f in spectral space (dealiased; ω = ∇×u).  The rotational form
        −(u·∇)u = u×ω − ∇(|u|²/2) is used and the gradient is left to the pressure.  u×ω is formed
        in the precision ``advection_precision`` (the spectra of ω (and u) stored in it, transformed,
        multiplied, transformed back) and returned to complex128 before the linear terms."""
        r = self.r[:, None, None]
        im = 1j * self.m[None, :, None]
        ik = 1j * self.kwave[None, None, :]
        dr = self._apply_r3(self._D1, uh)
        cdt, rdt = self._adv_dtypes
        # the cached double velocity only in double: in single precision u is always transformed
        # with ω, so that the result does not depend on whether it was cached (exact resume)
        U = self._phys_cache[1] if (self._phys_cache[0] is uh and rdt is np.float64) else None
        stack = np.empty((3 if U is not None else 6,) + uh.shape[1:], dtype=cdt)
        stack[0] = im * uh[2] / r - ik * uh[1]                   # ω_r = (1/r)∂_θu_z − ∂_zu_θ
        stack[1] = ik * uh[0] - dr[2]                            # ω_θ = ∂_zu_r − ∂_ru_z
        stack[2] = dr[1] + uh[1] / r - im * uh[0] / r            # ω_z = ∂_ru_θ + u_θ/r − (1/r)∂_θu_r
        if U is None:
            stack[3:6] = uh
        P = self._to_phys(stack)
        if U is None:
            U = P[3:6]
        nl = np.empty((3,) + P.shape[1:], dtype=rdt)
        mr, kz = self._wavenumbers
        lam = _cross_lambda(U, P[0:3], self._hr, mr, kz, check, nl)
        if check:
            self._check_bound(lam, omega)
        N = self._to_spec(nl)
        if N.dtype != np.complex128:
            N = N.astype(np.complex128)
        if self._axis_mask is not None:
            N *= self._axis_mask
        return self._add_linear(N, uh, omega, alpha, fh, self.r)

    def _check_bound(self, lam: float, omega: float) -> None:
        """Record λ_adv and raise UnstableError when it is not finite, StepLimitError (the state
        not yet changed: the check runs before the first substep's update) when (2|Ω| + λ_adv)Δt > √3."""
        if not math.isfinite(lam):
            raise UnstableError(f"fluid: non-finite velocity at t = {self.time:.6g} s (step {self.nstep})")
        self.last_lambda = lam
        if (2.0 * abs(omega) + lam) * self.dt > RK3_SQRT3 * (1.0 + 1e-12):
            raise StepLimitError(
                f"fluid dt = {self.dt:.4g} s exceeds the stable limit √3/(2|Ω| + λ_adv) = "
                f"{stable_dt(omega, lam):.4g} s at t = {self.time:.6g} s (|Ω| = {abs(omega):.4g} rad/s, "
                f"λ_adv = {lam:.4g} 1/s); use a smaller dt")

    @staticmethod
    def _add_linear(N, uh, omega: float, alpha: float, fh, r):
        """N − 2Ωẑ×u − αẑ×x + f, in place on the spectral N (numpy or torch; ``r`` the radial
        nodes in N's kind): ẑ×u = (−u_θ, u_r, 0), ẑ×x = (0, r, 0) in the mean mode."""
        N[0] += 2.0 * omega * uh[1]
        N[1] -= 2.0 * omega * uh[0]
        if alpha != 0.0:
            N[1, :, 0, 0] -= alpha * r
        if fh is not None:
            N += fh
        return N

    def _solve(self, j: int, rhs: np.ndarray, ops: Optional[ModeOperators] = None) -> np.ndarray:
        """Solve the mode systems of substep j (or with the operators ``ops``) for the momentum
        right-hand side (compact layout)."""
        return self._modes.solve(self._ops[j] if ops is None else ops, rhs)

    # ------------------------------------------------------------------ public API
    def step(self, omega: float, alpha: float = 0.0, force: Optional[np.ndarray] = None) -> None:
        """Advance one Δt with tube rate ``omega`` [rad/s], angular acceleration ``alpha`` [rad/s²]
        and body force ``force`` [m/s²] (3, nr, ntheta, nz) cylindrical, all held over the step.

        The three substeps of the module text, then the discrete wall impulse; the array work is
        done by the hooks ``_state``, ``_force_spec``, ``_explicit``, ``_laplacian``,
        ``_substep_solve`` and ``_set_stepped``, which a backend on other arrays
        (:class:`~dem_drum.fluid.torchflow.TorchTubeFlow`) replaces — this sequence is the same."""
        fh = None
        if force is not None:
            force = np.asarray(force, dtype=float)
            if force.shape != (3, self.nr, self.ntheta, self.nz):
                raise InputError(f"fluid force must have shape {(3, self.nr, self.ntheta, self.nz)}, got {force.shape}")
            fh = self._force_spec(force)
        u = self._state()
        n_prev = None
        dt, nu = self.dt, self.nu
        wint, wint_r, w_wall = self._wint, self._wint_r, float(self._wr[-1])
        fz_w = (fh[2, -1, 0, 0].real if fh is not None else 0.0)
        ft_w = (fh[1, -1, 0, 0].real if fh is not None else 0.0) - alpha * self.radius
        imp_z = imp_t = 0.0
        lap0 = self._lap_cache[1] if self._lap_cache[0] is u else self._laplacian(u)
        for j in range(3):
            N = self._explicit(u, omega, alpha, fh, check=(j == 0))
            rhs = u + (_ALPHA[j] * dt * nu) * lap0 + (_GAMMA[j] * dt) * N
            if n_prev is not None:
                rhs += (_ZETA[j] * dt) * n_prev
            unew = self._substep_solve(j, rhs)
            lap1 = self._laplacian(unew)
            # discrete wall impulse: viscous stress on the interior nodes minus the body force the
            # wall node would have felt (that node is held at rest by the wall)
            vz = nu * (_ALPHA[j] * lap0[2, :, 0, 0].real + _BETA[j] * lap1[2, :, 0, 0].real)
            vt = nu * (_ALPHA[j] * lap0[1, :, 0, 0].real + _BETA[j] * lap1[1, :, 0, 0].real)
            gz = _GAMMA[j] + _ZETA[j]
            imp_z += dt * (wint @ vz - w_wall * gz * fz_w)
            imp_t += dt * (wint_r @ vt - w_wall * self.radius * gz * ft_w)
            n_prev = N
            u = unew
            lap0 = lap1
        self._set_stepped(u)
        self._lap_cache = (u, lap0)
        vol = 2.0 * np.pi * self.length * self.rho
        self._last_wall = (vol * float(imp_z) / dt, vol * float(imp_t) / dt)
        self.time += dt
        self.nstep += 1

    def _state(self):
        """The spectral state the step starts from (this backend's arrays)."""
        return self.uh

    def _set_stepped(self, u) -> None:
        self.uh = u

    def _substep_solve(self, j: int, rhs):
        """Substep j's mode solve, then the substep constraint (the closed tube's faces), if any."""
        unew = self._solve(j, rhs)
        if self.substep_constraint is not None:
            unew = self.substep_constraint(j, unew)
        return unew

    @property
    def radial_weights(self) -> np.ndarray:
        """(nr,) quadrature weights w of the radial nodes: Σ w g(r_i) = ∫_0^R g r dr [m²]."""
        return self._wr.copy()

    def velocity(self) -> np.ndarray:
        """(u_r, u_θ, u_z) [m/s] on the physical grid, shape (3, nr, ntheta, nz), read-only.  It is
        kept with the state it belongs to, and the next step's first explicit terms use it
        instead of transforming the velocity again."""
        if self._phys_cache[0] is not self.uh:
            P = self._to_phys(self.uh)
            P.flags.writeable = False
            self._phys_cache = (self.uh, P)
        return self._phys_cache[1]

    def set_velocity(self, u: np.ndarray) -> None:
        """Set the state from physical values (3, nr, ntheta, nz); the field is truncated to the
        retained modes and projected: u ← u* − ∇φ at the interior nodes, u = 0 at the wall,
        ∇·u = 0 at every node (the discrete projection of the solver's own constraint)."""
        u = np.asarray(u, dtype=float)
        if u.shape != (3, self.nr, self.ntheta, self.nz):
            raise InputError(f"fluid velocity must have shape {(3, self.nr, self.ntheta, self.nz)}, got {u.shape}")
        self.set_spectral(self._to_spec(u))

    def set_spectral(self, uh: np.ndarray, project: bool = True) -> None:
        """Set the compact spectral state (3, nr, M+1, 2K+1) (projected as in :meth:`set_velocity`)."""
        uh = np.array(uh, dtype=complex)
        uh[:, -1] = 0.0
        if project:
            if self._proj_ops is None:           # built on first use and kept (the closed tube projects every step)
                self._proj_ops = self._modes.operators(0.0)
            uh = self._solve(0, uh, ops=self._proj_ops)
        self.uh = uh

    def kinetic_energy(self, mean: bool = True) -> float:
        """(ρ/2)∫|u|² dV [J] (relative to rigid rotation); ``mean=False`` leaves out the mean mode
        (m, k) = (0, 0), i.e. (ρ/2)∫|u − ū|² dV with ū the θ- and z-mean."""
        cm = np.where(self.m == 0, 1.0, 2.0)[None, None, :, None]
        e = np.abs(self.uh) ** 2 * cm
        if not mean:
            e[:, :, 0, 0] = 0.0
        e = e.sum(axis=(0, 2, 3))
        return 0.5 * self.rho * 2.0 * np.pi * self.length * float(self._wr @ e)

    def momentum(self) -> np.ndarray:
        """ρ∫u dV [kg m/s] in the tube's Cartesian axes (x', y', z); the lab-frame momentum of the
        water is Q(φ) times this (rigid rotation carries none)."""
        vol = self.rho * 2.0 * np.pi * self.length
        pxy = vol * (self._wr @ (np.conj(self.uh[0, :, 1, 0]) + 1j * np.conj(self.uh[1, :, 1, 0]))) \
            if self.M >= 1 else 0.0
        pz = vol * float(self._wr @ self.uh[2, :, 0, 0].real)
        return np.array([float(np.real(pxy)), float(np.imag(pxy)), pz])

    def angular_momentum(self) -> float:
        """ρ∫r u_θ dV [kg m²/s] about the axis (relative to rigid rotation)."""
        return self.rho * 2.0 * np.pi * self.length * float((self._wr * self.r) @ self.uh[1, :, 0, 0].real)

    def max_divergence(self) -> float:
        """max |∇·u| over all nodes [1/s] (evaluated spectrally in θ, z and by collocation in r)."""
        return float(np.abs(self._to_phys(self._divergence_spec(self.uh)[None])).max())

    def wall_shear_force(self):
        """(F_z [N], T_z [N m]): the axial force and torque the wall exerted on the water, averaged
        over the last step, as the discrete scheme applies them: the viscous stress summed over the
        interior nodes with the quadrature weights minus the body force on the wall node (held at
        rest).  With these, ΔP_z = Δt(∫ρf_z dV + F_z) and ΔL_z = Δt(∫ρ r(f_θ − αr) dV + T_z) hold to
        round-off for axisymmetric flows (where advection carries no net momentum)."""
        return self._last_wall

    def _step_operators(self) -> None:
        """What depends on the step Δt: the mode solve's operators of the three substeps and the
        advective bound's wavenumbers (:func:`advective_wavenumbers`)."""
        self._ops = [self._modes.operators(_BETA[j] * self.dt * self.nu) for j in range(3)]
        self._wavenumbers = advective_wavenumbers(self.r, self.M, self.K, self.length, self.nu, self.dt,
                                                  self._m_keep)

    def change_dt(self, dt: float) -> None:
        """A new time step [s]: the mode solve's operators are rebuilt (0.1–0.3 s on the ring runs' grids)."""
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0):
            raise InputError(f"fluid: dt must be a positive finite number, got {dt!r}")
        if dt != self.dt:
            self.dt = dt
            self._step_operators()
            self._lap_cache = (None, None)

    def grid_signature(self) -> np.ndarray:
        """(R, L, ν, ρ, n_r, n_θ, n_z): what a saved state must share with this flow to be set on
        it (the saved ``grid`` is this followed by the step Δt)."""
        return np.array([self.radius, self.length, self.nu, self.rho, self.nr, self.ntheta, self.nz], dtype=float)

    def get_state(self) -> dict:
        """Plain dict of numpy arrays; :meth:`set_state` resumes bit-identically."""
        return {"uh": self.uh.copy(), "time": np.array(self.time), "nstep": np.array(self.nstep),
                "grid": np.append(self.grid_signature(), self.dt)}

    def set_state(self, d: dict) -> None:
        g = np.asarray(d["grid"], dtype=float)
        mine = self.grid_signature()
        if g.shape != (mine.size + 1,) or not np.array_equal(g[:-1], mine):
            raise InputError("fluid state was saved with another grid or fluid")
        self.change_dt(float(g[7]))                 # the step it was saved with (it may have adapted)
        self.uh = np.array(d["uh"], dtype=complex).copy()
        self.time = float(d["time"])
        self.nstep = int(d["nstep"])
