r"""Numba kernels of the CPU engine (:mod:`dem_drum.dem.numba_engine`), SI units.

The physics is that of the Taichi engine (:mod:`dem_drum.dem.engine`), law for law and in the
same order of floating-point operations; the laws themselves are documented (equations and
references) in :mod:`dem_drum.dem.laws` (contacts) and :mod:`dem_drum.dem.terms` (seed eqs.
4–8).  Here each law is one small ``@njit`` function (inlined by LLVM), kept apart from the
loops that apply it.

What differs is the design of the loops, chosen for a CPU:

* **Half neighbour list by slot** (each pair once, in the row of its lower slot), so a contact
  is evaluated once and not twice.
* **Two-colour chunks instead of atomics.**  The beads are kept sorted by cell with the cell's
  x index slowest (x is never periodic), so a listed partner j > i lies less than ``span`` slots
  above i.  The slots are cut into chunks longer than ``span``: the rows of chunk c write only
  to beads of chunks c and c + 1.  All even chunks run in parallel, then all odd ones — no two
  concurrent chunks ever write the same bead, no atomic is needed, and every force is summed in
  an order fixed by the list alone: results are bit-for-bit reproducible, whatever the number
  of threads.
* **One parallel region per phase** (kick + drift, even chunks, odd chunks), and all steps of
  an ``advance`` call in one compiled loop, neighbour rebuilds included: no Python in the step
  loop (a Taichi CPU launch costs ~85 µs of thread-pool wake-up on this machine, numba/OpenMP
  ~3–6 µs).

* **C loops where a compiler is.**  The rows of a chunk (:func:`_rows`) and the kicks + drift
  (:func:`kick_drift`) call C functions (``csrc/contact_rows.c``, through the symbols that
  :func:`dem_drum.dem.ckernel.load_rows` registers — call it before any kernel here is compiled;
  ``NumbaEngine`` does) when ``FL[F_CROWS]``; the C performs the same operations in the same order
  (bit-identical results) in a loop shape that gcc vectorises.  The numba loops below remain the
  reference and the fallback.

Parameter vector ``P`` (float64) and flag vector ``FL`` (int64): the ``P_*`` and ``F_*`` indices
below, filled by ``NumbaEngine._parameters`` (the C file repeats them as enums).

The fluid seam (:mod:`dem_drum.dem.api`): ``UF`` (N, 3) is the fluid's velocity beyond the
rigid rotation ω_f ẑ × x at each bead, read only when ``FL[F_UF]``; ``JD`` (N, 3) receives each
bead's drag impulse, only when ``FL[F_JD]``; both are indexed by the bead's original id
``orig[i]`` (so that a re-sort inside an ``advance`` call needs no permutation of them).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..brenner import brenner_factor_nb as brenner_factor
from .ckernel import KICK_SYMBOL, SYMBOL as _C_ROWS_SYMBOL, kick_signature, rows_signature

#: the C contact rows and kick/drift (csrc/contact_rows.c, registered by ckernel.load_rows
#: before any kernel is compiled): bit-identical to :func:`_row` and :func:`kick_drift_beads`;
#: they return −1 when not available
c_rows = nb.types.ExternalFunction(_C_ROWS_SYMBOL, rows_signature())
c_kick_drift = nb.types.ExternalFunction(KICK_SYMBOL, kick_signature())
#: beads per block of the C kick/drift (one block per parallel task)
KICK_BLOCK = 4096

FOUR_THIRDS_PI = 4.0 / 3.0 * math.pi
SIX_PI = 6.0 * math.pi
HERTZ_DAMPING_FACTOR = 2.0 * math.sqrt(5.0 / 6.0)

# indices into P
(P_KN, P_KT, P_GN, P_GT, P_GNW, P_GTW, P_MU, P_MUW, P_ZETA, P_ZETAW, P_ES, P_GS,
 P_R, P_DELTA, P_RC, P_L, P_RHOP, P_RHOF, P_ETA, P_G, P_CM, P_HALFSKIN2, P_TOL, P_SKIN) = range(24)
N_P = 24
# indices into FL
(F_PERIODIC, F_HERTZ, F_DRAG, F_BRENNER, F_GRAV, F_CB, F_SN, F_AM, F_PRED, F_WALLSPRING,
 F_PAIRS, F_DEBUG, F_CROWS, F_UF, F_JD) = range(15)
N_FL = 15

# status codes of run_steps
OK, NEED_GROW, LEFT_TUBE = 0, 1, 2

_JIT = dict(cache=True, fastmath=False, error_model="numpy", boundscheck=False)
#: the step kernels: LLVM may use reciprocals and ignore the sign of zero, but neither fuse
#: multiply-adds nor reassociate (those make the rounding depend on how a kernel is inlined,
#: and the compiled step loop would then differ from the profiled one); NaN/inf semantics are
#: kept so that a blow-up still shows as non-finite
_FAST = dict(_JIT, fastmath={"arcp", "nsz", "afn"})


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
def normal_law(ov, vn, meff, rstar, gn, zeta, P, hertz):
    """(F_n, k_t, c_t): Hooke (laws.hooke_normal, k_t = K_T, c_t = m* γ_t) or Hertz–Mindlin
    (laws.hertz_normal / hertz_tangential_stiffness / hertz_damping)."""
    if hertz:
        sn = 2.0 * P[P_ES] * math.sqrt(rstar * ov)
        fn = (2.0 / 3.0) * sn * ov - HERTZ_DAMPING_FACTOR * zeta * math.sqrt(sn * meff) * vn
        kt = 8.0 * P[P_GS] * math.sqrt(rstar * ov)
        return fn, kt, HERTZ_DAMPING_FACTOR * zeta * math.sqrt(kt * meff)
    return P[P_KN] * ov - meff * gn * vn, P[P_KT], 0.0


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
    fn, kt, ct = normal_law(ov, vn, m, r, P[P_GNW], P[P_ZETAW], P, FL[F_HERTZ])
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


# ---------------------------------------------------------------------------- contacts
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


@nb.njit(inline="always", **_JIT)
def _row(i, x, v, w, vp, wp, rad, force, torque, hwall, hplug, nbr, ncnt, hist, omw, dt, upd, P, FL):
    """Row i of the half list (pairs i < j), then the wall and the plugs on bead i."""
    L = P[P_L]
    HL = 0.5 * L
    RHOP = P[P_RHOP]
    periodic = FL[F_PERIODIC]
    pred = FL[F_PRED]
    hertz = FL[F_HERTZ]
    xi0, xi1, xi2 = x[i, 0], x[i, 1], x[i, 2]
    vi0, vi1, vi2 = v[i, 0], v[i, 1], v[i, 2]
    r = rad[i]
    wi0, wi1, wi2 = r * w[i, 0], r * w[i, 1], r * w[i, 2]
    m = RHOP * bead_volume(r)
    f0 = 0.0
    f1 = 0.0
    f2 = 0.0
    t0 = 0.0
    t1 = 0.0
    t2 = 0.0
    for k in range(ncnt[i]):
        j = nbr[i, k]
        d0, d1, d2 = separation(xi0, xi1, xi2, x, j, periodic, L, HL)
        rj = rad[j]
        rsum = r + rj
        r2 = d0 * d0 + d1 * d1 + d2 * d2
        if r2 < rsum * rsum:
            dist = math.sqrt(r2)
            inv = 1.0 / dist
            n0 = d0 * inv
            n1 = d1 * inv
            n2 = d2 * inv
            ov = rsum - dist
            mj = RHOP * bead_volume(rj)
            meff = m * mj / (m + mj)
            vn, u0, u1, u2 = contact_velocity(n0, n1, n2, vi0 - v[j, 0], vi1 - v[j, 1], vi2 - v[j, 2],
                                              wi0 + rj * w[j, 0], wi1 + rj * w[j, 1], wi2 + rj * w[j, 2])
            e0, e1, e2 = u0, u1, u2
            if pred:
                vn, e0, e1, e2 = contact_velocity(
                    n0, n1, n2,
                    np.float64(vp[i, 0]) - np.float64(vp[j, 0]), np.float64(vp[i, 1]) - np.float64(vp[j, 1]),
                    np.float64(vp[i, 2]) - np.float64(vp[j, 2]),
                    r * np.float64(wp[i, 0]) + rj * np.float64(wp[j, 0]),
                    r * np.float64(wp[i, 1]) + rj * np.float64(wp[j, 1]),
                    r * np.float64(wp[i, 2]) + rj * np.float64(wp[j, 2]))
            fn, kt, ct = normal_law(ov, vn, meff, r * rj / rsum, P[P_GN], P[P_ZETA], P, hertz)
            if not hertz:
                ct = meff * P[P_GT]
            s0, s1, s2, h0, h1, h2 = tangential_history(
                np.float64(hist[i, k, 0]), np.float64(hist[i, k, 1]), np.float64(hist[i, k, 2]),
                u0, u1, u2, e0, e1, e2, n0, n1, n2, kt, ct, P[P_MU] * abs(fn), dt, upd)
            if upd:
                hist[i, k, 0] = h0
                hist[i, k, 1] = h1
                hist[i, k, 2] = h2
            g0 = fn * n0 + s0
            g1 = fn * n1 + s1
            g2 = fn * n2 + s2
            c0 = n1 * s2 - n2 * s1      # n × f_s
            c1 = n2 * s0 - n0 * s2
            c2 = n0 * s1 - n1 * s0
            f0 += g0
            f1 += g1
            f2 += g2
            t0 += -r * c0
            t1 += -r * c1
            t2 += -r * c2
            # the partner's share (j's row does not hold this pair)
            force[j, 0] -= g0
            force[j, 1] -= g1
            force[j, 2] -= g2
            torque[j, 0] += -rj * c0
            torque[j, 1] += -rj * c1
            torque[j, 2] += -rj * c2
        elif upd and (hist[i, k, 0] != 0.0 or hist[i, k, 1] != 0.0 or hist[i, k, 2] != 0.0):
            # a separated pair forgets its spring
            hist[i, k, 0] = 0.0
            hist[i, k, 1] = 0.0
            hist[i, k, 2] = 0.0
    a0, a1, a2, b0, b1, b2, ow = wall_contact(i, x, v, w, vp, wp, r, m, omw, hwall, dt, upd, P, FL)
    f0 += a0
    f1 += a1
    f2 += a2
    t0 += b0
    t1 += b1
    t2 += b2
    if not periodic:
        for side in range(2):
            a0, a1, a2, b0, b1, b2, ow = plug_contact(i, side, x, v, w, vp, wp, r, m, omw, hplug, dt, upd, P, FL)
            f0 += a0
            f1 += a1
            f2 += a2
            t0 += b0
            t1 += b1
            t2 += b2
    force[i, 0] += f0
    force[i, 1] += f1
    force[i, 2] += f2
    torque[i, 0] += t0
    torque[i, 1] += t1
    torque[i, 2] += t2


@nb.njit(inline="always", **_JIT)
def _rows(b0, b1, x, v, w, vp, wp, rad, force, torque, hwall, hplug, nbr, ncnt, hist, omw, dt, upd, P, FL):
    """Rows b0 … b1 − 1: by the C rows when FL[F_CROWS] (and they accept the row length),
    else by :func:`_row` — the same bits either way."""
    st = -1
    if FL[F_CROWS]:
        st = c_rows(b0, b1, x.ctypes.data, v.ctypes.data, w.ctypes.data, vp.ctypes.data, wp.ctypes.data,
                    rad.ctypes.data, force.ctypes.data, torque.ctypes.data, hwall.ctypes.data, hplug.ctypes.data,
                    nbr.ctypes.data, ncnt.ctypes.data, hist.ctypes.data, nbr.shape[1], omw, dt, 1 if upd else 0,
                    P.ctypes.data, FL.ctypes.data)
    if st != 0:
        for i in range(b0, b1):
            _row(i, x, v, w, vp, wp, rad, force, torque, hwall, hplug, nbr, ncnt, hist, omw, dt, upd, P, FL)


@nb.njit(parallel=True, **_FAST)
def forces_colour(colour, bounds, nchunk, x, v, w, vp, wp, rad, force, torque, hwall, hplug, nbr, ncnt, hist,
                  omw, dt, upd, P, FL):
    """The rows of the chunks c ≡ colour (mod 2), chunks in parallel (see the module docstring).
    ``force``/``torque`` must hold zero (or the other colour's contributions) on entry."""
    nq = (nchunk - colour + 1) // 2
    for q in nb.prange(nq):
        c = colour + 2 * q
        _rows(bounds[c], bounds[c + 1], x, v, w, vp, wp, rad, force, torque, hwall, hplug, nbr, ncnt, hist,
              omw, dt, upd, P, FL)


@nb.njit(**_FAST)
def forces_all(bounds, nchunk, x, v, w, vp, wp, rad, force, torque, hwall, hplug, nbr, ncnt, hist, omw, dt, upd, zero, P, FL):
    """[Zero the forces (``zero``), then] both colours: the contact forces/torques at the
    current state (``upd``: advance the tangential springs by one step)."""
    if zero:
        force[:, :] = 0.0
        torque[:, :] = 0.0
    if nchunk == 1:
        _rows(0, x.shape[0], x, v, w, vp, wp, rad, force, torque, hwall, hplug, nbr, ncnt, hist, omw, dt, upd, P, FL)
    else:
        forces_colour(0, bounds, nchunk, x, v, w, vp, wp, rad, force, torque, hwall, hplug, nbr, ncnt, hist,
                      omw, dt, upd, P, FL)
        forces_colour(1, bounds, nchunk, x, v, w, vp, wp, rad, force, torque, hwall, hplug, nbr, ncnt, hist,
                      omw, dt, upd, P, FL)


# ---------------------------------------------------------------------------- kicks and drift
@nb.njit(inline="always", **_JIT)
def drag_setup(i, x, r, h2, P, FL):
    """c = 6πηrλ(x) (seed eq. 5, λ Brenner's factor) and ome = 1 − e^{−h2 c/m*}
    (engine.drag_setup)."""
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
            lam = brenner_factor(max(P[P_R] - rho - r, P[P_DELTA]), r)
        c = SIX_PI * P[P_ETA] * r * lam
        if not FL[F_SN]:
            ome = one_minus_exp(h2 * c / minert)
    return c, ome


@nb.njit(inline="always", **_JIT)
def kick(i, x, v, w, force, torque, r, h2, omf, alf, c0, ome0, P, FL, UF, JD, o):
    """Half kick over h2 (engine.kick): drag integrated exactly (terms.exponential_kick),
    gravity less buoyancy (eq. 4), centrifugal buoyancy (eq. 8), added mass; spin explicit.
    The fluid velocity is ω_f ẑ × x [+ UF[o] when FL[F_UF]]; with FL[F_JD] the drag impulse of
    this half kick, m*(v(h2) − v(0)) − F h2 (the exact solution's ∫c(v_f − v)dt), is added to
    JD[o] (o: the bead's original id)."""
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
            vf0 += UF[o, 0]
            vf1 += UF[o, 1]
            vf2 = UF[o, 2]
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
            JD[o, 0] += minert * (n0 - v0) - fb0 * h2
            JD[o, 1] += minert * (n1 - v1) - fb1 * h2
            JD[o, 2] += minert * (n2 - v2) - fb2 * h2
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


@nb.njit(parallel=True, **_FAST)
def drag_all(x, rad, h2, P, FL, DR):
    """DR[0, i], DR[1, i] = c, 1 − e^{−h2 c/m*} of every bead at its position (``drag_setup``):
    a loop of its own, so that the cores overlap the logarithms (Brenner) and exponentials of
    many beads instead of waiting for each inside the kick (−25 % on a wall monolayer)."""
    for i in nb.prange(x.shape[0]):
        c, ome = drag_setup(i, x, rad[i], h2, P, FL)
        DR[0, i] = c
        DR[1, i] = ome


@nb.njit(**_FAST)
def kick_drift(two_kicks, fresh, x, v, w, vp, wp, rad, force, torque, xref, h2, h, omf0, alf0, omf, alf, cth, sth,
               P, FL, DR, orig, UF, JD):
    """``drag_all`` (into the scratch DR, (2, N): when ``fresh``, and at every step with Brenner's
    factor, the only term by which the drag factors depend on the position), then the kicks and
    drift (C when FL[F_CROWS], else ``kick_drift_beads``); returns the skin-test counts."""
    if fresh or FL[F_BRENNER]:
        drag_all(x, rad, h2, P, FL, DR)
    if FL[F_CROWS]:
        m1, m2 = kick_drift_c(two_kicks, x, v, w, vp, wp, rad, force, torque, xref, h2, h, omf0, alf0, omf, alf,
                              cth, sth, P, FL, DR, orig, UF, JD)
        if m1 >= 0:
            return m1, m2
    return kick_drift_beads(two_kicks, x, v, w, vp, wp, rad, force, torque, xref, h2, h, omf0, alf0, omf, alf,
                            cth, sth, P, FL, DR, orig, UF, JD)


@nb.njit(parallel=True, **_FAST)
def kick_drift_c(two_kicks, x, v, w, vp, wp, rad, force, torque, xref, h2, h, omf0, alf0, omf, alf, cth, sth,
                 P, FL, DR, orig, UF, JD):
    """``kick_drift_beads`` by the C function, blocks of KICK_BLOCK beads in parallel; returns
    (−1, −1) when the C function declines (Schiller–Naumann drag) and nothing was changed."""
    n = x.shape[0]
    nblk = (n + KICK_BLOCK - 1) // KICK_BLOCK
    M = np.zeros((nblk, 2), np.int64)
    st = np.zeros(nblk, np.int64)
    for b in nb.prange(nblk):
        b0 = b * KICK_BLOCK
        b1 = min(n, b0 + KICK_BLOCK)
        st[b] = c_kick_drift(b0, b1, 1 if two_kicks else 0, x.ctypes.data, v.ctypes.data, w.ctypes.data,
                             vp.ctypes.data, wp.ctypes.data, rad.ctypes.data, force.ctypes.data, torque.ctypes.data,
                             xref.ctypes.data, DR.ctypes.data, n, h2, h, omf0, alf0, omf, alf, cth, sth,
                             P.ctypes.data, FL.ctypes.data, M[b:].ctypes.data, orig.ctypes.data, UF.ctypes.data,
                             JD.ctypes.data)
    m1 = 0
    m2 = 0
    for b in range(nblk):
        if st[b] != 0:
            return -1, -1
        m1 += M[b, 0]
        m2 += M[b, 1]
    return m1, m2


@nb.njit(parallel=True, **_FAST)
def kick_drift_beads(two_kicks, x, v, w, vp, wp, rad, force, torque, xref, h2, h, omf0, alf0, omf, alf, cth, sth,
                     P, FL, DR, orig, UF, JD):
    """Per bead: [second half kick of the previous step (``two_kicks``)] + half kick + predicted
    dashpot velocities + zeroed contact forces + drift + skin test.  Returns (#beads moved > skin/2 in the lab frame,
    in the turning frame)."""
    n = x.shape[0]
    m1 = 0
    m2 = 0
    for i in nb.prange(n):
        r = rad[i]
        v0, v1, v2 = v[i, 0], v[i, 1], v[i, 2]
        w0, w1, w2 = w[i, 0], w[i, 1], w[i, 2]
        c, ome = DR[0, i], DR[1, i]      # drag_setup at this x (both half kicks are at x_{n+1})
        if two_kicks:
            kick(i, x, v, w, force, torque, r, h2, omf0, alf0, c, ome, P, FL, UF, JD, orig[i])
            v0, v1, v2 = v[i, 0], v[i, 1], v[i, 2]
            w0, w1, w2 = w[i, 0], w[i, 1], w[i, 2]
        kick(i, x, v, w, force, torque, r, h2, omf, alf, c, ome, P, FL, UF, JD, orig[i])
        if FL[F_PRED]:
            vp[i, 0] = np.float32(2.0 * v[i, 0] - v0)
            vp[i, 1] = np.float32(2.0 * v[i, 1] - v1)
            vp[i, 2] = np.float32(2.0 * v[i, 2] - v2)
            wp[i, 0] = np.float32(2.0 * w[i, 0] - w0)
            wp[i, 1] = np.float32(2.0 * w[i, 1] - w1)
            wp[i, 2] = np.float32(2.0 * w[i, 2] - w2)
        # the contact forces of the coming step are summed from zero
        force[i, 0] = 0.0
        force[i, 1] = 0.0
        force[i, 2] = 0.0
        torque[i, 0] = 0.0
        torque[i, 1] = 0.0
        torque[i, 2] = 0.0
        bits = drift(i, x, v, h, cth, sth, xref, P, FL)
        m1 += bits & 1
        m2 += bits >> 1
    return m1, m2


@nb.njit(parallel=True, **_FAST)
def final_kick(x, v, w, rad, force, torque, h2, omf, alf, P, FL, orig, UF, JD):
    for i in nb.prange(x.shape[0]):
        c, ome = drag_setup(i, x, rad[i], h2, P, FL)
        kick(i, x, v, w, force, torque, rad[i], h2, omf, alf, c, ome, P, FL, UF, JD, orig[i])


@nb.njit(**_JIT)
def first_outside(x, rad, P, FL):
    """The first slot whose bead left the tube (debug mode: |x_⊥| + r > R + TOL·r, or beyond a
    plug), or −1."""
    R, L, TOL = P[P_R], P[P_L], P[P_TOL]
    for i in range(x.shape[0]):
        rho = math.sqrt(x[i, 0] * x[i, 0] + x[i, 1] * x[i, 1])
        out = rho + rad[i] > R + TOL * rad[i]
        if not FL[F_PERIODIC]:
            out = out or x[i, 2] < 0.0 or x[i, 2] > L
        if out:
            return i
    return -1


# ---------------------------------------------------------------------------- neighbour list
@nb.njit(parallel=True, **_JIT)
def cell_index(x, rad, nx, ny, nz, hx, hz, x0, cell_of):
    """Cell of each bead, key (c_x·n_y + c_y)·n_z + c_z: x slowest, so that a spatially sorted
    bead array has its neighbours close in slot."""
    for i in nb.prange(x.shape[0]):
        cx = min(max(int(math.floor((x[i, 0] - x0) / hx)), 0), nx - 1)
        cy = min(max(int(math.floor((x[i, 1] - x0) / hx)), 0), ny - 1)
        cz = min(max(int(math.floor(x[i, 2] / hz)), 0), nz - 1)
        cell_of[i] = (cx * ny + cy) * nz + cz


@nb.njit(**_JIT)
def counting_sort(cell_of, ncell, cell_start, cell_beads):
    """Beads grouped by cell, ascending slot within a cell (a stable counting sort: no order
    depends on threads)."""
    cell_start[:] = 0
    for i in range(cell_of.shape[0]):
        cell_start[cell_of[i] + 1] += 1
    for c in range(ncell):
        cell_start[c + 1] += cell_start[c]
    cur = cell_start[:-1].copy()
    for i in range(cell_of.shape[0]):
        c = cell_of[i]
        cell_beads[cur[c]] = i
        cur[c] += 1


@nb.njit(parallel=True, **_JIT)
def old_contacts(orig, nbr, ncnt, hist, ostart, opart, oxi):
    """The springs of the current list as (original id of i, original id of j, ξ_ij) in CSR
    form by the original id of i (the carrier of the history across a rebuild and a re-sort).
    Returns the number of springs."""
    n = orig.shape[0]
    ostart[0] = 0
    for i in nb.prange(n):
        c = 0
        for k in range(ncnt[i]):
            if hist[i, k, 0] != 0.0 or hist[i, k, 1] != 0.0 or hist[i, k, 2] != 0.0:
                c += 1
        ostart[orig[i] + 1] = c
    for a in range(n):
        ostart[a + 1] += ostart[a]
    for i in nb.prange(n):
        p = ostart[orig[i]]
        for k in range(ncnt[i]):
            if hist[i, k, 0] != 0.0 or hist[i, k, 1] != 0.0 or hist[i, k, 2] != 0.0:
                opart[p] = orig[nbr[i, k]]
                oxi[p, 0] = hist[i, k, 0]
                oxi[p, 1] = hist[i, k, 1]
                oxi[p, 2] = hist[i, k, 2]
                p += 1
    return ostart[n]


@nb.njit(inline="always", **_JIT)
def _find_spring(a, b, ostart, opart):
    for p in range(ostart[a], ostart[a + 1]):
        if opart[p] == b:
            return p
    return -1


@nb.njit(inline="always", **_JIT)
def _scan_cells(p0, p1, i, xi0, xi1, xi2, ri, x, rad, cell_beads, nbr, cap, cnt, span, periodic, L, HL, skin):
    """Append to row i every j > i of cell_beads[p0:p1] within r_i + r_j + skin."""
    for p in range(p0, p1):
        j = cell_beads[p]
        if j > i:
            d0, d1, d2 = separation(xi0, xi1, xi2, x, j, periodic, L, HL)
            cut = ri + rad[j] + skin
            if d0 * d0 + d1 * d1 + d2 * d2 < cut * cut:
                if cnt < cap:
                    nbr[i, cnt] = j
                cnt += 1
                span = max(span, j - i)
    return cnt, span


@nb.njit(parallel=True, **_JIT)
def fill_rows(x, rad, orig, cell_of, cell_start, cell_beads, nx, ny, nz, nzs, L, periodic, skin,
              nbr, ncnt, hist, xref, ostart, opart, oxi, rowmax, rowspan):
    """Rows of the half list: every j > i (slot) with |x_i − x_j| < r_i + r_j + skin (minimum
    image), in the fixed order of the stencil (cells x−1…x+1, y−1…y+1, z−1…z+1; all n_z cells
    once on a short periodic axis), each carrying the spring of the old list for the same pair
    (ξ_ij from i's old springs or −ξ_ji from j's).  A row longer than the capacity is not
    written; ``rowmax[i]`` is its length (the caller grows the rows and calls again)."""
    n = x.shape[0]
    cap = nbr.shape[1]
    HL = 0.5 * L
    for i in nb.prange(n):
        c = cell_of[i]
        cz = c % nz
        cy = (c // nz) % ny
        cx = c // (nz * ny)
        xi0, xi1, xi2 = x[i, 0], x[i, 1], x[i, 2]
        ri = rad[i]
        cnt = 0
        span = 0
        for ddx in range(-1, 2):
            cxx = cx + ddx
            if cxx < 0 or cxx >= nx:
                continue
            for ddy in range(-1, 2):
                cyy = cy + ddy
                if cyy < 0 or cyy >= ny:
                    continue
                base = (cxx * ny + cyy) * nz
                if nzs == 3 and cz >= 1 and cz + 1 < nz:
                    # cells z−1, z, z+1 of a column are consecutive: one range
                    cnt, span = _scan_cells(cell_start[base + cz - 1], cell_start[base + cz + 2], i, xi0, xi1, xi2,
                                            ri, x, rad, cell_beads, nbr, cap, cnt, span, periodic, L, HL, skin)
                else:
                    for dzi in range(nzs):
                        czz = cz + dzi - 1
                        if nzs < 3:
                            czz = dzi
                        if periodic:
                            if czz < 0:
                                czz += nz
                            if czz >= nz:
                                czz -= nz
                        elif czz < 0 or czz >= nz:
                            continue
                        cnt, span = _scan_cells(cell_start[base + czz], cell_start[base + czz + 1], i, xi0, xi1,
                                                xi2, ri, x, rad, cell_beads, nbr, cap, cnt, span, periodic, L, HL,
                                                skin)
        rowmax[i] = cnt
        rowspan[i] = span
        if cnt <= cap:
            ncnt[i] = cnt
            a = orig[i]
            for k in range(cnt):
                b = orig[nbr[i, k]]
                p = _find_spring(a, b, ostart, opart)
                if p >= 0:
                    hist[i, k, 0] = oxi[p, 0]
                    hist[i, k, 1] = oxi[p, 1]
                    hist[i, k, 2] = oxi[p, 2]
                else:
                    p = _find_spring(b, a, ostart, opart)
                    if p >= 0:
                        hist[i, k, 0] = -oxi[p, 0]
                        hist[i, k, 1] = -oxi[p, 1]
                        hist[i, k, 2] = -oxi[p, 2]
                    else:
                        hist[i, k, 0] = 0.0
                        hist[i, k, 1] = 0.0
                        hist[i, k, 2] = 0.0
            xref[i, 0] = np.float32(xi0)
            xref[i, 1] = np.float32(xi1)
            xref[i, 2] = np.float32(xi2)


# ---------------------------------------------------------------------------- observables
@nb.njit(**_JIT)
def observe(x, rad, nbr, ncnt, P, FL):
    """(largest overlap of any bead–bead or bead–wall/plug contact (−r when none), bead–bead
    contact count)."""
    L = P[P_L]
    HL = 0.5 * L
    omax = -1e300
    cc = 0
    for i in range(x.shape[0]):
        r = rad[i]
        om = -r
        for k in range(ncnt[i]):
            j = nbr[i, k]
            d0, d1, d2 = separation(x[i, 0], x[i, 1], x[i, 2], x, j, FL[F_PERIODIC], L, HL)
            rs = r + rad[j]
            r2 = d0 * d0 + d1 * d1 + d2 * d2
            if r2 < rs * rs:
                om = max(om, rs - math.sqrt(r2))
                cc += 1
        rho = math.sqrt(x[i, 0] * x[i, 0] + x[i, 1] * x[i, 1])
        om = max(om, r + rho - P[P_RC])
        if not FL[F_PERIODIC]:
            om = max(om, r - x[i, 2])
            om = max(om, x[i, 2] + r - L)
        omax = max(omax, om)
    return omax, cc


# ---------------------------------------------------------------------------- rebuild + driver
NCHUNK_MAX = 64
# integer state vector IS
(S_FLAG, S_REBUILDS, S_SORTS, S_STEP, S_NCHUNK, S_SORT_EVERY, S_BAD, S_NEED) = range(8)
N_IS = 8
# grid vectors GI (int) and GF (float)
(G_NX, G_NY, G_NZ, G_NZS) = range(4)
(G_HX, G_HZ, G_X0) = range(3)


@nb.njit(**_JIT)
def _permute(a, perm):
    b = a.copy()
    for s in range(perm.shape[0]):
        a[s] = b[perm[s]]


@nb.njit(**_JIT)
def rebuild_begin(do_sort, x, v, w, vp, wp, rad, orig, force, torque, hwall, hplug, xref, nbr, ncnt, hist,
                  cell_of, cell_start, cell_beads, GI, GF):
    """First half of a rebuild: take the springs of the current list (by original ids), then
    the cells; with ``do_sort`` re-sort every per-bead array by cell first.  Returns the springs
    (CSR by original id) for :func:`rebuild_fill`."""
    n = x.shape[0]
    tot = 0
    for i in range(n):
        tot += ncnt[i]
    ostart = np.empty(n + 1, np.int64)
    opart = np.empty(max(tot, 1), np.int32)
    oxi = np.empty((max(tot, 1), 3), np.float32)
    old_contacts(orig, nbr, ncnt, hist, ostart, opart, oxi)
    nx, ny, nz = GI[G_NX], GI[G_NY], GI[G_NZ]
    ncell = nx * ny * nz
    cell_index(x, rad, nx, ny, nz, GF[G_HX], GF[G_HZ], GF[G_X0], cell_of)
    counting_sort(cell_of, ncell, cell_start, cell_beads)
    if do_sort:
        perm = cell_beads.copy()
        for a in (x, v, w, force, torque, hwall):
            _permute(a, perm)
        for a in (vp, wp, xref):
            _permute(a, perm)
        _permute(hplug, perm)
        _permute(rad, perm)
        _permute(orig, perm)
        cell_index(x, rad, nx, ny, nz, GF[G_HX], GF[G_HZ], GF[G_X0], cell_of)
        counting_sort(cell_of, ncell, cell_start, cell_beads)
    return ostart, opart, oxi


@nb.njit(**_JIT)
def rebuild_fill(x, rad, orig, xref, nbr, ncnt, hist, cell_of, cell_start, cell_beads, GI, GF, P, FL,
                 ostart, opart, oxi, bounds, IS):
    """Second half of a rebuild: the rows (:func:`fill_rows`) and the chunks of the two-colour
    force loop.  Returns the longest row; larger than the capacity means that nothing is
    usable yet (grow the rows and call again)."""
    n = x.shape[0]
    rowmax = np.empty(n, np.int64)
    rowspan = np.empty(n, np.int64)
    fill_rows(x, rad, orig, cell_of, cell_start, cell_beads, GI[G_NX], GI[G_NY], GI[G_NZ], GI[G_NZS],
              P[P_L], FL[F_PERIODIC], P[P_SKIN], nbr, ncnt, hist, xref, ostart, opart, oxi, rowmax, rowspan)
    need = 0
    span = 0
    for i in range(n):
        need = max(need, rowmax[i])
        span = max(span, rowspan[i])
    if need > nbr.shape[1]:
        return need
    # chunks of at least span + 1 slots: a row of chunk c writes to chunks c and c + 1 only
    nchunk = max(1, min(NCHUNK_MAX, n // (span + 1)))
    for c in range(nchunk + 1):
        bounds[c] = (c * n) // nchunk
    IS[S_NCHUNK] = nchunk
    IS[S_REBUILDS] += 1
    return need


@nb.njit(**_JIT)
def run_steps(start, phase, ow, of, al, dt, FA, IS, bounds,
              x, v, w, vp, wp, rad, orig, force, torque, hwall, hplug, xref, nbr, ncnt, hist,
              cell_of, cell_start, cell_beads, GI, GF, P, FL, UF, JD):
    """Steps ``start`` … len(ow) − 1 of an ``advance`` call (engine.Engine.advance documents the
    order of one step), all in compiled code.  ``phase`` = 1: step ``start`` was already drifted
    and rebuilt (a resumed row growth), go on with its forces.  FA[0] is the wall angle since the
    last build, IS the integer state (flag, rebuilds, …).

    Returns (status, step index, springs for a pending rebuild_fill): status OK; NEED_GROW (the
    rows must grow to IS[S_NEED] slots, then rebuild_fill and run_steps(s, 1, …)); LEFT_TUBE
    (debug mode: slot IS[S_BAD] left the tube)."""
    h2 = 0.5 * dt
    nsteps = ow.shape[0]
    pairs = FL[F_PAIRS]
    e0 = np.empty(1, np.int64)
    e1 = np.empty(1, np.int32)
    e2 = np.empty((1, 3), np.float32)
    DR = np.empty((2, x.shape[0]))
    dr_ready = False                 # DR holds this call's drag factors
    for s in range(start, nsteps):
        if phase == 0 or s > start:
            FA[0] += ow[s] * dt
            cth, sth = math.cos(FA[0]), math.sin(FA[0])
            if s == 0:
                m1, m2 = kick_drift(False, not dr_ready, x, v, w, vp, wp, rad, force, torque, xref, h2, dt,
                                    0.0, 0.0, of[0], al[0], cth, sth, P, FL, DR, orig, UF, JD)
            else:
                m1, m2 = kick_drift(True, not dr_ready, x, v, w, vp, wp, rad, force, torque, xref, h2, dt,
                                    of[s - 1], al[s - 1], of[s], al[s], cth, sth, P, FL, DR, orig, UF, JD)
            dr_ready = True
            if FL[F_DEBUG]:
                b = first_outside(x, rad, P, FL)
                if b >= 0:
                    IS[S_BAD] = b
                    IS[S_STEP] += 1
                    return LEFT_TUBE, s, e0, e1, e2
            if pairs:
                if m1 > 0:
                    IS[S_FLAG] |= 1
                if m2 > 0:
                    IS[S_FLAG] |= 2
                if IS[S_FLAG] == 3:
                    IS[S_FLAG] = 0
                    FA[0] = 0.0
                    do_sort = IS[S_REBUILDS] % IS[S_SORT_EVERY] == 0
                    if do_sort:
                        IS[S_SORTS] += 1
                    ostart, opart, oxi = rebuild_begin(do_sort, x, v, w, vp, wp, rad, orig, force, torque, hwall,
                                                       hplug, xref, nbr, ncnt, hist, cell_of, cell_start,
                                                       cell_beads, GI, GF)
                    need = rebuild_fill(x, rad, orig, xref, nbr, ncnt, hist, cell_of, cell_start, cell_beads,
                                        GI, GF, P, FL, ostart, opart, oxi, bounds, IS)
                    if need > nbr.shape[1]:
                        IS[S_NEED] = need
                        return NEED_GROW, s, ostart, opart, oxi
        forces_all(bounds, IS[S_NCHUNK], x, v, w, vp, wp, rad, force, torque, hwall, hplug, nbr, ncnt, hist,
                   ow[s], dt, True, False, P, FL)
        IS[S_STEP] += 1
    final_kick(x, v, w, rad, force, torque, h2, of[nsteps - 1], al[nsteps - 1], P, FL, orig, UF, JD)
    return OK, nsteps, e0, e1, e2
