r"""Validation runs of the tube-flow solver against exact solutions (library part of
``scripts/fluid_validation.py``).  SI units.

``spinup``: a periodic section without beads; the wall's frequency steps at t = 0 from
``rotation.frequency`` to ``rotation.final_frequency`` with the water in rigid rotation at the
old rate, i.e. in the new tube frame u_θ(r, 0) = −Δω r.  The θ-, z-averaged lab-frame increment
Δω r + ⟨u_θ⟩ is compared with the Bessel series of :func:`dem_drum.fluid.theory.spinup_profile`
at ``samples`` times evenly spaced in (0, ``time.duration``]; the error is max|·| / (ΔωR).

``kelvin``: the water starts in the inviscid retrograde Kelvin mode m = 1, k = 2π/L
(L = ``tube.length``) with peak speed ``amplitude``·ΩR at Ω = 2π·``rotation.frequency``; the
complex amplitude a(t) of the (m, k) = (1, 1) Fourier coefficient projected on the inviscid
profile is fitted over the last three quarters of ``time.duration``: ω from the slope of its unwrapped phase (a ∝ e^{−iωt}),
the decay rate σ from the slope of ln|a|.  Compared with the inviscid ω and with the viscous
complex frequency of :func:`dem_drum.fluid.theory.kelvin_viscous` (side-wall Stokes layer +
interior damping, both O(E^{1/2}) and O(E)).
"""

from __future__ import annotations

import math
import time
from typing import Optional, Sequence

import numpy as np

from ..config import Config
from .solver import TubeFlow
from .theory import kelvin_boundary_layer_decay, kelvin_mode, kelvin_retrograde, kelvin_viscous, spinup_profile

__all__ = ["spinup", "kelvin", "kelvin_initial_field"]


def spinup(cfg: Config, samples: int = 8, workers: Optional[int] = None) -> dict:
    """Run the spin-up check; returns a JSON-ready dict (see module text)."""
    f0, f1 = cfg.rotation.frequency, cfg.rotation.final_frequency
    dw = 2.0 * math.pi * (f1 - f0)
    if dw == 0.0:
        from ..config import ConfigError
        raise ConfigError("rotation.final_frequency", "must differ from rotation.frequency for a spin-up")
    om = 2.0 * math.pi * f1
    fl = TubeFlow.from_config(cfg, omega_max=2.0 * math.pi * max(abs(f0), abs(f1)),
                              u_ref=cfg.fluid.grid.velocity_scale or abs(dw) * cfg.tube.radius, workers=workers)
    R = fl.radius
    u = np.zeros((3, fl.nr, fl.ntheta, fl.nz))
    u[1] = -dw * fl.r[:, None, None]
    fl.set_velocity(u)
    T = cfg.time.duration
    nsteps = max(samples, int(math.ceil(T / fl.dt)))
    # a whole number of steps per sample: shrink dt slightly (never grows past the stable one)
    per = int(math.ceil(nsteps / samples))
    dt = T / (per * samples)
    if dt != fl.dt:
        fl = TubeFlow(R, fl.length, fl.nu, fl.rho, fl.nr, fl.ntheta, fl.nz, dt, omega_max=abs(om), workers=workers)
        fl.set_velocity(u)
    times, rows, errs = [], [], []
    t0 = time.perf_counter()
    for s in range(samples):
        for _ in range(per):
            fl.step(om)
        v = dw * fl.r + fl.velocity()[1].mean(axis=(1, 2))
        ex = spinup_profile(fl.r, fl.time, R, fl.nu, dw)
        times.append(fl.time)
        rows.append(v.tolist())
        errs.append(float(np.max(np.abs(v - ex)) / abs(dw * R)))
    wall = time.perf_counter() - t0
    return {
        "case": "spinup", "radius_m": R, "length_m": fl.length, "nu_m2_s": fl.nu,
        "f_initial_hz": f0, "f_final_hz": f1, "domega_rad_s": dw,
        "nr": fl.nr, "ntheta": fl.ntheta, "nz": fl.nz, "cells": fl.nr * fl.ntheta * fl.nz,
        "dt_s": fl.dt, "steps": fl.nstep,
        "r_m": fl.r.tolist(), "t_s": times, "u_theta_m_s": rows,
        "rel_error_per_time": errs, "max_rel_error": max(errs),
        "max_divergence_1_s": fl.max_divergence(), "wall_s": wall,
        "ms_per_step": 1e3 * wall / max(fl.nstep, 1),
    }


def kelvin_initial_field(fl: TubeFlow, Omega: float, amplitude: float):
    """Physical velocity of the inviscid retrograde m = 1, k = 2π/L mode with peak speed
    ``amplitude``·ΩR, its complex radial profile, ω/Ω and ξ."""
    k = 2.0 * math.pi / fl.length
    ratio, xi = kelvin_retrograde(1, k * fl.radius)
    prof = kelvin_mode(fl.r, 1, k, ratio, xi, fl.radius, Omega)
    A = amplitude * Omega * fl.radius / np.abs(prof).max()
    th = fl.theta[None, :, None]
    z = fl.z[None, None, :]
    u = np.real(A * prof[:, :, None, None] * np.exp(1j * (th + k * z)))
    return u, prof, ratio, xi


def _kelvin_run(cfg: Config, nr: Optional[int], amplitude: float, workers: Optional[int]):
    if nr is not None:
        cfg = cfg.replace(**{"fluid.grid.nr": int(nr)})
    Om = 2.0 * math.pi * cfg.rotation.frequency
    if Om == 0.0:
        from ..config import ConfigError
        raise ConfigError("rotation.frequency", "must be > 0 for the Kelvin-mode check")
    fl = TubeFlow.from_config(cfg, u_ref=amplitude * Om * cfg.tube.radius * 10.0, workers=workers)
    if fl.M < 1 or fl.K < 1:
        from ..config import ConfigError
        raise ConfigError("fluid.grid.ntheta", "ntheta ≥ 4 and nz ≥ 4 are needed to carry the mode m = 1, k = 2π/L")
    u, prof, ratio, xi = kelvin_initial_field(fl, Om, amplitude)
    fl.set_velocity(u)
    w = fl._wr
    norm = float((np.abs(prof) ** 2 * w).sum())
    nsteps = max(8, int(math.ceil(cfg.time.duration / fl.dt)))
    ts = np.empty(nsteps)
    a = np.empty(nsteps, dtype=complex)
    t0 = time.perf_counter()
    for i in range(nsteps):
        fl.step(Om)
        ts[i] = fl.time
        a[i] = (np.conj(prof) * fl.uh[:, :, 1, 1] * w).sum() / norm
    wall = time.perf_counter() - t0
    # fit over the last three quarters: the first quarter lets the wall layer form (the initial
    # field is the inviscid mode, which slips at the wall)
    sel = slice(nsteps // 4, None)
    ph = np.unwrap(np.angle(a))
    om_meas = -np.polyfit(ts[sel], ph[sel], 1)[0] / Om
    sigma = -np.polyfit(ts[sel], np.log(np.abs(a[sel])), 1)[0]
    return fl, om_meas, sigma, ratio, xi, wall, Om


def kelvin(cfg: Config, amplitude: float = 1e-4, nr_list: Sequence[int] = (), workers: Optional[int] = None) -> dict:
    """Run the Kelvin-mode check; ``nr_list`` adds a radial-resolution convergence table."""
    fl, om_meas, sigma, ratio, xi, wall, Om = _kelvin_run(cfg, None, amplitude, workers)
    k = 2.0 * math.pi / fl.length
    wv, sig_th = kelvin_viscous(1, k, fl.radius, Om, fl.nu)
    sig_bl = kelvin_boundary_layer_decay(1, k, ratio, xi, fl.radius, Om, fl.nu)
    E = fl.nu / (Om * fl.radius ** 2)
    conv = []
    for nr in nr_list:
        f2, o2, s2, *_ = _kelvin_run(cfg, nr, amplitude, workers)
        conv.append({"nr": f2.nr, "first_spacing_m": float(f2.r[-1] - f2.r[-2]),
                     "omega_over_Omega_measured": o2, "decay_rate_per_s": s2})
    return {
        "case": "kelvin", "radius_m": fl.radius, "length_m": fl.length, "nu_m2_s": fl.nu,
        "Omega_rad_s": Om, "ekman": E, "kR": k * fl.radius, "xi": xi,
        "nr": fl.nr, "ntheta": fl.ntheta, "nz": fl.nz, "cells": fl.nr * fl.ntheta * fl.nz,
        "dt_s": fl.dt, "steps": fl.nstep, "amplitude_over_OmegaR": amplitude,
        "omega_over_Omega_measured": om_meas,
        "omega_over_Omega_theory": ratio,
        "omega_over_Omega_viscous_theory": wv.real,
        "rel_error_vs_inviscid": (om_meas - ratio) / abs(ratio),
        "rel_error_vs_viscous": (om_meas - wv.real) / abs(wv.real),
        "decay_rate_per_s": sigma,
        "decay_rate_theory_per_s": sig_th,
        "decay_rate_stokes_layer_estimate_per_s": sig_bl,
        "decay_rate_interior_per_s": fl.nu * ((xi / fl.radius) ** 2 + k ** 2),
        "sqrt_E_Omega_per_s": math.sqrt(E) * Om,
        "convergence": conv,
        "max_divergence_1_s": fl.max_divergence(), "wall_s": wall,
        "ms_per_step": 1e3 * wall / max(fl.nstep, 1),
    }
