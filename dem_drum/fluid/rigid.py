r"""The water in solid-body rotation: ``fluid.model: rigid`` (the seed's assumption).

The fluid's velocity at x is v_f = ω_f(t) ẑ × x; the engines take ω_f per step
(:mod:`dem_drum.dem.api`) and no per-bead fluid array.

The fluid's angular velocity ω_f(t) (``fluid.spinup_time`` τ):

* τ = 0 — rigid rotation with the tube at every instant, ω_f(t) = ω_w(t) (the seed's
  assumption, exact only for steady rotation);
* τ > 0 — the fluid's solid-body angular velocity relaxes towards the wall's,

      dω_f/dt = (ω_w(t) − ω_f) / τ,     ω_f(0) = ω_w(0),

  solved exactly on each linear piece ω_w = a + b (t − t₀):

      ω_f(t) = ω_w(t) − bτ + (ω_f(t₀) − a + bτ) e^{−(t − t₀)/τ}.

  This is a stated modelling assumption (a single relaxation time, the fluid staying in
  solid-body rotation while it spins up).  For guidance: the viscous (diffusive) spin-up of an
  infinitely long tube is governed by its slowest Bessel mode, τ_ν = R²/(j₁² ν) ≈ 9.6 s for the
  seed's tube in water (j₁ = 3.8317, first zero of J₁).  In a closed container the end walls add
  Ekman pumping, spin-up time τ_E ≈ (L/2)/√(νΩ) (Greenspan & Howard, J. Fluid Mech. 17, 385
  (1963)); that is faster than viscous diffusion for a squat container, but for the seed's long
  thin tube it is ≈ 42 s at 3.6 Hz (L/2 = 0.2 m), *slower* than the side wall's 9.6 s, so the
  side wall dominates and τ ≈ 8–10 s is the relevant figure (both rates together:
  1/(1/9.6 + 1/42) ≈ 7.8 s).  Either way it is many rotation periods: after a quench the bulk
  fluid lags the wall for seconds.  (The fluid within a bead radius of the wall follows it much
  sooner, in ~r²/ν ≈ 20 ms; a single τ cannot represent that boundary layer.)

SI units; times are simulated seconds.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["RigidRotation"]


class RigidRotation:
    """ω_f(t) for a :class:`dem_drum.dem.schedule.RotationSchedule` and a spin-up time τ [s]
    (τ = 0: ω_f = ω_w).  ``model`` is ``"rigid"``."""

    model = "rigid"

    def __init__(self, schedule, spinup_time: float = 0.0):
        self.schedule = schedule
        self.spinup_time = float(spinup_time)
        pieces = schedule.pieces
        self._t0 = np.array([p.t0 for p in pieces])
        self._w0 = np.array([p.w0 for p in pieces])
        self._slope = np.array([p.slope for p in pieces])
        # the fluid's ω_f at the start of each piece (exact solution of the relaxation ODE)
        wf = [self._w0[0]]
        tau = self.spinup_time
        for p in pieces[:-1]:
            h = p.t1 - p.t0
            if tau > 0:
                a, b = p.w0, p.slope
                wf.append(a + b * h - b * tau + (wf[-1] - a + b * tau) * math.exp(-h / tau))
            else:
                wf.append(p.w0 + p.slope * h)
        self._wf0 = np.array(wf)

    @classmethod
    def from_config(cls, cfg, schedule=None) -> "RigidRotation":
        """From a :class:`dem_drum.config.Config` (``fluid.spinup_time``; the schedule from
        ``rotation`` unless given)."""
        if schedule is None:
            from ..dem.schedule import RotationSchedule

            schedule = RotationSchedule.from_config(cfg.rotation)
        return cls(schedule, cfg.fluid.spinup_time)

    def omega(self, t):
        """ω_f(t) [rad/s]: ω_w(t) for τ = 0, else the exact solution of dω_f/dt = (ω_w − ω_f)/τ
        with ω_f(0) = ω_w(0); vectorised."""
        tau = self.spinup_time
        if tau <= 0:
            return self.schedule.omega(t)
        ta = np.asarray(t, dtype=np.float64)
        i = np.clip(np.searchsorted(self._t0, ta, side="right") - 1, 0, len(self._t0) - 1)
        s = ta - self._t0[i]
        a, b = self._w0[i], self._slope[i]
        out = a + b * s - b * tau + (self._wf0[i] - a + b * tau) * np.exp(-s / tau)
        return out if out.ndim else float(out)

    def step_arrays(self, step0: int, nsteps: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Per-step (ω_wall, ω_fluid) float64 arrays for ``advance`` over steps
        step0 … step0 + nsteps − 1, both sampled at each step's midpoint t = (k + ½) dt."""
        ww = self.schedule.step_omegas(step0, nsteps, dt)
        if self.spinup_time <= 0:
            return ww, ww.copy()
        t = self.schedule.step_times(step0, nsteps, dt)
        return ww, np.ascontiguousarray(self.omega(t), dtype=np.float64)

    def advance(self, eng, step0: int, nsteps: int) -> None:
        """DEM steps step0 … step0 + nsteps − 1 of ``eng`` in this fluid (no per-bead arrays)."""
        eng.advance(*self.step_arrays(step0, nsteps, eng.dt))
