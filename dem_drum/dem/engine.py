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

#: in debug mode a bead counts as having left the tube when |x_⊥| + r > R + DEBUG_TOL·r
DEBUG_TOL = 0.2
#: loops over fewer beads than this run serially (a parallel launch costs ~50 µs on 2 busy cores)
SERIAL_BELOW = 1024
#: without bead–bead contacts and up to this many beads, ``advance`` runs all steps in one launch
MULTISTEP_MAX = 4096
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
            fb.dense(ti.i, n).place(self.ufluid, self.jdrag)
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
        import taichi as ti

        from . import laws, terms

        fm = self.model
        p = fm.contact
        n, real = self.n, self.real
        pos, vel, angv, force, torque = self.pos, self.vel, self.angv, self.force, self.torque
        rad, hwall, hplug, orig = self.rad, self.hwall, self.hplug, self.orig
        obs_overlap, obs_contacts = self.obs_overlap, self.obs_contacts
        rebuild_flag, bad_bead, nonfinite = self.rebuild_flag, self.bad_bead, self.nonfinite
        PAIRS = self.pair_contacts
        HALF = self.half_list
        CC_PER_PAIR = 2 if HALF else 1     # a listed contact counts for both beads
        PERIODIC = self.periodic
        HERTZ = p.model == "hertz"
        DRAG, BRENNER = fm.drag, fm.brenner
        GRAV, CB = fm.gravity, fm.centrifugal_buoyancy
        SN, AM = fm.schiller_naumann, fm.added_mass
        COUPLED = self.coupled
        ufluid = self.ufluid if COUPLED else None
        jdrag = self.jdrag if COUPLED else None
        DEBUG = self.debug
        R = fm.tube_radius
        DELTA = fm.roughness
        RC = R - DELTA                       # contact surface of the wall
        L = fm.tube_length
        HALF_L = 0.5 * L
        RHO_P, RHO_F = fm.bead_density, fm.fluid_density
        ETA, G = fm.viscosity, fm.gravity_acceleration
        CM = fm.added_mass_coefficient
        KN, KT = p.kn, p.kt
        GN, GT, GNW, GTW = p.gamma_n, p.gamma_t, p.gamma_n_wall, p.gamma_t_wall
        MU, MUW = p.mu, p.mu_wall
        ES, GS, ZETA = p.e_star, p.g_star, p.zeta
        ZETAW = fm.zeta_wall                 # Hertz wall damping: ζ (same e) or √2·ζ as LAMMPS
        TOL = DEBUG_TOL
        PRED = fm.predicted_damping
        WALL_SPRING = fm.wall_tangential_spring
        vpred, wpred = self.vpred, self.wpred
        SER = n < SERIAL_BELOW
        MULTI = (not PAIRS) and n <= MULTISTEP_MAX
        bad_step = self.bad_step
        if BRENNER:
            from ..brenner import brenner_factor_ti
        else:
            brenner_factor_ti = None
        if PAIRS:
            vl = self.vlist
            nbr, hist, ncnt, xref = vl.nbr, vl.hist, vl.ncnt, vl.xref
            half_skin2 = (0.5 * vl.skin) ** 2
        else:
            nbr = hist = ncnt = xref = None
            half_skin2 = 0.0

        @ti.func
        def mass_of(r):
            return RHO_P * terms.bead_volume(r)

        @ti.func
        def normal_and_tangential(ov, vn, vtr, vtr_d, n_, xi, meff, rstar, gn, gt, mu, zeta, h, upd,
                                  wall: ti.template()):
            """One contact: (normal force scalar, tangential force, new history).  ``wall``
            (compile-time): a bead–wall/plug contact, whose spring is dropped when
            ``contact.wall_tangential_spring`` is false."""
            fn = ov * 0.0
            kt = ov * 0.0
            ct = ov * 0.0
            if ti.static(HERTZ):
                fn, sn = laws.hertz_normal(ov, vn, ES, rstar, meff, zeta)
                kt = laws.hertz_tangential_stiffness(ov, GS, rstar)
                ct = laws.hertz_damping(kt, meff, zeta)
            else:
                fn = laws.hooke_normal(ov, vn, KN, meff * gn)
                kt = KT + ov * 0.0
                ct = meff * gt
            if ti.static(wall and not WALL_SPRING):
                kt = kt * 0.0
            fs, xn = laws.tangential_history(xi, vtr, vtr_d, n_, kt, ct, mu * ti.abs(fn), h, upd)
            if ti.static(wall and not WALL_SPRING):
                xn = xn * 0.0
            return fn, fs, xn

        @ti.func
        def boundary_law(n_, vw, ov, hist, v, w, vp, wp, r, m, h, upd):
            """The contact of bead (v, ω, r, m) with a surface (normal n_ into the bead, moving at
            vw, overlap ov, spring hist): the wall and the plugs share it (as nb_kernels'
            ``_boundary_law``).  Returns the force, the torque and the new spring."""
            vn, vtr = laws.contact_velocity(n_, v - vw, r * w)
            vtr_d = vtr
            if ti.static(PRED):
                vn, vtr_d = laws.contact_velocity(n_, vp - vw, r * wp)
            fn, fs, xn = normal_and_tangential(ov, vn, vtr, vtr_d, n_, hist, m, r, GNW, GTW, MUW, ZETAW, h, upd, True)
            return fn * n_ + fs, -r * n_.cross(fs), xn

        @ti.func
        def wall_contact(i, x, v, w, vp, wp, r, m, omw, h, upd):
            """Cylinder wall (contact surface at R − δ, rotating with ω_wall) on bead i."""
            f = ti.Vector([0.0, 0.0, 0.0], dt=real)
            t = ti.Vector([0.0, 0.0, 0.0], dt=real)
            rho = ti.sqrt(x[0] * x[0] + x[1] * x[1])
            ov = r + rho - RC
            if ov > 0.0 and rho > 0.0:
                n_ = ti.Vector([-x[0] / rho, -x[1] / rho, 0.0], dt=real)
                s = RC / rho
                vw = ti.Vector([-omw * x[1] * s, omw * x[0] * s, 0.0], dt=real)
                f, t, xn = boundary_law(n_, vw, ov, hwall[i], v, w, vp, wp, r, m, h, upd)
                if upd:
                    hwall[i] = xn
            elif upd:
                hwall[i] = ti.Vector([0.0, 0.0, 0.0], dt=real)
            return f, t, ov

        @ti.func
        def plug_contact(i, side: ti.template(), x, v, w, vp, wp, r, m, omw, h, upd):
            """End plug z = 0 (side 0, normal +z) or z = L (side 1, normal −z), rotating with the tube."""
            f = ti.Vector([0.0, 0.0, 0.0], dt=real)
            t = ti.Vector([0.0, 0.0, 0.0], dt=real)
            sgn = ti.static(1.0 - 2.0 * side)
            ov = r - x[2]
            if ti.static(side == 1):
                ov = x[2] + r - L
            if ov > 0.0:
                n_ = ti.Vector([0.0, 0.0, sgn], dt=real)
                vw = ti.Vector([-omw * x[1], omw * x[0], 0.0], dt=real)
                f, t, xn = boundary_law(n_, vw, ov, hplug[i, side], v, w, vp, wp, r, m, h, upd)
                if upd:
                    hplug[i, side] = xn
            elif upd:
                hplug[i, side] = ti.Vector([0.0, 0.0, 0.0], dt=real)
            return f, t, ov

        @ti.func
        def pair_delta(xi, xj):
            d = xi - xj
            if ti.static(PERIODIC):
                if d[2] > HALF_L:
                    d[2] -= L
                elif d[2] < -HALF_L:
                    d[2] += L
            return d

        @ti.func
        def contact_forces(i, omw, h, upd, observe):
            x, v, w, r = pos[i], vel[i], angv[i], rad[i]
            vp, wp = v, w
            if ti.static(PRED):
                vp, wp = ti.cast(vpred[i], real), ti.cast(wpred[i], real)
            m = mass_of(r)
            f = ti.Vector([0.0, 0.0, 0.0], dt=real)
            t = ti.Vector([0.0, 0.0, 0.0], dt=real)
            omax = -r
            cc = 0
            if ti.static(PAIRS):
                for k in range(ncnt[i]):
                    j = nbr[i, k]
                    d = pair_delta(x, pos[j])
                    rj = rad[j]
                    rsum = r + rj
                    r2 = d.dot(d)
                    if r2 < rsum * rsum:
                        dist = ti.sqrt(r2)
                        n_ = d * (1.0 / dist)
                        ov = rsum - dist
                        omax = ti.max(omax, ov)
                        cc += CC_PER_PAIR
                        if not observe:
                            mj = mass_of(rj)
                            meff = m * mj / (m + mj)
                            vn, vtr = laws.contact_velocity(n_, v - vel[j], r * w + rj * angv[j])
                            vtr_d = vtr
                            if ti.static(PRED):
                                vn, vtr_d = laws.contact_velocity(n_, vp - ti.cast(vpred[j], real),
                                                                  r * wp + rj * ti.cast(wpred[j], real))
                            fn, fs, xn = normal_and_tangential(ov, vn, vtr, vtr_d, n_, ti.cast(hist[i, k], real),
                                                               meff, r * rj / rsum,
                                                               GN, GT, MU, ZETA, h, upd, False)
                            if upd:
                                hist[i, k] = ti.cast(xn, ti.f32)
                            f += fn * n_ + fs
                            t += -r * n_.cross(fs)
                            if ti.static(HALF):
                                # the partner's share (its row does not hold this pair)
                                ti.atomic_sub(force[j], fn * n_ + fs)
                                ti.atomic_add(torque[j], -rj * n_.cross(fs))
                    elif upd and not observe:
                        # a separated pair forgets its spring (written only when non-zero:
                        # most listed pairs of a loose scene never touch)
                        hs = hist[i, k]
                        if hs[0] != 0.0 or hs[1] != 0.0 or hs[2] != 0.0:
                            hist[i, k] = ti.Vector([0.0, 0.0, 0.0], dt=ti.f32)
            upd_w = upd and not observe
            fw, tw, ow = wall_contact(i, x, v, w, vp, wp, r, m, omw, h, upd_w)
            f += fw
            t += tw
            omax = ti.max(omax, ow)
            if ti.static(not PERIODIC):
                for side in ti.static(range(2)):
                    fp, tp, op = plug_contact(i, side, x, v, w, vp, wp, r, m, omw, h, upd_w)
                    f += fp
                    t += tp
                    omax = ti.max(omax, op)
            return f, t, omax, cc

        @ti.func
        def force_one(i, omw, h):
            f, t, omax, cc = contact_forces(i, omw, h, True, False)
            force[i] = f
            torque[i] = t

        @ti.kernel
        def k_forces(omw: real, h: real, upd: ti.i32, observe: ti.i32):
            """Contact forces/torques (``observe`` = 0) or, with ``observe`` = 1, only the
            per-bead largest overlap and contact count (nothing else is written)."""
            ti.loop_config(serialize=SER)
            for i in range(n):
                f, t, omax, cc = contact_forces(i, omw, h, upd != 0 and observe == 0, observe != 0)
                if observe == 0:
                    if ti.static(HALF):     # partners add into force[i] concurrently
                        ti.atomic_add(force[i], f)
                        ti.atomic_add(torque[i], t)
                    else:
                        force[i] = f
                        torque[i] = t
                else:
                    ti.atomic_max(obs_overlap[None], omax)
                    ti.atomic_add(obs_contacts[None], cc)

        @ti.func
        def drag_setup(i, h2):
            """Position-dependent part of the half kick: c = 6πηrλ(x) (seed eq. 5, λ Brenner's
            factor) and ome = 1 − e^{−h2·c/m*}.  Both half kicks between two drifts are at the
            same x, so the fused kernel evaluates this once per bead (the log/series of λ and
            the exponential are ~15 % of a monolayer step); every kernel uses this same
            function, so chunked and unchunked advancing stay bit-identical."""
            x, r = pos[i], rad[i]
            vol = terms.bead_volume(r)
            minert = RHO_P * vol
            if ti.static(AM):
                minert = minert + CM * RHO_F * vol
            c = 1.0 + r * 0.0
            ome = r * 0.0
            if ti.static(DRAG):
                lam = 1.0 + r * 0.0
                if ti.static(BRENNER):
                    lam = brenner_factor_ti(terms.wall_gap(x, r, R, DELTA), r)
                c = terms.stokes_drag_coefficient(r, ETA, lam)
                if ti.static(not SN):
                    ome = terms.one_minus_exp(h2 * c / minert)
            return c, ome

        @ti.func
        def kick(i, h2, omf, alf, c0, ome0):
            """Half kick over h2: translational with drag integrated exactly
            (``terms.exponential_kick`` with c0, ome0 from ``drag_setup`` at this x),
            rotational explicit."""
            x, v, r = pos[i], vel[i], rad[i]
            vol = terms.bead_volume(r)
            m = RHO_P * vol
            minert = m
            if ti.static(AM):
                minert = m + CM * RHO_F * vol
            fb = force[i]
            if ti.static(GRAV):
                fb += terms.gravity_buoyancy(vol, RHO_P, RHO_F, G)
            if ti.static(CB):
                fb += terms.centrifugal_buoyancy(x, vol, RHO_F, omf)
            if ti.static(AM):
                fb += terms.added_mass_force(x, vol, RHO_F, omf, alf, CM)
            if ti.static(DRAG):
                vf = terms.fluid_velocity(x, omf)
                if ti.static(COUPLED):
                    vf += ufluid[orig[i]]
                c, ome = c0, ome0
                if ti.static(SN):
                    re = 2.0 * r * RHO_F * (v - vf).norm() / ETA
                    c = c0 * terms.schiller_naumann(re)
                    ome = terms.one_minus_exp(h2 * c / minert)
                vn = terms.exponential_kick_factor(v, vf, fb, c, ome)
                vel[i] = vn
                if ti.static(COUPLED):
                    # the drag impulse of this half kick, m*(v(h2) − v(0)) − F h2 (api.py)
                    jdrag[orig[i]] += ti.cast(minert * (vn - v) - fb * h2, ti.f64)
            else:
                vel[i] = v + fb * (h2 / minert)
            angv[i] += torque[i] * (h2 / (0.4 * m * r * r))

        @ti.func
        def predict(i, v0, w0):
            """Dashpot velocities at the end of the step: v_{n+1} ≈ 2 v_{n+1/2} − v_n."""
            if ti.static(PRED):
                vpred[i] = ti.cast(2.0 * vel[i] - v0, ti.f32)
                wpred[i] = ti.cast(2.0 * angv[i] - w0, ti.f32)

        @ti.func
        def drift(i, h, cth, sth):
            x = pos[i] + h * vel[i]
            if ti.static(PERIODIC):
                x[2] -= L * ti.floor(x[2] / L)
                if x[2] >= L:  # rounding of x − L·floor(x/L) for x just below 0
                    x[2] -= L
            pos[i] = x
            if ti.static(PAIRS):
                # skin test in two rigid frames: the lab (bit 1) and the frame turning with the
                # wall by the angle θ since the last build (bit 2); the list stays valid while
                # every bead moved less than skin/2 in either one of them
                xr = ti.cast(xref[i], real)
                d = pair_delta(x, xr)
                bits = 0
                if d.dot(d) > half_skin2:
                    bits = 1
                xrr = ti.Vector([cth * xr[0] - sth * xr[1], sth * xr[0] + cth * xr[1], xr[2]], dt=real)
                d2 = pair_delta(x, xrr)
                if d2.dot(d2) > half_skin2:
                    bits |= 2
                if bits != 0:
                    ti.atomic_or(rebuild_flag[None], bits)
            if ti.static(DEBUG):
                rho = ti.sqrt(x[0] * x[0] + x[1] * x[1])
                out = rho + rad[i] > R + TOL * rad[i]
                if ti.static(not PERIODIC):
                    out = out or x[2] < 0.0 or x[2] > L
                if out:
                    ti.atomic_min(bad_bead[None], i)

        @ti.kernel
        def k_kick_drift(h2: real, h: real, omf: real, alf: real, cth: real, sth: real):
            ti.loop_config(serialize=SER)
            for i in range(n):
                v0, w0 = vel[i], angv[i]
                c, ome = drag_setup(i, h2)
                kick(i, h2, omf, alf, c, ome)
                predict(i, v0, w0)
                drift(i, h, cth, sth)

        @ti.kernel
        def k_kick_kick_drift(h2: real, h: real, omf0: real, alf0: real, omf: real, alf: real, cth: real, sth: real):
            """Second half kick of step s fused with the first half kick + drift of step s+1
            (per-bead work only, so the arithmetic is exactly that of the unfused kernels)."""
            ti.loop_config(serialize=SER)
            for i in range(n):
                v0, w0 = vel[i], angv[i]
                c, ome = drag_setup(i, h2)      # once: both half kicks are at x_{n+1}
                for q in range(2):
                    if q == 1:
                        v0, w0 = vel[i], angv[i]
                    kick(i, h2, omf0 if q == 0 else omf, alf0 if q == 0 else alf, c, ome)
                predict(i, v0, w0)
                drift(i, h, cth, sth)

        @ti.kernel
        def k_kick(h2: real, omf: real, alf: real):
            ti.loop_config(serialize=SER)
            for i in range(n):
                c, ome = drag_setup(i, h2)
                kick(i, h2, omf, alf, c, ome)

        @ti.kernel
        def k_steps(ow: ti.types.ndarray(dtype=ti.f64, ndim=1), of: ti.types.ndarray(dtype=ti.f64, ndim=1),
                    al: ti.types.ndarray(dtype=ti.f64, ndim=1), nsteps: ti.i32, h2: real, h: real, step0: ti.i32):
            """All steps in one launch (scenes without bead–bead contacts and few beads)."""
            ti.loop_config(serialize=True)
            for s in range(nsteps):
                if bad_bead[None] >= n:
                    omf = ti.cast(of[s], real)
                    alf = ti.cast(al[s], real)
                    for i in range(n):
                        v0, w0 = vel[i], angv[i]
                        c, ome = drag_setup(i, h2)
                        kick(i, h2, omf, alf, c, ome)
                        predict(i, v0, w0)
                        drift(i, h, 1.0, 0.0)
                    if bad_bead[None] < n:
                        bad_step[None] = step0 + s + 1
                    for i in range(n):
                        force_one(i, ti.cast(ow[s], real), h)
                    for i in range(n):
                        c, ome = drag_setup(i, h2)
                        kick(i, h2, omf, alf, c, ome)

        @ti.kernel
        def k_zero_forces():
            for i in range(n):
                force[i] = ti.Vector([0.0, 0.0, 0.0], dt=real)
                torque[i] = ti.Vector([0.0, 0.0, 0.0], dt=real)

        @ti.kernel
        def k_finite():
            for i in range(n):
                s = pos[i].sum() + vel[i].sum() + angv[i].sum()
                if ti.math.isnan(s) or ti.math.isinf(s):
                    ti.atomic_min(nonfinite[None], i)

        if HALF:
            def forces_half(omw, h, upd, observe):
                if not observe:
                    k_zero_forces()
                k_forces(omw, h, upd, observe)
            self._k_forces = forces_half
        else:
            self._k_forces = k_forces
        self._k_kick_drift, self._k_kick, self._k_finite = k_kick_drift, k_kick, k_finite
        self._k_kkd, self._k_steps = k_kick_kick_drift, (k_steps if MULTI else None)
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
    def advance(self, omega_wall, omega_fluid, fluid_velocity=None, drag_impulse=None) -> None:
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

        The fluid seam (``fluid_velocity``, ``drag_impulse``: :mod:`dem_drum.dem.api`) is
        compiled only when ``fluid.model`` is not ``rigid``; the two arrays are copied to and from
        the device once per call."""
        import taichi as ti  # noqa: F401

        self._need_state()
        ow, of = checked_omegas(omega_wall, omega_fluid)
        if ow.size == 0:
            return
        u, j = checked_exchange(self.n, fluid_velocity, drag_impulse)
        if not self.coupled and (u is not None or j is not None):
            from ..config import ConfigError

            raise ConfigError("fluid.model", "the Taichi engine compiles the fluid seam only for a fluid that is "
                                             "not rigid: fluid_velocity/drag_impulse need fluid.model other than rigid")
        self._ensure_kernels()
        if self.coupled:
            ua = np.zeros((self.n, 3)) if u is None else u
            self.ufluid.from_numpy(ua.astype(np.float32 if self.cfg.precision == "f32" else np.float64))
            self.jdrag.fill(0.0)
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
