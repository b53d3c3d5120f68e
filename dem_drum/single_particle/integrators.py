"""The numba integrators of the single-particle flight (:mod:`dem_drum.single_particle`), in
the frame co-rotating with the tube: the equations of motion, the events of an accepted step
(apex, touchdown, grazing exit), the two steps — ``dopri5`` (Dormand–Prince 5(4), embedded error
estimate) and ``etd4`` (ETDRK4, error by step doubling) — and the adaptive step-control loop
they share (:func:`_flight_adaptive`)."""

from __future__ import annotations

import math

import numba
import numpy as np

from ..brenner import brenner_factor_nb

#: the method of :func:`_flight_adaptive`
DOPRI5, ETD4 = 0, 1

# --------------------------------------------------------------------------------------------
# Dormand–Prince coefficients; equations of motion, events, start of a flight (co-rotating frame)
# --------------------------------------------------------------------------------------------

# Dormand & Prince (1980) coefficients
_C2, _C3, _C4, _C5 = 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0
_A21 = 1.0 / 5.0
_A31, _A32 = 3.0 / 40.0, 9.0 / 40.0
_A41, _A42, _A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
_A51, _A52, _A53, _A54 = 19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0
_A61, _A62, _A63, _A64, _A65 = 9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0
_B1, _B3, _B4, _B5, _B6 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0
_E1, _E3, _E4, _E5, _E6, _E7 = (71.0 / 57600.0, -71.0 / 16695.0, 71.0 / 1920.0, -17253.0 / 339200.0,
                                 22.0 / 525.0, -1.0 / 40.0)


@numba.njit(cache=True)
def _accel(t, y, w, R, r, delta, beta, kst, omega, g):
    """ẇ in the co-rotating frame (module docstring); y, w complex."""
    d = R - r - abs(y)
    if d < delta:
        d = delta
    k = kst * brenner_factor_nb(d, r)
    return -(k + 2j * omega) * w + beta * (omega * omega * y - 1j * g * np.exp(-1j * omega * t))


@numba.njit(cache=True)
def _hermite5(th, h, y0, v0, a0, y1, v1, a1):
    """Quintic Hermite interpolant (position, derivative) on a step of length h at θ ∈ [0, 1]."""
    t2 = th * th
    t3 = t2 * th
    t4 = t3 * th
    t5 = t4 * th
    H0 = 1.0 - 10.0 * t3 + 15.0 * t4 - 6.0 * t5
    H1 = th - 6.0 * t3 + 8.0 * t4 - 3.0 * t5
    H2 = 0.5 * t2 - 1.5 * t3 + 1.5 * t4 - 0.5 * t5
    H3 = 0.5 * t3 - t4 + 0.5 * t5
    H4 = -4.0 * t3 + 7.0 * t4 - 3.0 * t5
    H5 = 10.0 * t3 - 15.0 * t4 + 6.0 * t5
    D0 = -30.0 * t2 + 60.0 * t3 - 30.0 * t4
    D1 = 1.0 - 18.0 * t2 + 32.0 * t3 - 15.0 * t4
    D2 = th - 4.5 * t2 + 6.0 * t3 - 2.5 * t4
    D3 = 1.5 * t2 - 4.0 * t3 + 2.5 * t4
    D4 = -12.0 * t2 + 28.0 * t3 - 15.0 * t4
    D5 = 30.0 * t2 - 60.0 * t3 + 30.0 * t4
    pos = H0 * y0 + H1 * h * v0 + H2 * h * h * a0 + H3 * h * h * a1 + H4 * h * v1 + H5 * y1
    vel = (D0 * y0 + D1 * h * v0 + D2 * h * h * a0 + D3 * h * h * a1 + D4 * h * v1 + D5 * y1) / h
    return pos, vel


@numba.njit(cache=True)
def _radial_velocity(y, w):
    return y.real * w.real + y.imag * w.imag


@numba.njit(cache=True)
def _inside(D, y0, Rt):
    """R̃ − |y0 + D| for |y0| = R̃, as −(2 Re(ȳ0 D) + |D|²)/(R̃ + |y0 + D|): exact to rounding
    of D, not of R̃ (matters when δ ≪ 1 µm)."""
    num = 2.0 * (y0.real * D.real + y0.imag * D.imag) + D.real * D.real + D.imag * D.imag
    return -num / (Rt + abs(y0 + D))


@numba.njit(cache=True)
def _accel_d(t, D, w, y0, Rt, r, delta, beta, kst, omega, g):
    """ẇ as :func:`_accel`, with the position given as displacement D from y0 (|y0| = R̃)."""
    d = delta + _inside(D, y0, Rt)
    if d < delta:
        d = delta
    k = kst * brenner_factor_nb(d, r)
    y = y0 + D
    return -(k + 2j * omega) * w + beta * (omega * omega * y - 1j * g * np.exp(-1j * omega * t))


@numba.njit(cache=True)
def _step_events(t, h, y, w, a, yn, wn, an, y0, Rt, r, delta, eta_arm, d_max, t_dmax, armed):
    """Bookkeeping after an accepted step [t, t + h] from (y, w, a) to (yn, wn, an), positions
    as displacements from y0: the apex (radial velocity − → +, located by bisection on the
    quintic Hermite interpolant) updates d_max; touchdown (|y| back to R̃ once the bead has been
    inside by more than ``eta_arm``) or a grazing exit ends the flight.
    Returns (d_max, t_dmax, armed, event, t_end, p_end), event 0 none, 1 touchdown, 2 grazing."""
    rv0 = _radial_velocity(y0 + y, w)
    rv1 = _radial_velocity(y0 + yn, wn)
    if rv0 < 0.0 and rv1 >= 0.0:  # apex: min |y| inside this step
        lo = 0.0
        hi = 1.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            pm, vm = _hermite5(mid, h, y, w, a, yn, wn, an)
            if _radial_velocity(y0 + pm, vm) < 0.0:
                lo = mid
            else:
                hi = mid
        pm, vm = _hermite5(0.5 * (lo + hi), h, y, w, a, yn, wn, an)
        dm = delta + _inside(pm, y0, Rt)
        if dm > d_max:
            d_max = dm
            t_dmax = t + 0.5 * (lo + hi) * h
    sn = _inside(yn, y0, Rt)
    dn = delta + sn
    if dn > d_max:
        d_max = dn
        t_dmax = t + h
    if not armed and sn > eta_arm:
        armed = True
    event = 0
    if armed and sn <= 0.0:
        event = 1
    elif (not armed) and sn < -1e-3 * r:
        event = 2
    t_end = t + h
    p_end = yn
    if event > 0:
        lo = 0.0
        hi = 1.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            pm, vm = _hermite5(mid, h, y, w, a, yn, wn, an)
            if _inside(pm, y0, Rt) > 0.0:
                lo = mid
            else:
                hi = mid
        t_end = t + hi * h
        p_end, vm = _hermite5(hi, h, y, w, a, yn, wn, an)
    return d_max, t_dmax, armed, event, t_end, p_end


@numba.njit(cache=True)
def _record(rec_t, rec_y, n_rec, t, y):
    """Append (t, y) to the trajectory record while it has room; returns the new count."""
    if n_rec < rec_t.shape[0]:
        rec_t[n_rec] = t
        rec_y[n_rec] = y
        n_rec += 1
    return n_rec


@numba.njit(cache=True)
def _step_factor(err, fmax):
    """Step-size factor after an accepted step: 0.9 err^(-1/5), clamped to [0.2, fmax]."""
    fac = 0.9 * err ** -0.2 if err > 1e-10 else fmax
    if fac > fmax:
        fac = fmax
    if fac < 0.2:
        fac = 0.2
    return fac


@numba.njit(cache=True)
def _flight_start(R, r, delta, beta, kst, omega, g, phi_d, rtol):
    """Initial state and tolerances shared by the flight integrators.

    Returns (R̃, eta_arm, y0, D, w, t, a, sw).  The state is the displacement D = y − y0 from the
    detachment point y0 (so that the gap, the quantity that matters, is computed without the
    cancellation R̃ − |y| of two ~1e-2 m numbers).  The bead must be inside by eta_arm (well above
    the error allowed near the wall) before touchdown is armed, so that integration noise cannot
    end the flight at once.  Error scales: position relative to the current gap (clipped to
    [δ, r]) so that the near-wall part is resolved however small δ is; slip velocity relative to
    v_Stokes (sw)."""
    Rt = R - r - delta
    eta_arm = max(1e-12 * r, 100.0 * rtol * delta)
    y0 = Rt * np.exp(1j * phi_d)
    y = 0.0 + 0.0j
    w = 0.0 + 0.0j
    t = 0.0
    a = _accel_d(t, y, w, y0, Rt, r, delta, beta, kst, omega, g)
    vs = beta * g / kst
    if vs < 1e-3 * omega * r:
        vs = 1e-3 * omega * r
    return Rt, eta_arm, y0, y, w, t, a, rtol * vs


# --------------------------------------------------------------------------------------------
# the exponential integrator's step (ETDRK4)
# --------------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _phi123(z):
    """φ1(z) = (e^z − 1)/z, φ2 = (e^z − 1 − z)/z², φ3 = (e^z − 1 − z − z²/2)/z³ for complex z
    (Taylor series Σ z^j/(j+k)! for |z| < 1, closed forms otherwise)."""
    if abs(z) < 1.0:
        p1 = 0.0j
        p2 = 0.0j
        p3 = 0.0j
        term = 1.0 + 0.0j  # z^j / j!
        for j in range(30):
            # z^j/(j+1)!, z^j/(j+2)!, z^j/(j+3)!
            p1 += term / (j + 1)
            p2 += term / ((j + 1) * (j + 2))
            p3 += term / ((j + 1) * (j + 2) * (j + 3))
            term = term * z / (j + 1)
        return p1, p2, p3
    ez = np.exp(z)
    p1 = (ez - 1.0) / z
    p2 = (ez - 1.0 - z) / (z * z)
    p3 = (ez - 1.0 - z - 0.5 * z * z) / (z * z * z)
    return p1, p2, p3


@numba.njit(cache=True)
def _etd4_step(t, h, D, w, a, y0, Rt, r, delta, beta, kst, omega, g):
    """One ETDRK4 step (Cox & Matthews, J. Comput. Phys. 176, 430 (2002)) of
    ẇ = L w + N, L = −(k(D_n) + 2iω) frozen at the step start, N = ẇ − L w (the change of k
    along the step, and the forcing); Ḋ = w with L = 0, i.e. classical RK4.  ``a`` is ẇ at the
    start.  Returns (D, w) at t + h."""
    gap = delta + _inside(D, y0, Rt)
    if gap < delta:
        gap = delta
    L = -(kst * brenner_factor_nb(gap, r) + 2j * omega)
    z = L * h
    E = np.exp(z)
    E2 = np.exp(0.5 * z)
    q1, q2, q3 = _phi123(0.5 * z)
    Q = 0.5 * h * q1
    p1, p2, p3 = _phi123(z)
    f1 = h * (p1 - 3.0 * p2 + 4.0 * p3)
    f2 = h * (p2 - 2.0 * p3)
    f3 = h * (-p2 + 4.0 * p3)
    Nu = a - L * w
    Da = D + 0.5 * h * w
    wa = E2 * w + Q * Nu
    Na = _accel_d(t + 0.5 * h, Da, wa, y0, Rt, r, delta, beta, kst, omega, g) - L * wa
    Db = D + 0.5 * h * wa
    wb = E2 * w + Q * Na
    Nb = _accel_d(t + 0.5 * h, Db, wb, y0, Rt, r, delta, beta, kst, omega, g) - L * wb
    Dc = Da + 0.5 * h * (2.0 * wb - w)
    wc = E2 * wa + Q * (2.0 * Nb - Nu)
    Nc = _accel_d(t + h, Dc, wc, y0, Rt, r, delta, beta, kst, omega, g) - L * wc
    Dn = D + h / 6.0 * (w + 2.0 * wa + 2.0 * wb + wc)
    wn = E * w + f1 * Nu + 2.0 * f2 * (Na + Nb) + f3 * Nc
    return Dn, wn


# --------------------------------------------------------------------------------------------
# the adaptive flight (one step-control loop for both methods)
# --------------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _dopri5_step(t, h, y, w, a, y0, Rt, r, delta, beta, kst, omega, g):
    """One Dormand–Prince 5(4) step from (y, w), ẇ = a at t: returns (y, w, ẇ at t + h, and the
    embedded error estimates of y and w)."""
    # stages (position stage increments are the w's, velocity stage increments the a's)
    k1y = w
    k1w = a
    y2 = y + h * _A21 * k1y
    w2 = w + h * _A21 * k1w
    k2y = w2
    k2w = _accel_d(t + _C2 * h, y2, w2, y0, Rt, r, delta, beta, kst, omega, g)
    y3 = y + h * (_A31 * k1y + _A32 * k2y)
    w3 = w + h * (_A31 * k1w + _A32 * k2w)
    k3y = w3
    k3w = _accel_d(t + _C3 * h, y3, w3, y0, Rt, r, delta, beta, kst, omega, g)
    y4 = y + h * (_A41 * k1y + _A42 * k2y + _A43 * k3y)
    w4 = w + h * (_A41 * k1w + _A42 * k2w + _A43 * k3w)
    k4y = w4
    k4w = _accel_d(t + _C4 * h, y4, w4, y0, Rt, r, delta, beta, kst, omega, g)
    y5 = y + h * (_A51 * k1y + _A52 * k2y + _A53 * k3y + _A54 * k4y)
    w5 = w + h * (_A51 * k1w + _A52 * k2w + _A53 * k3w + _A54 * k4w)
    k5y = w5
    k5w = _accel_d(t + _C5 * h, y5, w5, y0, Rt, r, delta, beta, kst, omega, g)
    y6 = y + h * (_A61 * k1y + _A62 * k2y + _A63 * k3y + _A64 * k4y + _A65 * k5y)
    w6 = w + h * (_A61 * k1w + _A62 * k2w + _A63 * k3w + _A64 * k4w + _A65 * k5w)
    k6y = w6
    k6w = _accel_d(t + h, y6, w6, y0, Rt, r, delta, beta, kst, omega, g)
    yn = y + h * (_B1 * k1y + _B3 * k3y + _B4 * k4y + _B5 * k5y + _B6 * k6y)
    wn = w + h * (_B1 * k1w + _B3 * k3w + _B4 * k4w + _B5 * k5w + _B6 * k6w)
    an = _accel_d(t + h, yn, wn, y0, Rt, r, delta, beta, kst, omega, g)
    ey = h * (_E1 * k1y + _E3 * k3y + _E4 * k4y + _E5 * k5y + _E6 * k6y + _E7 * wn)
    ew = h * (_E1 * k1w + _E3 * k3w + _E4 * k4w + _E5 * k5w + _E6 * k6w + _E7 * an)
    return yn, wn, an, ey, ew


@numba.njit(cache=True)
def _etd4_doubled(t, h, y, w, a, y0, Rt, r, delta, beta, kst, omega, g):
    """A step h of ETDRK4 taken whole and as two half steps (those are kept): returns (y, w at
    t + h, the error estimates (u_h/2 − u_h)/15 of y and w, and y, w, ẇ at the midpoint)."""
    yf, wf = _etd4_step(t, h, y, w, a, y0, Rt, r, delta, beta, kst, omega, g)
    ym, wm = _etd4_step(t, 0.5 * h, y, w, a, y0, Rt, r, delta, beta, kst, omega, g)
    am = _accel_d(t + 0.5 * h, ym, wm, y0, Rt, r, delta, beta, kst, omega, g)
    yn, wn = _etd4_step(t + 0.5 * h, 0.5 * h, ym, wm, am, y0, Rt, r, delta, beta, kst, omega, g)
    ey = (yn - yf) / 15.0
    ew = (wn - wf) / 15.0
    return yn, wn, ey, ew, ym, wm, am


@numba.njit(cache=True)
def _flight_adaptive(kind, R, r, delta, beta, kst, omega, g, phi_d, rtol, max_time, max_steps, rec_t, rec_y):
    """Integrate one flight with the method ``kind`` (DOPRI5 or ETD4).  Returns (status, d_max,
    t_dmax, t_end, n_steps, n_rejected, n_rec).

    status: 0 touched down, 1 max_time reached, 2 max_steps reached, 3 non-finite state,
    4 left through the wall without having been inside (grazing flight, d_max ≈ 0).

    The error of a step is measured against the scales of :func:`_flight_start`; a rejected step
    shrinks by 0.9 err^(-1/5) (at least 0.1×, 0.1× after a non-finite one), an accepted one grows
    by :func:`_step_factor` (at most 5× for dopri5, 4× for etd4).  The events of an accepted
    step are looked for on the quintic Hermite interpolant of each (half) step."""
    Rt, eta_arm, y0, y, w, t, a, sw = _flight_start(R, r, delta, beta, kst, omega, g, phi_d, rtol)
    if kind == DOPRI5:
        k0 = kst * brenner_factor_nb(delta, r)
        h = 0.05 / (k0 + omega) * rtol ** 0.2 * 10.0
        if h > 1e-3:
            h = 1e-3
        fmax = 5.0
    else:
        h = 1e-5
        fmax = 4.0
    d_max = delta
    t_dmax = 0.0
    armed = False
    n_rec = 0
    nrec_max = rec_t.shape[0]
    if nrec_max > 0:
        rec_t[0] = t
        rec_y[0] = y0 + y
        n_rec = 1
    n_steps = 0
    n_rej = 0
    status = 1
    hmin = 1e-15
    an = 0.0j
    ym = 0.0j
    wm = 0.0j
    am = 0.0j
    while t < max_time:
        if n_steps >= max_steps:
            status = 2
            break
        if t + h > max_time:
            h = max_time - t
        if kind == DOPRI5:
            yn, wn, an, ey, ew = _dopri5_step(t, h, y, w, a, y0, Rt, r, delta, beta, kst, omega, g)
        else:
            yn, wn, ey, ew, ym, wm, am = _etd4_doubled(t, h, y, w, a, y0, Rt, r, delta, beta, kst, omega, g)
        gap = delta + _inside(y, y0, Rt)
        if gap < delta:
            gap = delta
        if gap > r:
            gap = r
        sy = rtol * gap
        err = math.sqrt(0.25 * ((ey.real / sy) ** 2 + (ey.imag / sy) ** 2 + (ew.real / sw) ** 2 + (ew.imag / sw) ** 2))
        if not (math.isfinite(err) and math.isfinite(yn.real) and math.isfinite(yn.imag)):
            if h > hmin:
                h *= 0.1
                n_rej += 1
                continue
            status = 3
            break
        if err > 1.0:
            n_rej += 1
            fac = 0.9 * err ** -0.2
            if fac < 0.1:
                fac = 0.1
            h *= fac
            if h < hmin:
                status = 3
                break
            continue
        # accepted step [t, t + h]
        n_steps += 1
        if kind == DOPRI5:
            d_max, t_dmax, armed, event, t_end, p_end = _step_events(
                t, h, y, w, a, yn, wn, an, y0, Rt, r, delta, eta_arm, d_max, t_dmax, armed)
        else:
            an = _accel_d(t + h, yn, wn, y0, Rt, r, delta, beta, kst, omega, g)
            hh = 0.5 * h
            d_max, t_dmax, armed, event, t_end, p_end = _step_events(
                t, hh, y, w, a, ym, wm, am, y0, Rt, r, delta, eta_arm, d_max, t_dmax, armed)
            if event == 0:
                d_max, t_dmax, armed, event, t_end, p_end = _step_events(
                    t + hh, hh, ym, wm, am, yn, wn, an, y0, Rt, r, delta, eta_arm, d_max, t_dmax, armed)
        if event > 0:
            n_rec = _record(rec_t, rec_y, n_rec, t_end, y0 + p_end)
            status = 0 if event == 1 else 4
            return status, d_max, t_dmax, t_end, n_steps, n_rej, n_rec
        t = t + h
        y = yn
        w = wn
        a = an
        n_rec = _record(rec_t, rec_y, n_rec, t, y0 + y)
        h *= _step_factor(err, fmax)
    return status, d_max, t_dmax, t, n_steps, n_rej, n_rec


@numba.njit(cache=True)
def _flight_dopri5(R, r, delta, beta, kst, omega, g, phi_d, rtol, max_time, max_steps, rec_t, rec_y):
    """One flight by Dormand–Prince 5(4) (:func:`_flight_adaptive`)."""
    return _flight_adaptive(DOPRI5, R, r, delta, beta, kst, omega, g, phi_d, rtol, max_time, max_steps, rec_t, rec_y)


@numba.njit(cache=True)
def _flight_etd4(R, r, delta, beta, kst, omega, g, phi_d, rtol, max_time, max_steps, rec_t, rec_y):
    """One flight by the exponential integrator (:func:`_flight_adaptive`): the drag's linear
    part is integrated exactly, so the step is limited by accuracy, not by the 1/k ≈ 80 µs
    stability limit of explicit methods.  Error control by step doubling (local error ≈
    (u_h/2 − u_h)/15); the two half steps are kept."""
    return _flight_adaptive(ETD4, R, r, delta, beta, kst, omega, g, phi_d, rtol, max_time, max_steps, rec_t, rec_y)
