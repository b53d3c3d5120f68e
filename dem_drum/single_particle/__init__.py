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

The modules: :mod:`.model` (parameters, normal force, detachment, one flight, d_max, f_c, the
analysis), :mod:`.integrators` (the numba ``dopri5`` and ``etd4`` and their shared step control),
:mod:`.scipy_flight` (the scipy solvers); this package re-exports their names.
"""

from __future__ import annotations

from . import integrators, scipy_flight
from .model import (
    AUTO_OVERDAMPED, METHODS, Flight, Params, analyse, critical_frequency, d_max, d_max_curve,
    detachment_angle, detachment_frequency, flight, normal_force, params_from_config, resolve_method)

# the integrators, under the names they had in this module
_accel = integrators._accel
_hermite5 = integrators._hermite5
_phi123 = integrators._phi123
_flight_dopri5 = integrators._flight_dopri5
_flight_etd4 = integrators._flight_etd4
_flight_scipy = scipy_flight._flight_scipy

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
    "AUTO_OVERDAMPED",
]
