r"""Contact laws as scalar/vector ``@ti.func`` building blocks (SI units).

Conventions (identical for bead–bead and bead–wall contacts): ``n`` is the unit normal pointing
from the partner *j* to bead *i*, ``overlap`` δ = r_i + r_j − |x_i − x_j| > 0 (for a wall,
r_j = 0 and the distance is to the contact surface), ``vn`` = n·(v_i − v_j) (negative while
approaching) and ``vtr`` the tangential relative velocity of the contact points

.. math::  v_{tr} = (v_i - v_j) - n (n·(v_i - v_j)) - (r_i ω_i + r_j ω_j) × n ,

exactly as LAMMPS' ``pair gran/hooke/history`` writes it.  The force returned acts on *i*; the
partner gets the opposite force.  Every law below is written so that swapping i and j negates
all inputs (n, v, ξ) exactly and therefore negates the output bit for bit: Newton's third law
holds exactly although each bead sums its own forces (full neighbour list).

Hooke (LAMMPS ``gran/hooke/history``, Brilliantov et al. PRE 53, 5382 (1996) for the form;
Silbert et al. PRE 64, 051302 (2001) for the history spring):

.. math::  F_n = k_n δ - m_{eff} γ_n v_n ,\qquad
           F_t = -(k_t ξ + m_{eff} γ_t v_{tr}),\quad |F_t| ≤ μ |F_n| ,

with LAMMPS' convention that γ_n, γ_t are *per unit effective mass* [1/s].  With
γ_n = 2ζ√(k_n/m_eff), ζ = −ln e/√(π² + ln² e) the normal restitution coefficient is e.
This law pulls the surfaces together at the end of each impact (F_n < 0 while the dashpot
outweighs the spring): over an impact ∫|F_n|dt is 1.28× the net normal impulse m*(1 + e)v_n at
e = 0.1 (1.07× at e = 0.5), and the Coulomb limit μ|F_n| takes that much more tangential
momentum from a sliding contact.

Clamped Hooke (``contact.model: hooke_clamped``; Schwager & Pöschel, Granular Matter 9, 465
(2007)):

.. math::  F_n = \max(0,\; k_n δ - m_{eff} γ_n v_n) ,

never attractive, with the same tangential law (its Coulomb limit μF_n uses this F_n).  The
contact then ends when F_n reaches zero, at t_f before the overlap does, and the restitution of
the dashpot changes: with ω₀² = k_n/m_eff and β = γ_n/2 (b = β/ω₀)

.. math::  e = \exp\Big(-\frac{2β}{ω}\arctan\frac{ω}{β}\Big),\quad ω = \sqrt{ω_0^2 - β^2}
           \quad (b < 1);\qquad e = \exp\Big(-\frac{2β}{Ω}\,\mathrm{artanh}\frac{Ω}{β}\Big),
           \quad Ω = \sqrt{β^2 - ω_0^2}\quad (b > 1),

(e⁻² at b = 1; derivation in :func:`dem_drum.dem.timestep.clamped_restitution`).  γ_n is found
from e by inverting e(b) once per config (:func:`hooke_clamped_gamma_n`); e(b) falls
monotonically from 1 to 0, so every e ∈ (0, 1] is reached, those below e⁻² ≈ 0.135 (the wet
default 0.1) with an overdamped dashpot.  Assumptions: a constant k_n and γ_n over the contact,
a head-on (central) impact from δ = 0, no other force during the contact.

Hertz–Mindlin (Hertz 1882; Mindlin 1949; damping of Tsuji et al., Powder Technol. 71, 239
(1992) in the form of Antypov & Elliott, EPL 94, 50004 (2011)):

.. math::  S_n = 2E^*\sqrt{R^*δ},\quad F_n = \tfrac23 S_n δ - 2\sqrt{5/6}\,ζ\sqrt{S_n m^*}\,v_n ,

.. math::  S_t = 8G^*\sqrt{R^*δ},\quad F_t = -(S_t ξ + 2\sqrt{5/6}\,ζ\sqrt{S_t m^*}\,v_{tr}),

(2/3·S_n δ = 4/3 E*√R* δ^{3/2}, Hertz's law).

The tangential history ξ (the "shear" of LAMMPS) is advanced by ``tangential_history``:
ξ ← ξ + v_tr Δt, projected onto the tangent plane, and rescaled when Coulomb's limit
|F_t| ≤ μ|F_n| is reached (the spring then holds exactly the sliding force), as in LAMMPS.
"""

from __future__ import annotations

import math

import taichi as ti

__all__ = [
    "damping_ratio",
    "hooke_gamma_n",
    "hooke_normal",
    "hooke_clamped_normal",
    "hooke_clamped_gamma_n",
    "hertz_normal",
    "hertz_tangential_stiffness",
    "hertz_damping",
    "tangential_history",
    "contact_velocity",
    "HERTZ_DAMPING_FACTOR",
]

#: 2√(5/6): the Hertz damping prefactor (Tsuji et al. 1992 / Antypov & Elliott 2011)
HERTZ_DAMPING_FACTOR = 2.0 * math.sqrt(5.0 / 6.0)


def damping_ratio(restitution: float) -> float:
    """ζ(e) = −ln e / √(π² + ln² e): the damping ratio c/(2√(k m_eff)) of a linear
    spring–dashpot whose normal restitution coefficient is e (0 < e ≤ 1)."""
    le = math.log(restitution)
    return -le / math.sqrt(math.pi ** 2 + le * le)


def hooke_gamma_n(stiffness: float, m_eff: float, restitution: float) -> float:
    """LAMMPS' γ_n [1/s] (per unit effective mass): 2ζ√(k_n/m_eff)."""
    return 2.0 * damping_ratio(restitution) * math.sqrt(stiffness / m_eff)


def hooke_clamped_gamma_n(stiffness: float, m_eff: float, restitution: float) -> float:
    """γ_n [1/s] (per unit effective mass) of the clamped law with restitution e: 2b(e)√(k_n/m_eff),
    b(e) = :func:`dem_drum.dem.timestep.clamped_damping_ratio`."""
    from .timestep import clamped_damping_ratio

    return 2.0 * clamped_damping_ratio(restitution) * math.sqrt(stiffness / m_eff)


@ti.func
def hooke_clamped_normal(overlap, vn, kn, cn):
    """Clamped linear spring–dashpot normal force on i along n [N]: max(0, k_n δ − c_n v_n),
    c_n = m_eff γ_n [kg/s] (never attractive; Schwager & Pöschel 2007, module docstring)."""
    fn = kn * overlap - cn * vn
    if fn < 0.0:
        fn = 0.0
    return fn


@ti.func
def hooke_normal(overlap, vn, kn, cn):
    """Linear spring–dashpot normal force on i along n [N]: k_n δ − c_n v_n, c_n = m_eff γ_n
    [kg/s] (no clamping of the net attractive force at separation, as in LAMMPS)."""
    return kn * overlap - cn * vn


@ti.func
def hertz_normal(overlap, vn, e_star, r_star, m_star, zeta):
    """Hertz normal force with Tsuji damping [N] (see module docstring); returns
    (F_n, S_n) with S_n = 2E*√(R*δ) the normal contact stiffness."""
    sn = 2.0 * e_star * ti.sqrt(r_star * overlap)
    fn = (2.0 / 3.0) * sn * overlap - HERTZ_DAMPING_FACTOR * zeta * ti.sqrt(sn * m_star) * vn
    return fn, sn


@ti.func
def hertz_tangential_stiffness(overlap, g_star, r_star):
    """Mindlin's no-slip tangential stiffness S_t = 8G*√(R*δ) [N/m]."""
    return 8.0 * g_star * ti.sqrt(r_star * overlap)


@ti.func
def hertz_damping(stiffness, m_star, zeta):
    """Tsuji damping coefficient 2√(5/6) ζ √(S m*) [kg/s]."""
    return HERTZ_DAMPING_FACTOR * zeta * ti.sqrt(stiffness * m_star)


@ti.func
def contact_velocity(n, dv, w):
    """(v_n, v_tr) from the normal n, the relative velocity dv = v_i − v_j and
    w = r_i ω_i + r_j ω_j (LAMMPS' order of operations)."""
    vn = n.dot(dv)
    vt = dv - vn * n
    vtr = vt - w.cross(n)
    return vn, vtr


@ti.func
def tangential_history(xi, vtr, vtr_d, n, kt, ct, fn_max, dt, update):
    """Advance the tangential spring ξ and return (F_t, ξ_new).

    ξ ← ξ + v_tr Δt (when ``update``; v_tr the half-step contact velocity, a midpoint rule),
    |ξ| recorded, ξ projected onto the tangent plane, F_t = −(k_t ξ + c_t v_d) with v_d the
    dashpot velocity (``vtr_d``: the predicted end-of-step velocity, or v_tr as in LAMMPS);
    if |F_t| > fn_max = μ|F_n|: ξ ← (fn_max/|F_t|)(ξ + c_t v_d/k_t) − c_t v_d/k_t and F_t scaled
    to fn_max (zero when ξ was zero), exactly as LAMMPS' ``gran/hooke/history``.  k_t = 0
    disables the spring (pure viscous/Coulomb)."""
    x = xi
    if update:
        x = x + vtr * dt
    x_pre = x                     # LAMMPS tests |ξ| before the projection
    if update:
        x = x - x.dot(n) * n
    fs = -(kt * x + ct * vtr_d)
    fsm2 = fs.dot(fs)
    if fsm2 > fn_max * fn_max:
        fsm = ti.sqrt(fsm2)
        if x_pre.dot(x_pre) != 0.0:
            if kt > 0.0:
                a = ct / kt
                x = (fn_max / fsm) * (x + a * vtr_d) - a * vtr_d
            fs = fs * (fn_max / fsm)
        else:
            fs = fs * 0.0
    return fs, x
