r"""The CPU engine: the DEM of :mod:`dem_drum.dem.engine` compiled with numba for x86/ARM cores.

Same physics, same interface (``set_state``, ``advance``, ``get_state``, ``observables``,
``positions``, ``check_finite``, ``bytes_per_bead``, ``close``), same order of one step (see
:meth:`dem_drum.dem.engine.Engine.advance`); the laws are in :mod:`dem_drum.dem.nb_kernels`,
one ``@njit`` function each, with the equations they implement in
:mod:`dem_drum.dem.laws` and :mod:`dem_drum.dem.terms`.  Why a second backend: a Taichi CPU
parallel loop costs ~85 µs of thread-pool wake-up per launch here, two or three launches per
step, and the full neighbour list evaluates every contact twice.  This engine uses a half list
with two-colour chunking (no atomics, bit-reproducible whatever the number of threads) and runs
all steps of an ``advance`` call, neighbour rebuilds included, in one compiled loop.
``docs/performance.md`` has the measurements.

Selected by ``engine: numba`` (or ``engine: auto`` with ``--arch cpu`` and ``precision: f64``,
the default); the Taichi engine remains for ``--arch gpu`` and for ``precision: f32``.

State layout: beads live in *slots* (sorted by cell every ``neighbor.sort_every`` rebuilds,
``slot_bead[s]`` the original index); every public array is in the original bead order.  The
neighbour rows (``nbr_index``) hold, for slot i, the slots j > i within the cutoff; the springs
(``nbr_history``, f32) are ξ of the pair oriented from i to j.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import math
import os
import tempfile
from typing import Optional

import numpy as np

from ..errors import DemDrumError
from . import nb_kernels as K
from .ckernel import file_lock, load_rows
from .api import (check_inside, checked_exchange, checked_omegas, checked_state, left_tube_error, nonfinite_error,
                  observables_of)
from .model import force_model
from .timestep import choose_dt

__all__ = ["NumbaEngine", "LIST_LAYOUT"]

log = logging.getLogger(__name__)

#: ``get_state()['list_layout']``: half rows by slot (this engine)
LIST_LAYOUT = 3
DEBUG_TOL = 0.2
MONOLAYER_SLOTS = 8


@contextlib.contextmanager
def _cache_lock():
    """An exclusive lock (:func:`ckernel.file_lock`) on a file beside numba's cache of
    ``nb_kernels``: two processes that compile the kernels at the same time would otherwise both
    write the cache, and a mix of their files crashes a later process that loads it (seen with
    pytest-xdist)."""
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(os.path.dirname(K.__file__), "__pycache__")
    for d in (base, tempfile.gettempdir()):
        path = os.path.join(d, "dem_drum_nb_kernels.lock")
        try:
            os.makedirs(d, exist_ok=True)
            open(path, "a").close()
        except OSError:
            continue
        with file_lock(path):
            yield
        return
    yield                                     # pragma: no cover - nowhere writable: no lock


@functools.lru_cache(maxsize=None)
def compile_kernels() -> bool:
    """Compile (or load from numba's cache) every kernel once per process, under
    :func:`_cache_lock`: a closed tube and a periodic section of a few touching beads, each
    through set_state, advance (rebuilds and a re-sort), the profiled loop, observables and the
    debug check — every call signature the engine uses."""
    from ..config import load_config

    with _cache_lock():
        for periodic in (False, True):
            cfg = load_config(None, {"tube.periodic": periodic, "tube.length": 0.004, "neighbor.sort_every": 1})
            r = cfg.bead.radius
            x = np.array([[0.0, -0.0105, 0.002], [2.0 * r - 1e-6, -0.0105, 0.002], [r, -0.0105 + 1.7 * r, 0.002]])
            eng = NumbaEngine(cfg, 3, debug=True, _compile=False)
            eng.set_state(dict(position=x, velocity=np.full((3, 3), 0.01), angular_velocity=np.zeros((3, 3)),
                               radius=np.full(3, r)))
            w = np.full(4, 2.0 * math.pi)
            eng.advance(w, w)
            eng._rebuild(sort=True)
            eng.advance_profiled(w, w)
            eng.observables(w[0])
            eng.set_state(eng.get_state())
    return True


class _ListInfo:
    """What callers read of the neighbour list: ``rebuilds``, ``sorts``, ``skin`` [m], ``cap``."""

    def __init__(self, eng):
        self._e = eng
        self.skin = eng.skin

    @property
    def rebuilds(self) -> int:
        return int(self._e._IS[K.S_REBUILDS])

    @property
    def sorts(self) -> int:
        return int(self._e._IS[K.S_SORTS])

    @property
    def cap(self) -> int:
        return int(self._e.nbr.shape[1])

    @property
    def nchunk(self) -> int:
        return int(self._e._IS[K.S_NCHUNK])

    @property
    def grows(self) -> int:
        return self._e._grows

    def resize(self, cap: int) -> None:
        """Rows with ``cap`` slots (keeping the first min(old, new) of each; only valid while
        every row fits)."""
        if cap < int(self._e.ncnt.max(initial=0)):
            raise ValueError(f"cannot shrink the neighbour rows to {cap} slots: a row holds more")
        self._e._grow_rows(int(cap))


class NumbaEngine:
    """Soft-sphere DEM of ``n_beads`` beads for the scene ``cfg`` on the CPU (numba).

    ``debug``: check every step that no bead has left the tube (UnstableError naming the bead
    and step).  Raises UnstableError when a user-set ``time.dt`` exceeds the stable limit and
    DemDrumError for what this engine does not do (``precision: f32``)."""

    arch = "cpu"
    half_list = True

    def __init__(self, cfg, n_beads: int, arch: str = "cpu", debug: bool = False, _compile: bool = True):
        if int(n_beads) < 1:
            raise DemDrumError(f"the DEM needs at least one bead, got n_beads = {n_beads}")
        from ..config import ConfigError

        if arch != "cpu":
            raise ConfigError("engine", f"the numba engine runs on the CPU only (got --arch {arch}): "
                                        f"use engine: taichi (or auto) for the GPU")
        if cfg.precision != "f64":
            raise ConfigError("engine", "the numba engine computes in float64 only: use precision: f64 or engine: taichi")
        self.cfg = cfg
        self.n = int(n_beads)
        self.debug = bool(debug)
        self.model = force_model(cfg)
        self.params = self.model.contact
        self.pair_contacts = self.model.contacts and self.n >= 2
        self.periodic = self.model.periodic
        self.dt = choose_dt(cfg, np.full(self.n, self._cfg_r_min()))
        self.skin = cfg.neighbor.skin * 2.0 * cfg.bead.radius
        self.last_omega_fluid = math.nan
        self._FA = np.zeros(1)
        self._IS = np.zeros(K.N_IS, np.int64)
        self._IS[K.S_SORT_EVERY] = cfg.neighbor.sort_every
        self._bounds = np.zeros(K.NCHUNK_MAX + 1, np.int64)
        self._default_chunks()
        self._have_state = False
        self._grows = 0
        n = self.n
        self.x = np.zeros((n, 3))
        self.v = np.zeros((n, 3))
        self.w = np.zeros((n, 3))
        self.force = np.zeros((n, 3))
        self.torque = np.zeros((n, 3))
        self.hwall = np.zeros((n, 3))
        self.hplug = np.zeros((n, 1 if self.periodic else 2, 3))
        self.vp = np.zeros((n, 3), np.float32)
        self.wp = np.zeros((n, 3), np.float32)
        self.xref = np.zeros((n, 3), np.float32)
        self.rad = np.zeros(n)
        self.orig = np.arange(n, dtype=np.int32)
        cap = cfg.neighbor.max_neighbors if self.pair_contacts else 0
        self._alloc_rows(cap)
        self.cell_of = np.zeros(n, np.int32)
        self.cell_beads = np.zeros(n, np.int32)
        self._GI = np.zeros(4, np.int64)
        self._GF = np.zeros(3)
        self.cell_start = np.zeros(2, np.int32)
        #: "c": the contact rows run in csrc/contact_rows.c (SIMD); "numba": in nb_kernels._row
        self.rows_kind = load_rows()
        self._P, self._FL = self._parameters()
        self._UF0 = np.zeros((1, 3))    # the fluid seam's arrays when no coupled fluid is given
        self._JD0 = np.zeros((1, 3))
        self._BR0 = np.zeros(1)
        self._BT = np.zeros((2, 8))     # Brenner's table (forces.brenner_table), made at the first step
        self._bt_key = None
        self.vlist = _ListInfo(self) if self.pair_contacts else None
        if _compile:
            compile_kernels()

    # ------------------------------------------------------------------ setup
    def _default_chunks(self):
        """Chunks before any list build: one, or — without bead–bead contacts, when a row writes
        only its own bead — up to 64 of ≥ 512 beads, so that the walls run in parallel too (a list
        build sets its own)."""
        nchunk = 1 if self.pair_contacts else max(1, min(K.NCHUNK_MAX, self.n // 512))
        self._IS[K.S_NCHUNK] = nchunk
        self._bounds[:] = 0
        self._bounds[:nchunk + 1] = (np.arange(nchunk + 1) * self.n) // nchunk

    def _cfg_r_min(self):
        b = self.cfg.bead
        return b.radius_min if (b.polydisperse and b.radius_min is not None) else b.radius

    def _alloc_rows(self, cap):
        self.nbr = np.zeros((self.n, cap), np.int32)
        self.ncnt = np.zeros(self.n, np.int32)
        self.hist = np.zeros((self.n, cap, 3), np.float32)

    def _grow_rows(self, cap):
        """Rows with ``cap`` slots, keeping the first min(old, new) slots of every row."""
        old_n, old_h = self.nbr, self.hist
        if cap > old_n.shape[1]:
            self._grows += 1
        keep = min(old_n.shape[1], cap)
        self.nbr = np.zeros((self.n, cap), np.int32)
        self.hist = np.zeros((self.n, cap, 3), np.float32)
        self.nbr[:, :keep] = old_n[:, :keep]
        self.hist[:, :keep] = old_h[:, :keep]
        log.info("neighbour list resized from %d to %d slots per bead", old_n.shape[1], cap)

    def _parameters(self):
        """The kernels' parameter and flag vectors, from the scene's :class:`ForceModel`."""
        fm = self.model
        p = fm.contact
        P = np.zeros(K.N_P)
        P[K.P_KN], P[K.P_KT] = p.kn, p.kt
        P[K.P_GN], P[K.P_GT], P[K.P_GNW], P[K.P_GTW] = p.gamma_n, p.gamma_t, p.gamma_n_wall, p.gamma_t_wall
        P[K.P_MU], P[K.P_MUW], P[K.P_ZETA] = p.mu, p.mu_wall, p.zeta
        P[K.P_ZETAW] = fm.zeta_wall
        P[K.P_ES], P[K.P_GS] = p.e_star, p.g_star
        P[K.P_R], P[K.P_DELTA] = fm.tube_radius, fm.roughness
        P[K.P_RC], P[K.P_L] = fm.tube_radius - fm.roughness, fm.tube_length
        P[K.P_RHOP], P[K.P_RHOF] = fm.bead_density, fm.fluid_density
        P[K.P_ETA], P[K.P_G] = fm.viscosity, fm.gravity_acceleration
        P[K.P_CM] = fm.added_mass_coefficient
        P[K.P_HALFSKIN2] = (0.5 * self.skin) ** 2
        P[K.P_TOL] = DEBUG_TOL
        P[K.P_SKIN] = self.skin
        FL = np.zeros(K.N_FL, np.int64)
        FL[K.F_PERIODIC] = fm.periodic
        FL[K.F_HERTZ] = p.model == "hertz"
        FL[K.F_CLAMP] = p.model == "hooke_clamped"
        FL[K.F_DRAG] = fm.drag
        FL[K.F_BRENNER] = fm.brenner
        FL[K.F_GRAV] = fm.gravity
        FL[K.F_CB] = fm.centrifugal_buoyancy
        FL[K.F_SN] = fm.schiller_naumann
        FL[K.F_AM] = fm.added_mass
        FL[K.F_PRED] = fm.predicted_damping
        FL[K.F_WALLSPRING] = fm.wall_tangential_spring
        FL[K.F_PAIRS] = self.pair_contacts
        FL[K.F_DEBUG] = self.debug
        FL[K.F_CROWS] = self.rows_kind == "c"
        return P, FL

    def _setup_grid(self, radius):
        from .neighbor import make_cell_grid

        if not self.pair_contacts:
            return
        g = make_cell_grid(self.cfg.tube.radius, self.cfg.tube.length, self.periodic, float(radius.max()),
                           self.skin)
        self._GI[:] = (g.nx, g.ny, g.nz, g.nz_stencil)
        self._GF[:] = (g.hx, g.hz, g.x0)
        self.cell_start = np.zeros(g.n_cells + 1, np.int32)

    def _arrays(self):
        return (self.x, self.v, self.w, self.vp, self.wp, self.rad, self.orig, self.force, self.torque, self.hwall,
                self.hplug, self.xref, self.nbr, self.ncnt, self.hist)

    def _finish_fill(self, springs):
        """rebuild_fill with the springs of the old list, growing the rows until they fit."""
        ostart, opart, oxi = springs
        while True:
            need = K.rebuild_fill(self.x, self.rad, self.orig, self.xref, self.nbr, self.ncnt, self.hist,
                                  self.cell_of, self.cell_start, self.cell_beads, self._GI, self._GF, self._P,
                                  self._FL, ostart, opart, oxi, self._bounds, self._IS)
            if need <= self.nbr.shape[1]:
                return need
            self._grow_rows(int(need) + 4)

    def _rebuild(self, sort: bool):
        springs = K.rebuild_begin(sort, *self._arrays(), self.cell_of, self.cell_start, self.cell_beads,
                                  self._GI, self._GF)
        if sort:
            self._IS[K.S_SORTS] += 1
        return self._finish_fill(springs)

    def _forces(self, omw, upd):
        K.forces_all(self._bounds, int(self._IS[K.S_NCHUNK]), self.x, self.v, self.w, self.vp, self.wp, self.rad,
                     self.force, self.torque, self.hwall, self.hplug, self.nbr, self.ncnt, self.hist, float(omw),
                     self.dt, bool(upd), True, self._P, self._FL)

    # ------------------------------------------------------------------ state
    def set_state(self, state: dict) -> None:
        """As :meth:`dem_drum.dem.engine.Engine.set_state`: the four public arrays start a run
        (list built, forces evaluated without advancing the springs); a full state of this
        engine (``list_layout`` 3) continues bit-identically; a full state of the Taichi engine
        continues with its springs carried into a fresh list."""
        n = self.n
        arrs, full, slot = checked_state(state, n)
        radius = arrs["radius"]
        dt_new = choose_dt(self.cfg, radius)
        if full and "dt" in state:
            self.dt = float(state["dt"])
        elif dt_new != self.dt:
            if int(self._IS[K.S_STEP]):
                log.warning("time step changed from %.4g s to %.4g s by the radii of the new state", self.dt, dt_new)
            self.dt = dt_new
        pos = arrs["position"].copy()
        check_inside(self.cfg, pos, radius, full)   # the same checks (and z wrapping) as the Taichi engine
        self.orig[:] = slot.astype(np.int32)
        self.x[:] = pos[slot]
        self.v[:] = arrs["velocity"][slot]
        self.w[:] = arrs["angular_velocity"][slot]
        self.rad[:] = radius[slot]
        self._bt_key = None                # the radii (and maybe dt) changed: a new table
        self._setup_grid(radius)
        self._IS[:] = 0
        self._IS[K.S_SORT_EVERY] = self.cfg.neighbor.sort_every
        self._default_chunks()
        same = full and int(np.asarray(state.get("list_layout", 0))) == LIST_LAYOUT
        if full:
            self.force[:] = np.asarray(state["force"], dtype=np.float64)
            self.torque[:] = np.asarray(state["torque"], dtype=np.float64)
            self.hwall[:] = np.asarray(state["wall_history"], dtype=np.float64)
            self.hplug[:] = np.asarray(state["plug_history"], dtype=np.float64).reshape(self.hplug.shape)
            self._IS[K.S_STEP] = int(state["step"])
            self.last_omega_fluid = float(state["last_omega_fluid"])
            # (the predicted dashpot velocities are recomputed by every step before use)
            self.vp[:] = self.v.astype(np.float32)
            self.wp[:] = self.w.astype(np.float32)
            if self.pair_contacts:
                nbr_index = np.asarray(state["nbr_index"]).astype(np.int32)
                nbr_hist = np.asarray(state["nbr_history"]).astype(np.float32)
                # as the Taichi engine: longer saved rows grow this engine's; shorter ones are
                # padded, except for a monolayer run, whose short rows are kept
                cap = nbr_index.shape[1]
                if not (cap < self.nbr.shape[1] and self.cfg.initial.kind != "monolayer"):
                    cap = max(cap, 1)
                else:
                    cap = self.nbr.shape[1]
                self._alloc_rows(cap)
                self.nbr[:, :nbr_index.shape[1]] = nbr_index
                self.hist[:, :nbr_index.shape[1]] = nbr_hist
                self.ncnt[:] = np.asarray(state["nbr_count"]).astype(np.int32)
                if same:
                    self.xref[:] = np.asarray(state["x_ref"]).astype(np.float32)
                    self._IS[K.S_REBUILDS] = int(state["rebuilds"])
                    self._IS[K.S_SORTS] = int(state.get("sorts", 0))
                    self._IS[K.S_FLAG] = int(state.get("rebuild_flag", 0))
                    self._FA[0] = float(state.get("frame_angle", 0.0))
                    K.cell_index(self.x, self.rad, *self._GI[:3], *self._GF, self.cell_of)
                    K.counting_sort(self.cell_of, int(np.prod(self._GI[:3])), self.cell_start, self.cell_beads)
                    nchunk = int(state.get("nchunk", 1))
                    self._IS[K.S_NCHUNK] = nchunk
                    self._bounds[:nchunk + 1] = (np.arange(nchunk + 1) * n) // nchunk
                else:
                    # the springs of a Taichi-engine list (either layout) by pair, into a fresh list
                    self._IS[K.S_REBUILDS] = int(state.get("rebuilds", 0))
                    self._rebuild(sort=False)
                    self._FA[0] = 0.0
            else:
                self._FA[0] = float(state.get("frame_angle", 0.0))
        else:
            self.hwall[:] = 0.0
            self.hplug[:] = 0.0
            if self.pair_contacts:
                self.ncnt[:] = 0
                self.hist[:] = 0.0
                self._rebuild(sort=True)
                self._shrink_rows_for_monolayer(pos, radius)
            omw = 2.0 * math.pi * self.cfg.rotation.frequency
            self.vp[:] = self.v.astype(np.float32)
            self.wp[:] = self.w.astype(np.float32)
            self._forces(omw, upd=False)
            self.last_omega_fluid = math.nan
            self._FA[0] = 0.0
        self._have_state = True

    def _shrink_rows_for_monolayer(self, x, r):
        """As the Taichi engine: fewer slots per row for a wall monolayer (memory only)."""
        cfg = self.cfg
        if cfg.initial.kind != "monolayer":
            return
        if not np.all(np.hypot(x[:, 0], x[:, 1]) >= cfg.tube.radius - cfg.tube.roughness - 2.0 * r):
            return
        need = int(self.ncnt.max(initial=0))
        new_cap = min(self.nbr.shape[1], max(need + 2, MONOLAYER_SLOTS))
        if new_cap < self.nbr.shape[1]:
            self._grow_rows(new_cap)

    def _ensure_kernels(self):
        """(Nothing to do: the kernels take the arrays as arguments; kept for the Taichi
        engine's interface.)"""

    @property
    def step(self) -> int:
        return int(self._IS[K.S_STEP])

    @property
    def frame_angle(self) -> float:
        return float(self._FA[0])

    def get_state(self) -> dict:
        """The full state (keys of :data:`dem_drum.dem.engine.STATE_KEYS` plus ``list_layout``,
        ``sorts``, ``nchunk``): public arrays in the
        original bead order, internal ones in slot order."""
        self._need_state()
        slot = self.orig.astype(np.int64)
        out = {}
        for key, a in (("position", self.x), ("velocity", self.v), ("angular_velocity", self.w)):
            b = np.empty((self.n, 3))
            b[slot] = a
            out[key] = b
        r = np.empty(self.n)
        r[slot] = self.rad
        out["radius"] = r
        out["slot_bead"] = slot
        out["force"] = self.force.copy()
        out["torque"] = self.torque.copy()
        out["wall_history"] = self.hwall.copy()
        out["plug_history"] = self.hplug.copy()
        if self.pair_contacts:
            out["nbr_count"] = self.ncnt.copy()
            out["nbr_index"] = self.nbr.copy()
            out["nbr_history"] = self.hist.copy()
            out["x_ref"] = self.xref.copy()
        else:
            out["nbr_count"] = np.zeros(self.n, np.int32)
            out["nbr_index"] = np.zeros((self.n, 0), np.int32)
            out["nbr_history"] = np.zeros((self.n, 0, 3))
            out["x_ref"] = np.zeros((self.n, 3))
        out["rebuilds"] = np.int64(self._IS[K.S_REBUILDS])
        out["sorts"] = np.int64(self._IS[K.S_SORTS])
        out["nchunk"] = np.int64(self._IS[K.S_NCHUNK])
        out["frame_angle"] = np.float64(self._FA[0])
        out["rebuild_flag"] = np.int64(self._IS[K.S_FLAG])
        out["step"] = np.int64(self._IS[K.S_STEP])
        out["last_omega_fluid"] = np.float64(self.last_omega_fluid)
        out["dt"] = np.float64(self.dt)
        out["list_layout"] = np.int64(LIST_LAYOUT)
        return out

    def _need_state(self):
        if not self._have_state:
            raise DemDrumError("the engine has no state yet: call set_state first")

    # ------------------------------------------------------------------ stepping
    def _exchange(self, fluid_velocity, drag_impulse, drag_resistance=None):
        """The fluid seam's arrays for the kernels (:mod:`dem_drum.dem.api`), and its flags set."""
        u, j, b = checked_exchange(self.n, fluid_velocity, drag_impulse, drag_resistance)
        self._FL[K.F_UF] = u is not None
        self._FL[K.F_JD] = j is not None
        self._FL[K.F_BR] = b is not None
        return (self._UF0 if u is None else u), (self._JD0 if j is None else j), (self._BR0 if b is None else b)

    def advance(self, omega_wall, omega_fluid, fluid_velocity=None, drag_impulse=None, drag_resistance=None) -> None:
        """Advance len(omega_wall) steps of ``self.dt`` (the order of one step:
        :meth:`dem_drum.dem.engine.Engine.advance`; the fluid seam: :mod:`dem_drum.dem.api`)."""
        self._need_state()
        ow, of = checked_omegas(omega_wall, omega_fluid)
        if ow.size == 0:
            return
        UF, JD, BR = self._exchange(fluid_velocity, drag_impulse, drag_resistance)
        try:
            self._advance(ow, of, UF, JD, BR)
        finally:
            self._FL[K.F_UF] = self._FL[K.F_JD] = self._FL[K.F_BR] = 0

    def _drag_table(self):
        """Brenner's factor on a table (``forces.brenner_table``: dem_drum.brenner.brenner_table,
        relative error ≤ 2e-9) for this state's radii and step: FL[F_BTAB] = 2 when all beads
        have one radius (the table also holds the drag kick's 1 − e^{−k λ}, k = (dt/2)·6πηr/m*,
        m* = m (+ C_m ρ_f V with added mass): the factor drag_setup forms), 1 otherwise (λ only),
        0 without the option or when r_max/δ exceeds TABLE_T_MAX (the closed form)."""
        from ..brenner import TABLE_T_MAX, brenner_table

        key = (self.dt,)
        if self._bt_key == key:
            return
        self._bt_key = key
        fm = self.model
        self._FL[K.F_BTAB] = 0
        if not (fm.brenner_table and self.n):
            return
        r = self.rad
        t_max = float(r.max()) / fm.roughness
        if t_max > TABLE_T_MAX:
            log.info("Brenner's factor from the closed form: r/δ = %.3g exceeds the table's %.3g", t_max, TABLE_T_MAX)
            return
        one = bool(np.all(r == r[0]))
        kick = None
        if one:
            r0 = float(r[0])
            vol = K.bead_volume(r0)
            minert = fm.bead_density * vol + (fm.added_mass_coefficient * fm.fluid_density * vol if fm.added_mass else 0.0)
            kick = 0.5 * self.dt * K.SIX_PI * fm.viscosity * r0 / minert
        self._BT = brenner_table(t_max, kick)
        self._FL[K.F_BTAB] = 2 if one else 1

    def _advance(self, ow, of, UF, JD, BR) -> None:
        self._drag_table()
        dt = self.dt
        prev = of[0] if not math.isfinite(self.last_omega_fluid) else self.last_omega_fluid
        alpha = np.diff(np.concatenate(([prev], of))) / dt
        start, phase = 0, 0
        while True:
            status, s, ostart, opart, oxi = K.run_steps(
                start, phase, ow, of, alpha, dt, self._FA, self._IS, self._bounds, *self._arrays(),
                self.cell_of, self.cell_start, self.cell_beads, self._GI, self._GF, self._P, self._FL, UF, JD, BR,
                self._BT)
            if status == K.OK:
                break
            if status == K.NEED_GROW:
                self._grow_rows(int(self._IS[K.S_NEED]) + 4)
                self._finish_fill((ostart, opart, oxi))
                start, phase = int(s), 1
                continue
            self._raise_left(int(self._IS[K.S_BAD]))
        self.last_omega_fluid = float(of[-1])
        self.check_finite()

    def advance_profiled(self, omega_wall, omega_fluid, fluid_velocity=None, drag_impulse=None,
                         drag_resistance=None) -> dict:
        """:meth:`advance` step by step from Python, timing each phase: the same kernels in
        the same order (bit-identical results, tested), plus a few µs of Python per call.
        Returns seconds per phase: ``kick_drift`` (kicks, drag, body forces, drift, skin test),
        ``neighbour_rebuild`` (springs, cells, re-sort, rows), ``contacts`` (pairs, wall,
        plugs: both colours), ``final_kick``, and ``steps``, ``rebuilds``."""
        self._need_state()
        ow, of = checked_omegas(omega_wall, omega_fluid)
        if ow.size == 0:
            raise DemDrumError("advance_profiled: no steps")
        UF, JD, BR = self._exchange(fluid_velocity, drag_impulse, drag_resistance)
        try:
            return self._advance_profiled(ow, of, UF, JD, BR)
        finally:
            self._FL[K.F_UF] = self._FL[K.F_JD] = self._FL[K.F_BR] = 0

    def _advance_profiled(self, ow, of, UF, JD, BR) -> dict:
        import time

        self._drag_table()
        dt, h2 = self.dt, 0.5 * self.dt
        prev = of[0] if not math.isfinite(self.last_omega_fluid) else self.last_omega_fluid
        al = np.diff(np.concatenate(([prev], of))) / dt
        t = dict(kick_drift=0.0, neighbour_rebuild=0.0, contacts=0.0, final_kick=0.0)
        r0 = int(self._IS[K.S_REBUILDS])
        clock = time.perf_counter
        IS, FA = self._IS, self._FA
        DR = np.empty((2, self.n))
        US, JS = K.seam_scratch(self.n, UF, JD, self._FL)     # the seam's rows in slot order
        BS = K.seam_scratch_resistance(self.n, BR, self._FL)
        K.seam_gather(self.orig, UF, JD, US, JS, self._FL, BR, BS)
        fresh = True
        for s in range(ow.size):
            t0 = clock()
            FA[0] += ow[s] * dt
            cth, sth = math.cos(FA[0]), math.sin(FA[0])
            two = s > 0
            m1, m2 = K.kick_drift(two, fresh, self.x, self.v, self.w, self.vp, self.wp, self.rad, self.force, self.torque,
                                  self.xref, h2, dt, of[s - 1] if two else 0.0, al[s - 1] if two else 0.0,
                                  of[s], al[s], cth, sth, self._P, self._FL, DR, US, JS, BS, self._BT)
            fresh = False
            t1 = clock()
            t["kick_drift"] += t1 - t0
            if self.debug:
                b = K.first_outside(self.x, self.rad, self._P, self._FL)
                if b >= 0:
                    IS[K.S_STEP] += 1
                    self._raise_left(int(b))
            if self.pair_contacts:
                IS[K.S_FLAG] |= (1 if m1 > 0 else 0) | (2 if m2 > 0 else 0)
                if IS[K.S_FLAG] == 3:
                    IS[K.S_FLAG] = 0
                    FA[0] = 0.0
                    sort = bool(IS[K.S_REBUILDS] % IS[K.S_SORT_EVERY] == 0)
                    if sort:
                        K.seam_scatter(self.orig, JD, JS, self._FL)
                    self._rebuild(sort=sort)
                    if sort:
                        K.seam_gather(self.orig, UF, JD, US, JS, self._FL, BR, BS)
                        fresh = True         # the drag factors are per slot, and the beads moved
            t2 = clock()
            t["neighbour_rebuild"] += t2 - t1
            K.forces_all(self._bounds, int(IS[K.S_NCHUNK]), self.x, self.v, self.w, self.vp, self.wp, self.rad,
                         self.force, self.torque, self.hwall, self.hplug, self.nbr, self.ncnt, self.hist, ow[s],
                         dt, True, False, self._P, self._FL)
            t["contacts"] += clock() - t2
            IS[K.S_STEP] += 1
        t3 = clock()
        K.final_kick(self.x, self.v, self.w, self.rad, self.force, self.torque, h2, of[-1], al[-1], self._P, self._FL,
                     US, JS, BS, self._BT)
        K.seam_scatter(self.orig, JD, JS, self._FL)
        t["final_kick"] = clock() - t3
        self.last_omega_fluid = float(of[-1])
        self.check_finite()
        t["steps"] = int(ow.size)
        t["rebuilds"] = int(IS[K.S_REBUILDS]) - r0
        return t

    def _raise_left(self, slot):
        raise left_tube_error(int(self.orig[slot]), self.step, self.x[slot])

    def check_finite(self) -> None:
        """Raise UnstableError if any position/velocity/angular velocity is non-finite."""
        self._need_state()
        bad = ~(np.isfinite(self.x).all(axis=1) & np.isfinite(self.v).all(axis=1) & np.isfinite(self.w).all(axis=1))
        if bad.any():
            b = int(np.argmax(bad))
            raise nonfinite_error(int(self.orig[b]), self.step)

    # ------------------------------------------------------------------ output
    def positions(self) -> np.ndarray:
        """(N, 3) positions [m], float64, original bead order."""
        self._need_state()
        a = np.empty((self.n, 3))
        a[self.orig.astype(np.int64)] = self.x
        return a

    def observables(self, omega_wall: Optional[float] = None) -> dict:
        """As :meth:`dem_drum.dem.engine.Engine.observables`."""
        self._need_state()
        omax, cc = K.observe(self.x, self.rad, self.nbr, self.ncnt, self._P, self._FL)
        return observables_of(self.cfg, self.x, self.v, self.w, self.rad, max(float(omax), 0.0), int(cc))

    # ------------------------------------------------------------------ info
    def bytes_per_bead(self) -> float:
        """Memory per bead [bytes]: 6 float64 3-vectors (x, v, ω, force, torque, wall spring),
        the plug springs (closed tube), 3 f32 3-vectors (predicted dashpot velocities, list
        reference position), radius, slot map, cell index and cell slot, the drag scratch of a
        step (2 float64), the rows (i32 id + f32 spring per slot, count) and the cell array
        divided by N."""
        per = 6 * 24 + (0 if self.periodic else 2 * 24) + 3 * 12 + 8 + 4 + 8 + 16
        per += self.nbr.shape[1] * (4 + 12) + 4
        per += self.cell_start.size * 4 / max(self.n, 1)
        return per

    def close(self) -> None:
        """Release the arrays (the engine is unusable afterwards)."""
        self._have_state = False
