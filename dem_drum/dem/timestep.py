r"""Contact parameters and the time-step rule of the DEM (pure Python, SI units).

Derived contact parameters (:func:`contact_parameters`)
-------------------------------------------------------
Hooke (``contact.model: hooke``, LAMMPS ``gran/hooke/history`` conventions):

* k_n = ``contact.stiffness``, k_t = ``contact.tangential_ratio``·k_n;
* γ_n = 2ζ√(k_n/m_ref) per unit effective mass [1/s], ζ = −ln e/√(π² + ln² e),
  m_ref = m(r̄)/2 the effective mass of two beads of the mean radius r̄ = ``bead.radius``:
  a bead–bead impact then rebounds with exactly e = ``contact.restitution``;
* γ_t = ``contact.tangential_damping_ratio``·γ_n (LAMMPS' benchmark: ½);
* bead–wall contacts use m_eff = m_i; by default their γ_n,w = 2ζ√(k_n/m(r̄)) so that wall
  impacts also rebound with e; with ``contact.lammps_wall_damping`` the wall reuses γ_n as
  LAMMPS' ``fix wall/gran`` does with the same coefficients (damping ratio √2·ζ at the wall).

Clamped Hooke (``contact.model: hooke_clamped``; Schwager & Pöschel, Granular Matter 9, 465
(2007)): the same spring and dashpot, but F_n = max(0, k_n δ − m* γ_n δ̇) is never attractive,
so a contact ends when the force reaches zero, before the overlap does.  The restitution of
that law is :func:`clamped_restitution` of the damping ratio b = β/ω₀ (β = γ_n/2,
ω₀² = k_n/m*), and γ_n = 2 b(e) √(k_n/m_ref) with b(e) = :func:`clamped_damping_ratio` (the
inverse, found once per config) so that a bead–bead impact still rebounds with e; the wall's
γ_n,w = 2 b(e) √(k_n/m(r̄)) (or γ_n with ``contact.lammps_wall_damping``), and
γ_t = ``contact.tangential_damping_ratio``·γ_n with this recalibrated γ_n.  Every e ∈ (0, 1]
is reachable: e > e⁻² ≈ 0.135 with an underdamped dashpot, e = e⁻² at critical damping and
e < e⁻² overdamped (the default wet e = 0.1 needs b = 1.243).

Hertz–Mindlin (``contact.model: hertz``): E* = E/(2(1−ν²)), G* = G/(2(2−ν)), G = E/(2(1+ν))
(two bodies of the same glass; the walls are taken as the same material), ζ as above.

Time-step rule (:func:`choose_dt`)
----------------------------------
*Hooke.*  For every contact type present (bead–bead with the smallest effective mass
m(r_min)/2, which needs N ≥ 2; bead–wall with m(r_min)), ω₀² = k_eff/m_eff with
k_eff = max(k_n, 3.5·k_t) (the tangential spring acts on the reduced mass 2/7·m_eff of a
rolling solid sphere) and the contact duration

.. math::  t_c = π/\sqrt{ω_0^2 - (c/2m_{eff})^2}\quad(c = m_{eff}γ_n),

the stiffest (shortest) one counting; for ``hooke_clamped`` t_c is the duration t_f of the
clamped contact (:func:`clamped_contact_time`, shorter than the unclamped one).
``time.dt: auto`` gives dt = ``time.safety``·t_c (default t_c/20).  The stable limit is dt_max = 0.2·π/ω₀ (ω₀ h ≤ 0.63, well inside the
velocity-Verlet bound ω₀h < 2(√(1+ζ²) − ζ) ≥ 0.83 for every ζ < 1; for ``hooke_clamped``,
whose dashpot is overdamped below e⁻², ω₀ is raised to 0.2π·γ_n where that is larger, so that
γ_n h ≤ 1, half the explicit bound of a pure dashpot); a user-set ``time.dt``
above it raises :class:`UnstableError`; the automatic step is min(safety·t_c, dt_max).

*Hertz.*  The stiffness grows with the overlap, so the rule needs the largest impact speed
v_imp (``time.impact_velocity`` or, when 0, the largest of the Stokes settling speed
2(ρ_p − ρ_f) g r²/(9η) [free fall across the tube, √(4 g' R), without drag], the largest wall
speed 2π f_max R of the rotation schedule and 0.1 m/s).  With m* = m/2, R* = r/2 (bead–bead):
δ_max = (15 m* v²/(16 E*√R*))^{2/5}, the Hertz duration t_c = 2.87 (m*²/(R* E*² v))^{1/5}
(Johnson, Contact Mechanics, §11.4), ω₀ = √(S_n(δ_max)/m*) with S_n = 2E*√(R*δ) the
tangent stiffness there; dt = ``safety``·t_c, the stable limit 0.2·π/ω₀ as for Hooke.

Drag never limits dt: it is integrated exactly over a step (``terms.exponential_kick``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from ..errors import UnstableError

__all__ = ["ContactParameters", "contact_parameters", "damping_ratio", "clamped_restitution",
           "clamped_damping_ratio", "clamped_contact_time", "choose_dt", "stable_limit", "contact_time",
           "max_rotation_frequency", "STABLE_FRACTION", "LINEAR_MODELS"]

#: the stable limit is this fraction of π/ω₀ of the stiffest contact
STABLE_FRACTION = 0.2
#: the contact models with the linear (Hooke) normal spring
LINEAR_MODELS = ("hooke", "hooke_clamped")


def damping_ratio(restitution: float) -> float:
    """ζ(e) = −ln e / √(π² + ln² e) of a linear spring–dashpot with restitution e ∈ (0, 1]."""
    le = math.log(restitution)
    return -le / math.sqrt(math.pi ** 2 + le * le)


def clamped_restitution(b: float) -> float:
    r"""Normal restitution e of the clamped linear spring–dashpot F_n = max(0, k δ + 2β m* δ̇)
    (δ the overlap, growing while approaching) as a function of the damping ratio b = β/ω₀ ≥ 0,
    ω₀² = k/m* (Schwager & Pöschel, Granular Matter 9, 465 (2007)).

    Underdamped (b < 1, ω = √(ω₀² − β²)): from δ(0) = 0, δ̇(0) = v₀ the overlap is
    δ(t) = (v₀/ω) e^{−βt} sin ωt and the force m*(ω₀²δ + 2βδ̇) vanishes at the t_f in (0, π/ω]
    where tan ωt_f = −2βω/(ω² − β²), i.e. ωt_f = π − 2 arctan(β/ω) = 2 arctan(ω/β).  There
    δ̇(t_f) = −v₀ e^{−βt_f} (cos 2θ + tanθ sin 2θ = 1 with tanθ = β/ω), so

    .. math::  e = −δ̇(t_f)/v_0 = \exp(−β t_f) = \exp\Big(−\frac{2β}{ω}\arctan\frac{ω}{β}\Big) .

    Overdamped (b > 1, Ω = √(β² − ω₀²)): δ = (v₀/Ω) e^{−βt} sinh Ωt, the force vanishes at
    Ωt_f = 2 artanh(Ω/β) and e = exp(−βt_f) = exp(−(2β/Ω) artanh(Ω/β)); critical (b = 1):
    t_f = 2/β, e = e⁻².  After t_f the surfaces separate force-free (δ̇ < 0 stays constant), so
    this e is the rebound's.  e(b) falls monotonically from 1 (b = 0) through e⁻² (b = 1) to 0
    (b → ∞, e ≈ (2b)⁻²): every e ∈ (0, 1] has one b.  (The unclamped law has
    e = exp(−πb/√(1 − b²)), :func:`damping_ratio`.)"""
    b = float(b)
    if not b >= 0.0:
        raise ValueError(f"the damping ratio must be >= 0, got {b!r}")
    if b == 0.0:
        return 1.0
    if b < 1.0:
        u = math.sqrt((1.0 - b) * (1.0 + b)) / b            # ω/β
        g = math.atan(u) / u if u > 1e-6 else 1.0 - u * u / 3.0
        return math.exp(-2.0 * g)
    if b == 1.0:
        return math.exp(-2.0)
    s = math.sqrt((b - 1.0) * (b + 1.0)) / b                # Ω/β
    # artanh(s) = ln(b (1 + s)), written without the cancellation of 1 − s
    g = math.log1p((b - 1.0) + b * s) / s if s > 1e-6 else 1.0 + s * s / 3.0
    return math.exp(-2.0 * g)


def clamped_damping_ratio(restitution: float) -> float:
    """The damping ratio b = β/ω₀ of the clamped linear spring–dashpot whose restitution is
    ``restitution`` (the inverse of :func:`clamped_restitution`, by Brent's method on a bracket
    widened until it holds the root; to 1e-14 relative).  Raises ValueError outside (0, 1]."""
    e = float(restitution)
    if not 0.0 < e <= 1.0:
        raise ValueError(f"the clamped linear law reaches every restitution in (0, 1], not {e!r}")
    if e == 1.0:
        return 0.0
    from scipy.optimize import brentq

    target = math.log(e)
    f = lambda b: math.log(clamped_restitution(b)) - target   # noqa: E731  (decreasing in b)
    hi = 1.0
    while f(hi) > 0.0:
        hi *= 2.0
    return brentq(f, 0.0, hi, xtol=1e-300, rtol=1e-14, maxiter=500)


def clamped_contact_time(w0: float, beta: float) -> float:
    """The duration t_f [s] of a clamped linear contact (ω₀ = √(k/m*), β = γ_n/2, both in
    rad/s): 2 arctan(ω/β)/ω, 2/β at critical damping, 2 artanh(Ω/β)/Ω overdamped (see
    :func:`clamped_restitution`); π/ω₀ without damping."""
    if beta <= 0.0:
        return math.pi / w0
    b = beta / w0
    if b < 1.0:
        w = w0 * math.sqrt((1.0 - b) * (1.0 + b))
        return 2.0 * math.atan2(w, beta) / w
    if b == 1.0:
        return 2.0 / beta
    om = w0 * math.sqrt((b - 1.0) * (b + 1.0))
    return 2.0 * math.log1p((b - 1.0) + b * (om / beta)) / om


def bead_mass(radius: float, density: float) -> float:
    return density * 4.0 / 3.0 * math.pi * radius ** 3


@dataclass(frozen=True)
class ContactParameters:
    """Derived, per-scene contact constants (SI)."""

    model: str
    kn: float
    kt: float
    gamma_n: float        # bead–bead, per unit effective mass [1/s]
    gamma_t: float
    gamma_n_wall: float   # bead–wall, per unit mass [1/s]
    gamma_t_wall: float
    mu: float
    mu_wall: float
    zeta: float           # damping ratio: ζ(e) (hooke, hertz) or b(e) = β/ω₀ (hooke_clamped)
    e_star: float
    g_star: float


def contact_parameters(cfg) -> ContactParameters:
    c = cfg.contact
    r = cfg.bead.radius
    m = bead_mass(r, cfg.bead.density)
    if c.model == "hooke_clamped":
        try:
            zeta = clamped_damping_ratio(c.restitution)
        except ValueError as err:
            from ..config import ConfigError

            raise ConfigError("contact.restitution", str(err)) from None
    else:
        zeta = damping_ratio(c.restitution)
    kn = c.stiffness
    gn = 2.0 * zeta * math.sqrt(kn / (0.5 * m))
    gnw = gn if c.lammps_wall_damping else 2.0 * zeta * math.sqrt(kn / m)
    E, nu = c.youngs_modulus, c.poisson_ratio
    G = E / (2.0 * (1.0 + nu))
    return ContactParameters(
        model=c.model, kn=kn, kt=c.tangential_ratio * kn,
        gamma_n=gn, gamma_t=c.tangential_damping_ratio * gn,
        gamma_n_wall=gnw, gamma_t_wall=c.tangential_damping_ratio * gnw,
        mu=c.friction, mu_wall=c.wall_friction, zeta=zeta,
        e_star=E / (2.0 * (1.0 - nu * nu)), g_star=G / (2.0 * (2.0 - nu)),
    )


def max_rotation_frequency(cfg) -> float:
    """The largest |f| [Hz] the rotation schedule reaches."""
    rot = cfg.rotation
    fs = [rot.frequency, rot.final_frequency] + [s[0] for s in rot.steps]
    return max(abs(f) for f in fs)


def _impact_velocity(cfg, r: float) -> float:
    v = float(cfg.time.impact_velocity)
    if v > 0:
        return v
    g_eff = cfg.gravity * (1.0 - cfg.fluid.density / cfg.bead.density)
    if cfg.forces.drag:
        vs = 2.0 * (cfg.bead.density - cfg.fluid.density) * cfg.gravity * r * r / (9.0 * cfg.fluid.viscosity)
    else:
        vs = math.sqrt(max(4.0 * g_eff * cfg.tube.radius, 0.0))
    vw = 2.0 * math.pi * max_rotation_frequency(cfg) * cfg.tube.radius
    return max(vs, vw, 0.1)


def _contacts(cfg, r_min: float, n_beads: int):
    """[(name, m_eff, r_star)] of the contact types present."""
    m = bead_mass(r_min, cfg.bead.density)
    out = [("bead-wall", m, r_min)]
    if n_beads >= 2 and cfg.forces.contacts:
        out.insert(0, ("bead-bead", 0.5 * m, 0.5 * r_min))
    return out


def contact_time(cfg, radius: Optional[Sequence[float]] = None):
    """(t_c, ω₀, name) of the stiffest contact: the shortest contact duration [s], the
    undamped angular frequency [rad/s] entering the stable limit and which contact it is."""
    r_min, n = _radius_info(cfg, radius)
    p = contact_parameters(cfg)
    best = None
    for name, meff, rstar in _contacts(cfg, r_min, n):
        if p.model in LINEAR_MODELS:
            k_eff = max(p.kn, 3.5 * p.kt)
            w0 = math.sqrt(k_eff / meff)
            gam = p.gamma_n if name == "bead-bead" else p.gamma_n_wall
            wd2 = p.kn / meff - (0.5 * gam) ** 2
            if p.model == "hooke_clamped":
                tc = clamped_contact_time(math.sqrt(p.kn / meff), 0.5 * gam)
            else:
                tc = math.pi / math.sqrt(wd2) if wd2 > 0 else math.pi / w0
            tc = min(tc, math.pi / w0) if 3.5 * p.kt > p.kn else tc
            if p.model == "hooke_clamped":
                # a strong (overdamped) dashpot, explicit: keep γ_n h ≤ 1 at the stable limit
                w0 = max(w0, STABLE_FRACTION * math.pi * gam)
        else:
            v = _impact_velocity(cfg, r_min)
            es = p.e_star
            dmax = (15.0 * meff * v * v / (16.0 * es * math.sqrt(rstar))) ** 0.4
            tc = 2.87 * (meff * meff / (rstar * es * es * v)) ** 0.2
            sn = 2.0 * es * math.sqrt(rstar * dmax)
            st = 8.0 * p.g_star * math.sqrt(rstar * dmax)
            w0 = math.sqrt(max(sn, 3.5 * st) / meff)
        if best is None or math.pi / w0 < math.pi / best[1]:
            best = (tc, w0, name)
    return best


def _radius_info(cfg, radius):
    if radius is None:
        r = cfg.bead.radius
        if cfg.bead.polydisperse and cfg.bead.radius_min is not None:
            r = cfg.bead.radius_min
        return r, 2
    a = np.atleast_1d(np.asarray(radius, dtype=float))
    if a.size == 0:
        return cfg.bead.radius, 0
    return float(a.min()), int(a.size)


def stable_limit(cfg, radius=None) -> float:
    """dt_max = 0.2·π/ω₀ of the stiffest contact [s]."""
    _, w0, _ = contact_time(cfg, radius)
    return STABLE_FRACTION * math.pi / w0


def choose_dt(cfg, radius=None) -> float:
    """The time step [s]: ``time.safety``·t_c (capped at the stable limit) when ``time.dt`` is
    'auto', else the user's dt, refused (UnstableError) above the stable limit.
    ``radius``: the beads' radii (array; its length tells whether bead–bead contacts exist);
    None uses the config's smallest radius and assumes N ≥ 2."""
    tc, w0, name = contact_time(cfg, radius)
    limit = STABLE_FRACTION * math.pi / w0
    if isinstance(cfg.time.dt, str):
        return min(cfg.time.safety * tc, limit)
    dt = float(cfg.time.dt)
    if dt > limit:
        raise UnstableError(
            f"time.dt = {dt:.4g} s exceeds the stable limit {limit:.4g} s (0.2·π/ω₀ of the stiffest, {name} "
            f"contact, ω₀ = {w0:.4g} rad/s, contact time t_c = {tc:.4g} s); use time.dt: auto "
            f"(gives {min(cfg.time.safety * tc, limit):.4g} s) or a smaller step")
    return dt
