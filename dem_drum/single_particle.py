r"""The seed's single-particle model (section "Discussion and conclusion", eqs. 3–8).

One glass bead of radius r rides the wall of a tube of radius R that rotates with angular
velocity ω = 2πf about +z (gravity along −y, positions in the x–y cross-section, angle φ
measured from +x, counter-clockwise rotation).  The water is in rigid rotation,
v_f = ω ẑ × x.  Seed eq. 3 with eqs. 4, 5–7 and 8:

.. math::

    m\ddot{\mathbf x} = \underbrace{V(ρ_p-ρ_f)\mathbf g}_{\text{eq. 4}}
      \underbrace{- 6πηr\,λ(d)\,(\dot{\mathbf x} - ω\hat z\times\mathbf x)}_{\text{eqs. 5–7}}
      \underbrace{- Vρ_f ω^2 \mathbf x}_{\text{eq. 8}},
    \qquad m = ρ_p V,\; V = \tfrac43 π r^3,

with d = R − r − |x| the surface-to-wall distance and λ Brenner's factor
(:func:`dem_drum.brenner.brenner_factor`) evaluated at max(d, δ) (the roughness δ floors the
gap; in flight d ≥ δ anyway).  Added mass and the Basset force are not in the seed's model and
not here.

Detachment (radial force balance)
---------------------------------
While the bead co-rotates on the wall at |x| = R̃ = R − r − δ, x = R̃(cos φ, sin φ), its
velocity equals the fluid's, so the drag vanishes, and it needs the centripetal force
m ω² R̃ towards the axis.  Radially inward act: the wall's normal force N, the centrifugal
buoyancy Vρ_f ω² R̃ (eq. 8) and the inward component of reduced gravity,
V(ρ_p − ρ_f) g (−ŷ)·(−x̂) = V(ρ_p − ρ_f) g sin φ.  Hence

.. math::

    ρ_p V ω^2 \tilde R = N + ρ_f V ω^2 \tilde R + (ρ_p-ρ_f) V g \sin φ
    \;\Longrightarrow\; N(φ) = (ρ_p-ρ_f)\,V\,(ω^2\tilde R - g\sin φ).

N is largest at the bottom (φ = −90°) and decreases as the bead is carried up the ascending
side (x > 0).  The wall can only push, so the bead leaves it where N first vanishes:
sin φ_d = ω² R̃ / g, 0 < φ_d < 90°.  If ω² R̃ ≥ g then N ≥ 0 all the way round: the bead never
detaches, d_max = 0 (a result, not an error).  f = 0 gives φ_d = 0 as the limit, but a bead in a
tube at rest simply lies at the bottom: it never flies, d_max = 0.  (As f → 0⁺ the flight from
φ_d ≈ ω²R̃/g is a short vertical drop of depth ≈ R̃ φ_d²/2, so d_max → 0 continuously.)

Flight
------
The flight starts at x = R̃ e^{iφ_d} with the wall's velocity ω ẑ × x (zero slip) and ends
when the bead is back at |x| = R̃.  It is integrated in the frame co-rotating with the tube,
with complex numbers for the cross-section (ŷ = i): position y = e^{−iωt} x, velocity
relative to the (resting) fluid w = ẏ,

.. math::

    \dot y = w,\qquad
    \dot w = -\bigl(k(|y|) + 2iω\bigr)\,w + β\bigl(ω^2 y - i g\,e^{-iωt}\bigr),
    \qquad k = \frac{9ηλ}{2ρ_p r^2},\quad β = \frac{ρ_p-ρ_f}{ρ_p},

(drag rate k, Coriolis −2iωw, centrifugal force less centrifugal buoyancy βω²y, reduced
gravity rotating backwards in this frame).  It is the lab-frame eq. 3 exactly, transformed.
Near the wall λ(δ/r) ≈ 146, so 1/k ≈ 80 µs while a flight lasts ~0.1 s: stiff.  The working
method (``dopri5``, chosen by ``scripts/work_precision.py``, see docs/single_particle.md) is an
adaptive Dormand–Prince 5(4) in numba whose error control automatically takes the short steps
near the wall.  ``etd4``, a numba exponential integrator (ETDRK4: the drag's linear part exact)
needs ~10× fewer steps at δ = 1 nm but converges more slowly (order reduction from the varying
λ) — ``auto`` (the default) picks it only when the bead is overdamped even far from the wall
(k_Stokes > 200 ω, e.g. η = 1 Pa s: 600 steps instead of 1.4e6); the scipy solvers (Radau, BDF,
LSODA, DOP853, RK45) are available for cross-checks.
Both numba integrators carry the displacement D = y − y0 from the detachment point as state,
so that the gap R̃ − |y| = −(2 Re(ȳ0 D) + |D|²)/(R̃ + |y|) is free of cancellation.

d_max = max over the flight of the surface-to-wall distance R − r − |x|.  Like the seed's d it
is measured from the wall itself, so it includes the roughness δ at the ends of the flight
(d = δ at detachment and touchdown); with δ = 1 µm that is 0.3 % of 2r.  The criterion of the
seed is d_max(f_c) = 2r; d_max(f) falls with f on the seed's branch, so f_c is the upper
crossing; the curve also rises from d_max(0) = 0 at low f, so there is a second, lower
crossing, reported as ``lower_crossing_hz`` (not the seed's f_c).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass
from typing import Optional

import numba
import numpy as np

from .brenner import brenner_factor_nb
from .errors import DemDrumError, UnstableError

log = logging.getLogger(__name__)

__all__ = [
    "Params",
    "Flight",
    "params_from_config",
    "detachment_angle",
    "normal_force",
    "detachment_frequency",
    "flight",
    "d_max",
    "d_max_curve",
    "critical_frequency",
    "analyse",
    "resolve_method",
    "METHODS",
]

#: integrators: numba Dormand–Prince (default), numba exponential ETDRK4, scipy's solve_ivp methods
METHODS = ("auto", "dopri5", "etd4", "radau", "bdf", "lsoda", "dop853", "rk45")

#: ``auto`` uses etd4 when the bead is overdamped even far from the wall, k_Stokes > this × ω
AUTO_OVERDAMPED = 200.0


@dataclass(frozen=True)
class Params:
    """Physical parameters of the single-particle model (SI)."""

    R: float  #: tube radius [m]
    r: float  #: bead radius [m]
    delta: float  #: wall roughness δ [m]
    rho_p: float  #: bead density [kg/m³]
    rho_f: float  #: fluid density [kg/m³]
    eta: float  #: dynamic viscosity [Pa s]
    g: float  #: |gravity| [m/s²]

    @property
    def R_tilde(self) -> float:
        """Centre distance of a bead resting on the wall, R̃ = R − r − δ."""
        return self.R - self.r - self.delta

    @property
    def beta(self) -> float:
        """(ρ_p − ρ_f)/ρ_p: reduced gravity and net centrifugal force per unit g resp. ω²x."""
        return (self.rho_p - self.rho_f) / self.rho_p

    @property
    def k_stokes(self) -> float:
        """Stokes drag rate 6πηr/m = 9η/(2ρ_p r²) [1/s] (λ = 1)."""
        return 9.0 * self.eta / (2.0 * self.rho_p * self.r**2)

    @property
    def v_stokes(self) -> float:
        """Stokes terminal velocity far from walls, β g / k = 2(ρ_p − ρ_f) g r²/(9η) [m/s]."""
        return self.beta * self.g / self.k_stokes

    def replace(self, **kw) -> "Params":
        return dataclasses.replace(self, **kw)

    def check(self) -> None:
        """Raise DemDrumError for parameters the model cannot describe."""
        for name in ("R", "r", "delta", "rho_p", "rho_f", "eta"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise DemDrumError(f"single-particle model: {name} must be positive and finite, got {v!r}")
        if not (math.isfinite(self.g) and self.g >= 0):
            raise DemDrumError(f"single-particle model: g must be >= 0, got {self.g!r}")
        if self.R_tilde <= 0:
            raise DemDrumError("single-particle model: needs tube.radius > bead.radius + tube.roughness")
        if self.rho_p <= self.rho_f:
            raise DemDrumError("single-particle model: the bead must be denser than the fluid "
                               f"(bead.density {self.rho_p!r} <= fluid.density {self.rho_f!r})")


def params_from_config(cfg, radius: Optional[float] = None, viscosity: Optional[float] = None) -> Params:
    """Params from a :class:`dem_drum.config.Config` (tube, bead, fluid, gravity sections);
    ``radius``/``viscosity`` override the bead radius / fluid viscosity (uncertainty runs).
    The model is always the seed's (eqs. 3–8): ``forces`` switches are not applied here (a
    warning says so when they differ from the seed's set).  A bead not denser than the fluid
    is a ``ConfigError`` naming bead.density."""
    from .config import ConfigError

    if cfg.bead.density <= cfg.fluid.density:
        raise ConfigError("bead.density", f"the single-particle model needs a bead denser than the fluid "
                                          f"({cfg.bead.density!r} <= fluid.density {cfg.fluid.density!r})")
    F = getattr(cfg, "forces", None)
    if F is not None and not (F.gravity and F.drag and F.brenner and F.centrifugal_buoyancy
                              and not F.schiller_naumann and not F.added_mass):
        log.warning("the single-particle model always uses the seed's forces (eqs. 4-8); forces.* is ignored")
    p = Params(
        R=cfg.tube.radius,
        r=cfg.bead.radius if radius is None else float(radius),
        delta=cfg.tube.roughness,
        rho_p=cfg.bead.density,
        rho_f=cfg.fluid.density,
        eta=cfg.fluid.viscosity if viscosity is None else float(viscosity),
        g=cfg.gravity,
    )
    p.check()
    return p


# --------------------------------------------------------------------------------------------
# detachment
# --------------------------------------------------------------------------------------------


def normal_force(p: Params, f: float, phi: float) -> float:
    """Wall normal force on a co-rotating bead at angle φ (rad from +x):
    N = (ρ_p − ρ_f) V (ω² R̃ − g sin φ) [N] (derivation in the module docstring)."""
    omega = 2.0 * math.pi * f
    V = 4.0 / 3.0 * math.pi * p.r**3
    return (p.rho_p - p.rho_f) * V * (omega**2 * p.R_tilde - p.g * math.sin(phi))


def detachment_frequency(p: Params) -> float:
    """Frequency above which the bead never leaves the wall: ω² R̃ = g → f = √(g/R̃)/(2π)."""
    return math.sqrt(p.g / p.R_tilde) / (2.0 * math.pi)


def detachment_angle(p: Params, f: float) -> Optional[float]:
    """Detachment angle φ_d [rad] on the ascending side, sin φ_d = ω² R̃ / g; ``None`` when
    ω² R̃ ≥ g (the wall holds the bead all the way round); 0 at f = 0 (the limit)."""
    if not (math.isfinite(f) and f >= 0):
        raise DemDrumError(f"single-particle model: frequency must be >= 0, got {f!r}")
    omega = 2.0 * math.pi * f
    a = omega**2 * p.R_tilde
    if a >= p.g:
        return None
    return math.asin(a / p.g)


# --------------------------------------------------------------------------------------------
# numba Dormand–Prince 5(4) in the co-rotating frame
# --------------------------------------------------------------------------------------------

# Dormand & Prince (1980) coefficients
_C2, _C3, _C4, _C5 = 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0
_A21 = 1.0 / 5.0
_A31, _A32 = 3.0 / 40.0, 9.0 / 40.0
_A41, _A42, _A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
_A51, _A52, _A53, _A54 = 19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0
_A61, _A62, _A63, _A64, _A65 = 9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0
_B1, _B3, _B4, _B5, _B6 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0
_E1, _E3, _E4, _E5, _E6, _E7 = (71.0 / 57600.0, -71.0 / 16695.0, 71.0 / 1920.0, -17253.0 / 339200.0,
                                 22.0 / 525.0, -1.0 / 40.0)


@numba.njit(cache=True)
def _accel(t, y, w, R, r, delta, beta, kst, omega, g):
    """ẇ in the co-rotating frame (module docstring); y, w complex."""
    d = R - r - abs(y)
    if d < delta:
        d = delta
    k = kst * brenner_factor_nb(d, r)
    return -(k + 2j * omega) * w + beta * (omega * omega * y - 1j * g * np.exp(-1j * omega * t))


@numba.njit(cache=True)
def _hermite5(th, h, y0, v0, a0, y1, v1, a1):
    """Quintic Hermite interpolant (position, derivative) on a step of length h at θ ∈ [0, 1]."""
    t2 = th * th
    t3 = t2 * th
    t4 = t3 * th
    t5 = t4 * th
    H0 = 1.0 - 10.0 * t3 + 15.0 * t4 - 6.0 * t5
    H1 = th - 6.0 * t3 + 8.0 * t4 - 3.0 * t5
    H2 = 0.5 * t2 - 1.5 * t3 + 1.5 * t4 - 0.5 * t5
    H3 = 0.5 * t3 - t4 + 0.5 * t5
    H4 = -4.0 * t3 + 7.0 * t4 - 3.0 * t5
    H5 = 10.0 * t3 - 15.0 * t4 + 6.0 * t5
    D0 = -30.0 * t2 + 60.0 * t3 - 30.0 * t4
    D1 = 1.0 - 18.0 * t2 + 32.0 * t3 - 15.0 * t4
    D2 = th - 4.5 * t2 + 6.0 * t3 - 2.5 * t4
    D3 = 1.5 * t2 - 4.0 * t3 + 2.5 * t4
    D4 = -12.0 * t2 + 28.0 * t3 - 15.0 * t4
    D5 = 30.0 * t2 - 60.0 * t3 + 30.0 * t4
    pos = H0 * y0 + H1 * h * v0 + H2 * h * h * a0 + H3 * h * h * a1 + H4 * h * v1 + H5 * y1
    vel = (D0 * y0 + D1 * h * v0 + D2 * h * h * a0 + D3 * h * h * a1 + D4 * h * v1 + D5 * y1) / h
    return pos, vel


@numba.njit(cache=True)
def _radial_velocity(y, w):
    return y.real * w.real + y.imag * w.imag


@numba.njit(cache=True)
def _inside(D, y0, Rt):
    """R̃ − |y0 + D| for |y0| = R̃, as −(2 Re(ȳ0 D) + |D|²)/(R̃ + |y0 + D|): exact to rounding
    of D, not of R̃ (matters when δ ≪ 1 µm)."""
    num = 2.0 * (y0.real * D.real + y0.imag * D.imag) + D.real * D.real + D.imag * D.imag
    return -num / (Rt + abs(y0 + D))


@numba.njit(cache=True)
def _accel_d(t, D, w, y0, Rt, r, delta, beta, kst, omega, g):
    """ẇ as :func:`_accel`, with the position given as displacement D from y0 (|y0| = R̃)."""
    d = delta + _inside(D, y0, Rt)
    if d < delta:
        d = delta
    k = kst * brenner_factor_nb(d, r)
    y = y0 + D
    return -(k + 2j * omega) * w + beta * (omega * omega * y - 1j * g * np.exp(-1j * omega * t))


@numba.njit(cache=True)
def _step_events(t, h, y, w, a, yn, wn, an, y0, Rt, r, delta, eta_arm, d_max, t_dmax, armed):
    """Bookkeeping after an accepted step [t, t + h] from (y, w, a) to (yn, wn, an), positions
    as displacements from y0: the apex (radial velocity − → +, located by bisection on the
    quintic Hermite interpolant) updates d_max; touchdown (|y| back to R̃ once the bead has been
    inside by more than ``eta_arm``) or a grazing exit ends the flight.
    Returns (d_max, t_dmax, armed, event, t_end, p_end), event 0 none, 1 touchdown, 2 grazing."""
    rv0 = _radial_velocity(y0 + y, w)
    rv1 = _radial_velocity(y0 + yn, wn)
    if rv0 < 0.0 and rv1 >= 0.0:  # apex: min |y| inside this step
        lo = 0.0
        hi = 1.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            pm, vm = _hermite5(mid, h, y, w, a, yn, wn, an)
            if _radial_velocity(y0 + pm, vm) < 0.0:
                lo = mid
            else:
                hi = mid
        pm, vm = _hermite5(0.5 * (lo + hi), h, y, w, a, yn, wn, an)
        dm = delta + _inside(pm, y0, Rt)
        if dm > d_max:
            d_max = dm
            t_dmax = t + 0.5 * (lo + hi) * h
    sn = _inside(yn, y0, Rt)
    dn = delta + sn
    if dn > d_max:
        d_max = dn
        t_dmax = t + h
    if not armed and sn > eta_arm:
        armed = True
    event = 0
    if armed and sn <= 0.0:
        event = 1
    elif (not armed) and sn < -1e-3 * r:
        event = 2
    t_end = t + h
    p_end = yn
    if event > 0:
        lo = 0.0
        hi = 1.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            pm, vm = _hermite5(mid, h, y, w, a, yn, wn, an)
            if _inside(pm, y0, Rt) > 0.0:
                lo = mid
            else:
                hi = mid
        t_end = t + hi * h
        p_end, vm = _hermite5(hi, h, y, w, a, yn, wn, an)
    return d_max, t_dmax, armed, event, t_end, p_end


@numba.njit(cache=True)
def _record(rec_t, rec_y, n_rec, t, y):
    """Append (t, y) to the trajectory record while it has room; returns the new count."""
    if n_rec < rec_t.shape[0]:
        rec_t[n_rec] = t
        rec_y[n_rec] = y
        n_rec += 1
    return n_rec


@numba.njit(cache=True)
def _step_factor(err, fmax):
    """Step-size factor after an accepted step: 0.9 err^(-1/5), clamped to [0.2, fmax]."""
    fac = 0.9 * err ** -0.2 if err > 1e-10 else fmax
    if fac > fmax:
        fac = fmax
    if fac < 0.2:
        fac = 0.2
    return fac


@numba.njit(cache=True)
def _flight_start(R, r, delta, beta, kst, omega, g, phi_d, rtol):
    """Initial state and tolerances shared by the flight integrators.

    Returns (R̃, eta_arm, y0, D, w, t, a, sw).  The state is the displacement D = y − y0 from the
    detachment point y0 (so that the gap, the quantity that matters, is computed without the
    cancellation R̃ − |y| of two ~1e-2 m numbers).  The bead must be inside by eta_arm (well above
    the error allowed near the wall) before touchdown is armed, so that integration noise cannot
    end the flight at once.  Error scales: position relative to the current gap (clipped to
    [δ, r]) so that the near-wall part is resolved however small δ is; slip velocity relative to
    v_Stokes (sw)."""
    Rt = R - r - delta
    eta_arm = max(1e-12 * r, 100.0 * rtol * delta)
    y0 = Rt * np.exp(1j * phi_d)
    y = 0.0 + 0.0j
    w = 0.0 + 0.0j
    t = 0.0
    a = _accel_d(t, y, w, y0, Rt, r, delta, beta, kst, omega, g)
    vs = beta * g / kst
    if vs < 1e-3 * omega * r:
        vs = 1e-3 * omega * r
    return Rt, eta_arm, y0, y, w, t, a, rtol * vs


@numba.njit(cache=True)
def _flight_dopri5(R, r, delta, beta, kst, omega, g, phi_d, rtol, max_time, max_steps,
                   rec_t, rec_y):
    """Integrate one flight.  Returns (status, d_max, t_dmax, t_end, n_steps, n_rejected, n_rec).

    status: 0 touched down, 1 max_time reached, 2 max_steps reached, 3 non-finite state,
    4 left through the wall without having been inside (grazing flight, d_max ≈ 0)."""
    Rt, eta_arm, y0, y, w, t, a, sw = _flight_start(R, r, delta, beta, kst, omega, g, phi_d, rtol)
    k0 = kst * brenner_factor_nb(delta, r)
    h = 0.05 / (k0 + omega) * rtol ** 0.2 * 10.0
    if h > 1e-3:
        h = 1e-3
    d_max = delta
    t_dmax = 0.0
    armed = False
    n_rec = 0
    nrec_max = rec_t.shape[0]
    if nrec_max > 0:
        rec_t[0] = t
        rec_y[0] = y0 + y
        n_rec = 1
    n_steps = 0
    n_rej = 0
    status = 1
    hmin = 1e-15
    while t < max_time:
        if n_steps >= max_steps:
            status = 2
            break
        if t + h > max_time:
            h = max_time - t
        # stages (position stage increments are the w's, velocity stage increments the a's)
        k1y = w
        k1w = a
        y2 = y + h * _A21 * k1y
        w2 = w + h * _A21 * k1w
        k2y = w2
        k2w = _accel_d(t + _C2 * h, y2, w2, y0, Rt, r, delta, beta, kst, omega, g)
        y3 = y + h * (_A31 * k1y + _A32 * k2y)
        w3 = w + h * (_A31 * k1w + _A32 * k2w)
        k3y = w3
        k3w = _accel_d(t + _C3 * h, y3, w3, y0, Rt, r, delta, beta, kst, omega, g)
        y4 = y + h * (_A41 * k1y + _A42 * k2y + _A43 * k3y)
        w4 = w + h * (_A41 * k1w + _A42 * k2w + _A43 * k3w)
        k4y = w4
        k4w = _accel_d(t + _C4 * h, y4, w4, y0, Rt, r, delta, beta, kst, omega, g)
        y5 = y + h * (_A51 * k1y + _A52 * k2y + _A53 * k3y + _A54 * k4y)
        w5 = w + h * (_A51 * k1w + _A52 * k2w + _A53 * k3w + _A54 * k4w)
        k5y = w5
        k5w = _accel_d(t + _C5 * h, y5, w5, y0, Rt, r, delta, beta, kst, omega, g)
        y6 = y + h * (_A61 * k1y + _A62 * k2y + _A63 * k3y + _A64 * k4y + _A65 * k5y)
        w6 = w + h * (_A61 * k1w + _A62 * k2w + _A63 * k3w + _A64 * k4w + _A65 * k5w)
        k6y = w6
        k6w = _accel_d(t + h, y6, w6, y0, Rt, r, delta, beta, kst, omega, g)
        yn = y + h * (_B1 * k1y + _B3 * k3y + _B4 * k4y + _B5 * k5y + _B6 * k6y)
        wn = w + h * (_B1 * k1w + _B3 * k3w + _B4 * k4w + _B5 * k5w + _B6 * k6w)
        an = _accel_d(t + h, yn, wn, y0, Rt, r, delta, beta, kst, omega, g)
        ey = h * (_E1 * k1y + _E3 * k3y + _E4 * k4y + _E5 * k5y + _E6 * k6y + _E7 * wn)
        ew = h * (_E1 * k1w + _E3 * k3w + _E4 * k4w + _E5 * k5w + _E6 * k6w + _E7 * an)
        gap = delta + _inside(y, y0, Rt)
        if gap < delta:
            gap = delta
        if gap > r:
            gap = r
        sy = rtol * gap
        err = math.sqrt(0.25 * ((ey.real / sy) ** 2 + (ey.imag / sy) ** 2 + (ew.real / sw) ** 2 + (ew.imag / sw) ** 2))
        if not (math.isfinite(err) and math.isfinite(yn.real) and math.isfinite(yn.imag)):
            if h > hmin:
                h *= 0.1
                n_rej += 1
                continue
            status = 3
            break
        if err > 1.0:
            n_rej += 1
            fac = 0.9 * err ** -0.2
            if fac < 0.1:
                fac = 0.1
            h *= fac
            if h < hmin:
                status = 3
                break
            continue
        # accepted step [t, t + h]
        n_steps += 1
        d_max, t_dmax, armed, event, t_end, p_end = _step_events(
            t, h, y, w, a, yn, wn, an, y0, Rt, r, delta, eta_arm, d_max, t_dmax, armed)
        if event > 0:
            n_rec = _record(rec_t, rec_y, n_rec, t_end, y0 + p_end)
            status = 0 if event == 1 else 4
            return status, d_max, t_dmax, t_end, n_steps, n_rej, n_rec
        t = t + h
        y = yn
        w = wn
        a = an
        n_rec = _record(rec_t, rec_y, n_rec, t, y0 + y)
        h *= _step_factor(err, 5.0)
    return status, d_max, t_dmax, t, n_steps, n_rej, n_rec


# --------------------------------------------------------------------------------------------
# numba exponential integrator (ETDRK4) in the co-rotating frame
# --------------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _phi123(z):
    """φ1(z) = (e^z − 1)/z, φ2 = (e^z − 1 − z)/z², φ3 = (e^z − 1 − z − z²/2)/z³ for complex z
    (Taylor series Σ z^j/(j+k)! for |z| < 1, closed forms otherwise)."""
    if abs(z) < 1.0:
        p1 = 0.0j
        p2 = 0.0j
        p3 = 0.0j
        term = 1.0 + 0.0j  # z^j / j!
        fact = 1.0
        for j in range(30):
            # z^j/(j+1)!, z^j/(j+2)!, z^j/(j+3)!
            p1 += term / (j + 1)
            p2 += term / ((j + 1) * (j + 2))
            p3 += term / ((j + 1) * (j + 2) * (j + 3))
            term = term * z / (j + 1)
        return p1, p2, p3
    ez = np.exp(z)
    p1 = (ez - 1.0) / z
    p2 = (ez - 1.0 - z) / (z * z)
    p3 = (ez - 1.0 - z - 0.5 * z * z) / (z * z * z)
    return p1, p2, p3


@numba.njit(cache=True)
def _etd4_step(t, h, D, w, a, y0, Rt, r, delta, beta, kst, omega, g):
    """One ETDRK4 step (Cox & Matthews, J. Comput. Phys. 176, 430 (2002)) of
    ẇ = L w + N, L = −(k(D_n) + 2iω) frozen at the step start, N = ẇ − L w (the change of k
    along the step, and the forcing); Ḋ = w with L = 0, i.e. classical RK4.  ``a`` is ẇ at the
    start.  Returns (D, w) at t + h."""
    gap = delta + _inside(D, y0, Rt)
    if gap < delta:
        gap = delta
    L = -(kst * brenner_factor_nb(gap, r) + 2j * omega)
    z = L * h
    E = np.exp(z)
    E2 = np.exp(0.5 * z)
    q1, q2, q3 = _phi123(0.5 * z)
    Q = 0.5 * h * q1
    p1, p2, p3 = _phi123(z)
    f1 = h * (p1 - 3.0 * p2 + 4.0 * p3)
    f2 = h * (p2 - 2.0 * p3)
    f3 = h * (-p2 + 4.0 * p3)
    Nu = a - L * w
    Da = D + 0.5 * h * w
    wa = E2 * w + Q * Nu
    Na = _accel_d(t + 0.5 * h, Da, wa, y0, Rt, r, delta, beta, kst, omega, g) - L * wa
    Db = D + 0.5 * h * wa
    wb = E2 * w + Q * Na
    Nb = _accel_d(t + 0.5 * h, Db, wb, y0, Rt, r, delta, beta, kst, omega, g) - L * wb
    Dc = Da + 0.5 * h * (2.0 * wb - w)
    wc = E2 * wa + Q * (2.0 * Nb - Nu)
    Nc = _accel_d(t + h, Dc, wc, y0, Rt, r, delta, beta, kst, omega, g) - L * wc
    Dn = D + h / 6.0 * (w + 2.0 * wa + 2.0 * wb + wc)
    wn = E * w + f1 * Nu + 2.0 * f2 * (Na + Nb) + f3 * Nc
    return Dn, wn


@numba.njit(cache=True)
def _flight_etd4(R, r, delta, beta, kst, omega, g, phi_d, rtol, max_time, max_steps, rec_t, rec_y):
    """As :func:`_flight_dopri5` with the exponential integrator: the drag's linear part is
    integrated exactly, so the step is limited by accuracy, not by the 1/k ≈ 80 µs stability
    limit of explicit methods.  Error control by step doubling (local error ≈ (u_h/2 − u_h)/15);
    the two half steps are kept."""
    Rt, eta_arm, y0, y, w, t, a, sw = _flight_start(R, r, delta, beta, kst, omega, g, phi_d, rtol)
    h = 1e-5
    d_max = delta
    t_dmax = 0.0
    armed = False
    n_rec = 0
    nrec_max = rec_t.shape[0]
    if nrec_max > 0:
        rec_t[0] = t
        rec_y[0] = y0 + y
        n_rec = 1
    n_steps = 0
    n_rej = 0
    status = 1
    while t < max_time:
        if n_steps >= max_steps:
            status = 2
            break
        if t + h > max_time:
            h = max_time - t
        yf, wf = _etd4_step(t, h, y, w, a, y0, Rt, r, delta, beta, kst, omega, g)
        ym, wm = _etd4_step(t, 0.5 * h, y, w, a, y0, Rt, r, delta, beta, kst, omega, g)
        am = _accel_d(t + 0.5 * h, ym, wm, y0, Rt, r, delta, beta, kst, omega, g)
        yn, wn = _etd4_step(t + 0.5 * h, 0.5 * h, ym, wm, am, y0, Rt, r, delta, beta, kst, omega, g)
        ey = (yn - yf) / 15.0
        ew = (wn - wf) / 15.0
        gap = delta + _inside(y, y0, Rt)
        if gap < delta:
            gap = delta
        if gap > r:
            gap = r
        sy = rtol * gap
        err = math.sqrt(0.25 * ((ey.real / sy) ** 2 + (ey.imag / sy) ** 2 + (ew.real / sw) ** 2 + (ew.imag / sw) ** 2))
        if not (math.isfinite(err) and math.isfinite(yn.real) and math.isfinite(yn.imag)):
            if h > 1e-15:
                h *= 0.1
                n_rej += 1
                continue
            status = 3
            break
        if err > 1.0:
            n_rej += 1
            fac = 0.9 * err ** -0.2
            if fac < 0.1:
                fac = 0.1
            h *= fac
            if h < 1e-15:
                status = 3
                break
            continue
        n_steps += 1
        an = _accel_d(t + h, yn, wn, y0, Rt, r, delta, beta, kst, omega, g)
        hh = 0.5 * h
        d_max, t_dmax, armed, event, t_end, p_end = _step_events(
            t, hh, y, w, a, ym, wm, am, y0, Rt, r, delta, eta_arm, d_max, t_dmax, armed)
        if event == 0:
            d_max, t_dmax, armed, event, t_end, p_end = _step_events(
                t + hh, hh, ym, wm, am, yn, wn, an, y0, Rt, r, delta, eta_arm, d_max, t_dmax, armed)
        if event > 0:
            n_rec = _record(rec_t, rec_y, n_rec, t_end, y0 + p_end)
            status = 0 if event == 1 else 4
            return status, d_max, t_dmax, t_end, n_steps, n_rej, n_rec
        t = t + h
        y = yn
        w = wn
        a = an
        n_rec = _record(rec_t, rec_y, n_rec, t, y0 + y)
        h *= _step_factor(err, 4.0)
    return status, d_max, t_dmax, t, n_steps, n_rej, n_rec


# --------------------------------------------------------------------------------------------
# scipy path (cross-checks and the work-precision study)
# --------------------------------------------------------------------------------------------


def _flight_scipy(p: Params, f: float, phi_d: float, method: str, rtol: float, max_time: float, record: bool,
                  max_fev: int = 3_000_000):
    from scipy.integrate import solve_ivp

    omega = 2.0 * math.pi * f
    R, r, delta, beta, kst, g = p.R, p.r, p.delta, p.beta, p.k_stokes, p.g
    Rt = p.R_tilde
    eta_arm = 1e-12 * r
    vs = max(p.v_stokes, 1e-3 * omega * r)

    nfev = [0]

    def rhs(t, s):
        nfev[0] += 1
        if nfev[0] > max_fev:  # explicit scipy methods at tiny δ: refuse rather than run for hours
            raise UnstableError(f"single-particle model: scipy {method} needs more than {max_fev} evaluations "
                                f"at f = {f:g} Hz (tube.roughness = {delta:g} m); use method dopri5")
        y = complex(s[0], s[1])
        w = complex(s[2], s[3])
        a = _accel(t, y, w, R, r, delta, beta, kst, omega, g)
        return np.array([s[2], s[3], a.real, a.imag])

    def jac(t, s):
        # ∂ẇ/∂w exactly; ∂ẇ/∂y from the centrifugal term (the λ(|y|) dependence is left to the
        # solver's error control: it enters through w, which is small near the wall)
        y = complex(s[0], s[1])
        d = max(R - r - abs(y), delta)
        k = kst * brenner_factor_nb(d, r)
        J = np.zeros((4, 4))
        J[0, 2] = J[1, 3] = 1.0
        J[2, 0] = J[3, 1] = beta * omega**2
        J[2, 2] = J[3, 3] = -k
        J[2, 3] = 2 * omega
        J[3, 2] = -2 * omega
        return J

    def touchdown(t, s):
        return math.hypot(s[0], s[1]) - Rt + eta_arm

    touchdown.terminal = True
    touchdown.direction = 1.0

    def apex(t, s):
        return (s[0] * s[2] + s[1] * s[3]) / (Rt * vs)

    apex.direction = 1.0
    y0 = Rt * np.exp(1j * phi_d)
    s0 = np.array([y0.real, y0.imag, 0.0, 0.0])
    atol = np.array([rtol * r, rtol * r, rtol * vs, rtol * vs])
    kw = {"jac": jac} if method.upper() in ("RADAU", "BDF", "LSODA") else {}
    k0 = kst * brenner_factor_nb(delta, r)
    sol = solve_ivp(rhs, (0.0, max_time), s0, method={"radau": "Radau", "bdf": "BDF", "lsoda": "LSODA",
                                                      "dop853": "DOP853", "rk45": "RK45"}[method],
                    rtol=rtol, atol=atol, events=(touchdown, apex), first_step=min(0.1 / k0, 1e-4), **kw)
    if sol.status < 0:
        raise UnstableError(f"single-particle model: scipy {method} failed at f = {f} Hz: {sol.message}")
    ys = sol.y[0] + 1j * sol.y[1]
    d_all = R - r - np.abs(ys)
    i = int(np.argmax(d_all))
    d_max, t_dmax = float(d_all[i]), float(sol.t[i])
    for te, se in zip(sol.t_events[1], sol.y_events[1]):
        de = R - r - math.hypot(se[0], se[1])
        if de > d_max:
            d_max, t_dmax = de, float(te)
    touched = len(sol.t_events[0]) > 0
    t_end = float(sol.t_events[0][0]) if touched else float(sol.t[-1])
    status = 0 if touched else 1
    rec = (sol.t, ys) if record else (np.zeros(0), np.zeros(0, complex))
    return status, d_max, t_dmax, t_end, int(sol.t.size - 1), 0, rec


# --------------------------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Flight:
    """One flight from detachment to touchdown.

    ``t``, ``x`` (complex lab-frame positions, x + iy) are recorded only when asked for."""

    f_hz: float
    detached: bool
    phi_d: Optional[float]  #: detachment angle [rad]; None when the bead never detaches
    d_max: float  #: max surface-to-wall distance R − r − |x| [m] (0 when not detached)
    t_dmax: float  #: time of d_max after detachment [s]
    t_end: float  #: flight duration (touchdown) [s]
    status: int  #: 0 touched down, 1/2 ran out of time/steps, 4 grazing (d_max ≈ 0)
    n_steps: int
    n_rejected: int
    t: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    x: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, complex))

    @property
    def touchdown_angle(self) -> Optional[float]:
        """Lab-frame angle [rad] where the bead lands, if recorded."""
        return float(np.angle(self.x[-1])) if self.x.size else None


def resolve_method(p: Params, f: float, method: str) -> str:
    """The integrator ``auto`` stands for at frequency f: ``etd4`` when k_Stokes > AUTO_OVERDAMPED·ω
    (overdamped flight), else ``dopri5``; other names are returned unchanged."""
    if method != "auto":
        return method
    return "etd4" if p.k_stokes > AUTO_OVERDAMPED * 2.0 * math.pi * f else "dopri5"


def flight(p: Params, f: float, method: str = "auto", rtol: float = 1e-8, max_time: float = 5.0,
           record: bool = False, max_steps: int = 2_000_000, max_record: int = 200_000) -> Flight:
    """Integrate the flight at frequency ``f`` [Hz] (module docstring).  ``rtol``: for
    ``dopri5`` the local error allowed relative to the current gap clipped to [δ, r]
    (position) and to the Stokes velocity (slip); for the scipy methods their usual rtol with
    atol = rtol·(r, v_Stokes).  ``auto``: ``dopri5``, unless the Stokes drag rate exceeds
    ``AUTO_OVERDAMPED``·ω (e.g. η ≳ 0.05 Pa s for the seed's beads): then the whole flight is
    overdamped, an explicit method is stability-bound throughout (1.4e6 steps at η = 1 Pa s)
    and ``etd4`` needs ~600."""
    p.check()
    if method not in METHODS:
        raise DemDrumError(f"single-particle model: unknown method {method!r} (known: {', '.join(METHODS)})")
    if not (0 < rtol < 1e-2):
        raise DemDrumError(f"single-particle model: rtol must be in (0, 1e-2), got {rtol!r}")
    phi_d = detachment_angle(p, f)
    if phi_d is None or f == 0.0 or p.g == 0.0:
        return Flight(f, False, phi_d, 0.0, 0.0, 0.0, 0, 0, 0)
    omega = 2.0 * math.pi * f
    method = resolve_method(p, f, method)
    if method in ("dopri5", "etd4"):
        nrec = max_record if record else 0
        rec_t = np.zeros(nrec)
        rec_y = np.zeros(nrec, dtype=np.complex128)
        integrate = _flight_dopri5 if method == "dopri5" else _flight_etd4
        status, dm, tdm, tend, ns, nrj, nr = integrate(p.R, p.r, p.delta, p.beta, p.k_stokes, omega, p.g,
                                                              phi_d, rtol, max_time, max_steps, rec_t, rec_y)
        ts, ys = rec_t[:nr], rec_y[:nr]
    else:
        status, dm, tdm, tend, ns, nrj, (ts, ys) = _flight_scipy(p, f, phi_d, method, rtol, max_time, record)
    if status == 3 or not math.isfinite(dm):
        raise UnstableError(f"single-particle model: non-finite state at f = {f} Hz (try a smaller rtol)")
    if status == 2:
        raise UnstableError(f"single-particle model: the flight at f = {f:g} Hz needs more than {max_steps} steps "
                            f"(near-wall drag rate {p.k_stokes * brenner_factor_nb(p.delta, p.r):.3g} 1/s with "
                            f"tube.roughness = {p.delta:g} m); use a larger roughness, a larger single_particle.rtol "
                            f"or single_particle.method etd4")
    if status == 1:
        log.warning("flight at f = %g Hz did not touch down within single_particle.max_time = %g s; "
                    "d_max is over that window", f, max_time)
    x = ys * np.exp(1j * omega * ts) if record else np.zeros(0, complex)
    return Flight(float(f), True, phi_d, max(float(dm), 0.0), float(tdm), float(tend), int(status), int(ns),
                  int(nrj), ts.copy() if record else np.zeros(0), x)


def d_max(p: Params, f: float, **kw) -> float:
    """Maximal surface-to-wall distance [m] of the flight at ``f`` Hz (0 if no detachment)."""
    return flight(p, f, **kw).d_max


def d_max_curve(p: Params, freqs, **kw) -> np.ndarray:
    """d_max at each frequency of ``freqs``."""
    return np.array([d_max(p, float(f), **kw) for f in np.atleast_1d(freqs)])


def critical_frequency(p: Params, f_min: float = 2.0, f_max: float = 5.0, n: int = 61,
                       xtol: float = 1e-7, curve: Optional[tuple] = None, **kw) -> dict:
    """f_c where d_max(f) = 2r on the upper (seed's) branch, by brentq on the highest sign
    change of d_max − 2r found on an ``n``-point scan of [f_min, f_max] (capped at the
    detachment frequency, above which d_max = 0).  Returns a dict with ``f_c`` (None when
    d_max < 2r everywhere on the scan), ``lower_crossing`` and the scan."""
    from scipy.optimize import brentq

    if curve is None:
        freqs = np.linspace(f_min, f_max, n)
        dm = d_max_curve(p, freqs, **kw)
    else:
        freqs, dm = curve
    target = 2.0 * p.r
    s = dm - target
    up = [i for i in range(len(s) - 1) if s[i] >= 0 > s[i + 1]]
    lo_cross = [i for i in range(len(s) - 1) if s[i] < 0 <= s[i + 1]]

    def fun(f):
        return d_max(p, f, **kw) - target

    f_c = None
    if up:
        i = up[-1]
        f_c = brentq(fun, freqs[i], freqs[i + 1], xtol=xtol, rtol=1e-12)
    f_low = None
    if lo_cross:
        i = lo_cross[0]
        f_low = brentq(fun, freqs[i], freqs[i + 1], xtol=xtol, rtol=1e-12)
    return {"f_c": f_c, "lower_crossing": f_low, "freqs": freqs, "d_max": dm}


def analyse(cfg) -> dict:
    """Everything the ``single-particle`` command reports for a Config: the d_max(f) curve,
    f_c at the nominal parameters, its uncertainty, the detachment angle at f_c.

    Uncertainty: f_c is recomputed at each end of every range the config gives
    (bead.radius_min/radius_max — the criterion 2r moves with r — and fluid.viscosity_range);
    per range the larger deviation from the nominal f_c counts, the ranges are combined in
    quadrature (``critical_frequency_uncertainty_hz``); ``critical_frequency_range_hz`` is the
    span of all these f_c (the effect of viscosity is asymmetric)."""
    t0 = time.perf_counter()
    sp = cfg.single_particle
    kw = {"method": sp.method, "rtol": sp.rtol, "max_time": sp.max_time}
    p = params_from_config(cfg)
    f_det = detachment_frequency(p)
    res = critical_frequency(p, sp.f_min, sp.f_max, sp.n_frequencies, **kw)
    f_c = res["f_c"]
    if f_c is None:
        log.warning("d_max < 2r on the whole scan [%g, %g] Hz: no critical frequency", sp.f_min, sp.f_max)
    # uncertainty from the bead-size (and viscosity) range: f_c at the ends of each range
    variations = []
    ranges = []
    if cfg.bead.radius_min is not None or cfg.bead.radius_max is not None:
        ranges.append(("bead.radius", [v for v in (cfg.bead.radius_min, cfg.bead.radius_max) if v is not None],
                       lambda v: params_from_config(cfg, radius=v)))
    if cfg.fluid.viscosity_range is not None:
        ranges.append(("fluid.viscosity", list(cfg.fluid.viscosity_range),
                       lambda v: params_from_config(cfg, viscosity=v)))
    unc_sq = 0.0
    for key, vals, make in ranges:
        fcs = []
        for v in vals:
            pv = make(v)
            rv = critical_frequency(pv, sp.f_min, sp.f_max, max(11, sp.n_frequencies // 3), **kw)
            fcs.append(rv["f_c"])
            variations.append({"key": key, "value": v, "critical_frequency_hz": rv["f_c"]})
        good = [x for x in fcs if x is not None]
        if f_c is not None and good:
            dev = max(abs(x - f_c) for x in good)
            unc_sq += dev**2
    unc = math.sqrt(unc_sq) if (f_c is not None and variations) else None
    vals_fc = [v["critical_frequency_hz"] for v in variations if v["critical_frequency_hz"] is not None]
    f_range = [min(vals_fc + [f_c]), max(vals_fc + [f_c])] if (f_c is not None and vals_fc) else None
    phi_c = detachment_angle(p, f_c) if f_c is not None else None
    fl_c = flight(p, f_c, **kw) if f_c is not None else None
    out = {
        "critical_frequency_hz": f_c,
        "critical_frequency_uncertainty_hz": unc,
        "uncertainty_from": [k for k, _, _ in ranges],
        "critical_frequency_range_hz": f_range,
        "variations": variations,
        "detachment_angle_deg": math.degrees(phi_c) if phi_c is not None else None,
        "flight_time_at_fc_s": fl_c.t_end if fl_c is not None else None,
        "d_max_at_fc_m": fl_c.d_max if fl_c is not None else None,
        "criterion_m": 2.0 * p.r,
        "lower_crossing_hz": res["lower_crossing"],
        "detachment_frequency_hz": f_det,
        "paper_critical_frequency_hz": 3.642,
        "paper_uncertainty_hz": 0.060,
        "method": sp.method,
        "method_at_fc": resolve_method(p, f_c, sp.method) if f_c is not None else None,
        "rtol": sp.rtol,
        "curve": [{"f_hz": float(f), "d_max_m": float(d)} for f, d in zip(res["freqs"], res["d_max"])],
    }
    out["elapsed_s"] = time.perf_counter() - t0
    return out
