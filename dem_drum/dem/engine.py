r"""The Taichi DEM engine: N soft spheres in the rotating, water-filled tube.

Usage (SI units throughout)::

    from dem_drum.dem.engine import Engine
    eng = Engine(cfg, n_beads, arch="cpu", debug=False)
    eng.set_state(state)                  # position, velocity, angular_velocity (N,3), radius (N,)
    eng.advance(omega_wall, omega_fluid)  # one value per step [rad/s]
    eng.observables(); eng.positions(); eng.get_state(); eng.check_finite()

What is compiled follows the config (``ti.static`` on its flags): bead–bead contacts only when
``forces.contacts`` and N ≥ 2 (otherwise no neighbour grid at all), end-plug contacts only for
a closed tube, the Brenner factor only with ``forces.brenner``, drag/gravity/centrifugal
buoyancy/Schiller–Naumann/added mass only when enabled.  The tube wall and the end plugs
are always present (they confine the beads).
The kernels themselves are built in :mod:`dem_drum.dem.ti_kernels`.

State layout: structure of arrays (one Taichi field per quantity).  Beads live in *slots*;
``slot_bead[s]`` is the original index of the bead in slot s (the identity unless the arrays
were re-sorted); every public array (``positions()``, ``get_state()['position']`` …) is in
the original bead order.
"""



import logging
import math
from typing import Optional

import numpy as np

from ..errors import DemDrumError
from .api import (STATE_KEYS, check_inside, checked_exchange, checked_omegas, checked_state, left_tube_error,
                  nonfinite_error, observables_of)
from .backend import init_taichi, real_type
from .model import force_model
from .timestep import choose_dt

__all__ = ["Engine", "STATE_KEYS"]

log = logging.getLogger(__name__)

#: neighbour slots per bead (at least) when the initial state is a wall monolayer
MONOLAYER_SLOTS = 8


class Engine:
    """Soft-sphere DEM of ``n_beads`` beads for the scene ``cfg`` (a :class:`dem_drum.config.Config`).

    ``arch``: 'cpu' or 'gpu' (CUDA).  ``debug``: check every step that no bead has left the
    tube (UnstableError naming the bead and step).  Raises UnstableError when a user-set
    ``time.dt`` exceeds the stable limit."""

    def __init__(self, cfg, n_beads: int, arch: str = "cpu", debug: bool = False):
        import taichi as ti

        if int(n_beads) < 1:
            raise DemDrumError(f"the DEM needs at least one bead, got n_beads = {n_beads}")
        self.cfg = cfg
        self.n = int(n_beads)
        self.arch = arch
        self.debug = bool(debug)
        init_taichi(arch, cfg.precision, debug=False)
        self.real = real_type(cfg.precision)
        self.model = force_model(cfg)
        self.params = self.model.contact
        self.pair_contacts = self.model.contacts and self.n >= 2
        self.periodic = self.model.periodic
        # half neighbour list + atomic adds (not bit-reproducible); full list by default
        self.half_list = self.pair_contacts and cfg.neighbor.list == "half"
        self.dt = choose_dt(cfg, np.full(self.n, self._cfg_r_min()))
        self.step = 0
        self.last_omega_fluid = math.nan
        self.frame_angle = 0.0      # wall rotation since the last neighbour build [rad]
        self.vlist = None
        self._have_state = False
        self._kver = -1
        self._alloc_bead_fields()

    # ------------------------------------------------------------------ setup
    def _cfg_r_min(self):
        b = self.cfg.bead
        return b.radius_min if (b.polydisperse and b.radius_min is not None) else b.radius

    def _alloc_bead_fields(self):
        import taichi as ti

        n, real = self.n, self.real
        fb = ti.FieldsBuilder()
        self.pos = ti.Vector.field(3, real)
        self.vel = ti.Vector.field(3, real)
        self.angv = ti.Vector.field(3, real)
        self.force = ti.Vector.field(3, real)
        self.torque = ti.Vector.field(3, real)
        self.hwall = ti.Vector.field(3, real)
        self.vpred = ti.Vector.field(3, ti.f32)   # dashpot velocities predicted for t_{n+1} (f32)
        self.wpred = ti.Vector.field(3, ti.f32)
        self.rad = ti.field(real)
        self.orig = ti.field(ti.i32)
        # structure of arrays: one dense node per quantity, so that the neighbour gathers in the
        # contact loop (x, v, ω, r of bead j) touch only the bytes they use
        for fld in (self.pos, self.vel, self.angv, self.force, self.torque, self.hwall,
                    self.vpred, self.wpred, self.rad, self.orig):
            fb.dense(ti.i, n).place(fld)
        self.hplug = ti.Vector.field(3, real)
        fb.dense(ti.ij, (n, 1 if self.periodic else 2)).place(self.hplug)
        self.rebuild_flag = ti.field(ti.i32)
        self.bad_bead = ti.field(ti.i32)
        self.nonfinite = ti.field(ti.i32)
        self.bad_step = ti.field(ti.i32)
        self.obs_overlap = ti.field(real)       # observables: largest overlap (atomic max) …
        self.obs_contacts = ti.field(ti.i32)    # … and contact count (integer atomic add)
        fb.place(self.rebuild_flag, self.bad_bead, self.nonfinite, self.bad_step, self.obs_overlap, self.obs_contacts)
        #: the fluid seam (dem_drum/dem/api.py), compiled only for a fluid that is not rigid:
        #: the fluid velocity beyond rigid rotation and the drag impulse, by original bead id
        self.coupled = self.model.fluid_model != "rigid"
        if self.coupled:
            self.ufluid = ti.Vector.field(3, real)
            self.jdrag = ti.Vector.field(3, ti.f64)
            self.bresist = ti.field(real)     # the extra drag resistance β per bead (0: none)
            fb.dense(ti.i, n).place(self.ufluid, self.jdrag, self.bresist)
        self._tree = fb.finalize()

    def _setup_neighbors(self, radius: np.ndarray):
        from .neighbor import VerletList, make_cell_grid

        if not self.pair_contacts:
            return
        skin = self.cfg.neighbor.skin * 2.0 * self.cfg.bead.radius
        r_max = float(radius.max())
        grid = make_cell_grid(self.cfg.tube.radius, self.cfg.tube.length, self.periodic, r_max, skin)
        if self.vlist is not None:
            if self.vlist.grid == grid:
                return
            self.vlist.destroy()
        self.vlist = VerletList(self.n, grid, self.cfg.neighbor.max_neighbors, skin, self.real,
                                self.pos, self.rad, self.orig, half=self.half_list)
        self._kver = -1

    # ------------------------------------------------------------------ kernels
    def _build_kernels(self):
        """Compile the kernels for the current fields (:mod:`dem_drum.dem.ti_kernels`)."""
        from .ti_kernels import build_kernels

        k = build_kernels(self)
        self._k_forces = k.forces
        self._k_kick_drift, self._k_kick, self._k_finite = k.kick_drift, k.kick, k.finite
        self._k_kkd, self._k_steps = k.kick_kick_drift, k.steps
        self._kver = self.vlist.version if self.vlist is not None else 0

    def _ensure_kernels(self):
        ver = self.vlist.version if self.vlist is not None else 0
        if self._kver != ver:
            self._build_kernels()

    # ------------------------------------------------------------------ state
    def set_state(self, state: dict) -> None:
        """Load a state: ``position``, ``velocity``, ``angular_velocity`` (N,3), ``radius`` (N,)
        in the original bead order [SI]; with the remaining keys of :func:`get_state` the
        engine continues bit-identically.  With only the four, the neighbour list is built and
        the contact forces are evaluated (without advancing the tangential springs)."""
        n = self.n
        arrs, full, slot = checked_state(state, n)
        radius = arrs["radius"]
        # the time step follows the actual radii (auto) / is re-checked (user dt)
        if full and "dt" in state:
            dt_saved = float(state["dt"])
        else:
            dt_saved = None
        dt_new = choose_dt(self.cfg, radius)
        if dt_saved is not None:
            self.dt = dt_saved
        elif dt_new != self.dt:
            if self.step:
                log.warning("time step changed from %.4g s to %.4g s by the radii of the new state", self.dt, dt_new)
            self.dt = dt_new
        arrs["position"] = arrs["position"].copy()
        self._check_inside(arrs["position"], radius, full)   # (wraps z on a periodic axis)
        np_real = np.float32 if self.cfg.precision == "f32" else np.float64
        self.orig.from_numpy(slot.astype(np.int32))
        self.pos.from_numpy(arrs["position"][slot].astype(np_real))
        self.vel.from_numpy(arrs["velocity"][slot].astype(np_real))
        self.angv.from_numpy(arrs["angular_velocity"][slot].astype(np_real))
        self.rad.from_numpy(radius[slot].astype(np_real))
        self._setup_neighbors(radius)
        self._ensure_kernels()
        self.rebuild_flag[None] = 0
        self.bad_bead[None] = n
        self.nonfinite[None] = n
        if full:
            nbr_index = np.asarray(state["nbr_index"]).astype(np.int32)
            nbr_hist = np.asarray(state["nbr_history"]).astype(np.float32)
            if self.pair_contacts:
                cap = nbr_index.shape[1]
                if cap > self.vlist.cap or (cap < self.vlist.cap and self.cfg.initial.kind == "monolayer"):
                    # longer saved rows: grow; shorter ones of a monolayer run: keep their
                    # length (the saving of ``_shrink_rows_for_monolayer`` survives a resume)
                    self.vlist.ncnt.fill(0)        # (rows are overwritten below)
                    self.vlist.resize(cap)
                    self._ensure_kernels()
                elif cap < self.vlist.cap:         # shorter: pad (slots beyond the count are unused)
                    pad = self.vlist.cap - cap
                    nbr_index = np.pad(nbr_index, ((0, 0), (0, pad)))
                    nbr_hist = np.pad(nbr_hist, ((0, 0), (0, pad), (0, 0)))
            self.force.from_numpy(np.asarray(state["force"]).astype(np_real))
            self.torque.from_numpy(np.asarray(state["torque"]).astype(np_real))
            self.hwall.from_numpy(np.asarray(state["wall_history"]).astype(np_real))
            self.hplug.from_numpy(np.asarray(state["plug_history"]).astype(np_real))
            if self.pair_contacts:
                self.vlist.ncnt.from_numpy(np.asarray(state["nbr_count"]).astype(np.int32))
                self.vlist.nbr.from_numpy(nbr_index)
                self.vlist.hist.from_numpy(nbr_hist)
                self.vlist.xref.from_numpy(np.asarray(state["x_ref"]).astype(np.float32))
                self.vlist.rowdone.fill(0)
                self.vlist.rebuilds = int(state["rebuilds"])
                self.vlist.build_cells()
            self.step = int(state["step"])
            self.last_omega_fluid = float(state["last_omega_fluid"])
            self.frame_angle = float(state.get("frame_angle", 0.0))
            self.rebuild_flag[None] = int(state.get("rebuild_flag", 0))
        else:
            self.hwall.fill(0.0)
            self.hplug.fill(0.0)
            if self.pair_contacts:
                self.vlist.clear_history()
                self.vlist.rebuilds = 0
                self.vlist.rebuild(fresh=True, sort=True, bead_fields=self._bead_fields())
                self._shrink_rows_for_monolayer(arrs["position"], radius)
                self._ensure_kernels()   # the rows may have grown/shrunk: kernels follow the new fields
            omw = 2.0 * math.pi * self.cfg.rotation.frequency
            self.vpred.from_numpy(self.vel.to_numpy().astype(np.float32))
            self.wpred.from_numpy(self.angv.to_numpy().astype(np.float32))
            self._k_forces(omw, self.dt, 0, 0)
            self.step = 0
            self.last_omega_fluid = math.nan
            self.frame_angle = 0.0
        self._have_state = True

    def _is_monolayer(self, x, r) -> bool:
        """``initial.kind: monolayer`` and every bead centre within one radius of resting on
        the wall (ρ ≥ R − δ − 2r)."""
        if self.cfg.initial.kind != "monolayer":
            return False
        R, delta = self.cfg.tube.radius, self.cfg.tube.roughness
        return bool(np.all(np.hypot(x[:, 0], x[:, 1]) >= R - delta - 2.0 * r))

    def _shrink_rows_for_monolayer(self, x, r):
        """Fewer neighbour slots when the initial state is a wall monolayer (``initial.kind:
        monolayer`` and every bead centre within one radius of its resting position
        ρ = R − δ − r): in one layer on the wall a
        bead has at most 6 neighbours within d + skin (skin < 0.7 d), so the rows get
        max(needed + 2, MONOLAYER_SLOTS) slots instead of ``neighbor.max_neighbors`` (never
        more).  Rows still grow on overflow (``VerletList.rebuild``); the slot count changes
        no arithmetic, only memory (16 B per slot and bead)."""
        vl = self.vlist
        if not self._is_monolayer(x, r):
            return
        new_cap = min(vl.cap, max(int(vl.maxcnt[None]) + 2, MONOLAYER_SLOTS))
        if new_cap < vl.cap:
            vl.resize(new_cap)

    def _check_inside(self, x, r, full: bool = False):
        check_inside(self.cfg, x, r, full)

    def get_state(self) -> dict:
        """The full state as numpy arrays (see :data:`STATE_KEYS`): public arrays in the original
        bead order, internal ones (forces, contact histories, neighbour list) in slot order."""
        self._need_state()
        slot = self.orig.to_numpy().astype(np.int64)
        out = {}
        for key, fld in (("position", self.pos), ("velocity", self.vel), ("angular_velocity", self.angv)):
            a = np.empty((self.n, 3), dtype=np.float64)
            a[slot] = fld.to_numpy().astype(np.float64)
            out[key] = a
        r = np.empty(self.n, dtype=np.float64)
        r[slot] = self.rad.to_numpy().astype(np.float64)
        out["radius"] = r
        out["slot_bead"] = slot
        out["force"] = self.force.to_numpy()
        out["torque"] = self.torque.to_numpy()
        out["wall_history"] = self.hwall.to_numpy()
        out["plug_history"] = self.hplug.to_numpy()
        if self.pair_contacts:
            out["nbr_count"] = self.vlist.ncnt.to_numpy()
            out["nbr_index"] = self.vlist.nbr.to_numpy()
            out["nbr_history"] = self.vlist.hist.to_numpy()
            out["x_ref"] = self.vlist.xref.to_numpy()
        else:
            out["nbr_count"] = np.zeros(self.n, np.int32)
            out["nbr_index"] = np.zeros((self.n, 0), np.int32)
            out["nbr_history"] = np.zeros((self.n, 0, 3))
            out["x_ref"] = np.zeros((self.n, 3))
        out["rebuilds"] = np.int64(self.vlist.rebuilds if self.vlist is not None else 0)
        out["frame_angle"] = np.float64(self.frame_angle)
        out["rebuild_flag"] = np.int64(self.rebuild_flag[None])
        out["step"] = np.int64(self.step)
        out["last_omega_fluid"] = np.float64(self.last_omega_fluid)
        out["dt"] = np.float64(self.dt)
        return out

    def _need_state(self):
        if not self._have_state:
            raise DemDrumError("the engine has no state yet: call set_state first")

    # ------------------------------------------------------------------ stepping
    def advance(self, omega_wall, omega_fluid, fluid_velocity=None, drag_impulse=None, drag_resistance=None) -> None:
        """Advance len(omega_wall) steps of ``self.dt``; ``omega_wall[s]``, ``omega_fluid[s]``
        [rad/s] are the tube's and the fluid's angular velocities during step s.

        One step (velocity-Verlet-like splitting; F_c the stored contact force/torque):

        1. half kick over dt/2 at x_n: v ← exact solution of m dv/dt = F_c + F_body(x_n) −
           c(x_n)(v − v_f(x_n)) with everything but v frozen (``terms.exponential_kick``;
           F_body = gravity less buoyancy + centrifugal buoyancy [+ added-mass terms]),
           ω_p ← ω_p + T_c dt/(2I), I = 2/5 m r²;
        2. drift x ← x + dt·v (wrapped on a periodic axis); a neighbour rebuild is due when,
           both in the lab frame and in the frame turning with the wall (angle ∫ω_wall dt since
           the last build), some bead moved more than half the skin — a co-rotating monolayer
           then keeps its list for as long as its beads keep their neighbours;
        3. rebuild the neighbour list if flagged (history transferred by partner id);
        4. contact forces/torques at x_{n+1} with the half-step velocities (bead–bead, wall,
           end plugs; the tangential springs advance by v_tr·dt), wall velocity ω_wall ẑ × x_c;
        5. half kick over dt/2 at x_{n+1} with the new contact forces.

        With drag off this is velocity Verlet (second order, symplectic for conservative
        forces); with drag, Strang splitting of the exactly integrated linear drag and the
        drift (second order).  The angular acceleration ω̇_f entering the added-mass term is
        (ω_f[s] − ω_f[s−1])/dt.  No host–device copies of bead data happen inside the loop;
        per step the host reads one integer (the rebuild flag).

        The fluid seam (``fluid_velocity``, ``drag_impulse``, ``drag_resistance``:
        :mod:`dem_drum.dem.api`) is compiled only when ``fluid.model`` is not ``rigid``; the
        arrays are copied to and from the device once per call."""
        import taichi as ti  # noqa: F401

        self._need_state()
        ow, of = checked_omegas(omega_wall, omega_fluid)
        if ow.size == 0:
            return
        u, j, b = checked_exchange(self.n, fluid_velocity, drag_impulse, drag_resistance)
        if not self.coupled and (u is not None or j is not None or b is not None):
            from ..config import ConfigError

            raise ConfigError("fluid.model", "the Taichi engine compiles the fluid seam only for a fluid that is "
                                             "not rigid: fluid_velocity/drag_impulse/drag_resistance need fluid.model other "
                                             "than rigid")
        self._ensure_kernels()
        if self.coupled:
            ua = np.zeros((self.n, 3)) if u is None else u
            self.ufluid.from_numpy(ua.astype(np.float32 if self.cfg.precision == "f32" else np.float64))
            self.jdrag.fill(0.0)
            if b is None:
                self.bresist.fill(0.0)
            else:
                self.bresist.from_numpy(b.astype(np.float32 if self.cfg.precision == "f32" else np.float64))
        dt = self.dt
        h2 = 0.5 * dt
        prev = of[0] if not math.isfinite(self.last_omega_fluid) else self.last_omega_fluid
        alpha = np.diff(np.concatenate(([prev], of))) / dt
        if self._k_steps is not None:
            self._k_steps(ow, of, alpha, ow.size, h2, dt, self.step)
            self.step += ow.size
            if self.debug:
                b = int(self.bad_bead[None])
                if b < self.n:
                    self.step = int(self.bad_step[None])
                    self._raise_left(b)
        else:
            self._advance_loop(ow, of, alpha)
        self.last_omega_fluid = float(of[-1])
        if self.coupled and j is not None:
            j += self.jdrag.to_numpy()
        self.check_finite()

    def _advance_loop(self, ow, of, alpha):
        dt = self.dt
        h2 = 0.5 * dt
        ow_l, of_l, al_l = ow.tolist(), of.tolist(), alpha.tolist()
        flag = self.rebuild_flag
        vl = self.vlist if self.pair_contacts else None
        debug = self.debug
        nsteps = len(ow_l)
        for s in range(nsteps):
            self.frame_angle += ow_l[s] * dt
            cth, sth = math.cos(self.frame_angle), math.sin(self.frame_angle)
            if s == 0:
                self._k_kick_drift(h2, dt, of_l[0], al_l[0], cth, sth)
            else:
                self._k_kkd(h2, dt, of_l[s - 1], al_l[s - 1], of_l[s], al_l[s], cth, sth)
            if debug:
                b = int(self.bad_bead[None])
                if b < self.n:
                    self.step += 1
                    self._raise_left(b)
            if vl is not None and flag[None] == 3:
                flag[None] = 0
                self.frame_angle = 0.0
                vl.rebuild(sort=self._sort_due(), bead_fields=self._bead_fields())
                if vl.version != self._kver:
                    self._build_kernels()
            self._k_forces(ow_l[s], dt, 1, 0)
            self.step += 1
        self._k_kick(h2, of_l[-1], al_l[-1])

    def _bead_fields(self):
        """Per-bead fields that follow a bead when the arrays are re-sorted."""
        return [self.pos, self.vel, self.angv, self.force, self.torque, self.hwall, self.hplug,
                self.vpred, self.wpred, self.rad, self.orig]

    def _sort_due(self) -> bool:
        return self.vlist.rebuilds % self.cfg.neighbor.sort_every == 0

    def _raise_left(self, slot):
        raise left_tube_error(int(self.orig[slot]), self.step, self.pos[slot])

    def check_finite(self) -> None:
        """Raise UnstableError if any position/velocity/angular velocity is non-finite."""
        self._need_state()
        self.nonfinite[None] = self.n
        self._k_finite()
        b = int(self.nonfinite[None])
        if b < self.n:
            raise nonfinite_error(int(self.orig[b]), self.step)

    # ------------------------------------------------------------------ output
    def positions(self) -> np.ndarray:
        """(N, 3) positions [m], float64, original bead order."""
        self._need_state()
        slot = self.orig.to_numpy().astype(np.int64)
        a = np.empty((self.n, 3), dtype=np.float64)
        a[slot] = self.pos.to_numpy().astype(np.float64)
        return a

    def observables(self, omega_wall: Optional[float] = None) -> dict:
        """kinetic_energy (translational + rotational) [J], translational_energy [J],
        max_overlap (bead–bead or bead–wall/plug) [m], contact_count (bead–bead contacts),
        wall_contact_count, mean_wall_gap ⟨R − |x_⊥| − r⟩ [m]."""
        self._need_state()
        self._ensure_kernels()
        self.obs_overlap[None] = 0.0
        self.obs_contacts[None] = 0
        self._k_forces(0.0 if omega_wall is None else float(omega_wall), 0.0, 0, 1)
        return observables_of(self.cfg, self.pos.to_numpy().astype(np.float64), self.vel.to_numpy().astype(np.float64),
                              self.angv.to_numpy().astype(np.float64), self.rad.to_numpy().astype(np.float64),
                              float(self.obs_overlap[None]),
                              int(self.obs_contacts[None]) // 2)     # each pair is in both rows

    # ------------------------------------------------------------------ info
    def bytes_per_bead(self) -> float:
        """Device memory per bead [bytes]: position, velocity, spin, force, torque, wall spring
        (6 real 3-vectors), the predicted dashpot velocities (2 f32 3-vectors), plug springs
        (closed tube: 2), radius, slot map; plus the neighbour rows and cells/N."""
        rb = 4 if self.cfg.precision == "f32" else 8
        per = 6 * 3 * rb + 2 * 3 * 4 + (1 if self.periodic else 2) * 3 * rb + rb + 4
        if self.vlist is not None:
            per += self.vlist.bytes_per_bead()
        return per

    def close(self) -> None:
        """Free the Taichi fields (the engine is unusable afterwards)."""
        if self.vlist is not None:
            self.vlist.destroy()
        try:
            self._tree.destroy()
        except Exception:  # pragma: no cover
            pass
