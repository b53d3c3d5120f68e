r"""Neighbour search for the DEM: a cell list built by counting sort, and a Verlet list with a
skin that carries the tangential contact history.

Algorithm (all O(N) apart from the cell array, which is O(tube volume / cell volume)):

1. *Cells.*  The tube's bounding box [−R, R]² × [0, L] is cut into cubes of edge at least the
   list cutoff r_c = 2 r_max + s (s = ``neighbor.skin``·2r̄ the skin); a periodic axis uses
   n_z = ⌊L/r_c⌋ cells of edge L/n_z.  Each bead's cell index is computed, beads are counted
   per cell (integer atomics: order-independent), an exclusive prefix sum (two-level: blocks
   of 1024 cells in parallel, the block totals serially) gives each cell's start, beads are
   scattered and then each cell's short bead list is insertion-sorted by slot index — so the
   cell list, and everything built from it, is bit-for-bit deterministic.
2. *Verlet list.*  Each bead i scans the 27 cells around its own (all n_z cells once when
   n_z < 3) in a fixed order (as 9 contiguous ranges: three consecutive cells of a row) and records every j ≠ i with |x_i − x_j| < r_i + r_j + s (minimum
   image along a periodic axis) in its own row: a *full* list, each pair appears in both rows,
   so each bead sums its own forces in a fixed order without atomics (deterministic) and the
   antisymmetric pair law gives Newton's third law exactly.
3. *History transfer.*  Before a rebuild the rows are rewritten in terms of the beads'
   *original* ids; a new entry (i, j) takes over the tangential spring that i's old row held
   for j's original id (or zero).  Row slots ``cap`` are fixed per bead; a bead with more
   neighbours leaves its old row untouched, the list is grown (``cap`` → needed + 4) and only
   the unfinished rows are redone — never a silent loss.
4. *Trigger.*  The engine rebuilds when some bead has moved more than s/2 since the last build
   in the lab frame *and* some bead has in the frame rotating with the wall (tested per bead,
   flagged with integer atomics: deterministic).  Pair distances do not depend on the frame, so
   the usual argument (no pair can have come within the cutoff unseen while every bead moved
   less than s/2) holds in either frame; beads riding the rotating wall keep their list.
"""



import logging
import math
from dataclasses import dataclass

import numpy as np
import taichi as ti

from ..config import ConfigError

__all__ = ["CellGrid", "make_cell_grid", "VerletList"]

log = logging.getLogger(__name__)

SCAN_BLOCK = 1024
#: the tangential springs are stored in single precision in both precisions (|ξ| ≲ μF_n/k_t ~ 0.1 µm,
#: f32 keeps it to ~1e-15 m; halves the largest per-bead array)
HIST_REAL = ti.f32


@dataclass(frozen=True)
class CellGrid:
    """Regular cell grid over the tube's bounding box (SI)."""

    nx: int
    ny: int
    nz: int
    hx: float         # cell edge in x = y [m]
    hz: float         # cell edge in z [m]
    x0: float         # lower corner in x and y (−R) [m]
    length: float     # L [m]
    periodic: bool
    cutoff: float     # list cutoff for the largest pair, 2 r_max + skin [m]

    @property
    def n_cells(self) -> int:
        return self.nx * self.ny * self.nz

    @property
    def nz_stencil(self) -> int:
        """Cells visited along z: 3, or all n_z of them (once each) on a short periodic axis."""
        return 3 if (self.nz >= 3 or not self.periodic) else self.nz


def make_cell_grid(tube_radius: float, length: float, periodic: bool, r_max: float, skin: float) -> CellGrid:
    """Cells of edge ≥ 2 r_max + skin covering [−R, R]² × [0, L]."""
    cut = 2.0 * r_max + skin
    nx = max(1, int(math.floor(2.0 * tube_radius / cut)))
    hx = 2.0 * tube_radius / nx
    if periodic:
        if length < 2.0 * cut:
            raise ConfigError("tube.length", f"a periodic tube must be at least twice the neighbour cutoff "
                              f"(2·(2 r_max + skin) = {2 * cut:.4g} m) long, got {length:.4g} m")
        nz = max(1, int(math.floor(length / cut)))
    else:
        nz = max(1, int(math.floor(length / cut)))
    hz = length / nz
    return CellGrid(nx=nx, ny=nx, nz=nz, hx=hx, hz=hz, x0=-tube_radius, length=length,
                    periodic=periodic, cutoff=cut)


class VerletList:
    """Cell list + full Verlet list with per-slot tangential history (see module docstring).

    Fields (``n`` beads, ``cap`` slots): ``nbr`` (n, cap) i32 slot index of the neighbour,
    ``ncnt`` (n,) entries used, ``hist`` (n, cap) 3-vector tangential spring [m] of the
    contact with that neighbour, ``xref`` (n,) positions at the last build."""

    def __init__(self, n: int, grid: CellGrid, capacity: int, skin: float, real, pos, rad, orig,
                 half: bool = False):
        self.n = int(n)
        self.half = bool(half)    # half list: a pair only in the row of the smaller original id
        self.grid = grid
        self.cap = int(capacity)
        self.skin = float(skin)
        self.real = real
        self.pos, self.rad, self.orig = pos, rad, orig
        self.version = 0          # bumped whenever nbr/hist are reallocated
        self.rebuilds = 0
        self.sorts = 0
        self.grows = 0
        nb = (grid.n_cells + SCAN_BLOCK - 1) // SCAN_BLOCK
        self._nblocks = nb
        fb = ti.FieldsBuilder()
        self.ncnt = ti.field(ti.i32)
        self.rowdone = ti.field(ti.i32)
        self.xref = ti.Vector.field(3, ti.f32)   # f32: only compared with skin/2 ≈ 10 µm
        self.cell_of = ti.field(ti.i32)
        self.cell_beads = ti.field(ti.i32)
        fb.dense(ti.i, self.n).place(self.ncnt, self.rowdone, self.xref, self.cell_of, self.cell_beads)
        self.cell_count = ti.field(ti.i32)    # counts, then (after the scan) the fill cursor
        fb.dense(ti.i, grid.n_cells).place(self.cell_count)
        self.cell_start = ti.field(ti.i32)
        fb.dense(ti.i, grid.n_cells + 1).place(self.cell_start)
        self.block_off = ti.field(ti.i32)
        fb.dense(ti.i, nb + 1).place(self.block_off)
        self.maxcnt = ti.field(ti.i32)
        fb.place(self.maxcnt)
        self._tree = fb.finalize()
        self._list_tree = None
        self._alloc_list(self.cap)
        self._build_cell_kernels()
        self._build_list_kernels()

    # ---------------------------------------------------------------- allocation
    def _alloc_list(self, cap):
        fb = ti.FieldsBuilder()
        self.nbr = ti.field(ti.i32)
        self.hist = ti.Vector.field(3, HIST_REAL)
        fb.dense(ti.ij, (self.n, cap)).place(self.nbr, self.hist)
        self._list_tree = fb.finalize()
        self.cap = cap

    def grow(self, new_cap: int) -> None:
        """Reallocate the rows with ``new_cap`` slots, keeping their content."""
        self.resize(new_cap)

    def resize(self, new_cap: int) -> None:
        """Reallocate the rows with ``new_cap`` slots, keeping the first min(old, new) slots of
        every row (shrinking is only valid while every row's count fits ``new_cap``)."""
        old_nbr, old_hist, old_tree, old_cap = self.nbr, self.hist, self._list_tree, self.cap
        if new_cap < old_cap and int(self.ncnt.to_numpy().max(initial=0)) > new_cap:
            raise ValueError(f"cannot shrink the neighbour rows to {new_cap} slots: a row holds more")
        self._alloc_list(new_cap)
        nbr, hist = self.nbr, self.hist
        keep = min(old_cap, new_cap)

        @ti.kernel
        def copy_rows():
            for i, k in ti.ndrange(self.n, keep):
                nbr[i, k] = old_nbr[i, k]
                hist[i, k] = old_hist[i, k]

        copy_rows()
        old_tree.destroy()
        self.version += 1
        if new_cap > old_cap:
            self.grows += 1
        self._build_list_kernels()
        log.info("neighbour list resized from %d to %d slots per bead", old_cap, new_cap)

    def destroy(self):
        for t in (self._list_tree, self._tree):
            try:
                t.destroy()
            except Exception:  # pragma: no cover - taichi already reset
                pass

    def bytes_per_bead(self) -> float:
        """Per-bead bytes of the list: count, generation, cell, cell slot, f32 reference position,
        ``cap`` × (i32 id + 3 × f32 spring), plus the cell arrays (8 B/cell) divided by N."""
        per = 4 * 4 + 3 * 4 + self.cap * (4 + 3 * 4)
        per += (self.grid.n_cells * 2 * 4 + self._nblocks * 4) / max(self.n, 1)
        return per

    # ---------------------------------------------------------------- kernels
    def _build_cell_kernels(self):
        g = self.grid
        n, real = self.n, self.real
        pos, ncell = self.pos, g.n_cells
        cell_of, cell_count = self.cell_of, self.cell_count
        cell_start, cell_beads, block_off = self.cell_start, self.cell_beads, self.block_off
        nx, ny, nz, hx, hz, x0 = g.nx, g.ny, g.nz, g.hx, g.hz, g.x0
        nb = self._nblocks
        B = SCAN_BLOCK

        @ti.kernel
        def assign():
            for c in range(ncell):
                cell_count[c] = 0
            for i in range(n):
                x = pos[i]
                cx = ti.min(ti.max(int(ti.floor((x[0] - x0) / hx)), 0), nx - 1)
                cy = ti.min(ti.max(int(ti.floor((x[1] - x0) / hx)), 0), ny - 1)
                cz = ti.min(ti.max(int(ti.floor(x[2] / hz)), 0), nz - 1)
                c = (cz * ny + cy) * nx + cx
                cell_of[i] = c
                ti.atomic_add(cell_count[c], 1)

        @ti.kernel
        def scan():
            for b in range(nb):
                acc = 0
                for c in range(b * B, ti.min((b + 1) * B, ncell)):
                    cell_start[c] = acc
                    acc += cell_count[c]
                block_off[b + 1] = acc
            ti.loop_config(serialize=True)
            for b in range(1):
                block_off[0] = 0
                for q in range(nb):
                    block_off[q + 1] += block_off[q]
            for c in range(ncell):
                cell_start[c] += block_off[c // B]
                cell_count[c] = 0          # reused as the scatter cursor
            cell_start[ncell] = n

        @ti.kernel
        def scatter():
            for i in range(n):
                c = cell_of[i]
                p = ti.atomic_add(cell_count[c], 1)
                cell_beads[cell_start[c] + p] = i
            for c in range(ncell):
                a, e = cell_start[c], cell_start[c + 1]
                for p in range(a + 1, e):
                    v = cell_beads[p]
                    q = p - 1
                    while q >= a and cell_beads[q] > v:
                        cell_beads[q + 1] = cell_beads[q]
                        q -= 1
                    cell_beads[q + 1] = v

        self._k_assign, self._k_scan, self._k_scatter = assign, scan, scatter

    def _build_list_kernels(self):
        g = self.grid
        n, real, cap = self.n, self.real, self.cap
        pos, rad, orig = self.pos, self.rad, self.orig
        nbr, hist, ncnt, rowdone, xref = self.nbr, self.hist, self.ncnt, self.rowdone, self.xref
        cell_of, cell_start, cell_beads, maxcnt = self.cell_of, self.cell_start, self.cell_beads, self.maxcnt
        nx, ny, nz = g.nx, g.ny, g.nz
        L = g.length
        periodic = g.periodic
        nzs = g.nz_stencil
        skin = self.skin
        half_L = 0.5 * L
        HALF = self.half

        @ti.kernel
        def fill(gen: ti.i32):
            """Rebuild the rows of the beads not yet done in generation ``gen``: scan the
            stencil, then carry over the tangential springs of the old row's contacts (entries
            with a non-zero spring) to the new entries of the same partner."""
            for i in range(n):
                if rowdone[i] != gen:
                    xi = pos[i]
                    ri = rad[i]
                    c = cell_of[i]
                    cx = c % nx
                    cy = (c // nx) % ny
                    cz = c // (nx * ny)
                    ids = ti.Vector([0] * cap, dt=ti.i32)
                    cnt = 0
                    x_lo = ti.max(cx - 1, 0)
                    x_hi = ti.min(cx + 1, nx - 1)
                    for dzi in range(nzs):
                        czz = cz + dzi - 1
                        if ti.static(nzs < 3):
                            czz = dzi
                        ok_z = True
                        if ti.static(periodic):
                            if czz < 0:
                                czz += nz
                            if czz >= nz:
                                czz -= nz
                        else:
                            ok_z = czz >= 0 and czz < nz
                        if ok_z:
                            for dy in range(-1, 2):
                                cyy = cy + dy
                                if cyy >= 0 and cyy < ny:
                                    # the cells cx−1 … cx+1 of a row are consecutive: one range
                                    base = (czz * ny + cyy) * nx
                                    for p in range(cell_start[base + x_lo], cell_start[base + x_hi + 1]):
                                        j = cell_beads[p]
                                        take = j != i
                                        if ti.static(HALF):
                                            # half list: by original id, which a re-sort keeps,
                                            # so a pair's row (and spring) never changes bead
                                            take = orig[j] > orig[i]
                                        if take:
                                            d = xi - pos[j]
                                            if ti.static(periodic):
                                                if d[2] > half_L:
                                                    d[2] -= L
                                                elif d[2] < -half_L:
                                                    d[2] += L
                                            cut = ri + rad[j] + skin
                                            if d.dot(d) < cut * cut:
                                                if cnt < cap:
                                                    ids[cnt] = j
                                                cnt += 1
                    if cnt <= cap:
                        # the old row's contacts (non-zero springs), then the new row in place
                        oid = ti.Vector([0] * cap, dt=ti.i32)
                        ohx = ti.Vector([0.0] * cap, dt=HIST_REAL)
                        ohy = ti.Vector([0.0] * cap, dt=HIST_REAL)
                        ohz = ti.Vector([0.0] * cap, dt=HIST_REAL)
                        m = 0
                        for q in range(ncnt[i]):
                            h = hist[i, q]
                            if h[0] != 0.0 or h[1] != 0.0 or h[2] != 0.0:
                                oid[m] = nbr[i, q]
                                ohx[m] = h[0]
                                ohy[m] = h[1]
                                ohz[m] = h[2]
                                m += 1
                        for k in range(cnt):
                            nbr[i, k] = ids[k]
                            hist[i, k] = ti.Vector([0.0, 0.0, 0.0], dt=HIST_REAL)
                        for q in range(m):
                            for k in range(cnt):
                                if ids[k] == oid[q]:
                                    hist[i, k] = ti.Vector([ohx[q], ohy[q], ohz[q]], dt=HIST_REAL)
                                    break
                        ncnt[i] = cnt
                        rowdone[i] = gen
                        xref[i] = ti.cast(xi, ti.f32)
                    ti.atomic_max(maxcnt[None], cnt)

        @ti.kernel
        def permute_rows(perm: ti.types.ndarray(dtype=ti.i32, ndim=1), inv: ti.types.ndarray(dtype=ti.i32, ndim=1),
                         tn: ti.types.ndarray(dtype=ti.i32, ndim=2), th: ti.types.ndarray(dtype=HIST_REAL, ndim=3),
                         tc: ti.types.ndarray(dtype=ti.i32, ndim=1)):
            """Rows follow their beads to the new slots; neighbour ids are renumbered."""
            for s in range(n):
                o = perm[s]
                tc[s] = ncnt[o]
                for k in range(ncnt[o]):
                    tn[s, k] = inv[nbr[o, k]]
                    h = hist[o, k]
                    th[s, k, 0] = h[0]
                    th[s, k, 1] = h[1]
                    th[s, k, 2] = h[2]
            for s in range(n):
                ncnt[s] = tc[s]
                for k in range(tc[s]):
                    nbr[s, k] = tn[s, k]
                    hist[s, k] = ti.Vector([th[s, k, 0], th[s, k, 1], th[s, k, 2]], dt=HIST_REAL)
                cell_beads[s] = s

        @ti.kernel
        def clear_history():
            for i, k in ti.ndrange(n, cap):
                hist[i, k] = ti.Vector([0.0, 0.0, 0.0], dt=HIST_REAL)

        self._k_fill, self._k_permute_rows, self.clear_history = fill, permute_rows, clear_history

    # ---------------------------------------------------------------- host driver
    def build_cells(self):
        self._k_assign()
        self._k_scan()
        self._k_scatter()

    def rebuild(self, fresh: bool = False, sort: bool = False, bead_fields=()):
        """Rebuild cells and the list at the current positions, transferring the springs.
        ``fresh``: the rows hold no valid entries (first build).  ``sort``: first re-sort the
        beads by cell (``bead_fields``: the engine's per-bead fields, permuted along; the
        engine's slot→bead map must be among them)."""
        import numpy as np

        if fresh:
            self.ncnt.fill(0)
            self.rowdone.fill(0)
        self.build_cells()
        if sort and self.n > 1:
            perm = self.cell_beads.to_numpy().astype(np.int32)   # new slot s ← old slot perm[s]
            inv = np.empty_like(perm)
            inv[perm] = np.arange(self.n, dtype=np.int32)
            permute_bead_fields(list(bead_fields) + [self.xref, self.cell_of], perm)
            self._k_permute_rows(perm, inv, np.zeros((self.n, self.cap), np.int32),
                                 np.zeros((self.n, self.cap, 3), np.float32),
                                 np.zeros(self.n, np.int32))
            self.sorts += 1
        gen = self.rebuilds + 1
        self.maxcnt[None] = 0
        self._k_fill(gen)
        need = int(self.maxcnt[None])
        while need > self.cap:
            self.grow(need + 4)
            self._k_fill(gen)
            need = int(self.maxcnt[None])
        self.rebuilds += 1


def permute_bead_fields(fields, perm):
    """field[s] ← field[perm[s]] for each per-bead field (first axis = bead), via numpy (a rare
    operation: once per ``neighbor.sort_every`` rebuilds)."""
    for f in fields:
        a = f.to_numpy()
        f.from_numpy(np.ascontiguousarray(a[perm]))
