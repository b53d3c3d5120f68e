r"""Body and fluid force terms of the DEM (seed eqs. 4–8), one ``@ti.func`` per term, SI units.

Geometry: tube axis z, gravity −ŷ, the fluid in rigid rotation with angular velocity ω_f ẑ,
so its velocity at x is v_f = ω_f ẑ × x = ω_f(−y, x, 0).  V = 4/3 π r³ is the bead volume.

* :func:`gravity_buoyancy` — seed eq. 4: F_G,res = V (ρ_p − ρ_f) g, g = −|g| ŷ.
* :func:`centrifugal_buoyancy` — seed eq. 8: F_cb = −V ρ_f ω_f² x_⊥ (the radial pressure
  gradient of the rigidly rotating fluid; x_⊥ = (x, y, 0)).
* :func:`stokes_drag_coefficient` — seed eqs. 5–7: F_S = −c (v − v_f) with
  c = 6πηr λ(d) [· (1 + 0.15 Re_p^0.687) with Schiller–Naumann], d = max(R − |x_⊥| − r, δ)
  the surface-to-wall gap floored at the roughness δ (seed), λ Brenner's factor.
* :func:`added_mass_force` — optional, off by default.  With the added-mass coefficient C_m
  (½ for a sphere) the bead's equation of motion in the undisturbed flow u_f is
  (m + C_m ρ_f V) dv/dt = F + (1 + C_m) ρ_f V Du_f/Dt  (Maxey & Riley, Phys. Fluids 26, 883
  (1983), inviscid terms; the "1" is the pressure-gradient/Froude–Krylov force).  For rigid
  rotation Du_f/Dt = −ω_f² x_⊥ + ω̇_f ẑ × x.  The "1·ρ_f V (−ω_f² x_⊥)" part is the seed's
  centrifugal buoyancy (eq. 8, its own term); this function returns the rest,
  C_m ρ_f V (−ω_f² x_⊥ + ω̇_f ẑ × x) + ρ_f V ω̇_f ẑ × x, and the inertia becomes m + C_m ρ_f V.
* :func:`exponential_kick` — the exact solution of m dv/dt = F − c (v − v_f) with F, c, v_f
  frozen over the interval h:  v(h) = v_∞ + (v − v_∞) e^{−h c/m},  v_∞ = v_f + F/c.
  The drag relaxation time m/c (≈ 80 µs at the seed's δ = 1 µm) therefore never limits the
  time step.
"""

from __future__ import annotations

import math

import taichi as ti

__all__ = [
    "bead_volume",
    "gravity_buoyancy",
    "centrifugal_buoyancy",
    "fluid_velocity",
    "wall_gap",
    "schiller_naumann",
    "stokes_drag_coefficient",
    "added_mass_force",
    "one_minus_exp",
    "exponential_kick",
    "ADDED_MASS_COEFFICIENT",
]

from .model import ADDED_MASS_COEFFICIENT  # C_m of a sphere (the one definition)

FOUR_THIRDS_PI = 4.0 / 3.0 * math.pi
SIX_PI = 6.0 * math.pi


@ti.func
def bead_volume(r):
    """V = 4/3 π r³ [m³]."""
    return FOUR_THIRDS_PI * r * r * r


@ti.func
def gravity_buoyancy(volume, rho_p, rho_f, g):
    """Seed eq. 4: V (ρ_p − ρ_f) g with g = −|g| ŷ [N]."""
    return ti.Vector([0.0, -volume * (rho_p - rho_f) * g, 0.0])


@ti.func
def centrifugal_buoyancy(x, volume, rho_f, omega_f):
    """Seed eq. 8: −V ρ_f ω_f² x_⊥ [N] (x_⊥ = (x, y, 0))."""
    a = -volume * rho_f * omega_f * omega_f
    return ti.Vector([a * x[0], a * x[1], 0.0])


@ti.func
def fluid_velocity(x, omega_f):
    """Rigid rotation: v_f = ω_f ẑ × x = ω_f (−y, x, 0) [m/s]."""
    return ti.Vector([-omega_f * x[1], omega_f * x[0], 0.0])


@ti.func
def wall_gap(x, r, tube_radius, roughness):
    """Surface-to-wall gap d = R − |x_⊥| − r, floored at the roughness δ (seed) [m]."""
    rho = ti.sqrt(x[0] * x[0] + x[1] * x[1])
    return ti.max(tube_radius - rho - r, roughness)


@ti.func
def schiller_naumann(re):
    """Schiller & Naumann (1933) drag correction 1 + 0.15 Re_p^0.687 (Re_p < ~800)."""
    return 1.0 + 0.15 * ti.pow(re, 0.687)


@ti.func
def stokes_drag_coefficient(r, eta, lam):
    """Seed eq. 5: c = 6πηr·λ [kg/s], so that F_S = −c (v_p − v_f)."""
    return SIX_PI * eta * r * lam


@ti.func
def added_mass_force(x, volume, rho_f, omega_f, alpha_f, c_m):
    """Fluid-acceleration force of the rotating fluid beyond the seed's eq. 8 (see module
    docstring): C_m ρ_f V (−ω_f² x_⊥ + ω̇_f ẑ×x) + ρ_f V ω̇_f ẑ×x [N]."""
    cv = c_m * rho_f * volume
    a = -cv * omega_f * omega_f
    b = (cv + rho_f * volume) * alpha_f
    return ti.Vector([a * x[0] - b * x[1], a * x[1] + b * x[0], 0.0])


@ti.func
def one_minus_exp(a):
    """1 − e^{−a} for a ≥ 0 without cancellation (6-term Taylor series below a = 1e-2,
    truncation error < a⁶/720 relative)."""
    res = a * 0.0
    if a < 1e-2:
        res = a * (1.0 - a * 0.5 * (1.0 - a * (1.0 / 3.0) * (1.0 - a * 0.25 * (1.0 - a * 0.2 * (1.0 - a * (1.0 / 6.0))))))
    else:
        res = 1.0 - ti.exp(-a)
    return res


@ti.func
def exponential_kick(v, v_f, force, c, mass, h):
    """Exact integration over h of m dv/dt = F − c (v − v_f) with F, c, v_f frozen:
    v + (v_∞ − v)(1 − e^{−hc/m}), v_∞ = v_f + F/c."""
    return exponential_kick_factor(v, v_f, force, c, one_minus_exp(h * c / mass))


@ti.func
def exponential_kick_factor(v, v_f, force, c, ome):
    """``exponential_kick`` with the factor ome = 1 − e^{−hc/m} given (computed once when
    two half kicks share x, hence c): v + (v_f + F/c − v)·ome."""
    v_inf = v_f + force / c
    return v + (v_inf - v) * ome
