"""The neighbour build of the numba kernels: cells, the stable counting sort, the springs of
the current list by original id, the rows of the new half list carrying those springs, and the
two halves of a rebuild (with an optional re-sort of every per-bead array by cell)."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .laws import separation
from .params import F_PERIODIC, G_HX, G_HZ, G_NX, G_NY, G_NZ, G_NZS, G_X0, NCHUNK_MAX, P_L, P_SKIN, S_NCHUNK, \
    S_REBUILDS, _JIT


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
