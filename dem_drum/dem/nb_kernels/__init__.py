r"""Numba kernels of the CPU engine (:mod:`dem_drum.dem.numba_engine`), SI units.

The physics is that of the Taichi engine (:mod:`dem_drum.dem.engine`), law for law and in the
same order of floating-point operations; the laws themselves are documented (equations and
references) in :mod:`dem_drum.dem.laws` (contacts) and :mod:`dem_drum.dem.terms` (seed eqs.
4–8).  Here each law is one small ``@njit`` function (inlined into the loops), kept apart from the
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
  (bit-identical results) in a loop shape that gcc vectorises.  The numba loops remain the
  reference and the fallback.

Parameter vector ``P`` (float64) and flag vector ``FL`` (int64): the ``P_*`` and ``F_*`` indices
of :mod:`.params`, filled by ``NumbaEngine._parameters`` (the C file repeats them as enums).

The fluid seam (:mod:`dem_drum.dem.api`): ``UF`` (N, 3) is the fluid's velocity beyond the
rigid rotation ω_f ẑ × x at each bead, read only when ``FL[F_UF]``; ``JD`` (N, 3) receives each
bead's drag impulse, only when ``FL[F_JD]``; both are indexed by the bead's original id
``orig[i]``.  The kick loops read and write slot-ordered copies (``US``, ``JS``: row i is bead
slot i), which :func:`run_steps` gathers at the start of a call and after each re-sort and
scatters back before each re-sort and at the end — contiguous rows keep the kick loop
vectorised (gathered per bead through ``orig`` it ran 2–3× slower), and each impulse is summed
in the same order as before (the copy starts from JD's value).

The modules, one job each (this package re-exports every name of them):

* :mod:`.params`: the ``P_*``, ``F_*``, ``S_*``, ``G_*`` indices, status codes, compile options;
* :mod:`.laws`: the scalar laws (contact velocity, tangential history, normal law, the wall and
  plug law, drag factors, half kick, drift);
* :mod:`.rows`: the contact rows (``_row``, ``_rows``, ``forces_colour``, ``forces_all``);
* :mod:`.kicks`: the kick–drift loops (``drag_all``, ``kick_drift``, ``kick_drift_c``,
  ``kick_drift_beads``, ``final_kick``, ``first_outside``);
* :mod:`.rebuild`: the neighbour build (``cell_index``, ``counting_sort``, ``old_contacts``,
  ``fill_rows``, ``rebuild_begin``, ``rebuild_fill``);
* :mod:`.driver`: ``observe`` and the step loop ``run_steps``;
* :mod:`._cache`: numba's cache stamped with the sources of all of them (a kernel carries the
  code it calls from the other modules, so an edit of any one recompiles every kernel).
"""


from __future__ import annotations

from . import _cache

_cache.install()           # before the kernels' modules are imported (their functions' cache stamps)

from .params import (  # noqa: E402
    F_AM, F_BR, F_BRENNER, F_BTAB, F_CB, F_CLAMP, F_CROWS, F_DEBUG, F_DRAG, F_GRAV, F_HERTZ, F_JD, F_PAIRS, F_PERIODIC,
    F_PRED, F_SN, F_UF, F_WALLSPRING, G_HX, G_HZ, G_NX, G_NY, G_NZ, G_NZS, G_X0, LEFT_TUBE,
    NCHUNK_MAX, NEED_GROW, N_FL, N_IS, N_P, OK, P_CM, P_DELTA, P_ES, P_ETA, P_G, P_GN, P_GNW, P_GS,
    P_GT, P_GTW, P_HALFSKIN2, P_KN, P_KT, P_L, P_MU, P_MUW, P_R, P_RC, P_RHOF, P_RHOP, P_SKIN,
    P_TOL, P_ZETA, P_ZETAW, S_BAD, S_FLAG, S_NCHUNK, S_NEED, S_REBUILDS, S_SORTS, S_SORT_EVERY,
    S_STEP, _FAST, _JIT)
from .laws import (  # noqa: E402
    FOUR_THIRDS_PI, HERTZ_DAMPING_FACTOR, SIX_PI, _boundary_law, _min_image, bead_volume,
    brenner_factor, contact_velocity, drag_setup, drift, kick, normal_law, one_minus_exp,
    plug_contact, separation, tangential_history, wall_contact)
from .rows import (  # noqa: E402
    _C_ROWS_SYMBOL, _row, _rows, c_rows, forces_all, forces_colour, rows_signature)
from .kicks import (  # noqa: E402
    KICK_BLOCK, KICK_SYMBOL, c_kick_drift, drag_all, final_kick, first_outside, kick_drift,
    kick_drift_beads, kick_drift_c, kick_signature)
from .rebuild import (  # noqa: E402
    _find_spring, _permute, _scan_cells, cell_index, counting_sort, fill_rows, old_contacts,
    rebuild_begin, rebuild_fill)
from .driver import (  # noqa: E402
    observe, run_steps, seam_gather, seam_scatter, seam_scratch, seam_scratch_resistance)

__all__ = [
    "FOUR_THIRDS_PI", "F_AM", "F_BR", "F_BRENNER", "F_BTAB", "F_CB", "F_CLAMP", "F_CROWS", "F_DEBUG", "F_DRAG", "F_GRAV",
    "F_HERTZ", "F_JD", "F_PAIRS", "F_PERIODIC", "F_PRED", "F_SN", "F_UF", "F_WALLSPRING", "G_HX",
    "G_HZ", "G_NX", "G_NY", "G_NZ", "G_NZS", "G_X0", "HERTZ_DAMPING_FACTOR", "KICK_BLOCK",
    "KICK_SYMBOL", "LEFT_TUBE", "NCHUNK_MAX", "NEED_GROW", "N_FL", "N_IS", "N_P", "OK", "P_CM",
    "P_DELTA", "P_ES", "P_ETA", "P_G", "P_GN", "P_GNW", "P_GS", "P_GT", "P_GTW", "P_HALFSKIN2",
    "P_KN", "P_KT", "P_L", "P_MU", "P_MUW", "P_R", "P_RC", "P_RHOF", "P_RHOP", "P_SKIN", "P_TOL",
    "P_ZETA", "P_ZETAW", "SIX_PI", "S_BAD", "S_FLAG", "S_NCHUNK", "S_NEED", "S_REBUILDS", "S_SORTS",
    "S_SORT_EVERY", "S_STEP", "_C_ROWS_SYMBOL", "_FAST", "_JIT", "_boundary_law", "_find_spring",
    "_min_image", "_permute", "_row", "_rows", "_scan_cells", "bead_volume", "brenner_factor",
    "c_kick_drift", "c_rows", "cell_index", "contact_velocity", "counting_sort", "drag_all",
    "drag_setup", "drift", "fill_rows", "final_kick", "first_outside", "forces_all",
    "forces_colour", "kick", "kick_drift", "kick_drift_beads", "kick_drift_c", "kick_signature",
    "normal_law", "observe", "old_contacts", "one_minus_exp", "plug_contact", "rebuild_begin",
    "rebuild_fill", "rows_signature", "run_steps", "seam_gather", "seam_scatter", "seam_scratch", "seam_scratch_resistance", "separation", "tangential_history",
    "wall_contact"]
