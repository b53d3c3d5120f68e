"""The contact rows of the numba kernels: row i of the half list (pairs i < j, then the wall
and the plugs on bead i), a range of rows (by the C rows when ``FL[F_CROWS]``), and the
two-colour loop over the chunks (see :mod:`dem_drum.dem.nb_kernels`)."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..ckernel import SYMBOL as _C_ROWS_SYMBOL, rows_signature
from .laws import bead_volume, contact_velocity, normal_law, plug_contact, separation, tangential_history, wall_contact
from .params import F_CLAMP, F_CROWS, F_HERTZ, F_PERIODIC, F_PRED, P_GN, P_GT, P_L, P_MU, P_RHOP, P_ZETA, _FAST, _JIT

#: the C contact rows (csrc/contact_rows.c, registered by ckernel.load_rows before any kernel
#: is compiled): bit-identical to :func:`_row`; it returns −1 when not available
c_rows = nb.types.ExternalFunction(_C_ROWS_SYMBOL, rows_signature())


@nb.njit(inline="always", **_JIT)
def _row(i, x, v, w, vp, wp, rad, force, torque, hwall, hplug, nbr, ncnt, hist, omw, dt, upd, P, FL):
    """Row i of the half list (pairs i < j), then the wall and the plugs on bead i."""
    L = P[P_L]
    HL = 0.5 * L
    RHOP = P[P_RHOP]
    periodic = FL[F_PERIODIC]
    pred = FL[F_PRED]
    hertz = FL[F_HERTZ]
    clamp = FL[F_CLAMP]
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
            fn, kt, ct = normal_law(ov, vn, meff, r * rj / rsum, P[P_GN], P[P_ZETA], P, hertz, clamp)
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
