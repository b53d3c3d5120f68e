"""Rotation schedules f(t) of the tube wall.

The wall's angular velocity ω_w(t) = 2π f(t) is piecewise linear: plateaus joined by ramps
whose slope is the motor's largest angular acceleration α_max (``rotation.max_angular_acceleration``;
the seed's control unit: 1047 s⁻²).  A change Δf therefore takes 2π|Δf|/α_max (6.0 ms per Hz).

Kinds (``rotation.kind``):

* ``constant`` — f(t) = ``rotation.frequency`` for all t (no ramp; the initial state is
  co-rotating at that f);
* ``steps`` — ``rotation.steps`` = [[f₀, d₀], [f₁, d₁], …]: step i starts at
  T_i = Σ_{k<i} d_k, ramps from f_{i−1} to f_i at α_max (step 0 starts at f₀, no ramp), then
  holds f_i until T_{i+1}; the ramp counts towards d_i (a step shorter than its ramp is
  refused).  ``duration`` = Σ d_i; after it f stays at the last f_i.  The seed's quasi-static
  sweep 2.4 → 4.0 → 2.4 Hz with 5 min per step is such a list;
* ``quench`` — f = ``rotation.frequency`` until ``rotation.quench_time``, then a ramp at α_max
  to ``rotation.final_frequency``, held from then on.

The fluid's motion is not part of the schedule: :class:`dem_drum.fluid.rigid.RigidRotation`
(solid-body rotation following the wall or relaxing towards it) and the Navier–Stokes fluid take
the wall's ω_w(t) from here.

All functions of t are vectorised over numpy arrays; times are simulated seconds (SI).
The per-step arrays for :meth:`Engine.advance` are sampled at the midpoint of each step,
t = (k + ½) dt, which makes a linear ramp exact to second order (see :meth:`step_arrays`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..config import ConfigError

__all__ = ["RotationSchedule", "ramp_time", "viscous_spinup_time", "ekman_spinup_time"]

TWO_PI = 2.0 * math.pi
#: first zero of the Bessel function J₁
J1_FIRST_ZERO = 3.8317059702075125


def ramp_time(f_from: float, f_to: float, max_angular_acceleration: float) -> float:
    """Duration [s] of a frequency change at the largest angular acceleration:
    2π |f_to − f_from| / α_max."""
    return TWO_PI * abs(f_to - f_from) / max_angular_acceleration


def viscous_spinup_time(radius: float, kinematic_viscosity: float) -> float:
    """Viscous spin-up time of an infinitely long tube, R² / (j₁² ν) [s] (slowest mode of the
    diffusion of angular momentum from the wall, J₁(j₁ r/R) e^{−t/τ})."""
    return radius ** 2 / (J1_FIRST_ZERO ** 2 * kinematic_viscosity)


def ekman_spinup_time(length: float, kinematic_viscosity: float, omega: float) -> float:
    """Ekman spin-up time of a closed tube of length L, (L/2)/√(νΩ) [s] (Greenspan & Howard 1963;
    the half-length is the distance from an end plug to the mid-plane)."""
    return 0.5 * length / math.sqrt(kinematic_viscosity * omega)


@dataclass(frozen=True)
class _Piece:
    """ω(t) = w0 + slope·(t − t0) on [t0, t1)."""

    t0: float
    t1: float
    w0: float
    slope: float


class RotationSchedule:
    """The wall's angular velocity ω_w(t) (piecewise linear).

    Build it with :meth:`from_config`.  ``duration`` is the schedule's own length (the sum of
    the step durations for ``steps``; for ``quench`` the end of the ramp; ``None`` for
    ``constant``).  Beyond its last piece the last value is held.
    """

    def __init__(self, pieces: list[_Piece], duration: Optional[float] = None, kind: str = "custom"):
        if not pieces:
            raise ValueError("a schedule needs at least one piece")
        self.kind = kind
        self.duration = duration
        # a final open-ended plateau
        last = pieces[-1]
        w_end = last.w0 + last.slope * (last.t1 - last.t0)
        if math.isfinite(last.t1):
            pieces = list(pieces) + [_Piece(last.t1, math.inf, w_end, 0.0)]
        self._pieces = tuple(pieces)
        self._t0 = np.array([p.t0 for p in self._pieces])
        self._w0 = np.array([p.w0 for p in self._pieces])
        self._slope = np.array([p.slope for p in self._pieces])

    @property
    def pieces(self) -> tuple:
        """The linear pieces ω = w0 + slope (t − t0) on [t0, t1) (the last one open-ended)."""
        return self._pieces

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_config(cls, rotation) -> "RotationSchedule":
        """From a ``Rotation`` config section.  Raises ConfigError for a step shorter than its
        ramp."""
        alpha = rotation.max_angular_acceleration
        kind = rotation.kind
        if kind == "constant":
            w = TWO_PI * rotation.frequency
            return cls([_Piece(0.0, math.inf, w, 0.0)], None, kind)
        if kind == "quench":
            w0 = TWO_PI * rotation.frequency
            w1 = TWO_PI * rotation.final_frequency
            tq = rotation.quench_time
            tr = abs(w1 - w0) / alpha
            pieces = []
            if tq > 0:
                pieces.append(_Piece(0.0, tq, w0, 0.0))
            if tr > 0:
                pieces.append(_Piece(tq, tq + tr, w0, math.copysign(alpha, w1 - w0)))
            pieces.append(_Piece(tq + tr, math.inf, w1, 0.0))
            return cls(pieces, tq + tr, kind)
        if kind == "steps":
            pieces = []
            t = 0.0
            w_prev = TWO_PI * rotation.steps[0][0]
            for i, (f, d) in enumerate(rotation.steps):
                w = TWO_PI * f
                tr = abs(w - w_prev) / alpha
                if tr > d:
                    raise ConfigError(f"rotation.steps[{i}]",
                                      f"duration {d!r} s is shorter than the ramp from {w_prev / TWO_PI:g} Hz "
                                      f"to {f:g} Hz at rotation.max_angular_acceleration ({tr:.3g} s)")
                if tr > 0:
                    pieces.append(_Piece(t, t + tr, w_prev, math.copysign(alpha, w - w_prev)))
                if d - tr > 0:
                    pieces.append(_Piece(t + tr, t + d, w, 0.0))
                t += d
                w_prev = w
            return cls(pieces, t, kind)
        raise ConfigError("rotation.kind", f"unknown rotation kind {kind!r}")  # pragma: no cover

    # ------------------------------------------------------------------ evaluation
    def _index(self, t: np.ndarray) -> np.ndarray:
        return np.clip(np.searchsorted(self._t0, t, side="right") - 1, 0, len(self._t0) - 1)

    def omega(self, t):
        """Wall angular velocity ω_w(t) = 2π f(t) [rad/s]; vectorised."""
        ta = np.asarray(t, dtype=np.float64)
        i = self._index(ta)
        out = self._w0[i] + self._slope[i] * (ta - self._t0[i])
        return out if out.ndim else float(out)

    def angle(self, t):
        """The wall's angle φ(t) = ∫₀ᵗ ω_w dt' [rad] (exact for the linear pieces); vectorised."""
        if not hasattr(self, "_phi0"):
            phi = [0.0]
            for p in self._pieces[:-1]:
                h = p.t1 - p.t0
                phi.append(phi[-1] + p.w0 * h + 0.5 * p.slope * h * h)
            self._phi0 = np.array(phi)
        ta = np.asarray(t, dtype=np.float64)
        i = self._index(ta)
        s = ta - self._t0[i]
        out = self._phi0[i] + self._w0[i] * s + 0.5 * self._slope[i] * s * s
        return out if out.ndim else float(out)

    def frequency(self, t):
        """Tube rotation frequency f(t) [Hz]; vectorised."""
        w = self.omega(t)
        return w / TWO_PI

    def angular_acceleration(self, t):
        """dω_w/dt [rad/s²] (the ramp slope, 0 on plateaus); vectorised."""
        ta = np.asarray(t, dtype=np.float64)
        out = self._slope[self._index(ta)]
        return out if out.ndim else float(out)

    def step_times(self, step0: int, nsteps: int, dt: float) -> np.ndarray:
        """Midpoints t = (k + ½) dt of steps k = step0 … step0 + nsteps − 1 [s]."""
        k = np.arange(step0, step0 + nsteps, dtype=np.float64)
        return (k + 0.5) * dt

    def step_omegas(self, step0: int, nsteps: int, dt: float) -> np.ndarray:
        """ω_w of steps step0 … step0 + nsteps − 1 as a float64 array, sampled at each step's
        midpoint t = (k + ½) dt (computed from the step number, never accumulated, so a chunked or
        resumed run gets exactly the same values as an uninterrupted one)."""
        return np.ascontiguousarray(self.omega(self.step_times(step0, nsteps, dt)), dtype=np.float64)

    @property
    def initial_frequency(self) -> float:
        """f(0) [Hz] (the frequency a co-rotating initial state rotates at)."""
        return float(self._w0[0] / TWO_PI)

    def breakpoints(self) -> np.ndarray:
        """Start times of the schedule's linear pieces [s]."""
        return self._t0.copy()

    def __repr__(self) -> str:  # pragma: no cover
        return f"RotationSchedule(kind={self.kind!r}, pieces={len(self._pieces)}, duration={self.duration})"
