"""The kick–drift loops of the numba kernels: the drag factors of every bead, the kicks +
drift of a step (by the C function when ``FL[F_CROWS]``, else per bead in numba), the last
half kick of an ``advance`` call, and the debug test for a bead that left the tube."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..ckernel import KICK_SYMBOL, kick_signature
from .laws import drag_setup, drift, kick
from .params import F_BRENNER, F_CROWS, F_PERIODIC, F_PRED, P_L, P_R, P_TOL, _FAST, _JIT

#: the C kick/drift (csrc/contact_rows.c, registered by ckernel.load_rows before any kernel is
#: compiled): bit-identical to :func:`kick_drift_beads`; it returns −1 when not available
c_kick_drift = nb.types.ExternalFunction(KICK_SYMBOL, kick_signature())
#: beads per block of the C kick/drift (one block per parallel task)
KICK_BLOCK = 4096


@nb.njit(parallel=True, **_FAST)
def drag_all(x, rad, h2, P, FL, DR, BS, BT):
    """DR[0, i], DR[1, i] = c, 1 − e^{−h2 c/m*} of every bead at its position (``drag_setup``):
    a loop of its own, so that the cores overlap the logarithms (Brenner) and exponentials of
    many beads instead of waiting for each inside the kick (−25 % on a wall monolayer)."""
    for i in nb.prange(x.shape[0]):
        c, ome = drag_setup(i, x, rad[i], h2, P, FL, BS, BT)
        DR[0, i] = c
        DR[1, i] = ome


@nb.njit(**_FAST)
def kick_drift(two_kicks, fresh, x, v, w, vp, wp, rad, force, torque, xref, h2, h, omf0, alf0, omf, alf, cth, sth,
               P, FL, DR, US, JS, BS, BT):
    """``drag_all`` (into the scratch DR, (2, N): when ``fresh``, and at every step with Brenner's
    factor, the only term by which the drag factors depend on the position), then the kicks and
    drift (C when FL[F_CROWS], else ``kick_drift_beads``); returns the skin-test counts."""
    if fresh or FL[F_BRENNER]:
        drag_all(x, rad, h2, P, FL, DR, BS, BT)
    if FL[F_CROWS]:
        m1, m2 = kick_drift_c(two_kicks, x, v, w, vp, wp, rad, force, torque, xref, h2, h, omf0, alf0, omf, alf,
                              cth, sth, P, FL, DR, US, JS)
        if m1 >= 0:
            return m1, m2
    return kick_drift_beads(two_kicks, x, v, w, vp, wp, rad, force, torque, xref, h2, h, omf0, alf0, omf, alf,
                            cth, sth, P, FL, DR, US, JS)


@nb.njit(parallel=True, **_FAST)
def kick_drift_c(two_kicks, x, v, w, vp, wp, rad, force, torque, xref, h2, h, omf0, alf0, omf, alf, cth, sth,
                 P, FL, DR, US, JS):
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
                             P.ctypes.data, FL.ctypes.data, M[b:].ctypes.data, US.ctypes.data, JS.ctypes.data)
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
                     P, FL, DR, US, JS):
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
            kick(i, x, v, w, force, torque, r, h2, omf0, alf0, c, ome, P, FL, US, JS)
            v0, v1, v2 = v[i, 0], v[i, 1], v[i, 2]
            w0, w1, w2 = w[i, 0], w[i, 1], w[i, 2]
        kick(i, x, v, w, force, torque, r, h2, omf, alf, c, ome, P, FL, US, JS)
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
def final_kick(x, v, w, rad, force, torque, h2, omf, alf, P, FL, US, JS, BS, BT):
    for i in nb.prange(x.shape[0]):
        c, ome = drag_setup(i, x, rad[i], h2, P, FL, BS, BT)
        kick(i, x, v, w, force, torque, rad[i], h2, omf, alf, c, ome, P, FL, US, JS)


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
