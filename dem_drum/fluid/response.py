r"""The water's linear response to the bead layer's weight, against the axial wavelength (SI units).

Why
---
In the tube's frame gravity turns backwards at −Ω. A wall layer of beads whose axial density is
modulated as 1 + a cos(kz) therefore pushes on the water (through the drag of beads that do not
ride rigidly with the wall) with a body force of azimuthal order m = 1 and frequency ω = −Ω,

.. math::  f(r, θ, z, t) = F_0\, g(r) \cos(kz)\, \hat e(t),\qquad
           \hat e(t) = (\cos φ(t), \sin φ(t), 0),\quad φ(t) = −Ω t,

in the tube's Cartesian axes, i.e. in cylindrical components f_r = F_0 g(r) cos(kz) cos(θ − φ),
f_θ = −F_0 g(r) cos(kz) sin(θ − φ), f_z = 0 [m/s² per unit mass of water]. g(r) is the radial
shape of the forcing: 1 over the whole section (``profile="uniform"``) or exp(−((R − r)/w)²), a
layer of width w at the wall (``profile="wall"``, where the beads are).

The water in a rotating cylinder carries inertial (Kelvin) modes exp(i(mθ + kz − ωt)). The
forcing is in resonance with the m = 1 mode of frequency ω = −Ω, which exists at kR = ξ/√3 with
ξJ₁′(ξ) + 2J₁(ξ) = 0 (:func:`dem_drum.fluid.theory.resonant_wavelengths`: λ = 3.98 R, 1.91 R,
…). With viscosity the mode is damped at σ ≈ E^{1/2}Ω (:func:`~dem_drum.fluid.theory.kelvin_viscous`)
and the response is finite: near resonance a damped oscillator's,
|û|² ∝ 1/((Re ω_v(k) + Ω)² + σ(k)²), so the response against k peaks where Re ω_v(k) = −Ω
(:func:`viscous_resonance`) with a width set by σ.

What is computed
----------------
:func:`forced_response` integrates the tube flow (:class:`~dem_drum.fluid.solver.TubeFlow`, the
same solver and scheme as the coupled runs) in a periodic section of length L = λ (so k = 2π/λ is
its first axial mode) from rest under f for ``duration`` seconds, long against the damping time
1/σ, and reports the kinetic energy averaged over the last ``average`` fraction of the run as
the gain G = ⟨|u|²⟩/(F_0/Ω)² (volume mean over the section; F_0/Ω is the velocity that the force
gives free water in one radian of its turn). Assumptions: the force is small (linear response:
G does not depend on F_0, tested); it is held over each step at its mid-step value (the scheme's
f is constant over a step), which changes a force turning by ΩΔt per step by the factor
sinc(ΩΔt/2) in amplitude, ≥ 0.998 at the default step; the beads' own response to the water is
left out: this is the water's half of the coupled problem.

On a mean flow
--------------
The coupled runs' water does not stay at rest in the tube's frame: the beads spin it up into a
mean azimuthal flow U(r) (docs/fluid.md §12). ``mean_flow=(r, U)`` runs the same forced problem on
that flow instead of on rest: the water starts as u = U(r) θ̂ (interpolated onto the solver's
nodes, zero at the wall) and a steady body force f_θ = −ν(∂_r² + ∂_r/r − 1/r²)U holds it (the
solver's own discrete Laplacian of the mean mode). An axisymmetric azimuthal flow is an exact
steady state of the scheme with that force: its advection u×ω and its Coriolis force are radial
and go into the pressure, and the RK3/Crank–Nicolson substeps map U onto itself
(α_j − γ_j − ζ_j = −β_j). The response is then the energy of every mode but the mean one,
(m, k) = (0, 0) — what the turning force adds to U — and the perturbation feels U's Doppler shift
and its vorticity through the nonlinear terms.
"""

from __future__ import annotations

import math
import time
from typing import Optional, Sequence

import numpy as np

from .solver import TubeFlow, tube_flow
from .theory import kelvin_viscous, resonant_wavelengths

__all__ = ["PROFILES", "forcing_field", "forced_response", "response_curve", "viscous_resonance", "lorentzian_fit"]

#: radial shapes of the forcing
PROFILES = ("uniform", "wall")


def forcing_field(fl: TubeFlow, t: float, omega: float, amplitude: float, k: float, g: np.ndarray,
                  out: Optional[np.ndarray] = None) -> np.ndarray:
    """f (3, nr, ntheta, nz) [m/s²] in cylindrical components at time t (module text)."""
    th = fl.theta[None, :, None]
    phi = -omega * t
    c = amplitude * g[:, None, None] * np.cos(k * fl.z)[None, None, :]
    f = np.zeros((3, fl.nr, fl.ntheta, fl.nz)) if out is None else out
    f[0] = c * np.cos(th - phi)
    f[1] = -c * np.sin(th - phi)
    f[2] = 0.0
    return f


def _profile(r: np.ndarray, radius: float, profile: str, width: float) -> np.ndarray:
    if profile == "uniform":
        return np.ones_like(r)
    if profile == "wall":
        return np.exp(-((radius - r) / width) ** 2)
    raise ValueError(f"profile: {profile!r} is not one of {', '.join(PROFILES)}")


def forced_response(radius: float, wavelength: float, nu: float, rho: float, frequency: float, *,
                    nr: int = 24, ntheta: int = 8, nz: int = 8, profile: str = "uniform",
                    width: float = 3.0e-4, amplitude: float = 1.0e-4, duration: float = 30.0,
                    cfl: float = 0.2, average: float = 0.2, backend: str = "numpy", device: str = "cpu",
                    mean_flow: Optional[tuple] = None) -> dict:
    """The water's steady response to the forcing of the module text in a periodic section of
    length ``wavelength`` [m], the tube turning at ``frequency`` [Hz]; returns a dict with
    ``gain`` (G), ``energy_j``, ``fluctuation`` (relative r.m.s. of the energy over the averaging
    window: small once the response is steady), ``settled`` (energy at 60 % over that at the end
    of the run), ``dt_s``, ``steps``, ``wall_s`` and the inputs.  ``backend``/``device``: the
    solver's (``fluid.grid.backend``/``device``: numpy on the CPU, or torch on ``device``).
    ``mean_flow``: None (the water at rest in the tube's frame) or (r [m], U [m/s]), a mean
    azimuthal flow to force on top of (module text); the gain then counts the energy of the modes
    other than the mean one."""
    if not (wavelength > 0 and radius > 0 and frequency > 0 and duration > 0 and 0 < average <= 1):
        raise ValueError("wavelength, radius, frequency and duration must be > 0 and average in (0, 1]")
    omega = 2.0 * math.pi * frequency
    dt = cfl * math.sqrt(3.0) / (2.0 * omega)
    fl = tube_flow(radius, wavelength, nu, rho, nr, ntheta, nz, dt, omega_max=omega, workers=1, backend=backend,
                   device=device)
    k = 2.0 * math.pi / wavelength
    g = _profile(fl.r, radius, profile, width)
    n = max(1, int(round(duration / dt)))
    energy = np.empty(n)
    f = np.zeros((3, fl.nr, fl.ntheta, fl.nz))
    hold = None
    if mean_flow is not None:
        hold = _hold_mean_flow(fl, *mean_flow)
    t0 = time.perf_counter()
    for s in range(n):
        forcing_field(fl, (s + 0.5) * dt, omega, amplitude, k, g, out=f)
        if hold is not None:
            f[1] += hold[:, None, None]
        fl.step(omega, 0.0, f)
        energy[s] = fl.kinetic_energy(mean=hold is None)
    wall = time.perf_counter() - t0
    tail = energy[-max(1, int(round(average * n))):]
    volume = math.pi * radius ** 2 * wavelength
    mean_u2 = 2.0 * float(tail.mean()) / (rho * volume)
    return {"wavelength_m": wavelength, "wavelength_over_R": wavelength / radius, "frequency_hz": frequency,
            "profile": profile, "width_m": width if profile == "wall" else None, "amplitude_m_s2": amplitude,
            "gain": mean_u2 / (amplitude / omega) ** 2, "energy_j": float(tail.mean()),
            "fluctuation": float(tail.std() / tail.mean()) if tail.mean() > 0 else 0.0,
            "settled": float(energy[int(0.6 * (n - 1))] / energy[-1]) if energy[-1] > 0 else float("nan"),
            "grid": [nr, ntheta, nz], "dt_s": dt, "steps": n, "duration_s": n * dt, "wall_s": wall,
            "mean_flow": mean_flow is not None}


def _hold_mean_flow(fl: TubeFlow, r, U) -> np.ndarray:
    """Set the water to the azimuthal flow U(r) (interpolated onto the nodes, zero at the wall) and
    return the body force f_θ(r) = −ν𝓛U that holds it steady (module text), on the nodes."""
    r, U = np.asarray(r, dtype=float), np.asarray(U, dtype=float)
    if r.ndim != 1 or r.shape != U.shape or r.size < 2 or np.any(np.diff(r) <= 0) or not np.all(np.isfinite(U)):
        raise ValueError("mean_flow: expected (r, U), two equal 1-D arrays, r ascending, U finite")
    u = np.interp(fl.r, r, U)
    u[-1] = 0.0
    uh = np.zeros_like(fl.uh)
    uh[1, :, 0, 0] = u
    fl.set_spectral(uh, project=False)
    return -fl.nu * TubeFlow._laplacian(fl, uh)[1, :, 0, 0].real      # the host arrays on any backend


def response_curve(radius: float, wavelengths: Sequence[float], nu: float, rho: float, frequency: float,
                   **kw) -> list:
    """:func:`forced_response` at each wavelength [m]."""
    return [forced_response(radius, lam, nu, rho, frequency, **kw) for lam in wavelengths]


def viscous_resonance(radius: float, nu: float, frequency: float) -> dict:
    """The wavelength where the viscous retrograde m = 1 mode of the first radial order has the
    frequency −Ω exactly (Re ω_v(k) = −Ω, :func:`~dem_drum.fluid.theory.kelvin_viscous`, which
    follows that mode only; the inviscid resonance is at 3.98 R), with the mode's decay rate σ
    there and dω_v/dk, which turn σ into the resonance's half-width in k, Δk ≈ σ/|dω_v/dk|."""
    from scipy.optimize import brentq

    omega = 2.0 * math.pi * frequency

    def detune(lam):
        w, _ = kelvin_viscous(1, 2.0 * math.pi / lam, radius, omega, nu)
        return w.real + 1.0

    lam0 = float(resonant_wavelengths(1)[0]) * radius
    lam = brentq(detune, 0.8 * lam0, 1.2 * lam0, xtol=1e-12 * lam0)
    k = 2.0 * math.pi / lam
    w, sigma = kelvin_viscous(1, k, radius, omega, nu)
    h = 1e-4 * k
    wp, _ = kelvin_viscous(1, k + h, radius, omega, nu)
    wm, _ = kelvin_viscous(1, k - h, radius, omega, nu)
    dwdk = omega * (wp.real - wm.real) / (2.0 * h)
    return {"wavelength_m": lam, "wavelength_over_R": lam / radius, "sigma_per_s": sigma,
            "domega_dk_m_s": dwdk, "half_width_k_per_m": abs(sigma / dwdk)}


def lorentzian_fit(points, around: float, span: float = 0.05):
    """Least-squares fit of ln G = ln A − ln(1 + ((k − k0)/Δk)²) to the points within ``span`` of
    the wavelength ``around`` (k = 2π/λ): a damped mode's response near its resonance (the
    forcing's other modes add a slowly varying background, so only the peak's flanks are used).
    Returns {k0, half_width_k, wavelength_m, gain, points} or None with fewer than 4 points."""
    from scipy.optimize import curve_fit

    sel = [p for p in points if abs(p["wavelength_m"] / around - 1.0) <= span]
    if len(sel) < 4:
        return None
    k = np.array([2.0 * math.pi / p["wavelength_m"] for p in sel])
    g = np.array([p["gain"] for p in sel])
    k0 = 2.0 * math.pi / around

    def model(kk, lnA, kc, w):
        return lnA - np.log1p(((kk - kc) / w) ** 2)

    (lnA, kc, w), _ = curve_fit(model, k, np.log(g), p0=(math.log(g.max()), k0, 0.02 * k0))
    return {"k0_per_m": float(kc), "half_width_k_per_m": float(abs(w)), "wavelength_m": float(2.0 * math.pi / kc),
            "gain": float(math.exp(lnA)), "points": len(sel)}
