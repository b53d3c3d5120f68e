"""The kernels of the Taichi engine (:class:`dem_drum.dem.engine.Engine`), built for one
engine by :func:`build_kernels`: the compile-time constants of its config and fields
(:func:`kernel_constants`: the ``ti.static`` flags, the parameters, the fields the kernels
close over), then the contact functions and force kernel, the per-bead motion functions, and
the step kernels, each builder closing over the constants it names.  Rebuilt whenever the
neighbour list's fields change (``Engine._ensure_kernels``)."""

from types import SimpleNamespace

#: in debug mode a bead counts as having left the tube when |x_⊥| + r > R + DEBUG_TOL·r
DEBUG_TOL = 0.2
#: loops over fewer beads than this run serially (a parallel launch costs ~50 µs on 2 busy cores)
SERIAL_BELOW = 1024
#: without bead–bead contacts and up to this many beads, ``advance`` runs all steps in one launch
MULTISTEP_MAX = 4096


def kernel_constants(eng) -> SimpleNamespace:
    """What the kernels of engine ``eng`` close over: its fields, the flags of its force model
    (compile-time, ``ti.static``) and the parameters of its laws."""
    fm = eng.model
    p = fm.contact
    n, real = eng.n, eng.real
    pos, vel, angv, force, torque = eng.pos, eng.vel, eng.angv, eng.force, eng.torque
    rad, hwall, hplug, orig = eng.rad, eng.hwall, eng.hplug, eng.orig
    obs_overlap, obs_contacts = eng.obs_overlap, eng.obs_contacts
    rebuild_flag, bad_bead, nonfinite = eng.rebuild_flag, eng.bad_bead, eng.nonfinite
    PAIRS = eng.pair_contacts
    HALF = eng.half_list
    CC_PER_PAIR = 2 if HALF else 1     # a listed contact counts for both beads
    PERIODIC = eng.periodic
    HERTZ = p.model == "hertz"
    CLAMP = p.model == "hooke_clamped"
    DRAG, BRENNER = fm.drag, fm.brenner
    GRAV, CB = fm.gravity, fm.centrifugal_buoyancy
    SN, AM = fm.schiller_naumann, fm.added_mass
    COUPLED = eng.coupled
    ufluid = eng.ufluid if COUPLED else None
    jdrag = eng.jdrag if COUPLED else None
    bresist = eng.bresist if COUPLED else None
    DEBUG = eng.debug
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
    vpred, wpred = eng.vpred, eng.wpred
    SER = n < SERIAL_BELOW
    MULTI = (not PAIRS) and n <= MULTISTEP_MAX
    bad_step = eng.bad_step
    if BRENNER:
        from ..brenner import brenner_factor_ti
    else:
        brenner_factor_ti = None
    if PAIRS:
        vl = eng.vlist
        nbr, hist, ncnt, xref = vl.nbr, vl.hist, vl.ncnt, vl.xref
        half_skin2 = (0.5 * vl.skin) ** 2
    else:
        nbr = hist = ncnt = xref = None
        half_skin2 = 0.0
    return SimpleNamespace(**{k: v for k, v in locals().items() if k != "eng"})


def contact_functions(cst):
    """The contact functions (pairs, wall, plugs) and the force kernel ``k_forces`` for the
    compile-time constants ``cst`` (:func:`kernel_constants`)."""
    import taichi as ti

    from . import laws, terms

    (CC_PER_PAIR, CLAMP, ES, GN, GNW, GS, GT, GTW, HALF,
     HALF_L, HERTZ, KN, KT, L, MU, MUW, PAIRS,
     PERIODIC, PRED, RC, RHO_P, SER, WALL_SPRING, ZETA, ZETAW,
     angv, force, hist, hplug, hwall, n, nbr, ncnt,
     obs_contacts, obs_overlap, pos, rad, real, torque, vel, vpred,
     wpred) = (
        cst.CC_PER_PAIR, cst.CLAMP, cst.ES, cst.GN, cst.GNW, cst.GS, cst.GT, cst.GTW, cst.HALF,
        cst.HALF_L, cst.HERTZ, cst.KN, cst.KT, cst.L, cst.MU, cst.MUW, cst.PAIRS,
        cst.PERIODIC, cst.PRED, cst.RC, cst.RHO_P, cst.SER, cst.WALL_SPRING, cst.ZETA, cst.ZETAW,
        cst.angv, cst.force, cst.hist, cst.hplug, cst.hwall, cst.n, cst.nbr, cst.ncnt,
        cst.obs_contacts, cst.obs_overlap, cst.pos, cst.rad, cst.real, cst.torque, cst.vel, cst.vpred,
        cst.wpred)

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
        elif ti.static(CLAMP):
            fn = laws.hooke_clamped_normal(ov, vn, KN, meff * gn)
            kt = KT + ov * 0.0
            ct = meff * gt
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

    return SimpleNamespace(pair_delta=pair_delta, force_one=force_one, k_forces=k_forces)


def motion_functions(cst, contact):
    """The per-bead motion functions: drag factors, half kick, predicted dashpot velocities,
    drift with the skin test (``contact.pair_delta``) and the debug check."""
    import taichi as ti

    from . import terms

    (AM, BRENNER, CB, CM, COUPLED, DEBUG, DELTA, DRAG, bresist,
     ETA, G, GRAV, L, PAIRS, PERIODIC, PRED, R,
     RHO_F, RHO_P, SN, TOL, angv, bad_bead, brenner_factor_ti, force,
     half_skin2, jdrag, orig, pos, rad, real, rebuild_flag, torque,
     ufluid, vel, vpred, wpred, xref) = (
        cst.AM, cst.BRENNER, cst.CB, cst.CM, cst.COUPLED, cst.DEBUG, cst.DELTA, cst.DRAG, cst.bresist,
        cst.ETA, cst.G, cst.GRAV, cst.L, cst.PAIRS, cst.PERIODIC, cst.PRED, cst.R,
        cst.RHO_F, cst.RHO_P, cst.SN, cst.TOL, cst.angv, cst.bad_bead, cst.brenner_factor_ti, cst.force,
        cst.half_skin2, cst.jdrag, cst.orig, cst.pos, cst.rad, cst.real, cst.rebuild_flag, cst.torque,
        cst.ufluid, cst.vel, cst.vpred, cst.wpred, cst.xref)
    pair_delta = contact.pair_delta

    @ti.func
    def drag_setup(i, h2):
        """Position-dependent part of the half kick: c = 6πηr(λ(x) + β) (seed eq. 5, λ
        Brenner's factor, β the seam's extra resistance of the bead when coupled, else 0) and
        ome = 1 − e^{−h2·c/m*}.  Both half kicks between two drifts are at the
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
            if ti.static(COUPLED):
                lam += bresist[orig[i]]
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

    return SimpleNamespace(drag_setup=drag_setup, kick=kick, predict=predict, drift=drift)


def step_kernels(cst, contact, motion):
    """The kernels of a step: kick + drift (and the fused second half kick), the last half kick,
    all steps in one launch (no bead–bead contacts, few beads), zeroed forces, the finiteness
    check."""
    import taichi as ti

    (SER, angv, bad_bead, bad_step, force, n, nonfinite, pos,
     real, torque, vel) = (
        cst.SER, cst.angv, cst.bad_bead, cst.bad_step, cst.force, cst.n, cst.nonfinite, cst.pos,
        cst.real, cst.torque, cst.vel)
    drag_setup = motion.drag_setup
    drift = motion.drift
    force_one = contact.force_one
    kick = motion.kick
    predict = motion.predict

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

    return SimpleNamespace(k_kick_drift=k_kick_drift, k_kick_kick_drift=k_kick_kick_drift, k_kick=k_kick,
                           k_steps=k_steps, k_zero_forces=k_zero_forces, k_finite=k_finite)


def build_kernels(eng) -> SimpleNamespace:
    """The kernels of engine ``eng``: ``forces`` (contact forces, zeroed first with the half
    list), ``kick_drift``, ``kick_kick_drift``, ``kick``, ``finite``, ``steps`` (None unless all
    steps can run in one launch)."""
    cst = kernel_constants(eng)
    contact = contact_functions(cst)
    motion = motion_functions(cst, contact)
    k = step_kernels(cst, contact, motion)
    k_forces, k_zero_forces = contact.k_forces, k.k_zero_forces
    if cst.HALF:
        def forces_half(omw, h, upd, observe):
            if not observe:
                k_zero_forces()
            k_forces(omw, h, upd, observe)
        forces = forces_half
    else:
        forces = k_forces
    return SimpleNamespace(forces=forces, kick_drift=k.k_kick_drift, kick_kick_drift=k.k_kick_kick_drift,
                           kick=k.k_kick, finite=k.k_finite, steps=k.k_steps if cst.MULTI else None)
