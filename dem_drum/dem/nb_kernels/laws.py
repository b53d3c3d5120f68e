"""The scalar laws of the numba kernels, one small ``@njit(inline="always")`` function each
(inlined into the loops that apply them): contact velocity, tangential history, normal law, the
wall and plug law, the minimum image, the drag factors, the half kick and the drift.  Equations
and references: :mod:`dem_drum.dem.laws` (contacts) and :mod:`dem_drum.dem.terms` (body and
fluid forces)."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ...brenner import brenner_factor_nb as brenner_factor
from ...brenner import table_eval2_nb, table_eval_nb
from .params import (F_AM, F_BR, F_BRENNER, F_BTAB, F_CB, F_CLAMP, F_DRAG, F_GRAV, F_HERTZ, F_JD, F_PAIRS, F_PERIODIC, F_PRED, F_SN,
                     F_UF, F_WALLSPRING, P_CM, P_DELTA, P_ES, P_ETA, P_G, P_GNW, P_GS, P_GTW, P_HALFSKIN2, P_KN,
                     P_KT, P_L, P_MUW, P_R, P_RC, P_RHOF, P_RHOP, P_ZETAW, _JIT)

FOUR_THIRDS_PI = 4.0 / 3.0 * math.pi
SIX_PI = 6.0 * math.pi
HERTZ_DAMPING_FACTOR = 2.0 * math.sqrt(5.0 / 6.0)


# ---------------------------------------------------------------------------- laws (scalar)
@nb.njit(inline="always", **_JIT)
def bead_volume(r):
    """V = 4/3 π r³ (terms.bead_volume)."""
    return FOUR_THIRDS_PI * r * r * r


@nb.njit(inline="always", **_JIT)
def one_minus_exp(a):
    """1 − e^{−a} without cancellation (terms.one_minus_exp)."""
    if a < 1e-2:
        return a * (1.0 - a * 0.5 * (1.0 - a * (1.0 / 3.0) * (1.0 - a * 0.25 * (1.0 - a * 0.2 * (1.0 - a * (1.0 / 6.0))))))
    return 1.0 - math.exp(-a)


@nb.njit(inline="always", **_JIT)
def contact_velocity(n0, n1, n2, dv0, dv1, dv2, w0, w1, w2):
    """(v_n, v_tr) for normal n, relative velocity dv, w = r_i ω_i + r_j ω_j
    (laws.contact_velocity: v_tr = dv − (n·dv) n − w × n)."""
    vn = n0 * dv0 + n1 * dv1 + n2 * dv2
    vt0 = dv0 - vn * n0
    vt1 = dv1 - vn * n1
    vt2 = dv2 - vn * n2
    return vn, vt0 - (w1 * n2 - w2 * n1), vt1 - (w2 * n0 - w0 * n2), vt2 - (w0 * n1 - w1 * n0)


@nb.njit(inline="always", **_JIT)
def tangential_history(x0, x1, x2, t0, t1, t2, d0, d1, d2, n0, n1, n2, kt, ct, fn_max, dt, update):
    """Tangential spring ξ = (x0, x1, x2), half-step contact velocity t, dashpot velocity d:
    returns (F_t, ξ_new) exactly as laws.tangential_history (LAMMPS gran/hooke/history)."""
    if update:
        x0 = x0 + t0 * dt
        x1 = x1 + t1 * dt
        x2 = x2 + t2 * dt
    p2 = x0 * x0 + x1 * x1 + x2 * x2
    if update:
        xn = x0 * n0 + x1 * n1 + x2 * n2
        x0 = x0 - xn * n0
        x1 = x1 - xn * n1
        x2 = x2 - xn * n2
    f0 = -(kt * x0 + ct * d0)
    f1 = -(kt * x1 + ct * d1)
    f2 = -(kt * x2 + ct * d2)
    fsm2 = f0 * f0 + f1 * f1 + f2 * f2
    if fsm2 > fn_max * fn_max:
        fsm = math.sqrt(fsm2)
        if p2 != 0.0:
            if kt > 0.0:
                a = ct / kt
                s = fn_max / fsm
                x0 = s * (x0 + a * d0) - a * d0
                x1 = s * (x1 + a * d1) - a * d1
                x2 = s * (x2 + a * d2) - a * d2
            s = fn_max / fsm
            f0 = f0 * s
            f1 = f1 * s
            f2 = f2 * s
        else:
            f0 = 0.0
            f1 = 0.0
            f2 = 0.0
    return f0, f1, f2, x0, x1, x2


@nb.njit(inline="always", **_JIT)
def normal_law(ov, vn, meff, rstar, gn, zeta, P, hertz, clamp):
    """(F_n, k_t, c_t): Hooke (laws.hooke_normal, k_t = K_T, c_t = m* γ_t; with ``clamp`` the
    force is clamped at zero, laws.hooke_clamped_normal) or Hertz–Mindlin (laws.hertz_normal /
    hertz_tangential_stiffness / hertz_damping)."""
    if hertz:
        sn = 2.0 * P[P_ES] * math.sqrt(rstar * ov)
        fn = (2.0 / 3.0) * sn * ov - HERTZ_DAMPING_FACTOR * zeta * math.sqrt(sn * meff) * vn
        kt = 8.0 * P[P_GS] * math.sqrt(rstar * ov)
        return fn, kt, HERTZ_DAMPING_FACTOR * zeta * math.sqrt(kt * meff)
    fn = P[P_KN] * ov - meff * gn * vn
    if clamp and fn < 0.0:
        fn = 0.0
    return fn, P[P_KT], 0.0


# ---------------------------------------------------------------------------- wall and plugs
@nb.njit(inline="always", **_JIT)
def _boundary_law(i, n0, n1, n2, vw0, vw1, ov, h0, h1, h2, v, w, vp, wp, r, m, dt, upd, P, FL):
    """A bead on a moving rigid surface (tube wall or end plug): normal n into the bead, surface
    velocity (vw0, vw1, 0), overlap ov > 0, spring h.  The wall parameters of the contact law
    (m* = m, R* = r, γ_wall, μ_wall; no spring unless ``contact.wall_tangential_spring``):
    returns (force, torque −r n × F_t, new spring), as engine.normal_and_tangential."""
    vn, t0, t1, t2 = contact_velocity(n0, n1, n2, v[i, 0] - vw0, v[i, 1] - vw1, v[i, 2] - 0.0,
                                      r * w[i, 0], r * w[i, 1], r * w[i, 2])
    d0, d1, d2 = t0, t1, t2
    if FL[F_PRED]:
        vn, d0, d1, d2 = contact_velocity(n0, n1, n2, np.float64(vp[i, 0]) - vw0, np.float64(vp[i, 1]) - vw1,
                                          np.float64(vp[i, 2]) - 0.0, r * np.float64(wp[i, 0]),
                                          r * np.float64(wp[i, 1]), r * np.float64(wp[i, 2]))
    fn, kt, ct = normal_law(ov, vn, m, r, P[P_GNW], P[P_ZETAW], P, FL[F_HERTZ], FL[F_CLAMP])
    if not FL[F_HERTZ]:
        ct = m * P[P_GTW]
    if not FL[F_WALLSPRING]:
        kt = 0.0
    f0, f1, f2, h0, h1, h2 = tangential_history(h0, h1, h2, t0, t1, t2, d0, d1, d2, n0, n1, n2, kt, ct,
                                                P[P_MUW] * abs(fn), dt, upd)
    if not FL[F_WALLSPRING]:
        h0 = 0.0
        h1 = 0.0
        h2 = 0.0
    return (fn * n0 + f0, fn * n1 + f1, fn * n2 + f2,
            -r * (n1 * f2 - n2 * f1), -r * (n2 * f0 - n0 * f2), -r * (n0 * f1 - n1 * f0), h0, h1, h2)


@nb.njit(inline="always", **_JIT)
def wall_contact(i, x, v, w, vp, wp, r, m, omw, hwall, dt, upd, P, FL):
    """Cylinder wall (surface at R − δ, turning at ω_wall) on bead i: (f, t, overlap); the
    wall spring hwall[i] is advanced (engine.wall_contact)."""
    RC = P[P_RC]
    x0, x1 = x[i, 0], x[i, 1]
    rho = math.sqrt(x0 * x0 + x1 * x1)
    ov = r + rho - RC
    f0 = f1 = f2 = t0 = t1 = t2 = 0.0
    h0 = h1 = h2 = 0.0
    if ov > 0.0 and rho > 0.0:
        s = RC / rho
        f0, f1, f2, t0, t1, t2, h0, h1, h2 = _boundary_law(
            i, -x0 / rho, -x1 / rho, 0.0, -omw * x1 * s, omw * x0 * s, ov, hwall[i, 0], hwall[i, 1], hwall[i, 2],
            v, w, vp, wp, r, m, dt, upd, P, FL)
    if upd:              # (a bead off the wall forgets its spring)
        hwall[i, 0] = h0
        hwall[i, 1] = h1
        hwall[i, 2] = h2
    return f0, f1, f2, t0, t1, t2, ov


@nb.njit(inline="always", **_JIT)
def plug_contact(i, side, x, v, w, vp, wp, r, m, omw, hplug, dt, upd, P, FL):
    """End plug z = 0 (side 0, normal +z) or z = L (side 1, normal −z), turning with the tube."""
    x0, x1, x2 = x[i, 0], x[i, 1], x[i, 2]
    ov = r - x2
    if side == 1:
        ov = x2 + r - P[P_L]
    f0 = f1 = f2 = t0 = t1 = t2 = 0.0
    h0 = h1 = h2 = 0.0
    if ov > 0.0:
        f0, f1, f2, t0, t1, t2, h0, h1, h2 = _boundary_law(
            i, 0.0, 0.0, 1.0 - 2.0 * side, -omw * x1, omw * x0, ov, hplug[i, side, 0], hplug[i, side, 1],
            hplug[i, side, 2], v, w, vp, wp, r, m, dt, upd, P, FL)
    if upd:
        hplug[i, side, 0] = h0
        hplug[i, side, 1] = h1
        hplug[i, side, 2] = h2
    return f0, f1, f2, t0, t1, t2, ov


# ---------------------------------------------------------------------------- minimum image
@nb.njit(inline="always", **_JIT)
def separation(xi0, xi1, xi2, x, j, periodic, L, HL):
    """x_i − x_j, minimum image along a periodic axis of length L (HL = L/2)."""
    d0 = xi0 - x[j, 0]
    d1 = xi1 - x[j, 1]
    d2 = xi2 - x[j, 2]
    if periodic:
        if d2 > HL:
            d2 -= L
        elif d2 < -HL:
            d2 += L
    return d0, d1, d2


# ---------------------------------------------------------------------------- drag, half kick, drift
@nb.njit(inline="always", **_JIT)
def drag_setup(i, x, r, h2, P, FL, BS, BT):
    """c = 6πηr(λ(x) + β_i) (seed eq. 5, λ Brenner's factor; β_i = BS[i] the seam's extra
    resistance of slot i when FL[F_BR], e.g. hindered settling, else 0) and
    ome = 1 − e^{−h2 c/m*} (engine.drag_setup).  λ from the closed form, or with FL[F_BTAB]
    from the table BT in t = r/d (``brenner.brenner_table``, relative error ≤ 2e-9), and with
    FL[F_BTAB] = 2 (beads of one radius, the table's ome made for this h2) ome from it too
    where FL[F_BR] adds no resistance to this bead (so that β_i = 0 gives the bits of no β)."""
    vol = bead_volume(r)
    minert = P[P_RHOP] * vol
    if FL[F_AM]:
        minert = minert + P[P_CM] * P[P_RHOF] * vol
    c = 1.0
    ome = 0.0
    if FL[F_DRAG]:
        lam = 1.0
        if FL[F_BRENNER]:
            rho = math.sqrt(x[i, 0] * x[i, 0] + x[i, 1] * x[i, 1])
            gap = max(P[P_R] - rho - r, P[P_DELTA])
            if FL[F_BTAB]:
                t = r / gap
                if FL[F_BTAB] == 2 and not FL[F_SN] and (not FL[F_BR] or BS[i] == 0.0):
                    lam, ome = table_eval2_nb(BT, t)
                    return SIX_PI * P[P_ETA] * r * lam, ome
                lam = table_eval_nb(BT, t, 0)
            else:
                lam = brenner_factor(gap, r)
        if FL[F_BR]:
            lam += BS[i]
        c = SIX_PI * P[P_ETA] * r * lam
        if not FL[F_SN]:
            ome = one_minus_exp(h2 * c / minert)
    return c, ome


@nb.njit(inline="always", **_JIT)
def kick(i, x, v, w, force, torque, r, h2, omf, alf, c0, ome0, P, FL, US, JS):
    """Half kick over h2 (engine.kick): drag integrated exactly (terms.exponential_kick),
    gravity less buoyancy (eq. 4), centrifugal buoyancy (eq. 8), added mass; spin explicit.
    The fluid velocity is ω_f ẑ × x [+ US[i] when FL[F_UF]]; with FL[F_JD] the drag impulse of
    this half kick, m*(v(h2) − v(0)) − F h2 (the exact solution's ∫c(v_f − v)dt), is added to
    JS[i] (US, JS: the seam's arrays in slot order, ``run_steps``)."""
    RHOP, RHOF = P[P_RHOP], P[P_RHOF]
    vol = bead_volume(r)
    m = RHOP * vol
    minert = m
    if FL[F_AM]:
        minert = m + P[P_CM] * RHOF * vol
    x0, x1 = x[i, 0], x[i, 1]
    fb0, fb1, fb2 = force[i, 0], force[i, 1], force[i, 2]
    if FL[F_GRAV]:
        fb1 += -vol * (RHOP - RHOF) * P[P_G]
    if FL[F_CB]:
        a = -vol * RHOF * omf * omf
        fb0 += a * x0
        fb1 += a * x1
    if FL[F_AM]:
        cv = P[P_CM] * RHOF * vol
        a = -cv * omf * omf
        b = (cv + RHOF * vol) * alf
        fb0 += a * x0 - b * x1
        fb1 += a * x1 + b * x0
    v0, v1, v2 = v[i, 0], v[i, 1], v[i, 2]
    if FL[F_DRAG]:
        vf0 = -omf * x1
        vf1 = omf * x0
        vf2 = 0.0
        if FL[F_UF]:
            vf0 += US[i, 0]
            vf1 += US[i, 1]
            vf2 = US[i, 2]
        c, ome = c0, ome0
        if FL[F_SN]:
            u0, u1, u2 = v0 - vf0, v1 - vf1, v2 - vf2
            re = 2.0 * r * RHOF * math.sqrt(u0 * u0 + u1 * u1 + u2 * u2) / P[P_ETA]
            c = c0 * (1.0 + 0.15 * re ** 0.687)
            ome = one_minus_exp(h2 * c / minert)
        ic = 1.0 / c                     # one division for the three components
        n0 = v0 + ((vf0 + fb0 * ic) - v0) * ome
        n1 = v1 + ((vf1 + fb1 * ic) - v1) * ome
        n2 = v2 + ((vf2 + fb2 * ic) - v2) * ome
        v[i, 0] = n0
        v[i, 1] = n1
        v[i, 2] = n2
        if FL[F_JD]:
            JS[i, 0] += minert * (n0 - v0) - fb0 * h2
            JS[i, 1] += minert * (n1 - v1) - fb1 * h2
            JS[i, 2] += minert * (n2 - v2) - fb2 * h2
    else:
        q = h2 / minert
        v[i, 0] = v0 + fb0 * q
        v[i, 1] = v1 + fb1 * q
        v[i, 2] = v2 + fb2 * q
    q = h2 / (0.4 * m * r * r)
    w[i, 0] += torque[i, 0] * q
    w[i, 1] += torque[i, 1] * q
    w[i, 2] += torque[i, 2] * q


@nb.njit(inline="always", **_JIT)
def drift(i, x, v, h, cth, sth, xref, P, FL):
    """x ← x + h v (wrapped on a periodic axis); returns the skin-test bits (1: moved more than
    skin/2 in the lab frame since the last build, 2: in the frame turning with the wall)."""
    L = P[P_L]
    x0 = x[i, 0] + h * v[i, 0]
    x1 = x[i, 1] + h * v[i, 1]
    x2 = x[i, 2] + h * v[i, 2]
    if FL[F_PERIODIC]:
        x2 -= L * math.floor(x2 / L)
        if x2 >= L:
            x2 -= L
    x[i, 0] = x0
    x[i, 1] = x1
    x[i, 2] = x2
    bits = 0
    if FL[F_PAIRS]:
        r0, r1, r2 = np.float64(xref[i, 0]), np.float64(xref[i, 1]), np.float64(xref[i, 2])
        hs2 = P[P_HALFSKIN2]
        d0, d1, d2 = x0 - r0, x1 - r1, _min_image(x2 - r2, FL, L)
        if d0 * d0 + d1 * d1 + d2 * d2 > hs2:
            bits = 1
        q0 = cth * r0 - sth * r1
        q1 = sth * r0 + cth * r1
        d0, d1 = x0 - q0, x1 - q1
        if d0 * d0 + d1 * d1 + d2 * d2 > hs2:
            bits |= 2
    return bits


@nb.njit(inline="always", **_JIT)
def _min_image(d, FL, L):
    if FL[F_PERIODIC]:
        if d > 0.5 * L:
            d -= L
        elif d < -0.5 * L:
            d += L
    return d
