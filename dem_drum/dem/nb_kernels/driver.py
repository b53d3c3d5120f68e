"""The driver of the numba kernels: the observables of the contacts, and all steps of an
``advance`` call in one compiled loop, neighbour rebuilds included."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .kicks import final_kick, first_outside, kick_drift
from .laws import separation
from .params import (F_DEBUG, F_JD, F_PAIRS, F_PERIODIC, LEFT_TUBE, NEED_GROW, OK, P_L, P_RC, S_BAD, S_FLAG, S_NEED,
                     S_NCHUNK, S_REBUILDS, S_SORTS, S_SORT_EVERY, S_STEP, F_BR, F_UF, _JIT)
from .rebuild import rebuild_begin, rebuild_fill
from .rows import forces_all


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



@nb.njit(inline="always", **_JIT)
def _rows_by_slot(orig, src, dst):
    """dst[i] = src[orig[i]] for every slot i."""
    for i in range(orig.shape[0]):
        o = orig[i]
        dst[i, 0] = src[o, 0]
        dst[i, 1] = src[o, 1]
        dst[i, 2] = src[o, 2]


@nb.njit(**_JIT)
def seam_gather(orig, UF, JD, US, JS, FL, BR, BS):
    """The fluid seam's arrays in slot order: US[i] = UF[orig[i]] (when FL[F_UF]),
    JS[i] = JD[orig[i]] (when FL[F_JD]), BS[i] = BR[orig[i]] (when FL[F_BR]) — the kick
    loops' contiguous rows."""
    if FL[F_UF]:
        _rows_by_slot(orig, UF, US)
    if FL[F_JD]:
        _rows_by_slot(orig, JD, JS)
    if FL[F_BR]:
        for i in range(orig.shape[0]):
            BS[i] = BR[orig[i]]


@nb.njit(**_JIT)
def seam_scatter(orig, JD, JS, FL):
    """JD[orig[i]] = JS[i] (when FL[F_JD]): the impulses summed in slot order, back by bead id."""
    if FL[F_JD]:
        for i in range(orig.shape[0]):
            o = orig[i]
            JD[o, 0] = JS[i, 0]
            JD[o, 1] = JS[i, 1]
            JD[o, 2] = JS[i, 2]


@nb.njit(**_JIT)
def seam_scratch(n, UF, JD, FL):
    """Slot-ordered rows for the seam's arrays: both (n, 3) when either flag is set (US zero
    without FL[F_UF], JS a scratch without FL[F_JD]: the C loop reads and writes both without
    conditions), else the (1, 3) placeholders."""
    if FL[F_UF] or FL[F_JD]:
        return np.zeros((n, 3)), np.zeros((n, 3))
    return UF, JD


@nb.njit(**_JIT)
def seam_scratch_resistance(n, BR, FL):
    """The slot-ordered row of the extra drag resistances: (n,) when FL[F_BR], else ``BR``
    (the (1,) placeholder, never read)."""
    if FL[F_BR]:
        return np.zeros(n)
    return BR


@nb.njit(**_JIT)
def run_steps(start, phase, ow, of, al, dt, FA, IS, bounds,
              x, v, w, vp, wp, rad, orig, force, torque, hwall, hplug, xref, nbr, ncnt, hist,
              cell_of, cell_start, cell_beads, GI, GF, P, FL, UF, JD, BR, BT):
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
    US, JS = seam_scratch(x.shape[0], UF, JD, FL)
    BS = seam_scratch_resistance(x.shape[0], BR, FL)
    seam_gather(orig, UF, JD, US, JS, FL, BR, BS)
    for s in range(start, nsteps):
        if phase == 0 or s > start:
            FA[0] += ow[s] * dt
            cth, sth = math.cos(FA[0]), math.sin(FA[0])
            if s == 0:
                m1, m2 = kick_drift(False, not dr_ready, x, v, w, vp, wp, rad, force, torque, xref, h2, dt,
                                    0.0, 0.0, of[0], al[0], cth, sth, P, FL, DR, US, JS, BS, BT)
            else:
                m1, m2 = kick_drift(True, not dr_ready, x, v, w, vp, wp, rad, force, torque, xref, h2, dt,
                                    of[s - 1], al[s - 1], of[s], al[s], cth, sth, P, FL, DR, US, JS, BS, BT)
            dr_ready = True
            if FL[F_DEBUG]:
                b = first_outside(x, rad, P, FL)
                if b >= 0:
                    IS[S_BAD] = b
                    IS[S_STEP] += 1
                    seam_scatter(orig, JD, JS, FL)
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
                        seam_scatter(orig, JD, JS, FL)       # the slots are about to move
                    ostart, opart, oxi = rebuild_begin(do_sort, x, v, w, vp, wp, rad, orig, force, torque, hwall,
                                                       hplug, xref, nbr, ncnt, hist, cell_of, cell_start,
                                                       cell_beads, GI, GF)
                    need = rebuild_fill(x, rad, orig, xref, nbr, ncnt, hist, cell_of, cell_start, cell_beads,
                                        GI, GF, P, FL, ostart, opart, oxi, bounds, IS)
                    if do_sort:
                        seam_gather(orig, UF, JD, US, JS, FL, BR, BS)
                        dr_ready = False     # the drag factors are per slot, and the beads moved
                    if need > nbr.shape[1]:
                        IS[S_NEED] = need
                        seam_scatter(orig, JD, JS, FL)       # the call resumes with a fresh gather
                        return NEED_GROW, s, ostart, opart, oxi
        forces_all(bounds, IS[S_NCHUNK], x, v, w, vp, wp, rad, force, torque, hwall, hplug, nbr, ncnt, hist,
                   ow[s], dt, True, False, P, FL)
        IS[S_STEP] += 1
    final_kick(x, v, w, rad, force, torque, h2, of[nsteps - 1], al[nsteps - 1], P, FL, US, JS, BS, BT)
    seam_scatter(orig, JD, JS, FL)
    return OK, nsteps, e0, e1, e2
