r"""Hindered settling: the extra drag a bead feels among other beads (Richardson–Zaki).

A homogeneous suspension of volume fraction φ (voidage ε = 1 − φ) settles in a closed vessel at

.. math::  U/U_t = ε^{n},\qquad \frac{5.1 − n}{n − 2.7} = 0.1\,Re_t^{0.9}

(Richardson & Zaki, Trans. Inst. Chem. Eng. 32, 35 (1954); the exponent's continuous fit of
Garside & Al-Dibouni, Ind. Eng. Chem. Process Des. Dev. 16, 206 (1977): n = 5.1 in the Stokes
limit, 2.7 at large Re_t), with U_t and Re_t = 2rρ_f U_t/η the single bead's terminal velocity
and Reynolds number in unbounded fluid.

How it enters the DEM: the coupled fluid here is the dilute (ε = 1) Navier–Stokes equation —
the beads do not displace water, so the return flow of the displaced water through the gaps,
part of what slows a settling suspension, is not in the fluid.  The correction therefore carries
all of Richardson–Zaki's hindrance: the Stokes part of each bead's drag coefficient is
multiplied by the *hindrance* χ = ε^{−n}, i.e. the engines get the extra resistance
β = χ − 1 in units of the Stokes drag (:mod:`dem_drum.dem.api`, c = 6πηr(λ + β)).  A
homogeneous suspension in water at rest on average (a closed section's mean flow is zero) then
settles at U_t/χ = U_t ε^n, Richardson–Zaki's law (tests/test_hindered_settling.py).  Assumptions
stated: the correlation is for homogeneous suspensions; φ is the kernel-smoothed local volume
fraction at the bead (:mod:`dem_drum.fluid.kernel`), held over a fluid step; it is capped at
:data:`PHI_MAX` (random close packing is ≈ 0.64: a smoothed field can overshoot it in a dense
monolayer); Brenner's wall factor is not multiplied (the film's resistance is the film's).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["PHI_MAX", "richardson_zaki_exponent", "terminal_velocity", "hindrance"]

#: the largest volume fraction the hindrance is evaluated at (χ(0.6) = 0.4^{−n})
PHI_MAX = 0.6


def richardson_zaki_exponent(re_t: float) -> float:
    """n(Re_t) of Garside & Al-Dibouni (module docstring): (5.1 + 0.27 Re^0.9)/(1 + 0.1 Re^0.9)."""
    if not (math.isfinite(re_t) and re_t >= 0):
        raise ValueError(f"terminal Reynolds number must be finite and >= 0, got {re_t!r}")
    a = 0.1 * re_t ** 0.9
    return (5.1 + 2.7 * a) / (1.0 + a)


def terminal_velocity(radius: float, bead_density: float, fluid_density: float, viscosity: float, g: float,
                      schiller_naumann: bool = False) -> float:
    """The single bead's terminal settling speed U_t [m/s] in unbounded fluid: buoyant weight
    (ρ_p − ρ_f)gV against the Stokes drag 6πηrU (seed eq. 5), times (1 + 0.15 Re^0.687) with
    ``schiller_naumann`` (solved by bisection, to 1e-12 relative)."""
    w = (bead_density - fluid_density) * g * 4.0 / 3.0 * math.pi * radius ** 3
    cs = 6.0 * math.pi * viscosity * radius
    u_st = abs(w) / cs
    if not schiller_naumann or u_st == 0.0:
        return u_st

    def excess(u):
        re = 2.0 * radius * fluid_density * u / viscosity
        return cs * u * (1.0 + 0.15 * re ** 0.687) - abs(w)

    lo, hi = 0.0, u_st          # the drag at U_st already exceeds the weight
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if excess(mid) > 0:
            hi = mid
        else:
            lo = mid
        if hi - lo <= 1e-12 * hi:
            break
    return 0.5 * (lo + hi)


def hindrance(phi, n: float) -> np.ndarray:
    """χ = (1 − min(φ, PHI_MAX))^{−n} per bead (φ < 0 from round-off is taken as 0)."""
    p = np.clip(np.asarray(phi, dtype=np.float64), 0.0, PHI_MAX)
    return (1.0 - p) ** (-float(n))
