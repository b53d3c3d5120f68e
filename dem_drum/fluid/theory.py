r"""Exact and asymptotic solutions used to validate the tube-flow solver (SI units).

Spin-up of a periodic (infinitely long) tube
--------------------------------------------
The wall's rate steps by Δω at t = 0 with the water in rigid rotation at the old rate.  The
flow stays axisymmetric and purely azimuthal; the increment over the old rigid rotation obeys
∂v/∂t = ν(∂_r² + ∂_r/r − 1/r²)v, v(R, t) = ΔωR, v(r, 0) = 0, solved by separation of variables:

.. math::  v(r, t) = Δω r + 2ΔωR \sum_n \frac{J_1(j_n r/R)}{j_n J_0(j_n)} e^{−j_n^2 ν t/R^2},

j_n the positive zeros of J₁ (the series is the Fourier–Bessel expansion of −Δω r, using
∫_0^R r² J₁(j_n r/R) dr = −R³J₀(j_n)/j_n and ∫_0^R r J₁²(j_n r/R) dr = R²J₀²(j_n)/2).

Inviscid inertial (Kelvin) modes of a rotating cylinder
-------------------------------------------------------
Kelvin (1880); Greenspan (1968) §2.7.  Linearised about rigid rotation, in the rotating frame,
∂u/∂t + 2Ωẑ×u = −∇p, ∇·u = 0, u_r(R) = 0.  For u, p ∝ exp(i(mθ + kz − ωt)):

    −iωu_r − 2Ωu_θ = −p′,  −iωu_θ + 2Ωu_r = −imp/r,  −iωu_z = −ikp,

so with Δ = 4Ω² − ω²: u_r = i(ωp′ − 2Ωmp/r)/Δ, u_θ = (2Ωp′ − ωmp/r)/Δ, u_z = kp/ω, and
continuity gives Bessel's equation for p: p = J_m(ξr/R), ξ² = k²R²(4Ω²/ω² − 1), real for
|ω| < 2Ω.  The wall condition u_r(R) = 0 is the dispersion relation

.. math::  ξ J_m′(ξ) = (2Ωm/ω) J_m(ξ).

With s = ω/(2Ω), |s| = kR/√(ξ² + k²R²); the retrograde branch (s < 0) reads
ξJ_m′(ξ) + m√(ξ² + k²R²)/(kR)·J_m(ξ) = 0, and its smallest root ξ gives the largest |ω|.

Resonance with the gravity forcing (m = 1, ω = −Ω): ξJ₁′(ξ) + 2J₁(ξ) = 0 and kR = ξ/√3
(:func:`resonant_wavelengths`: ξ = 2.7346, 5.6914, 8.7666 → λ/R = 2π√3/ξ = 3.98, 1.91, 1.24).

Viscous damping (side-wall boundary layer)
------------------------------------------
An oscillating boundary layer of thickness √(ν/|ω|) on the side wall damps the mode at a rate
of order E^{1/2}Ω, E = ν/(ΩR²) (Greenspan 1968 §2.8; Kerswell & Barenghi, JFM 285 (1995) 203
for the cylinder).  :func:`kelvin_boundary_layer_decay` evaluates the standard estimate from the
energy dissipated in a Stokes layer under the inviscid tangential slip U_s at the wall,
D = ρ∮ √(|ω|ν/2)·|U_s|²/2 dA (time-averaged, Stokes' second problem; Landau & Lifshitz,
*Fluid Mechanics* §24), giving the amplitude decay rate σ = D/(2E_k), E_k = (ρ/4)∫|u|²dV.
This neglects the Coriolis modification of the layer (the layer of a rotating fluid has the two
thicknesses √(ν/|ω ± 2Ω|)); it is an order-of-magnitude check, not an exact result.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq
from scipy.special import j0, j1, jn_zeros, jv, jvp

__all__ = ["spinup_profile", "viscous_spinup_time", "kelvin_retrograde", "kelvin_mode", "resonant_roots", "resonant_wavelengths", "retrograde_orders",
           "kelvin_boundary_layer_decay", "kelvin_viscous"]


def spinup_profile(r, t, radius: float, nu: float, domega: float, nterms: int = 400) -> np.ndarray:
    """Azimuthal velocity increment v(r, t) [m/s] after a step Δω of the wall (series above)."""
    r = np.asarray(r, dtype=float)
    jn = jn_zeros(1, nterms)
    x = r[..., None] / radius
    if t <= 0:
        return np.zeros_like(r)
    ser = (j1(jn * x) * np.exp(-(jn ** 2) * nu * t / radius ** 2) / (jn * j0(jn))).sum(axis=-1)
    return domega * r + 2.0 * domega * radius * ser


def viscous_spinup_time(radius: float, nu: float) -> float:
    """τ₁ = R²/(j₁,₁²ν) [s], j₁,₁ = 3.8317 the first zero of J₁: the e-folding time of the slowest
    term of the spin-up series above, the last part of the mean azimuthal flow of a periodic tube
    (no end walls, so no Ekman layers) to settle after a change of the wall's rate or of a steady
    forcing.  For the seed's tube (R = 11.86 mm, water at 20 °C) about 9.6 s."""
    if radius <= 0.0 or nu <= 0.0:
        raise ValueError(f"viscous_spinup_time: radius and nu must be > 0, got {radius}, {nu}")
    return float(radius ** 2 / (float(jn_zeros(1, 1)[0]) ** 2 * nu))


def _roots(fun, count: int = 1, xmax: float = 60.0, n: int = 60000) -> list:
    """The first ``count`` roots of ``fun`` in (0, xmax], from its sign changes on n nodes."""
    xs = np.linspace(1e-6, xmax, n)
    f = fun(xs)
    idx = np.nonzero(np.sign(f[1:]) != np.sign(f[:-1]))[0][:count]
    if idx.size < count:
        raise ValueError(f"{idx.size} of {count} roots found below {xmax}")
    return [brentq(fun, xs[i], xs[i + 1], xtol=1e-14, rtol=1e-15, maxiter=200) for i in idx]


def _retrograde_relation(m: int, kR: float):
    """ξJ_m′(ξ) + m√(ξ² + k²R²)/(kR)·J_m(ξ): zero at the retrograde modes (module text)."""
    if m < 1 or kR <= 0:
        raise ValueError("need m ≥ 1 and kR > 0")

    def F(xi):
        return xi * jvp(m, xi) + m * np.sqrt(xi ** 2 + kR ** 2) / kR * jv(m, xi)

    return F


def kelvin_retrograde(m: int, kR: float):
    """(ω/Ω, ξ) of the retrograde inertial mode of azimuthal order m ≥ 1 with the largest |ω|."""
    return retrograde_orders(m, kR, 1)[0]


def retrograde_orders(m: int, kR: float, count: int = 2) -> list:
    """(ω/Ω, ξ) of the retrograde inertial modes of azimuthal order m ≥ 1 at the axial wavenumber
    kR, for the first ``count`` radial orders, in order of ξ (the first is the mode with the
    largest |ω|): the first roots ξ of the retrograde relation, ω/Ω = −2kR/√(ξ² + k²R²)."""
    if count < 1:
        raise ValueError("need count ≥ 1")
    F = _retrograde_relation(m, kR)
    return [(-2.0 * kR / math.sqrt(xi ** 2 + kR ** 2), xi) for xi in _roots(F, count)]


def kelvin_mode(r, m: int, k: float, omega_ratio: float, xi: float, radius: float, Omega: float):
    """Complex radial profiles (u_r, u_θ, u_z) of the mode ∝ e^{i(mθ + kz − ωt)}, ω = ratio·Ω,
    for the pressure eigenfunction p = J_m(ξr/R) [units: m/s per unit p]."""
    r = np.asarray(r, dtype=float)
    w = omega_ratio * Omega
    a = xi / radius
    p = jv(m, a * r)
    dp = a * jvp(m, a * r)
    det = 4.0 * Omega ** 2 - w ** 2
    ur = 1j * (w * dp - 2.0 * Omega * m * p / r) / det
    ut = (2.0 * Omega * dp - w * m * p / r) / det + 0j
    uz = (k * p / w) + 0j
    return np.array([ur, ut, uz])


def resonant_roots(count: int = 3, omega_ratio: float = -1.0) -> np.ndarray:
    """The first roots ξ of ξJ₁′(ξ) = (2Ω/ω)J₁(ξ), the m = 1 modes at the frequency ω =
    ``omega_ratio``·Ω (retrograde: −2 < ratio < 0; the gravity forcing is −1, where the relation
    reads ξJ₁′(ξ) + 2J₁(ξ) = 0)."""
    s = float(omega_ratio)
    if not -2.0 < s < 0.0:
        raise ValueError(f"omega_ratio: a retrograde inertial mode needs -2 < omega/Omega < 0, got {s}")

    def F(x):
        return x * jvp(1, x) - (2.0 / s) * jv(1, x)

    xs = np.linspace(0.1, 5.0 * count + 10.0, 20000)
    f = F(xs)
    idx = np.nonzero(np.sign(f[1:]) != np.sign(f[:-1]))[0][:count]
    return np.array([brentq(F, xs[i], xs[i + 1], xtol=1e-14) for i in idx])


def resonant_wavelengths(count: int = 3, omega_ratio: float = -1.0) -> np.ndarray:
    """λ/R = 2π√(4/s² − 1)/ξ of the m = 1 modes of the first ``count`` radial orders at the
    frequency ω = sΩ, s = ``omega_ratio`` (ξ² = k²R²(4Ω²/ω² − 1)); at s = −1, λ/R = 2π√3/ξ."""
    s = float(omega_ratio)
    return 2.0 * math.pi * math.sqrt(4.0 / s ** 2 - 1.0) / resonant_roots(count, s)


def kelvin_boundary_layer_decay(m: int, k: float, omega_ratio: float, xi: float, radius: float,
                                Omega: float, nu: float) -> float:
    """Stokes-layer estimate of the amplitude decay rate σ [1/s] of the mode (see module text)."""
    w = abs(omega_ratio) * Omega
    # slip at the wall: u_θ(R), u_z(R) of the inviscid mode (u_r(R) = 0)
    ur, ut, uz = kelvin_mode(np.array([radius]), m, k, omega_ratio, xi, radius, Omega)
    slip2 = abs(ut[0]) ** 2 + abs(uz[0]) ** 2
    # per unit length and unit ρ: D = √(ων/2)·|U_s|²/2 · 2πR ; E_k = (1/4)∫|u|² 2πr dr
    gx, gw = np.polynomial.legendre.leggauss(400)
    rr = 0.5 * radius * (gx + 1.0)
    ww = 0.5 * radius * gw
    u = kelvin_mode(rr, m, k, omega_ratio, xi, radius, Omega)
    ek = 0.25 * float(((np.abs(u) ** 2).sum(axis=0) * rr * ww).sum()) * 2.0 * math.pi
    D = math.sqrt(w * nu / 2.0) * 0.5 * slip2 * 2.0 * math.pi * radius
    return D / (2.0 * ek)


def kelvin_viscous(m: int, k: float, radius: float, Omega: float, nu: float):
    r"""Complex frequency ω/Ω of the retrograde mode with the viscous corrections to O(E^{1/2}):

    * side wall: the oscillating layer has the plain Stokes-layer structure because Ω·n = 0 on the
      side wall (Greenspan 1968 §2.6: the layer thicknesses are √(ν/|ω ± 2Ω·n|)), so the tangential
      slip U_s decays as e^{−λy}, λ = (1 − i sgn ω)/δ, δ = √(2ν/|ω|); mass conservation in the layer
      turns the no-penetration condition into the transpiration condition
      u_r(R) = −(1/λ)(imU_θ/R + ikU_z) for the inviscid interior (displacement-thickness argument,
      e.g. Greenspan §2.8, Kerswell & Barenghi 1995);
    * interior: every velocity component of the mode is a constant-coefficient derivative of
      p = J_m(ξr/R)e^{i(mθ+kz)}, so ν∇²u = −νκ²u with κ² = ξ²/R² + k², i.e. ω = ω′ − iνκ² where ω′
      satisfies the inviscid relations.

    Returns (ω/Ω complex, amplitude decay rate σ = −Im ω [1/s])."""
    w0, xi0 = kelvin_retrograde(m, k * radius)
    w0 *= Omega

    def residual(w):
        xi = k * radius * np.sqrt(4.0 * Omega ** 2 / w ** 2 - 1.0 + 0j)
        a = xi / radius
        p = jv(m, a * radius)
        dp = a * jvp(m, a * radius)
        det = 4.0 * Omega ** 2 - w ** 2
        ur = 1j * (w * dp - 2.0 * Omega * m * p / radius) / det
        ut = (2.0 * Omega * dp - w * m * p / radius) / det
        uz = k * p / w
        lam = (1.0 - 1j * np.sign(w.real)) / math.sqrt(2.0 * nu / abs(w.real))
        return ur + (1j * m * ut / radius + 1j * k * uz) / lam

    from scipy.optimize import newton

    wp = newton(residual, w0 * (1 + 1e-3) + 0j, x1=w0 * (1 - 1e-3) + 1e-3j, tol=1e-13, maxiter=200)
    xi = k * radius * np.sqrt(4.0 * Omega ** 2 / wp ** 2 - 1.0 + 0j)
    kap2 = (xi / radius) ** 2 + k ** 2
    w = wp - 1j * nu * kap2
    return complex(w / Omega), float(-w.imag)
