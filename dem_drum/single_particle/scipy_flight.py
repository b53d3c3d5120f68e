"""The scipy integrators of the single-particle flight (``solve_ivp``: Radau, BDF, LSODA,
DOP853, RK45), in the lab frame, for cross-checks and the work-precision study."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..brenner import brenner_factor_nb
from ..errors import UnstableError
from .integrators import _accel

if TYPE_CHECKING:
    from .model import Params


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
