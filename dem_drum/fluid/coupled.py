r"""Water that answers the beads: a Navier–Stokes fluid two-way coupled to the DEM.

The fluid is solved in the frame turning with the tube (angle φ(t) = ∫ω_w dt, the wall's;
:class:`dem_drum.dem.schedule.RotationSchedule.angle`), as the velocity u beyond the rigid
rotation with the wall; the beads stay in the lab frame.  The transformation between the two is
that of :mod:`dem_drum.fluid.frames`: x_tube = Q(φ)ᵀ x_lab, v_lab = ω_w ẑ × x_lab + Q(φ) u.

Unresolved (volume-averaged) coupling with sub-cycling (Capecelatro & Desjardins, J. Comput.
Phys. 238, 1 (2013) for the structure; the kernel: :mod:`dem_drum.fluid.kernel`).  One fluid
step of Δt_f = N·dt covers N DEM steps (N = ``substeps``), in this order:

1. at its start t_k: the fluid velocity at each bead, u_p = Q(φ_k) I[u](Q(−φ_k) x_p) (I the
   kernel interpolation), is handed to the engine (``fluid_velocity``; the engine's rigid part
   is ω_f = ω_w);
2. the N DEM steps, each bead's drag impulse accumulated (``drag_impulse``: exactly what the
   exponential kicks applied, Brenner's factor included);
3. the fluid step t_k → t_k + Δt_f with the body force per unit mass
   f = −S[Q(−φ_m) J_p]/(ρ_f Δt_f) (S the kernel spreading at the beads' positions in the tube's
   frame, φ_m the angle at mid-step), the tube's Ω and α = dΩ/dt at mid-step (Coriolis, Euler
   force).  Σ_p J_p and the momentum the fluid receives cancel to round-off (the kernel's
   spreading is exact).  The kernel's nodes are the solver's nodes *inside* the tube: the wall
   node is held at rest by the no-slip condition, so a force put there would pass to the wall
   at once (momentum leaving through it); the kernel is renormalised over the inner nodes.

Where the drag goes: Brenner's factor λ (seed eqs. 6–7) is the resistance of the thin film
between a bead and the wall, so with ``wall_lubrication: wall`` (the default) the drag is split
into the Stokes drag against the water and the film's resistance against the wall:

    F = −c_s (v − v_f) − c_s (λ − 1)(v − v_w) = −c_s λ (v − v_eff),
    v_eff = v_w + (v_f − v_w)/λ,   c_s = 6πηr,

with v_w = ω_w ẑ × x the wall's velocity (the engines' rigid part) and v_f = v_w + u the
water's.  The engine is handed u/λ (λ at the bead's position at the start of the fluid step),
its exponential kicks integrate F exactly, and of the impulse J it reports the water receives
the Stokes part J_f = J/λ + c_s (1 − 1/λ) u Δt_f, the wall the rest.  (With Schiller–Naumann's
factor the split is that of the Stokes law.)  Handing the
water all of it (``fluid``) is the literal exchange; a monolayer sliding on the wall (λ ≈ 150 at
a 1 µm gap) then drags the near-wall water along as if the film's resistance were the water's:
30× the water's motion of the default after 12 ms at 3.3 Hz (tests/test_fluid_coupling.py), and
with the self-correction on top the exchange diverges within a few steps.  The wall's share
is accumulated in :attr:`CoupledFluid.wall_impulse` (lab frame, as received by the beads) so that
beads + water + walls balance.

Hindered settling (``hindered_settling: richardson_zaki``, :mod:`.hindered`): at the start of
each fluid step the beads' volume fraction is spread onto the grid with the kernel and
interpolated back to the beads, φ_p = I[S[V_b]](x_p), and each bead's Stokes drag is multiplied
by χ_p = (1 − φ_p)^{−n}: the engine gets the extra resistance β_p = χ_p − 1 (its drag
coefficient c = c_s(λ + β)), held over the fluid step.  With the film split above the force is
F = −c_s χ(v − v_f) − c_s(λ − 1)(v − v_w) = −c_s λ'(v − v_eff), λ' = λ + χ − 1,
v_eff = v_w + s u, s = χ/λ', and the water receives J_f = s J + c_s χ (1 − s) u Δt_f (which is
the formula above at χ = 1; that case keeps the χ-free arithmetic, so runs without the option
are unchanged bit for bit).

Self-interaction: the velocity I[u] at a bead contains the disturbance of the bead's own force,
smeared by the kernel.  With ``self_correction: stokes`` (not the default: beside the wall and
over short flights it over-corrects, docs/fluid.md §9) its steady-Stokes value is removed,
u_p ← u_p − F_p/(6πη a_k), F_p = −J_p/Δt_f the bead's force on the water in the previous fluid
step and a_k = σ_e√π the force-coupling radius of a Gaussian of width σ_e = (σ_r σ²)^{1/3}
(Maxey & Patel, Int. J. Multiphase Flow 27, 1603 (2001): exact for an isotropic Gaussian in an
unbounded Stokes flow; an approximation for the anisotropic kernel, near walls, in unsteady or
rotating flow — the settling test in tests/test_fluid_coupling.py states what it achieves).

The step: N starts at the largest whole number of DEM steps within the fluid's CFL step
(:mod:`.factory`), N_max; after every fluid step the explicit terms' nearness to their stability
limit, q = (2|Ω| + λ_adv)Δt_f/√3 (q = 1 the limit; the beads' rain stirs the water), decides it
(:meth:`CoupledFluid._adapt`).  ``step_rule: target`` (the default): when q leaves
[2q*/3, 4q*/3], N becomes the largest level N_max·2^(−k/4) (floored, at least 1) not above N·q*/q,
q* = ``step_target`` (0.7 by default: the band [0.467, 0.933]; 0.45: [0.3, 0.6]), so that q
returns into (q*/2^(1/4), q*] after the change (for a field that holds); the
levels are a fixed ladder, so a run that goes back and forth revisits the same steps (the closed
tube keeps the operators of the last few).  ``step_rule: doubling``: halve N when q > 0.6,
double it back when q < 0.2 (between changes q then spans a factor 3, and sits near 0.27 in a
ring run's late phase where the target rule at q* = 0.45 holds it near 0.45, docs/performance.md
§0.15).  The default q* = 0.7 takes 1.54× fewer water steps than 0.45 late in the 3.3 Hz ring run,
with the same result at the end of a 2 s branch (§0.16); the exchange stays far inside its
stability bound there (Δt_f/τ_p ≈ 0.27, so coth(Δt_f/2τ_p) ≈ 7.5 against a largest
kernel-smoothed loading of 2.7: :func:`exchange_map`).
Either rule stays at or below N_max — or, in a run branched from another's checkpoint, below
the step it was handed if that is larger (the parent's rule allowed it; a schedule with a
frequency step has a smaller CFL rule); the solver's operators are rebuilt for the new step.
The decision uses the state only (chunk- and resume-independent).  A fluid step whose field
fails the solver's stability check (q > 1; the check runs before the state changes) is taken in
n equal pieces with the same Ω, α and force, n the least that brings each to q* (at least 2),
and the rule then shortens N (:meth:`CoupledFluid._split_step`); at N = 1 the check's
UnstableError stands (the exchange runs away at the DEM's own step).  Over one fluid step the bound
moved by at most 3.8 % late in the 3.3 Hz ring run (230 steps at 99–140 DEM steps;
docs/performance.md §0.16), so the default band's top, 0.933, keeps clear of the limit and the
split is a safeguard, not the rule (none in that 2 s branch).

The coupling is explicit (first order in Δt_f for the exchange); the drag law, the wall factor
and the body forces are the engine's (one law, one place).  A chunk of DEM steps may end
inside a fluid step: the impulses so far and the velocities at the beads are part of the state
(:meth:`get_state`), so a checkpointed run resumes exactly.
"""

from __future__ import annotations

import logging
import math
from typing import Optional

import numpy as np

from ..config import DEFAULT_STEP_TARGET, MAX_STEP_TARGET, STEP_RULES
from ..errors import StepLimitError
from .frames import rotation_matrix

log = logging.getLogger(__name__)
from .kernel import TransferGrid, interpolate, interpolate_scalar, spread, spread_scalar

__all__ = ["CoupledFluid", "exchange_map", "target_substeps", "STEP_RULES"]

#: the target rule's default q* (``fluid.coupling.step_target``) and its band [2q*/3, 4q*/3]
#: of q = (2|Ω| + λ_adv)Δt_f/√3 outside which it retunes
TARGET_Q = DEFAULT_STEP_TARGET
TARGET_BAND_FACTORS = (2.0 / 3.0, 4.0 / 3.0)
TARGET_BAND = (TARGET_BAND_FACTORS[0] * TARGET_Q, TARGET_BAND_FACTORS[1] * TARGET_Q)
#: the target rule's ladder: N_max·LADDER_RATIO^(−k)
LADDER_RATIO = 2.0 ** 0.25


def target_substeps(n: int, q: float, n_max: int, q_target: float = TARGET_Q) -> int:
    """The ``target`` step rule: N unchanged while q (the explicit terms' fraction of their
    stability limit at N DEM steps per fluid step) lies in [2q*/3, 4q*/3] (q* = ``q_target``;
    [0.467, 0.933] at the default 0.7, [0.3, 0.6] at 0.45); otherwise the largest level
    ⌊N_max·2^(−k/4)⌋ (k = 0, 1, …; at least 1) not above N·q*/q.  q scales with N (the field's
    λ_adv held), so after the change q ∈ (q*/2^(1/4), q*] (= (0.589, 0.7]) unless N_max or 1 binds."""
    n, n_max = int(n), int(n_max)
    lo, hi = (f * q_target for f in TARGET_BAND_FACTORS)
    if lo <= q <= hi or (q < lo and n >= n_max) or (q > hi and n <= 1):
        return n
    want = n * q_target / q if q > 0 else math.inf
    level = n_max
    k = 0
    while level > want and level > 1:
        k += 1
        level = max(1, int(math.floor(n_max * LADDER_RATIO ** (-k) * (1.0 + 1e-12))))
    return level


def exchange_map(mass_loading: float, step_over_response: float, lam: float = 1.0) -> np.ndarray:
    r"""The 2×2 map of one fluid step of this scheme on a bead and its share of water, at rest
    otherwise (wall frame, one velocity component; the model behind the sub-cycling's stability):
    the bead's velocity v relaxes exactly towards v_eff = u/λ with the rate λ/τ_p over Δt_f (the
    exponential kicks, u frozen), h = λΔt_f/τ_p, E = e^{−h}:

        v′ = E v + (1 − E) u/λ,

    and the water of mass m_p/μ (μ the local mass loading, ρ_p φ/(ρ_f(1 − φ)) for a volume
    fraction φ) takes back the Stokes part of the impulse, J_f = J/λ + c_s(1 − 1/λ) u Δt_f with
    J = m_p (v′ − v), c_s Δt_f/m_p = g = Δt_f/τ_p (τ_p = m_p/(6πηr), ``step_over_response`` = g):

        u′ = u − μ (J_f/m_p).

    Returns the matrix A with (v′, u′) = A (v, u).  At λ = 1 its eigenvalues are 1 (the pair's
    momentum) and E − μ(1 − E), so the exchange is stable for μ < coth(h/2): every loading for
    a step shorter than the bead's response, and μ < 1 only in the limit h → ∞ (a point-force
    coupling of heavy particles over long fluid steps overshoots)."""
    mu, g, lam = float(mass_loading), float(step_over_response), float(lam)
    E = math.exp(-lam * g)
    return np.array([[E, (1.0 - E) / lam],
                     [mu * (1.0 - E) / lam, 1.0 - mu * (1.0 - E) / lam ** 2 - mu * g * (1.0 - 1.0 / lam)]])


def _points_to_tube(x_lab, phi):
    """Q(φ)ᵀ x for points or vectors (N, 3) (:mod:`.frames`)."""
    return np.asarray(x_lab, dtype=np.float64) @ rotation_matrix(phi)


def _vectors_to_lab(u_tube, phi):
    """Q(φ) u for vectors (N, 3) given in the tube's frame (:mod:`.frames`)."""
    return np.asarray(u_tube, dtype=np.float64) @ rotation_matrix(phi).T


class CoupledFluid:
    """The coupled fluid of one run: ``flow`` (a tube-frame Navier–Stokes solver with
    ``step(omega, alpha, force)``, ``velocity()``, ``dt``, ``get_state``/``set_state``), the wall's
    ``schedule``, the transfer ``grid`` (the flow's radial nodes but the last, the wall) and
    ``substeps`` N (flow.dt = N·dt_DEM)."""

    model = "navier_stokes"

    def __init__(self, flow, schedule, grid: TransferGrid, substeps: int, fluid_density: float,
                 self_mobility: float = 0.0, stokes_share=None, viscosity: float = 0.0,
                 hindered_exponent: Optional[float] = None, step_rule: str = "target",
                 step_target: float = TARGET_Q):
        self.flow = flow
        self.schedule = schedule
        self.grid = grid
        self.substeps = int(substeps)
        #: the largest N the step rule may return to (the CFL rule's, at construction)
        self.max_substeps = int(substeps)
        self.rho = float(fluid_density)
        if self.substeps < 1:
            raise ValueError("substeps must be >= 1")
        if step_rule not in STEP_RULES:
            raise ValueError(f"step_rule must be one of {', '.join(STEP_RULES)}, got {step_rule!r}")
        #: the sub-cycling's step rule (module docstring): ``target`` or ``doubling``
        self.step_rule = step_rule
        if not (0.0 < step_target <= MAX_STEP_TARGET):
            raise ValueError(f"step_target must be in (0, {MAX_STEP_TARGET}], got {step_target!r}")
        #: the target rule's q* (module docstring)
        self.step_target = float(step_target)
        #: fluid steps that failed the stability check and were taken in shorter pieces
        self.split_steps = 0
        self._u: Optional[np.ndarray] = None   # fluid velocity at the beads (lab frame), this fluid step
        self._J: Optional[np.ndarray] = None   # drag impulses so far in this fluid step [N s]
        #: 1/(6πη a_k) [s/kg] of the self-interaction correction (0: none)
        self.self_mobility = float(self_mobility)
        self._Jprev: Optional[np.ndarray] = None   # the previous fluid step's impulses
        #: ``stokes_share(x_lab)`` → 1/λ per bead (None: the water gets every impulse whole)
        self.stokes_share = stokes_share
        self.viscosity = float(viscosity)
        self._share: Optional[np.ndarray] = None    # 1/λ of this fluid step
        self._water: Optional[np.ndarray] = None    # the water's u at the beads, this fluid step
        self._cs: Optional[np.ndarray] = None       # 6πηr per bead
        #: Richardson–Zaki's n of the hindered-settling correction (None: no correction)
        self.hindered_exponent = None if hindered_exponent is None else float(hindered_exponent)
        self._chi: Optional[np.ndarray] = None      # the hindrance χ per bead, this fluid step
        self._beta: Optional[np.ndarray] = None     # χ − 1: the engine's extra resistance
        self._radius: Optional[np.ndarray] = None
        #: the impulse the beads received from the wall through the lubrication films [N s], lab
        #: frame (the wall received its negative)
        self.wall_impulse = np.zeros(3)
        self.fluid_seconds = 0.0               # wall time spent in the fluid (solver + transfer)
        self._k0: Optional[int] = None         # the DEM step at which the current fluid step began
        self._dtf_prev = 0.0                   # the previous fluid step's length [s]

    # the rigid part the engines see: the water turns with the wall, u is the rest
    def omega(self, t):
        return self.schedule.omega(t)

    def step_arrays(self, step0: int, nsteps: int, dt: float):
        ww = self.schedule.step_omegas(step0, nsteps, dt)
        return ww, ww.copy()

    def bead_velocity(self, x_lab, t: float) -> np.ndarray:
        """u at the beads (N, 3), lab frame, at time t (the wall's angle φ(t))."""
        phi = float(self.schedule.angle(t))
        u = interpolate(self.grid, _points_to_tube(x_lab, phi), self.flow.velocity()[:, :-1])
        return _vectors_to_lab(u, phi)

    def forcing(self, x_lab, impulse_lab, t_mid: float, dt_fluid: float, t_pos: Optional[float] = None) -> np.ndarray:
        """The body force per unit mass (3, nr, ntheta, nz) [m/s², cylindrical, tube frame] that
        the beads' drag impulses J (N, 3) over a fluid step exert on the water: the beads'
        positions (taken at ``t_pos``, default ``t_mid``) turned into the tube's frame with the
        wall's angle at that time, the impulses (accumulated over the step) with its angle at
        mid-step."""
        phi_x = float(self.schedule.angle(t_mid if t_pos is None else t_pos))
        phi_j = float(self.schedule.angle(t_mid))
        nr, nt, nz = self.grid.shape
        f = np.zeros((3, nr + 1, nt, nz))                                       # nothing at the wall node
        spread(self.grid, _points_to_tube(x_lab, phi_x), -_points_to_tube(impulse_lab, phi_j), out=f[:, :nr],
               scale=1.0 / (self.rho * dt_fluid))
        return f

    def advance(self, eng, step0: int, nsteps: int) -> None:
        """DEM steps step0 … step0 + nsteps − 1 with the fluid steps they complete (module
        docstring).  The fluid's BLAS runs on one thread (threadpoolctl): its matrices are small,
        and BLAS threads left spinning between calls would take the cores from the DEM's
        threads (measured: set-up 6–10× and steps several times slower on 2 busy cores)."""
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=1, user_api="blas"):
            self._advance(eng, step0, nsteps)

    def _advance(self, eng, step0: int, nsteps: int) -> None:
        import time

        dt = eng.dt
        k, end = int(step0), int(step0) + int(nsteps)
        n = eng.n
        if self._k0 is None:
            self._k0 = k                     # the first fluid step starts here
        while k < end:
            N = self.substeps
            if k == self._k0 or self._u is None:
                t0 = time.perf_counter()
                x = eng.positions()
                u = self.bead_velocity(x, k * dt)
                if self.self_mobility and self._Jprev is not None:
                    # the bead's own disturbance: its force on the water was −J/Δt_f
                    u += self.self_mobility * self._Jprev / self._dtf_prev
                self._water = u
                if self.hindered_exponent is not None:
                    self._chi = self.hindrance(eng, x, k * dt)
                    self._beta = self._chi - 1.0
                if self.stokes_share is not None:
                    self._share = self.stokes_share(x)
                    if self._chi is not None:                 # s = χ/(λ + χ − 1), λ = 1/share
                        self._share = self._chi / (1.0 / self._share + self._beta)
                    self._u = u * self._share[:, None]        # v_eff − v_w = s u (s = 1/λ at χ = 1)
                else:
                    self._u = u
                if k == self._k0 or self._J is None:
                    self._J = np.zeros((n, 3))
                self.fluid_seconds += time.perf_counter() - t0
            kb = self._k0 + N                # the end of this fluid step
            m = min(end, kb) - k
            ww, wf = self.step_arrays(k, m, dt)
            eng.advance(ww, wf, fluid_velocity=self._u, drag_impulse=self._J, drag_resistance=self._beta)
            k += m
            if k == kb:
                t0 = time.perf_counter()
                dtf = N * dt
                tm = (k - 0.5 * N) * dt
                x = eng.positions()
                Jf = self._J
                if self.stokes_share is not None:
                    if self._cs is None:
                        self._cs = 6.0 * np.pi * self.viscosity * np.asarray(eng.get_state()["radius"], dtype=np.float64)
                    s_ = self._share[:, None]
                    if self._chi is None:
                        Jf = self._J * s_ + (self._cs[:, None] * (1.0 - s_) * dtf) * self._water
                    else:
                        Jf = self._J * s_ + ((self._cs * self._chi)[:, None] * (1.0 - s_) * dtf) * self._water
                    self.wall_impulse += (self._J - Jf).sum(axis=0)
                f = self.forcing(x, Jf, tm, dtf, t_pos=k * dt)      # x: the positions at the step's end
                om = float(self.schedule.omega(tm))
                al = float(self.schedule.angular_acceleration(tm))
                try:
                    self.flow.step(om, al, force=f)
                except StepLimitError:
                    if N == 1:           # already one DEM step: the exchange itself runs away
                        raise
                    self._split_step(om, al, f, dtf)
                self._u = None
                self._Jprev = Jf
                self._dtf_prev = dtf
                self._k0 = k
                self._adapt(om, dt)
                self.fluid_seconds += time.perf_counter() - t0

    def _bound(self, omega: float) -> float:
        """2|Ω| + λ_adv [1/s], λ_adv of the field the last check saw: the explicit terms' largest
        rate, q = bound·Δt_f/√3 their nearness to the stability limit."""
        return 2.0 * abs(omega) + self.flow.last_lambda

    def _split_step(self, omega: float, alpha: float, force, dtf: float) -> None:
        """The fluid step Δt_f whose field failed the stability check (raised before the state
        changed) in n equal pieces with the same Ω, α and body force (so the same impulse reaches
        the water), n the least with (2|Ω| + λ_adv)Δt_f/(n√3) ≤ q* for the λ_adv the check found
        (at least 2).  The step rule then shortens N (:meth:`_adapt`).  Not at N = 1: a field
        too fast for a fluid step of one DEM step is a runaway of the exchange (UnstableError)."""
        from .solver import RK3_SQRT3

        q = self._bound(omega) * dtf / RK3_SQRT3
        n = max(2, int(math.ceil(q / self.step_target)))
        log.warning("fluid step of %.3g s over its stability limit (q = %.3f): taken in %d pieces", dtf, q, n)
        self.flow.change_dt(dtf / n)
        for _ in range(n):
            self.flow.step(omega, alpha, force=force)
        self.split_steps += 1

    def _adapt(self, omega: float, dt: float) -> None:
        """The step rule of the sub-cycling, after every fluid step (module docstring): with
        q = (2|Ω| + λ_adv)Δt_f/√3 (λ_adv of the field at the step's start; q = 1 is the explicit
        terms' stability limit), N goes to :func:`target_substeps` (``target``) or is halved at
        q > 0.6 and doubled at q < 0.2 (``doubling``), never above :attr:`max_substeps`.
        Decided from the state alone, so chunking and resuming do not change it."""
        from .solver import RK3_SQRT3

        N = self.substeps
        q = self._bound(omega) * N * dt / RK3_SQRT3
        if self.step_rule == "target":
            new = target_substeps(N, q, self.max_substeps, self.step_target)
        else:
            new = N
            if q > 0.6 and N > 1:
                new = max(1, N // 2)
            elif q < 0.2 and 2 * N <= self.max_substeps:
                new = 2 * N
        if new != N:
            log.info("fluid step %d -> %d DEM steps (%.3g s) at q = %.2f", N, new, new * dt, q)
            self.substeps = new
        self.flow.change_dt(self.substeps * dt)      # no-op unless N changed or the step was split

    def observables(self, bead_radius: float) -> dict:
        """The water's kinetic energy relative to rigid rotation [J], the rms over θ and z of u_z
        at the node nearest one bead radius from the wall [m/s] (where the beads ride), the
        axial momentum [kg m/s] and the water's step [s] (the HDF5 ``fluid_series``)."""
        u = self.flow.velocity()
        j = int(np.argmin(np.abs(self.flow.r - (self.flow.radius - bead_radius))))
        return dict(kinetic_energy=self.flow.kinetic_energy(),
                    wall_axial_velocity_rms=float(np.sqrt(np.mean(u[2, j] ** 2))),
                    axial_momentum=float(self.flow.momentum()[2]), fluid_dt=float(self.flow.dt))

    def hindrance(self, eng, x_lab, t: float) -> np.ndarray:
        """χ_p = (1 − φ_p)^{−n} per bead (:mod:`.hindered`), φ_p the kernel-smoothed volume
        fraction at the bead (:meth:`bead_volume_fraction`) at time t."""
        from .hindered import hindrance

        if self._radius is None:
            self._radius = np.asarray(eng.get_state()["radius"], dtype=np.float64)
        return hindrance(self.bead_volume_fraction(x_lab, self._radius, t), self.hindered_exponent)

    def bead_volume_fraction(self, x_lab, radius, t: float) -> np.ndarray:
        """φ at each bead (N,): the beads' volume fraction spread onto the grid with the coupling
        kernel and interpolated back with it (the bead's own volume included)."""
        phi = float(self.schedule.angle(t))
        xt = _points_to_tube(x_lab, phi)
        vol = 4.0 / 3.0 * np.pi * np.asarray(radius, dtype=np.float64) ** 3
        return interpolate_scalar(self.grid, xt, spread_scalar(self.grid, xt, vol))

    def volume_fraction(self, x_lab, radius, t: float) -> np.ndarray:
        """The beads' volume fraction on the flow's grid (nr, ntheta, nz), spread with the coupling
        kernel (zero on the wall node)."""
        phi = float(self.schedule.angle(t))
        vol = 4.0 / 3.0 * np.pi * np.asarray(radius, dtype=np.float64) ** 3
        c = spread_scalar(self.grid, _points_to_tube(x_lab, phi), vol)
        return np.concatenate([c, np.zeros((1,) + c.shape[1:])], axis=0)

    def get_state(self) -> dict:
        st = {"flow": self.flow.get_state()}
        if self._u is not None:
            st["bead_velocity"] = self._u.copy()
        if self._J is not None:
            st["drag_impulse"] = self._J.copy()
        if self._Jprev is not None:
            st["previous_drag_impulse"] = self._Jprev.copy()
        st["wall_impulse"] = self.wall_impulse.copy()
        if self._water is not None:
            st["water_velocity"] = self._water.copy()
        if self._share is not None:
            st["stokes_share"] = self._share.copy()
        if self._chi is not None:
            st["hindrance"] = self._chi.copy()
        st["substeps"] = np.int64(self.substeps)
        st["fluid_step_start"] = np.int64(-1 if self._k0 is None else self._k0)
        st["previous_fluid_dt"] = np.float64(self._dtf_prev)
        return st

    def set_state(self, st: dict) -> None:
        self.flow.set_state(st["flow"])
        self._u = np.asarray(st["bead_velocity"], dtype=np.float64).copy() if "bead_velocity" in st else None
        self._J = np.asarray(st["drag_impulse"], dtype=np.float64).copy() if "drag_impulse" in st else None
        self._Jprev = (np.asarray(st["previous_drag_impulse"], dtype=np.float64).copy()
                       if "previous_drag_impulse" in st else None)
        self.wall_impulse = np.asarray(st.get("wall_impulse", np.zeros(3)), dtype=np.float64).copy()
        self._water = np.asarray(st["water_velocity"], dtype=np.float64).copy() if "water_velocity" in st else None
        self._share = np.asarray(st["stokes_share"], dtype=np.float64).copy() if "stokes_share" in st else None
        self._chi = np.asarray(st["hindrance"], dtype=np.float64).copy() if "hindrance" in st else None
        self._beta = None if self._chi is None else self._chi - 1.0
        self.substeps = int(st["substeps"])
        # a run branched from another one's checkpoint keeps that run's step, which its CFL rule
        # allowed: the step rule may return to it even where the new schedule's rule is smaller
        self.max_substeps = max(self.max_substeps, self.substeps)
        k0 = int(st["fluid_step_start"])
        self._k0 = None if k0 < 0 else k0
        self._dtf_prev = float(st["previous_fluid_dt"])
