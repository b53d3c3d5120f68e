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

``closed``: the closed tube (:mod:`.plugs`), length H = ``tube.length`` between the end plugs.
(a) The exact Stokes mode u_θ = J₁(j₁r/R) sin(πz/H) (no rotation, amplitude 1e-6 m/s), which
vanishes on the side wall and on both end walls, decays as exp(−ν(j₁²/R² + π²/H²)t): its
measured rate over the first half e-fold against the exact one.  (b) The linear Ekman spin-up
after the wall's frequency steps from ``rotation.frequency`` to ``rotation.final_frequency``
(u_θ = −Δω r in the new frame at t = 0): the interior's u_θ at r = R/2, z = H/2 relaxes as
exp(−t/τ_E), τ_E = H/(2√(νΩ)) (Greenspan & Howard, J. Fluid Mech. 17, 385 (1963), to
O(E^{1/2}), E = 4ν/(ΩH²)); its rate fitted over the last 3/4 of ``time.duration`` against 1/τ_E.

``cloud``: the two-way coupling on a spherical cloud of N beads settling at low Reynolds number
on the axis of a wide, still tube (:func:`cloud`).  A cloud of N point forces F spread
uniformly over a ball of radius R_c settles like a drop of the same viscosity (Hadamard–
Rybczynski; Nitsche & Batchelor, J. Fluid Mech. 340, 161 (1997)):

    U = U_s + (6/5)·N F/(6πη R_c),        U_s = F/(6πη a) the single bead's Stokes velocity.

The coupled DEM adds three things the formula does not hold: each bead's own smeared
disturbance (+F/(6πη σ√π) for a Gaussian kernel of width σ used to spread and to interpolate:
Maxey & Patel, Int. J. Multiphase Flow 27, 1603 (2001)), the tube wall's reflection of the
total force N F (−k N F/(6πη R_t) to first order in R_c/R_t) and the unsteady approach to
Stokes flow (the far field of a started force lags as r/√(πνt)).  All three are, to first
order, the same for two clouds of the same N beads in the same tube at the same time, whatever
their radius; the interaction term scales as 1/R_c.  So the check is the *difference* of the
settling velocities of two clouds, the same random unit-ball configuration scaled to radii
R₁ < R₂, against the exact difference for that configuration in unbounded steady Stokes flow
with the coupling's kernel,

    ΔU_ref = (1/N) Σ_i Σ_{j≠i} [G_s(x_i − x_j; R₁) − G_s(x_i − x_j; R₂)]·F,

G_s the Stokeslet regularised by a Gaussian of variance 2σ² (spreading and interpolation each
contribute σ²; :func:`regularized_stokeslet`), and against the continuum value
(6/5)·N F/(6πη)·(1/R₁ − 1/R₂).
"""

from __future__ import annotations

import math
import time
from typing import Optional, Sequence

import numpy as np

from ..config import Config
from .solver import TubeFlow
from .theory import kelvin_boundary_layer_decay, kelvin_mode, kelvin_retrograde, kelvin_viscous, spinup_profile

__all__ = ["spinup", "closed", "closed_stokes_mode", "kelvin", "kelvin_initial_field", "cloud", "regularized_stokeslet", "cloud_positions"]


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
        fl = TubeFlow.from_config(cfg, omega_max=2.0 * math.pi * max(abs(f0), abs(f1)), workers=workers, dt=dt)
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


def closed_stokes_mode(fl, amplitude: float = 1e-6) -> dict:
    """Check (a) of the module text on a fresh :class:`~dem_drum.fluid.plugs.PluggedTubeFlow`
    ``fl`` (its step, no rotation): the mode's decay rate measured over the second quarter to the
    half e-fold against ν(j₁²/R² + π²/H²); returns rate_per_s, exact_per_s, the initial amplitude
    (after projection) over ``amplitude``, steps, and the largest divergence at the end [1/s]."""
    from scipy.special import j1, jn_zeros

    R, H = fl.radius, fl.length
    al = float(jn_zeros(1, 1)[0]) / R
    shape = j1(al * fl.r)[:, None, None] * np.sin(np.pi * fl.z / H)[None, None, :] * np.ones((1, fl.ntheta, 1))
    u = np.zeros((3,) + shape.shape)
    u[1] = amplitude * shape
    fl.set_velocity(u)
    w = fl.radial_weights[:, None, None] * np.ones(shape.shape)

    def amp():
        return float((fl.velocity()[1] * shape * w).sum() / (shape * shape * w).sum())

    a0 = amp()
    exact = fl.nu * (al ** 2 + (math.pi / H) ** 2)
    n = max(2, int(round(0.5 / (exact * fl.dt))))          # half an e-fold
    for _ in range(n // 2):
        fl.step(0.0)
    a1, t1 = amp(), fl.time
    for _ in range(n - n // 2):
        fl.step(0.0)
    rate = math.log(a1 / amp()) / (fl.time - t1)
    return {"rate_per_s": rate, "exact_per_s": exact, "initial_amplitude_rel": a0 / amplitude, "steps": n,
            "max_divergence_1_s": fl.max_divergence()}


def closed(cfg: Config, workers: Optional[int] = None) -> dict:
    """Run the closed-tube checks (a) and (b) of the module text; returns a JSON-ready dict."""
    from .plugs import PluggedTubeFlow, ekman_spinup_time

    f0, f1 = cfg.rotation.frequency, cfg.rotation.final_frequency
    if f1 == f0 or f1 == 0.0:
        from ..config import ConfigError
        raise ConfigError("rotation.final_frequency", "must differ from rotation.frequency and from 0 for a spin-up")
    g = cfg.fluid.grid
    R, H, nu = cfg.tube.radius, cfg.tube.length, cfg.fluid.viscosity / cfg.fluid.density
    om, dw = 2.0 * math.pi * f1, 2.0 * math.pi * (f1 - f0)
    dt = TubeFlow.config_dt(cfg, omega_max=2.0 * math.pi * max(abs(f0), abs(f1)),
                            u_ref=g.velocity_scale or abs(dw) * R)[0]

    def make():
        return PluggedTubeFlow(R, H, nu, cfg.fluid.density, g.nr, g.ntheta, g.nz, dt, plug_cells=g.plug_cells,
                               omega_max=abs(om), workers=workers, axis_filter=g.axis_filter,
                               advection_precision=g.advection_precision,
                               forcing=g.plug_forcing, backend=g.backend, device=g.device)

    t0 = time.perf_counter()
    a = closed_stokes_mode(make())           # (a)
    rate, exact, n = a["rate_per_s"], a["exact_per_s"], a["steps"]
    wall_a = time.perf_counter() - t0
    # (b) the Ekman spin-up
    t0 = time.perf_counter()
    fl = make()
    u = np.zeros((3, fl.nr, fl.ntheta, fl.nz))
    u[1] = -dw * fl.r[:, None, None]
    fl.set_velocity(u)
    jr = int(np.argmin(np.abs(fl.r - 0.5 * R)))
    jz = int(np.argmin(np.abs(fl.z - 0.5 * H)))
    T = cfg.time.duration
    nsteps = max(8, int(round(T / dt)))
    ts, us = [], []
    for k in range(nsteps):
        fl.step(om)
        ts.append(fl.time)
        us.append(float(fl.velocity()[1, jr, :, jz].mean()) / (-dw * fl.r[jr]))
    ts, us = np.array(ts), np.array(us)
    sel = (ts >= 0.25 * ts[-1]) & (us > 0)
    spin = -float(np.polyfit(ts[sel], np.log(us[sel]), 1)[0]) if sel.sum() >= 2 else float("nan")
    tau = ekman_spinup_time(H, nu, om)
    wall_b = time.perf_counter() - t0
    return {
        "case": "closed", "radius_m": R, "length_m": H, "nu_m2_s": nu, "nr": g.nr, "ntheta": g.ntheta,
        "nz": g.nz, "plug_cells": g.plug_cells, "plug_forcing": g.plug_forcing, "dz_m": H / g.nz, "dt_s": dt,
        "stokes_mode_rate_per_s": rate, "stokes_mode_exact_per_s": exact, "stokes_mode_rel_error": rate / exact - 1.0,
        "f_initial_hz": f0, "f_final_hz": f1, "ekman_number": 4.0 * nu / (abs(om) * H * H),
        "ekman_layer_m": math.sqrt(nu / abs(om)), "sqrt_omega_dt": math.sqrt(abs(om) * dt),
        "spinup_rate_per_s": spin, "greenspan_howard_rate_per_s": 1.0 / tau, "spinup_ratio": spin * tau,
        "spinup_t_s": ts[:: max(1, nsteps // 16)].tolist(), "spinup_u_rel": us[:: max(1, nsteps // 16)].tolist(),
        "wall_s": wall_a + wall_b, "ms_per_step": 1e3 * (wall_a + wall_b) / (n + nsteps),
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


# ------------------------------------------------------------------------------------ cloud
def regularized_stokeslet(dx: np.ndarray, force: np.ndarray, mu: float, s: float) -> np.ndarray:
    """Velocity (…, 3) [m/s] at separations dx (…, 3) [m] of the steady Stokes flow of a force
    ``force`` (3,) [N] spread as a Gaussian of standard deviation ``s`` per axis, in unbounded
    fluid of viscosity ``mu`` [Pa s] (Maxey & Patel 2001, the FCM monopole):

        u = F/(8πμr)·{[(1 + s²/r²) erf(r/s√2) − √(2/π)(s/r)e^{−r²/2s²}] I
                       + [(1 − 3s²/r²) erf(r/s√2) + 3√(2/π)(s/r)e^{−r²/2s²}] r̂r̂}·F,

    for r ≫ s the Stokeslet F(I + r̂r̂)/(8πμr) plus (s²/2)∇² of it, s²(I − 3r̂r̂)F/(8πμr³), and
    F/(6πμ s√(π/2)) at r = 0."""
    from scipy.special import erf

    dx = np.asarray(dx, dtype=np.float64)
    F = np.asarray(force, dtype=np.float64)
    r = np.linalg.norm(dx, axis=-1)
    out = np.empty(dx.shape)
    small = r < 1e-3 * s
    rr = np.where(small, s, r)
    e = erf(rr / (s * math.sqrt(2.0)))
    g = math.sqrt(2.0 / math.pi) * (s / rr) * np.exp(-rr * rr / (2.0 * s * s))
    a = ((1.0 + s * s / rr ** 2) * e - g) / (8.0 * math.pi * mu * rr)
    b = ((1.0 - 3.0 * s * s / rr ** 2) * e + 3.0 * g) / (8.0 * math.pi * mu * rr)
    rh = dx / rr[..., None]
    out[...] = a[..., None] * F + b[..., None] * rh * (rh @ F)[..., None]
    out[small] = F / (6.0 * math.pi * mu * s * math.sqrt(0.5 * math.pi))
    return out


def cloud_positions(n: int, min_separation: float, seed: int) -> np.ndarray:
    """n points uniform in the unit ball, no two closer than ``min_separation`` (random
    sequential addition; ``seed``)."""
    rng = np.random.default_rng(seed)
    pts = np.empty((0, 3))
    tries = 0
    while pts.shape[0] < n:
        tries += 1
        if tries > 200 * n:
            raise ValueError(f"cloud: cannot place {n} points {min_separation} apart in the unit ball")
        p = rng.uniform(-1.0, 1.0, 3)
        if p @ p > 1.0:
            continue
        if pts.shape[0] and np.min(np.sum((pts - p) ** 2, axis=1)) < min_separation ** 2:
            continue
        pts = np.vstack([pts, p])
    return pts


def _cloud_run(cfg: Config, unit: np.ndarray, Rc: float, t_avg: float) -> dict:
    """One cloud of radius Rc (the unit-ball points scaled) on the tube's axis at mid-length:
    the beads' mean v_y over t ≥ t_avg (sampled once per fluid step)."""
    from ..dem.factory import make_engine
    from ..dem.schedule import RotationSchedule
    from .factory import make_fluid

    n = unit.shape[0]
    r = cfg.bead.radius
    x = unit * Rc
    x[:, 2] += 0.5 * cfg.tube.length
    eng = make_engine(cfg, n)
    eng.set_state(dict(position=x, velocity=np.zeros((n, 3)), angular_velocity=np.zeros((n, 3)),
                       radius=np.full(n, r)))
    fl = make_fluid(cfg, RotationSchedule.from_config(cfg.rotation), eng.dt)
    t0 = time.perf_counter()
    k = 0
    nsteps = int(round(cfg.time.duration / eng.dt))
    vs = []
    while k < nsteps:
        m = min(fl.substeps, nsteps - k)
        fl.advance(eng, k, m)
        k += m
        if k * eng.dt >= t_avg:
            st = eng.get_state()
            vs.append(float(np.mean(st["velocity"][:, 1])))
    xe = eng.get_state()["position"]
    return {"R_c_m": Rc, "v_y_m_s": float(np.mean(vs)), "v_y_first_m_s": vs[0], "v_y_last_m_s": vs[-1],
            "samples": len(vs), "drift_m": float(np.mean(xe[:, 1] - x[:, 1])), "wall_s": time.perf_counter() - t0,
            "fluid_dt_s": fl.flow.dt, "dem_dt_s": eng.dt, "fluid_steps": fl.flow.nstep}


def cloud(cfg: Config, n_beads: int = 200, radii: Sequence[float] = (3.0e-3, 4.5e-3), t_avg: Optional[float] = None,
          seed: int = 1) -> dict:
    """The cloud-settling check (module docstring): two clouds of ``n_beads`` beads, radii
    ``radii`` (the same unit-ball configuration, no two beads closer than 4 bead radii in the
    smaller cloud), settling for ``time.duration``; velocities averaged over t ≥ ``t_avg``
    (default: the last fifth).  Returns the measured and the reference velocities."""
    if len(radii) != 2 or not (0 < radii[0] < radii[1]):
        raise ValueError("cloud: two radii R1 < R2 are needed")
    R_t = cfg.tube.radius
    if radii[1] > 0.5 * R_t:
        raise ValueError(f"cloud: the cloud radius {radii[1]} m must stay below half the tube radius {R_t} m")
    a = cfg.bead.radius
    mu = cfg.fluid.viscosity
    g = cfg.gravity
    F = (cfg.bead.density - cfg.fluid.density) * g * 4.0 / 3.0 * math.pi * a ** 3
    Us = F / (6.0 * math.pi * mu * a)
    sig = cfg.fluid.coupling.kernel_width
    t_avg = 0.8 * cfg.time.duration if t_avg is None else float(t_avg)
    unit = cloud_positions(n_beads, 4.0 * a / radii[0], seed)
    Fv = np.array([0.0, -F, 0.0])
    runs, ref = [], []
    s2 = sig * math.sqrt(2.0)
    dx_unit = unit[:, None, :] - unit[None, :, :]
    off = ~np.eye(n_beads, dtype=bool)
    for Rc in radii:
        res = _cloud_run(cfg, unit, Rc, t_avg)
        u = regularized_stokeslet(dx_unit[off] * Rc, Fv, mu, s2)
        inter = float(np.sum(u[:, 1])) / n_beads          # (1/N) Σ_i Σ_{j≠i} G_s·F, the y component
        res["U_over_Us"] = -res["v_y_m_s"] / Us
        res["interaction_ref_over_Us"] = -inter / Us
        res["nitsche_batchelor_over_Us"] = 1.0 + 1.2 * n_beads * a / Rc
        ref.append(inter)
        runs.append(res)
    dU = -(runs[0]["v_y_m_s"] - runs[1]["v_y_m_s"]) / Us
    dref = -(ref[0] - ref[1]) / Us
    dnb = 1.2 * n_beads * a * (1.0 / radii[0] - 1.0 / radii[1])
    self_term = a / (sig * math.sqrt(math.pi))
    rest = [r["U_over_Us"] - 1.0 - r["interaction_ref_over_Us"] - self_term for r in runs]
    return {
        "case": "cloud", "n_beads": n_beads, "bead_radius_m": a, "tube_radius_m": R_t, "length_m": cfg.tube.length,
        "viscosity_pa_s": mu, "kernel_width_m": sig, "U_stokes_m_s": Us,
        "reynolds_cloud": Us * runs[0]["U_over_Us"] * radii[0] * cfg.fluid.density / mu,
        "nr": cfg.fluid.grid.nr, "ntheta": cfg.fluid.grid.ntheta, "nz": cfg.fluid.grid.nz,
        "runs": runs,
        "delta_U_over_Us": dU, "delta_U_ref_over_Us": dref, "delta_U_nitsche_batchelor_over_Us": dnb,
        "rel_error_vs_ref": (dU - dref) / dref, "rel_error_vs_nitsche_batchelor": (dU - dnb) / dnb,
        "self_interaction_over_Us": self_term,
        "wall_and_unsteady_over_Us": rest,
        "wall_first_order_estimate_over_Us": -n_beads * a / R_t,
        "wall_s": sum(r["wall_s"] for r in runs),
    }
