/* dem_drum: the two hot loops of the numba CPU engine in C, for gcc -O3 -march=native — the
 * contact rows (dem_drum_rows, here) and the kicks + drift (dem_drum_kick_drift, at the end).
 * Built and loaded by dem_drum/dem/ckernel.py.
 *
 * dem_drum_rows: one call computes rows b0 .. b1-1 of the half neighbour list (pairs i < j) and the tube wall /
 * end plugs on those beads: exactly nb_kernels._row, law for law and in the same order of
 * floating-point operations (no FMA contraction, no reassociation: build with
 * -ffp-contract=off and without -ffast-math), so the forces, torques and springs are
 * bit-identical to the numba kernels (tests/test_ckernel.py).  The laws and their equations:
 * dem_drum/dem/laws.py (contacts: Hooke, clamped Hooke or Hertz-Mindlin normal force, LAMMPS gran/hooke/history
 * tangential spring with Coulomb cap) and nb_kernels/laws.py (wall and plugs).  SI units.
 *
 * What is different is the shape of the loop, so that the compiler can use SIMD:
 *   A. (scalar) for a block of whole rows: find the listed pairs that touch (no branch per
 *      pair), pack the touching pairs' inputs (separation, radii, relative velocity, spring)
 *      into arrays, one lane per contact, and zero the row's springs (a separated pair forgets
 *      its spring; C stores the new springs of the touching ones) — no branch per pair: an
 *      unpredictable branch per listed pair cost more than the whole SIMD law;
 *   B. (SIMD)  the pair law on the packed contacts, branch-free (both sides of the Coulomb
 *      test are computed and one is selected: the same values as the branch);
 *   C. (scalar) in the order of the rows and of their entries, add each contact's force and
 *      torque to bead i and to its partner j, store the springs, then the wall and plugs:
 *      every bead's force is summed in the order of the scalar loop.
 * The caller runs chunks of rows in parallel (two colours, nb_kernels.forces_colour); this
 * function is serial and re-entrant (its buffers are on the stack).
 *
 * Arrays: x, v, w, force, torque, hwall (N, 3) float64; vp, wp (N, 3) float32; rad (N,);
 * hplug (N, 2, 3) float64 (not read when periodic); nbr (N, cap) int32; ncnt (N,) int32;
 * hist (N, cap, 3) float32; P, FL the parameter and flag vectors of nb_kernels.
 * Returns 0, or -1 (nothing done) if cap > BLK: the caller then uses the numba rows. */
#include <math.h>
#include <string.h>
#include <stdint.h>
#define FOUR_THIRDS_PI (4.0 / 3.0 * 3.141592653589793)
enum {P_KN, P_KT, P_GN, P_GT, P_GNW, P_GTW, P_MU, P_MUW, P_ZETA, P_ZETAW, P_ES, P_GS,
      P_R, P_DELTA, P_RC, P_L, P_RHOP, P_RHOF, P_ETA, P_G, P_CM, P_HALFSKIN2, P_TOL, P_SKIN};
enum {F_PERIODIC, F_HERTZ, F_DRAG, F_BRENNER, F_GRAV, F_CB, F_SN, F_AM, F_PRED, F_WALLSPRING, F_PAIRS, F_DEBUG,
      F_CROWS, F_UF, F_JD, F_CLAMP, F_BR, F_BTAB};   /* F_BR, F_BTAB: read by the numba drag set-up only (DR) */

static inline double vol(double r) { return FOUR_THIRDS_PI * r * r * r; }

/* the axial separation with the minimum image on a periodic axis (nb_kernels.separation) */
static inline double min_image(double d2, int periodic, double L, double HL) {
    const double e2 = d2 > HL ? d2 - L : (d2 < -HL ? d2 + L : d2);
    return periodic ? e2 : d2;
}

typedef struct { double vn, t0, t1, t2; } cvel;
static inline cvel contact_velocity(double n0, double n1, double n2, double dv0, double dv1, double dv2,
                                    double w0, double w1, double w2) {
    cvel c;
    double vn = n0 * dv0 + n1 * dv1 + n2 * dv2;
    double vt0 = dv0 - vn * n0, vt1 = dv1 - vn * n1, vt2 = dv2 - vn * n2;
    c.vn = vn;
    c.t0 = vt0 - (w1 * n2 - w2 * n1);
    c.t1 = vt1 - (w2 * n0 - w0 * n2);
    c.t2 = vt2 - (w0 * n1 - w1 * n0);
    return c;
}

/* The tangential law, one copy for the pair lanes (law_block) and the wall/plugs (boundary_law):
 * nb_kernels.tangential_history (LAMMPS gran/hooke/history) written branch-free — both sides of
 * the Coulomb test are computed and one is selected, which gives the values of the branches (a
 * rescale only when sliding with a non-zero spring and k_t > 0; a zero force when sliding with a
 * zero spring).  Spring x (in/out), half-step contact velocity u, dashpot velocity e, normal n. */
typedef struct { double x0, x1, x2, f0, f1, f2; } tang_t;
static inline __attribute__((always_inline)) tang_t tangential_law(double x0, double x1, double x2,
        double u0, double u1, double u2, double e0, double e1, double e2, double n0, double n1, double n2,
        double kt, double ct, double fn_max, double dt, int upd) {
    tang_t t;
    if (upd) { x0 = x0 + u0 * dt; x1 = x1 + u1 * dt; x2 = x2 + u2 * dt; }
    const double p2 = x0 * x0 + x1 * x1 + x2 * x2;
    if (upd) {
        const double xn = x0 * n0 + x1 * n1 + x2 * n2;
        x0 = x0 - xn * n0; x1 = x1 - xn * n1; x2 = x2 - xn * n2;
    }
    double f0 = -(kt * x0 + ct * e0), f1 = -(kt * x1 + ct * e1), f2 = -(kt * x2 + ct * e2);
    const double fsm2 = f0 * f0 + f1 * f1 + f2 * f2;
    const int slide = fsm2 > fn_max * fn_max;
    const double fsm = sqrt(fsm2);
    const double s = fn_max / fsm;
    const double a = ct / kt;
    const int resc = slide & (p2 != 0.0) & (kt > 0.0);
    const double y0 = s * (x0 + a * e0) - a * e0;
    const double y1 = s * (x1 + a * e1) - a * e1;
    const double y2 = s * (x2 + a * e2) - a * e2;
    t.x0 = resc ? y0 : x0; t.x1 = resc ? y1 : x1; t.x2 = resc ? y2 : x2;
    const int nz = p2 != 0.0;
    t.f0 = slide ? (nz ? f0 * s : 0.0) : f0;
    t.f1 = slide ? (nz ? f1 * s : 0.0) : f1;
    t.f2 = slide ? (nz ? f2 * s : 0.0) : f2;
    return t;
}

static inline __attribute__((always_inline)) void normal_law(double ov, double vn, double meff, double rstar,
        double gn, double zeta, const double *P, int hertz, int clamp, double *fn, double *kt, double *ct) {
    if (hertz) {
        const double HD = 2.0 * sqrt(5.0 / 6.0);
        double sn = 2.0 * P[P_ES] * sqrt(rstar * ov);
        *fn = (2.0 / 3.0) * sn * ov - HD * zeta * sqrt(sn * meff) * vn;
        *kt = 8.0 * P[P_GS] * sqrt(rstar * ov);
        *ct = HD * zeta * sqrt(*kt * meff);
    } else {
        const double f = P[P_KN] * ov - meff * gn * vn;
        *fn = (clamp && f < 0.0) ? 0.0 : f;              /* hooke_clamped: never attractive */
        *kt = P[P_KT];
        *ct = 0.0;
    }
}

/* bead i on a moving surface (normal n, surface velocity vw, overlap ov); out: f[3], t[3];
 * h[3] in/out.  The flags (FL[F_HERTZ], FL[F_CLAMP], FL[F_PRED], FL[F_WALLSPRING]) are
 * arguments, so that a loop over beads with constant flags vectorises (wall_block). */
static inline __attribute__((always_inline)) void boundary_law(int64_t i, double n0, double n1, double n2,
        double vw0, double vw1, double ov, double *h, const double *v, const double *w, const float *vp,
        const float *wp, double r, double m, double dt, int64_t upd, const double *P, const int hertz,
        const int clamp, const int pred, const int wspring, double *out) {
    cvel c = contact_velocity(n0, n1, n2, v[3 * i] - vw0, v[3 * i + 1] - vw1, v[3 * i + 2] - 0.0,
                              r * w[3 * i], r * w[3 * i + 1], r * w[3 * i + 2]);
    double vn = c.vn, d0 = c.t0, d1 = c.t1, d2 = c.t2;
    if (pred) {
        cvel e = contact_velocity(n0, n1, n2, (double)vp[3 * i] - vw0, (double)vp[3 * i + 1] - vw1,
                                  (double)vp[3 * i + 2] - 0.0, r * (double)wp[3 * i], r * (double)wp[3 * i + 1],
                                  r * (double)wp[3 * i + 2]);
        vn = e.vn; d0 = e.t0; d1 = e.t1; d2 = e.t2;
    }
    double fn, kt, ct;
    normal_law(ov, vn, m, r, P[P_GNW], P[P_ZETAW], P, hertz, clamp, &fn, &kt, &ct);
    if (!hertz) ct = m * P[P_GTW];
    kt = wspring ? kt : 0.0;
    const tang_t tl = tangential_law(h[0], h[1], h[2], c.t0, c.t1, c.t2, d0, d1, d2, n0, n1, n2, kt, ct,
                                     P[P_MUW] * fabs(fn), dt, (int)upd);
    const double f[3] = {tl.f0, tl.f1, tl.f2};
    h[0] = wspring ? tl.x0 : 0.0; h[1] = wspring ? tl.x1 : 0.0; h[2] = wspring ? tl.x2 : 0.0;
    out[0] = fn * n0 + f[0]; out[1] = fn * n1 + f[1]; out[2] = fn * n2 + f[2];
    out[3] = -r * (n1 * f[2] - n2 * f[1]);
    out[4] = -r * (n2 * f[0] - n0 * f[2]);
    out[5] = -r * (n0 * f[1] - n1 * f[0]);
}


#define BLK 128
#define BLKA (BLK + 1)

/* phase B: the pair law on packed contacts, branch-free (selects), one lane per contact:
 * nb_kernels.normal_law and tangential_history, the same operations */
static inline void law_block(int64_t nc, const double *restrict D0, const double *restrict D1,
        const double *restrict D2, const double *restrict RI, const double *restrict RJ,
        const double *restrict DV0, const double *restrict DV1, const double *restrict DV2,
        const double *restrict W0, const double *restrict W1, const double *restrict W2,
        const double *restrict DP0, const double *restrict DP1, const double *restrict DP2,
        const double *restrict WP0, const double *restrict WP1, const double *restrict WP2,
        double *restrict H0, double *restrict H1, double *restrict H2,
        double *restrict G0, double *restrict G1, double *restrict G2,
        double *restrict C0, double *restrict C1, double *restrict C2,
        const double *restrict P, const int hertz, const int clamp, const int pred, const int upd,
        const double dt) {
    const double KN = P[P_KN], KT = P[P_KT], GN = P[P_GN], GT = P[P_GT], ZETA = P[P_ZETA], MU = P[P_MU];
    const double ES = P[P_ES], GS = P[P_GS], RHOP = P[P_RHOP];
    const double HD = 2.0 * sqrt(5.0 / 6.0);
    for (int64_t q = 0; q < nc; q++) {
        const double d0 = D0[q], d1 = D1[q], d2 = D2[q];
        const double m = RHOP * (FOUR_THIRDS_PI * RI[q] * RI[q] * RI[q]);
        const double mj = RHOP * (FOUR_THIRDS_PI * RJ[q] * RJ[q] * RJ[q]);
        const double rsum = RI[q] + RJ[q];
        const double dist = sqrt(d0 * d0 + d1 * d1 + d2 * d2), inv = 1.0 / dist;
        const double n0 = d0 * inv, n1 = d1 * inv, n2 = d2 * inv;
        const double ov = rsum - dist;
        const double r = RI[q], rj = RJ[q];
        const double meff = m * mj / (m + mj);
        const double dv0 = DV0[q], dv1 = DV1[q], dv2 = DV2[q], w0 = W0[q], w1 = W1[q], w2 = W2[q];
        double vn = n0 * dv0 + n1 * dv1 + n2 * dv2;
        const double u0 = (dv0 - vn * n0) - (w1 * n2 - w2 * n1);
        const double u1 = (dv1 - vn * n1) - (w2 * n0 - w0 * n2);
        const double u2 = (dv2 - vn * n2) - (w0 * n1 - w1 * n0);
        double e0 = u0, e1 = u1, e2 = u2;
        if (pred) {
            const double p0 = DP0[q], p1 = DP1[q], p2_ = DP2[q], a0 = WP0[q], a1 = WP1[q], a2 = WP2[q];
            vn = n0 * p0 + n1 * p1 + n2 * p2_;
            e0 = (p0 - vn * n0) - (a1 * n2 - a2 * n1);
            e1 = (p1 - vn * n1) - (a2 * n0 - a0 * n2);
            e2 = (p2_ - vn * n2) - (a0 * n1 - a1 * n0);
        }
        double fn, kt, ct;
        const double rstar = r * rj / rsum;
        if (hertz) {
            const double sn = 2.0 * ES * sqrt(rstar * ov);
            fn = (2.0 / 3.0) * sn * ov - HD * ZETA * sqrt(sn * meff) * vn;
            kt = 8.0 * GS * sqrt(rstar * ov);
            ct = HD * ZETA * sqrt(kt * meff);
        } else {
            const double f = KN * ov - meff * GN * vn;
            fn = (clamp & (f < 0.0)) ? 0.0 : f;           /* hooke_clamped (a select: vectorises) */
            kt = KT;
            ct = meff * GT;
        }
        const tang_t tl = tangential_law(H0[q], H1[q], H2[q], u0, u1, u2, e0, e1, e2, n0, n1, n2, kt, ct,
                                         MU * fabs(fn), dt, upd);
        const double f0 = tl.f0, f1 = tl.f1, f2 = tl.f2;
        H0[q] = tl.x0; H1[q] = tl.x1; H2[q] = tl.x2;
        G0[q] = fn * n0 + f0; G1[q] = fn * n1 + f1; G2[q] = fn * n2 + f2;
        C0[q] = n1 * f2 - n2 * f1; C1[q] = n2 * f0 - n0 * f2; C2[q] = n0 * f1 - n1 * f0;
    }
}
/* the tube wall on bead i (scalar, with the branch: a bed whose beads mostly do not touch the
 * wall), added to (f, t) */
static inline void wall(int64_t i, const double *restrict x, const double *restrict v, const double *restrict w,
        const float *restrict vp, const float *restrict wp, double r, double m, double *restrict hwall,
        double omw, double dt, int64_t upd, const double *restrict P, const int hertz, const int clamp,
        const int pred, const int wspring, double *acc) {
    const double xi0 = x[3 * i], xi1 = x[3 * i + 1];
    const double RC = P[P_RC];
    const double rho = sqrt(xi0 * xi0 + xi1 * xi1);
    const double ov = r + rho - RC;
    double out[6] = {0, 0, 0, 0, 0, 0};
    double h[3] = {0.0, 0.0, 0.0};
    if (ov > 0.0 && rho > 0.0) {
        const double irho = 1.0 / rho;
        const double s = RC * irho;
        h[0] = hwall[3 * i]; h[1] = hwall[3 * i + 1]; h[2] = hwall[3 * i + 2];
        boundary_law(i, -xi0 * irho, -xi1 * irho, 0.0, -omw * xi1 * s, omw * xi0 * s, ov, h, v, w, vp, wp,
                     r, m, dt, upd, P, hertz, clamp, pred, wspring, out);
    }
    if (upd) { hwall[3 * i] = h[0]; hwall[3 * i + 1] = h[1]; hwall[3 * i + 2] = h[2]; }
    for (int c = 0; c < 6; c++) acc[c] += out[c];
}

/* the end plugs on bead i (scalar; closed tube only), added to (f, t) */
static __attribute__((noinline)) void plugs(int64_t i, const double *restrict x, const double *restrict v, const double *restrict w,
        const float *restrict vp, const float *restrict wp, double r, double m, double *restrict hplug,
        double omw, double dt, int64_t upd, const double *restrict P, const int64_t *restrict FL, double *acc) {
    const double xi0 = x[3 * i], xi1 = x[3 * i + 1], xi2 = x[3 * i + 2];
    for (int side = 0; side < 2; side++) {
        double ov = side == 1 ? xi2 + r - P[P_L] : r - xi2;
        double out[6] = {0, 0, 0, 0, 0, 0};
        double h[3] = {0.0, 0.0, 0.0};
        double *hp = hplug + 6 * i + 3 * side;
        if (ov > 0.0) {
            h[0] = hp[0]; h[1] = hp[1]; h[2] = hp[2];
            boundary_law(i, 0.0, 0.0, 1.0 - 2.0 * side, -omw * xi1, omw * xi0, ov, h, v, w, vp, wp,
                         r, m, dt, upd, P, (int)FL[F_HERTZ], FL[F_CLAMP] != 0, (int)FL[F_PRED],
                         FL[F_WALLSPRING] != 0, out);
        }
        if (upd) { hp[0] = h[0]; hp[1] = h[1]; hp[2] = h[2]; }
        for (int c = 0; c < 6; c++) acc[c] += out[c];
    }
}

/* phase B': the tube wall on the beads of a block, branch-free: the
 * law (boundary_law, the same operations) is evaluated for every bead of the block and its
 * force, torque and spring are selected where the bead touches the wall (zeros elsewhere, as
 * the branch gives), so that gcc vectorises the loop over beads.  WO[c][q], WH[c][q]: the
 * wall's force and torque (c = 0..5) and new spring (c = 0..2) of bead r0 + q. */
static inline __attribute__((always_inline)) void wall_block(int64_t r0, int64_t nr, const double *restrict x,
        const double *restrict v, const double *restrict w, const float *restrict vp, const float *restrict wp,
        const double *restrict rad, const double *restrict hwall, double omw, double dt, int64_t upd,
        const double *restrict P, const int hertz, const int clamp, const int pred, const int wspring,
        double (*restrict WO)[BLKA], double (*restrict WH)[BLKA]) {
    const double RC = P[P_RC], RHOP = P[P_RHOP];
    for (int64_t q = 0; q < nr; q++) {
        const int64_t i = r0 + q;
        const double r = rad[i];
        const double xi0 = x[3 * i], xi1 = x[3 * i + 1];
        const double rho = sqrt(xi0 * xi0 + xi1 * xi1);
        const double ov = r + rho - RC;
        const int touch = (ov > 0.0) & (rho > 0.0);
        const double irho = 1.0 / rho;
        const double s = RC * irho;
        double out[6] = {0, 0, 0, 0, 0, 0};
        double h[3] = {hwall[3 * i], hwall[3 * i + 1], hwall[3 * i + 2]};
        boundary_law(i, -xi0 * irho, -xi1 * irho, 0.0, -omw * xi1 * s, omw * xi0 * s, ov, h, v, w, vp, wp,
                     r, RHOP * vol(r), dt, upd, P, hertz, clamp, pred, wspring, out);
        for (int c = 0; c < 6; c++) WO[c][q] = touch ? out[c] : 0.0;
        for (int c = 0; c < 3; c++) WH[c][q] = touch ? h[c] : 0.0;
    }
}

/* wall_block for each (Hertz, predicted dashpot, spring update): one function each, so that gcc
 * inlines and vectorises every variant (eight inlined copies in one caller exceed its budget) */
#define WALL_FN(HZ, PR, UP) \
static __attribute__((noinline)) void wall_##HZ##PR##UP(int64_t r0, int64_t nr, const double *restrict x, \
        const double *restrict v, const double *restrict w, const float *restrict vp, const float *restrict wp, \
        const double *restrict rad, const double *restrict hwall, double omw, double dt, const double *restrict P, \
        const int clamp, const int wspring, double (*restrict WO)[BLKA], double (*restrict WH)[BLKA]) { \
    wall_block(r0, nr, x, v, w, vp, wp, rad, hwall, omw, dt, UP, P, HZ, clamp, PR, wspring, WO, WH); \
}
WALL_FN(0, 0, 0) WALL_FN(0, 0, 1) WALL_FN(0, 1, 0) WALL_FN(0, 1, 1)
WALL_FN(1, 0, 0) WALL_FN(1, 0, 1) WALL_FN(1, 1, 0) WALL_FN(1, 1, 1)
#undef WALL_FN

typedef struct {
    double D0[BLKA], D1[BLKA], D2[BLKA], RI[BLKA], RJ[BLKA];
    double DV0[BLKA], DV1[BLKA], DV2[BLKA], W0[BLKA], W1[BLKA], W2[BLKA];
    double DP0[BLKA], DP1[BLKA], DP2[BLKA], WP0[BLKA], WP1[BLKA], WP2[BLKA];
    double H0[BLKA], H1[BLKA], H2[BLKA], G0[BLKA], G1[BLKA], G2[BLKA], C0[BLKA], C1[BLKA], C2[BLKA];
    int32_t J[BLKA]; int64_t HK[BLKA];
    double WO[6][BLKA], WH[3][BLKA];       /* the wall on the block's beads (wall_block) */
} block_t;

static inline __attribute__((always_inline)) void flush_body(block_t *B, int64_t nc, int64_t r0, int64_t r1,
        const int32_t *restrict rowc,
        const double *restrict x, const double *restrict v, const double *restrict w,
        const float *restrict vp, const float *restrict wp, const double *restrict rad,
        double *restrict force, double *restrict torque, double *restrict hwall, double *restrict hplug,
        float *restrict hist, double omw, double dt, int64_t upd, const double *restrict P,
        const int64_t *restrict FL, const int simd_wall) {
    const int hertz = (int)FL[F_HERTZ], clamp = (int)(FL[F_CLAMP] != 0), pred = (int)FL[F_PRED];
    const int up = (int)(upd != 0);
#define LAW(HZ, PR, UP) law_block(nc, B->D0, B->D1, B->D2, B->RI, B->RJ, B->DV0, B->DV1, \
        B->DV2, B->W0, B->W1, B->W2, B->DP0, B->DP1, B->DP2, B->WP0, B->WP1, B->WP2, B->H0, B->H1, B->H2, \
        B->G0, B->G1, B->G2, B->C0, B->C1, B->C2, P, HZ, clamp, PR, UP, dt)
    switch (hertz * 4 + pred * 2 + up) {
        case 0: LAW(0, 0, 0); break;
        case 1: LAW(0, 0, 1); break;
        case 2: LAW(0, 1, 0); break;
        case 3: LAW(0, 1, 1); break;
        case 4: LAW(1, 0, 0); break;
        case 5: LAW(1, 0, 1); break;
        case 6: LAW(1, 1, 0); break;
        default: LAW(1, 1, 1); break;
    }
#undef LAW
    const int wsp = FL[F_WALLSPRING] != 0;
    if (simd_wall) {
    switch (hertz * 4 + pred * 2 + up) {
        case 0: wall_000(r0, r1 - r0, x, v, w, vp, wp, rad, hwall, omw, dt, P, clamp, wsp, B->WO, B->WH); break;
        case 1: wall_001(r0, r1 - r0, x, v, w, vp, wp, rad, hwall, omw, dt, P, clamp, wsp, B->WO, B->WH); break;
        case 2: wall_010(r0, r1 - r0, x, v, w, vp, wp, rad, hwall, omw, dt, P, clamp, wsp, B->WO, B->WH); break;
        case 3: wall_011(r0, r1 - r0, x, v, w, vp, wp, rad, hwall, omw, dt, P, clamp, wsp, B->WO, B->WH); break;
        case 4: wall_100(r0, r1 - r0, x, v, w, vp, wp, rad, hwall, omw, dt, P, clamp, wsp, B->WO, B->WH); break;
        case 5: wall_101(r0, r1 - r0, x, v, w, vp, wp, rad, hwall, omw, dt, P, clamp, wsp, B->WO, B->WH); break;
        case 6: wall_110(r0, r1 - r0, x, v, w, vp, wp, rad, hwall, omw, dt, P, clamp, wsp, B->WO, B->WH); break;
        default: wall_111(r0, r1 - r0, x, v, w, vp, wp, rad, hwall, omw, dt, P, clamp, wsp, B->WO, B->WH); break;
    }
    }
    /* phase C: in the order of the rows, as the scalar loop */
    const double RHOP = P[P_RHOP];
    int64_t q = 0;
    for (int64_t i = r0; i < r1; i++) {
        const double r = rad[i];
        double acc[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
        for (int32_t e = 0; e < rowc[i - r0]; e++, q++) {
            const int64_t j = B->J[q];
            const double rj = B->RJ[q];
            const double g0 = B->G0[q], g1 = B->G1[q], g2 = B->G2[q];
            const double c0 = B->C0[q], c1 = B->C1[q], c2 = B->C2[q];
            if (upd) {
                float *hk = hist + B->HK[q];
                hk[0] = (float)B->H0[q]; hk[1] = (float)B->H1[q]; hk[2] = (float)B->H2[q];
            }
            acc[0] += g0; acc[1] += g1; acc[2] += g2;
            acc[3] += -r * c0; acc[4] += -r * c1; acc[5] += -r * c2;
            force[3 * j] -= g0; force[3 * j + 1] -= g1; force[3 * j + 2] -= g2;
            torque[3 * j] += -rj * c0; torque[3 * j + 1] += -rj * c1; torque[3 * j + 2] += -rj * c2;
        }
        const int64_t q1 = i - r0;           /* the wall (wall_block, or here), then the plugs */
        if (simd_wall) {
            for (int c = 0; c < 6; c++) acc[c] += B->WO[c][q1];
            if (upd) { hwall[3 * i] = B->WH[0][q1]; hwall[3 * i + 1] = B->WH[1][q1]; hwall[3 * i + 2] = B->WH[2][q1]; }
        } else {
            wall(i, x, v, w, vp, wp, r, RHOP * vol(r), hwall, omw, dt, upd, P, hertz, clamp, pred, wsp, acc);
        }
        if (!FL[F_PERIODIC]) {               /* the plugs' law only on a bead that touches one */
            const double zi = x[3 * i + 2];
            if (zi < r || zi + r > P[P_L]) plugs(i, x, v, w, vp, wp, r, RHOP * vol(r), hplug, omw, dt, upd, P, FL, acc);
            else if (upd) { double *hp = hplug + 6 * i; for (int c = 0; c < 6; c++) hp[c] = 0.0; }
        }
        force[3 * i] += acc[0]; force[3 * i + 1] += acc[1]; force[3 * i + 2] += acc[2];
        torque[3 * i] += acc[3]; torque[3 * i + 1] += acc[4]; torque[3 * i + 2] += acc[5];
    }
}

/* flush_body with the wall in SIMD (wall_block: the law for every bead of the block, for a wall
 * layer) or with a branch per bead (a bed, whose beads mostly do not touch the wall): two
 * functions, so that each is compiled for its case (one function with both was 20 % slower on a
 * bed).  Both give the bits of the numba rows. */
#define FLUSH_FN(NAME, SIMD) \
static __attribute__((noinline)) void NAME(block_t *B, int64_t nc, int64_t r0, int64_t r1, \
        const int32_t *restrict rowc, const double *restrict x, const double *restrict v, const double *restrict w, \
        const float *restrict vp, const float *restrict wp, const double *restrict rad, double *restrict force, \
        double *restrict torque, double *restrict hwall, double *restrict hplug, float *restrict hist, double omw, \
        double dt, int64_t upd, const double *restrict P, const int64_t *restrict FL) { \
    flush_body(B, nc, r0, r1, rowc, x, v, w, vp, wp, rad, force, torque, hwall, hplug, hist, omw, dt, upd, P, FL, SIMD); \
}
FLUSH_FN(flush_scalar_wall, 0)
FLUSH_FN(flush_simd_wall, 1)
#undef FLUSH_FN

int64_t dem_drum_rows(int64_t b0, int64_t b1, const double *restrict x, const double *restrict v, const double *restrict w,
              const float *restrict vp, const float *restrict wp, const double *restrict rad,
              double *restrict force, double *restrict torque, double *restrict hwall, double *restrict hplug,
              const int32_t *restrict nbr, const int32_t *restrict ncnt, float *restrict hist, int64_t cap,
              double omw, double dt, int64_t upd, const double *restrict P, const int64_t *restrict FL) {
    if (cap > BLK) return -1;
    block_t B;
    int32_t rowc[BLKA];
    const double L = P[P_L], HL = 0.5 * L;
    const int64_t periodic = FL[F_PERIODIC], pred = FL[F_PRED];
    int64_t i = b0;
    while (i < b1) {
        int64_t nc = 0, r0 = i, ntouch = 0;
        /* phase A: pack the contacts of whole rows while they fit; count the beads that touch
         * the wall (|x_perp| > R_c - r, without the root) */
        while (i < b1 && i - r0 < BLK && nc + ncnt[i] <= BLK) {
            const double xi0 = x[3 * i], xi1 = x[3 * i + 1], xi2 = x[3 * i + 2];
            const double vi0 = v[3 * i], vi1 = v[3 * i + 1], vi2 = v[3 * i + 2];
            const double r = rad[i];
            const double wi0 = r * w[3 * i], wi1 = r * w[3 * i + 1], wi2 = r * w[3 * i + 2];
            const double aw = P[P_RC] - r;
            ntouch += xi0 * xi0 + xi1 * xi1 > aw * aw;
            const int32_t *row = nbr + i * cap;
            float *hrow = hist + 3 * i * cap;
            const int64_t nk = ncnt[i];
            const int64_t nc0 = nc;
            int32_t kk[BLKA];
            int64_t m2 = 0;
            for (int64_t k = 0; k < nk; k++) {       /* pass 1: which entries touch (no branch) */
                const int64_t j = row[k];
                const double d0 = xi0 - x[3 * j], d1 = xi1 - x[3 * j + 1];
                const double d2 = min_image(xi2 - x[3 * j + 2], periodic, L, HL);
                const double rsum = r + rad[j];
                const double r2 = d0 * d0 + d1 * d1 + d2 * d2;
                kk[m2] = (int32_t)k;
                m2 += r2 < rsum * rsum;
            }
            for (int64_t p = 0; p < m2; p++) {       /* pass 2: pack the touching ones */
                const int64_t k = kk[p];
                const int64_t j = row[k];
                const double d0 = xi0 - x[3 * j], d1 = xi1 - x[3 * j + 1];
                const double d2 = min_image(xi2 - x[3 * j + 2], periodic, L, HL);
                const double rj = rad[j];
                float *hk = hrow + 3 * k;
                B.D0[nc] = d0; B.D1[nc] = d1; B.D2[nc] = d2; B.RI[nc] = r; B.RJ[nc] = rj;
                B.DV0[nc] = vi0 - v[3 * j]; B.DV1[nc] = vi1 - v[3 * j + 1]; B.DV2[nc] = vi2 - v[3 * j + 2];
                B.W0[nc] = wi0 + rj * w[3 * j]; B.W1[nc] = wi1 + rj * w[3 * j + 1]; B.W2[nc] = wi2 + rj * w[3 * j + 2];
                if (pred) {
                    B.DP0[nc] = (double)vp[3 * i] - (double)vp[3 * j];
                    B.DP1[nc] = (double)vp[3 * i + 1] - (double)vp[3 * j + 1];
                    B.DP2[nc] = (double)vp[3 * i + 2] - (double)vp[3 * j + 2];
                    B.WP0[nc] = r * (double)wp[3 * i] + rj * (double)wp[3 * j];
                    B.WP1[nc] = r * (double)wp[3 * i + 1] + rj * (double)wp[3 * j + 1];
                    B.WP2[nc] = r * (double)wp[3 * i + 2] + rj * (double)wp[3 * j + 2];
                }
                B.H0[nc] = (double)hk[0]; B.H1[nc] = (double)hk[1]; B.H2[nc] = (double)hk[2];
                B.J[nc] = (int32_t)j; B.HK[nc] = (hk - hist);
                nc++;
            }
            /* the springs of the row are zeroed (a separated pair forgets its spring); phase C
             * stores the new springs of the touching pairs.  A row of zeros (every bit) is only
             * read: most rows of a sparse layer are, and a read costs half a write */
            if (upd) memset(hrow, 0, (size_t)nk * 3 * sizeof(float));
            rowc[i - r0] = (int32_t)(nc - nc0);
            i++;
        }
        /* the wall in SIMD when at least 40 % of the block's beads touch it */
        if (5 * ntouch >= 2 * (i - r0))
            flush_simd_wall(&B, nc, r0, i, rowc, x, v, w, vp, wp, rad, force, torque, hwall, hplug, hist, omw, dt, upd, P, FL);
        else
            flush_scalar_wall(&B, nc, r0, i, rowc, x, v, w, vp, wp, rad, force, torque, hwall, hplug, hist, omw, dt, upd, P, FL);
    }
    return 0;
}

/* ------------------------------------------------------------------------------------------
 * Kicks and drift of beads b0 .. b1-1: exactly nb_kernels.kick_drift_beads (half kick of the
 * previous step if two_kicks, half kick, predicted dashpot velocities, zeroed contact forces,
 * drift with the periodic wrap, skin test), the same operations, written branch-free so that
 * gcc vectorises the loop over beads.  Physics: seed eqs. 4-8 (dem_drum/dem/terms.py): gravity
 * less buoyancy, centrifugal buoyancy, added mass, Stokes drag with the factors c, 1 - e^{-h2 c/m*}
 * of DR (computed by nb_kernels.drag_all) integrated exactly; spin explicit.
 * m12[0], m12[1]: the numbers of beads moved more than skin/2 (lab frame, turning frame).
 * The fluid seam (dem_drum/dem/api.py): with FL[F_UF] the fluid velocity at bead i is
 * omf z x x + uf[i]; with FL[F_JD] each half kick's drag impulse m*(v(h2) - v(0)) - F h2 is
 * added to jd[i] (both (N, 3) float64 in slot order, gathered and scattered through orig by
 * nb_kernels.run_steps, so that the loop stays vectorised; not read otherwise).
 * Returns 0, or -1 (nothing done) for Schiller-Naumann drag, which the numba loop handles. */
static inline __attribute__((always_inline)) void kick1(double *v0, double *v1, double *v2, double *w0, double *w1, double *w2,
        double x0, double x1, double f0, double f1, double f2, double t0, double t1, double t2,
        double r, double c, double ome, double h2, double omf, double alf, const double *restrict P,
        int grav, int cb, int am, int drag, int ufl, double uf0, double uf1, double uf2, int imp,
        double *j0, double *j1, double *j2) {
    const double RHOP = P[P_RHOP], RHOF = P[P_RHOF];
    const double vol = FOUR_THIRDS_PI * r * r * r;
    const double m = RHOP * vol;
    const double minert = am ? m + P[P_CM] * RHOF * vol : m;
    double fb0 = f0, fb1 = f1;
    const double fb2 = f2;
    const double g = -vol * (RHOP - RHOF) * P[P_G];
    fb1 = grav ? fb1 + g : fb1;
    const double a = -vol * RHOF * omf * omf;
    fb0 = cb ? fb0 + a * x0 : fb0;
    fb1 = cb ? fb1 + a * x1 : fb1;
    const double cv = P[P_CM] * RHOF * vol;
    const double aa = -cv * omf * omf;
    const double bb = (cv + RHOF * vol) * alf;
    fb0 = am ? fb0 + (aa * x0 - bb * x1) : fb0;
    fb1 = am ? fb1 + (aa * x1 + bb * x0) : fb1;
    const double r0 = -omf * x1, r1 = omf * x0;         /* rigid rotation, + uf when ufl */
    const double vf0 = ufl ? r0 + uf0 : r0, vf1 = ufl ? r1 + uf1 : r1, vf2 = ufl ? uf2 : 0.0;
    const double ic = 1.0 / c;
    const double q = h2 / minert;
    const double u0 = *v0 + ((vf0 + fb0 * ic) - *v0) * ome;
    const double u1 = *v1 + ((vf1 + fb1 * ic) - *v1) * ome;
    const double u2 = *v2 + ((vf2 + fb2 * ic) - *v2) * ome;
    if (imp && drag) {
        *j0 += minert * (u0 - *v0) - fb0 * h2;
        *j1 += minert * (u1 - *v1) - fb1 * h2;
        *j2 += minert * (u2 - *v2) - fb2 * h2;
    }
    const double e0 = *v0 + fb0 * q, e1 = *v1 + fb1 * q, e2 = *v2 + fb2 * q;
    *v0 = drag ? u0 : e0;
    *v1 = drag ? u1 : e1;
    *v2 = drag ? u2 : e2;
    const double qw = h2 / (0.4 * m * r * r);
    *w0 += t0 * qw;
    *w1 += t1 * qw;
    *w2 += t2 * qw;
}

static inline __attribute__((always_inline)) void kick_drift_loop(int64_t b0, int64_t b1, const int two, double *restrict x, double *restrict v,
        double *restrict w, float *restrict vp, float *restrict wp, const double *restrict rad,
        double *restrict force, double *restrict torque, const float *restrict xref, const double *restrict DR,
        int64_t n, double h2, double h, double omf0, double alf0, double omf, double alf, double cth,
        double sth, const double *restrict P, const int grav, const int cb, const int am, const int drag,
        const int periodic, const int pred, const int pairs, int64_t *restrict m12,
        const int coupled, const double *restrict uf, double *restrict jd) {
    const double L = P[P_L], HL = 0.5 * L, hs2 = P[P_HALFSKIN2];
    int64_t c1 = 0, c2 = 0;
    for (int64_t i = b0; i < b1; i++) {
        const double r = rad[i], c = DR[i], ome = DR[n + i];
        const double x0 = x[3 * i], x1 = x[3 * i + 1], x2 = x[3 * i + 2];
        const double f0 = force[3 * i], f1 = force[3 * i + 1], f2 = force[3 * i + 2];
        const double t0 = torque[3 * i], t1 = torque[3 * i + 1], t2 = torque[3 * i + 2];
        double v0 = v[3 * i], v1 = v[3 * i + 1], v2 = v[3 * i + 2];
        double w0 = w[3 * i], w1 = w[3 * i + 1], w2 = w[3 * i + 2];
        double a0 = v0, a1 = v1, a2 = v2, s0 = w0, s1 = w1, s2 = w2;
        /* the fluid beyond rigid rotation, and the drag impulse (coupled: FL[F_UF] or FL[F_JD]) */
        const double uf0 = coupled ? uf[3 * i] : 0.0, uf1 = coupled ? uf[3 * i + 1] : 0.0;
        const double uf2 = coupled ? uf[3 * i + 2] : 0.0;
        double ja0 = 0.0, ja1 = 0.0, ja2 = 0.0, jb0 = 0.0, jb1 = 0.0, jb2 = 0.0;
        kick1(&a0, &a1, &a2, &s0, &s1, &s2, x0, x1, f0, f1, f2, t0, t1, t2, r, c, ome, h2, omf0, alf0, P,
              grav, cb, am, drag, coupled, uf0, uf1, uf2, coupled, &ja0, &ja1, &ja2);
        v0 = two ? a0 : v0; v1 = two ? a1 : v1; v2 = two ? a2 : v2;
        w0 = two ? s0 : w0; w1 = two ? s1 : w1; w2 = two ? s2 : w2;
        double n0 = v0, n1 = v1, n2 = v2, o0 = w0, o1 = w1, o2 = w2;
        kick1(&n0, &n1, &n2, &o0, &o1, &o2, x0, x1, f0, f1, f2, t0, t1, t2, r, c, ome, h2, omf, alf, P,
              grav, cb, am, drag, coupled, uf0, uf1, uf2, coupled, &jb0, &jb1, &jb2);
        if (coupled) {
            if (two) { jd[3 * i] += ja0; jd[3 * i + 1] += ja1; jd[3 * i + 2] += ja2; }
            jd[3 * i] += jb0; jd[3 * i + 1] += jb1; jd[3 * i + 2] += jb2;
        }
        if (pred) {
            vp[3 * i] = (float)(2.0 * n0 - v0); vp[3 * i + 1] = (float)(2.0 * n1 - v1);
            vp[3 * i + 2] = (float)(2.0 * n2 - v2);
            wp[3 * i] = (float)(2.0 * o0 - w0); wp[3 * i + 1] = (float)(2.0 * o1 - w1);
            wp[3 * i + 2] = (float)(2.0 * o2 - w2);
        }
        v[3 * i] = n0; v[3 * i + 1] = n1; v[3 * i + 2] = n2;
        w[3 * i] = o0; w[3 * i + 1] = o1; w[3 * i + 2] = o2;
        force[3 * i] = 0.0; force[3 * i + 1] = 0.0; force[3 * i + 2] = 0.0;
        torque[3 * i] = 0.0; torque[3 * i + 1] = 0.0; torque[3 * i + 2] = 0.0;
        /* drift (nb_kernels.drift) */
        const double y0 = x0 + h * n0, y1 = x1 + h * n1;
        double y2 = x2 + h * n2;
        double z2 = y2 - L * floor(y2 / L);
        z2 = z2 >= L ? z2 - L : z2;
        y2 = periodic ? z2 : y2;
        x[3 * i] = y0; x[3 * i + 1] = y1; x[3 * i + 2] = y2;
        if (pairs) {
            const double r0 = (double)xref[3 * i], r1 = (double)xref[3 * i + 1], r2 = (double)xref[3 * i + 2];
            const double d0 = y0 - r0, d1 = y1 - r1;
            const double d2 = min_image(y2 - r2, periodic, L, HL);
            c1 += d0 * d0 + d1 * d1 + d2 * d2 > hs2;
            const double q0 = cth * r0 - sth * r1, q1 = sth * r0 + cth * r1;
            const double e0 = y0 - q0, e1 = y1 - q1;
            c2 += e0 * e0 + e1 * e1 + d2 * d2 > hs2;
        }
    }
    m12[0] = c1;
    m12[1] = c2;
}

int64_t dem_drum_kick_drift(int64_t b0, int64_t b1, int64_t two_kicks, double *restrict x, double *restrict v,
        double *restrict w, float *restrict vp, float *restrict wp, const double *restrict rad,
        double *restrict force, double *restrict torque, const float *restrict xref, const double *restrict DR,
        int64_t n, double h2, double h, double omf0, double alf0, double omf, double alf, double cth,
        double sth, const double *restrict P, const int64_t *restrict FL, int64_t *restrict m12,
        const double *restrict uf, double *restrict jd) {
    if (FL[F_SN] && FL[F_DRAG]) return -1;
    const int grav = FL[F_GRAV] != 0, cb = FL[F_CB] != 0, am = FL[F_AM] != 0, drag = FL[F_DRAG] != 0;
    const int periodic = FL[F_PERIODIC] != 0, two = two_kicks != 0;
    /* coupled (FL[F_UF] or FL[F_JD]): uf and jd are both (N, 3) rows in slot order (uf zero
     * without F_UF, jd a scratch without F_JD: nb_kernels.seam_scratch), read and written
     * without conditions so that the loop vectorises */
    const int coupled = (FL[F_UF] != 0) | (FL[F_JD] != 0);
#define KD(PRED, PAIRS, CPL) kick_drift_loop(b0, b1, two, x, v, w, vp, wp, rad, force, torque, xref, DR, n, h2, h, \
        omf0, alf0, omf, alf, cth, sth, P, grav, cb, am, drag, periodic, PRED, PAIRS, m12, CPL, uf, jd)
    switch (coupled * 4 + (FL[F_PRED] != 0) * 2 + (FL[F_PAIRS] != 0)) {
        case 0: KD(0, 0, 0); break;
        case 1: KD(0, 1, 0); break;
        case 2: KD(1, 0, 0); break;
        case 3: KD(1, 1, 0); break;
        case 4: KD(0, 0, 1); break;
        case 5: KD(0, 1, 1); break;
        case 6: KD(1, 0, 1); break;
        default: KD(1, 1, 1); break;
    }
#undef KD
    return 0;
}
