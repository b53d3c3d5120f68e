"""The single-particle model itself (:mod:`dem_drum.single_particle`): its parameters, the
wall's normal force and the detachment, one flight by the chosen integrator, d_max(f) and the
critical frequency f_c, and the analysis the ``single-particle`` command reports."""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..brenner import brenner_factor_nb
from ..errors import DemDrumError, UnstableError
from .integrators import _flight_dopri5, _flight_etd4
from .scipy_flight import _flight_scipy

log = logging.getLogger("dem_drum.single_particle")

#: integrators: numba Dormand–Prince (default), numba exponential ETDRK4, scipy's solve_ivp methods
METHODS = ("auto", "dopri5", "etd4", "radau", "bdf", "lsoda", "dop853", "rk45")

#: ``auto`` uses etd4 when the bead is overdamped even far from the wall, k_Stokes > this × ω
AUTO_OVERDAMPED = 200.0


@dataclass(frozen=True)
class Params:
    """Physical parameters of the single-particle model (SI)."""

    R: float  #: tube radius [m]
    r: float  #: bead radius [m]
    delta: float  #: wall roughness δ [m]
    rho_p: float  #: bead density [kg/m³]
    rho_f: float  #: fluid density [kg/m³]
    eta: float  #: dynamic viscosity [Pa s]
    g: float  #: |gravity| [m/s²]

    @property
    def R_tilde(self) -> float:
        """Centre distance of a bead resting on the wall, R̃ = R − r − δ."""
        return self.R - self.r - self.delta

    @property
    def beta(self) -> float:
        """(ρ_p − ρ_f)/ρ_p: reduced gravity and net centrifugal force per unit g resp. ω²x."""
        return (self.rho_p - self.rho_f) / self.rho_p

    @property
    def k_stokes(self) -> float:
        """Stokes drag rate 6πηr/m = 9η/(2ρ_p r²) [1/s] (λ = 1)."""
        return 9.0 * self.eta / (2.0 * self.rho_p * self.r**2)

    @property
    def v_stokes(self) -> float:
        """Stokes terminal velocity far from walls, β g / k = 2(ρ_p − ρ_f) g r²/(9η) [m/s]."""
        return self.beta * self.g / self.k_stokes

    def replace(self, **kw) -> "Params":
        return dataclasses.replace(self, **kw)

    def check(self) -> None:
        """Raise DemDrumError for parameters the model cannot describe."""
        for name in ("R", "r", "delta", "rho_p", "rho_f", "eta"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise DemDrumError(f"single-particle model: {name} must be positive and finite, got {v!r}")
        if not (math.isfinite(self.g) and self.g >= 0):
            raise DemDrumError(f"single-particle model: g must be >= 0, got {self.g!r}")
        if self.R_tilde <= 0:
            raise DemDrumError("single-particle model: needs tube.radius > bead.radius + tube.roughness")
        if self.rho_p <= self.rho_f:
            raise DemDrumError("single-particle model: the bead must be denser than the fluid "
                               f"(bead.density {self.rho_p!r} <= fluid.density {self.rho_f!r})")


def params_from_config(cfg, radius: Optional[float] = None, viscosity: Optional[float] = None) -> Params:
    """Params from a :class:`dem_drum.config.Config` (tube, bead, fluid, gravity sections);
    ``radius``/``viscosity`` override the bead radius / fluid viscosity (uncertainty runs).
    The model is always the seed's (eqs. 3–8): ``forces`` switches are not applied here (a
    warning says so when they differ from the seed's set).  A bead not denser than the fluid
    is a ``ConfigError`` naming bead.density."""
    from ..config import ConfigError

    if cfg.bead.density <= cfg.fluid.density:
        raise ConfigError("bead.density", f"the single-particle model needs a bead denser than the fluid "
                                          f"({cfg.bead.density!r} <= fluid.density {cfg.fluid.density!r})")
    F = cfg.forces
    if not (F.gravity and F.drag and F.brenner and F.centrifugal_buoyancy and not F.schiller_naumann
            and not F.added_mass):
        log.warning("the single-particle model always uses the seed's forces (eqs. 4-8); forces.* is ignored")
    p = Params(
        R=cfg.tube.radius,
        r=cfg.bead.radius if radius is None else float(radius),
        delta=cfg.tube.roughness,
        rho_p=cfg.bead.density,
        rho_f=cfg.fluid.density,
        eta=cfg.fluid.viscosity if viscosity is None else float(viscosity),
        g=cfg.gravity,
    )
    p.check()
    return p


# --------------------------------------------------------------------------------------------
# detachment
# --------------------------------------------------------------------------------------------


def normal_force(p: Params, f: float, phi: float) -> float:
    """Wall normal force on a co-rotating bead at angle φ (rad from +x):
    N = (ρ_p − ρ_f) V (ω² R̃ − g sin φ) [N] (derivation in the module docstring)."""
    omega = 2.0 * math.pi * f
    V = 4.0 / 3.0 * math.pi * p.r**3
    return (p.rho_p - p.rho_f) * V * (omega**2 * p.R_tilde - p.g * math.sin(phi))


def detachment_frequency(p: Params) -> float:
    """Frequency above which the bead never leaves the wall: ω² R̃ = g → f = √(g/R̃)/(2π)."""
    return math.sqrt(p.g / p.R_tilde) / (2.0 * math.pi)


def detachment_angle(p: Params, f: float) -> Optional[float]:
    """Detachment angle φ_d [rad] on the ascending side, sin φ_d = ω² R̃ / g; ``None`` when
    ω² R̃ ≥ g (the wall holds the bead all the way round); 0 at f = 0 (the limit)."""
    if not (math.isfinite(f) and f >= 0):
        raise DemDrumError(f"single-particle model: frequency must be >= 0, got {f!r}")
    omega = 2.0 * math.pi * f
    a = omega**2 * p.R_tilde
    if a >= p.g:
        return None
    return math.asin(a / p.g)


# --------------------------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Flight:
    """One flight from detachment to touchdown.

    ``t``, ``x`` (complex lab-frame positions, x + iy) are recorded only when asked for."""

    f_hz: float
    detached: bool
    phi_d: Optional[float]  #: detachment angle [rad]; None when the bead never detaches
    d_max: float  #: max surface-to-wall distance R − r − |x| [m] (0 when not detached)
    t_dmax: float  #: time of d_max after detachment [s]
    t_end: float  #: flight duration (touchdown) [s]
    status: int  #: 0 touched down, 1/2 ran out of time/steps, 4 grazing (d_max ≈ 0)
    n_steps: int
    n_rejected: int
    t: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    x: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, complex))

    @property
    def touchdown_angle(self) -> Optional[float]:
        """Lab-frame angle [rad] where the bead lands, if recorded."""
        return float(np.angle(self.x[-1])) if self.x.size else None


def resolve_method(p: Params, f: float, method: str) -> str:
    """The integrator ``auto`` stands for at frequency f: ``etd4`` when k_Stokes > AUTO_OVERDAMPED·ω
    (overdamped flight), else ``dopri5``; other names are returned unchanged."""
    if method != "auto":
        return method
    return "etd4" if p.k_stokes > AUTO_OVERDAMPED * 2.0 * math.pi * f else "dopri5"


def flight(p: Params, f: float, method: str = "auto", rtol: float = 1e-8, max_time: float = 5.0,
           record: bool = False, max_steps: int = 2_000_000, max_record: int = 200_000) -> Flight:
    """Integrate the flight at frequency ``f`` [Hz] (module docstring).  ``rtol``: for
    ``dopri5`` the local error allowed relative to the current gap clipped to [δ, r]
    (position) and to the Stokes velocity (slip); for the scipy methods their usual rtol with
    atol = rtol·(r, v_Stokes).  ``auto``: ``dopri5``, unless the Stokes drag rate exceeds
    ``AUTO_OVERDAMPED``·ω (e.g. η ≳ 0.05 Pa s for the seed's beads): then the whole flight is
    overdamped, an explicit method is stability-bound throughout (1.4e6 steps at η = 1 Pa s)
    and ``etd4`` needs ~600."""
    p.check()
    if method not in METHODS:
        raise DemDrumError(f"single-particle model: unknown method {method!r} (known: {', '.join(METHODS)})")
    if not (0 < rtol < 1e-2):
        raise DemDrumError(f"single-particle model: rtol must be in (0, 1e-2), got {rtol!r}")
    phi_d = detachment_angle(p, f)
    if phi_d is None or f == 0.0 or p.g == 0.0:
        return Flight(f, False, phi_d, 0.0, 0.0, 0.0, 0, 0, 0)
    omega = 2.0 * math.pi * f
    method = resolve_method(p, f, method)
    if method in ("dopri5", "etd4"):
        nrec = max_record if record else 0
        rec_t = np.zeros(nrec)
        rec_y = np.zeros(nrec, dtype=np.complex128)
        integrate = _flight_dopri5 if method == "dopri5" else _flight_etd4
        status, dm, tdm, tend, ns, nrj, nr = integrate(p.R, p.r, p.delta, p.beta, p.k_stokes, omega, p.g,
                                                              phi_d, rtol, max_time, max_steps, rec_t, rec_y)
        ts, ys = rec_t[:nr], rec_y[:nr]
    else:
        status, dm, tdm, tend, ns, nrj, (ts, ys) = _flight_scipy(p, f, phi_d, method, rtol, max_time, record)
    if status == 3 or not math.isfinite(dm):
        raise UnstableError(f"single-particle model: non-finite state at f = {f} Hz (try a smaller rtol)")
    if status == 2:
        raise UnstableError(f"single-particle model: the flight at f = {f:g} Hz needs more than {max_steps} steps "
                            f"(near-wall drag rate {p.k_stokes * brenner_factor_nb(p.delta, p.r):.3g} 1/s with "
                            f"tube.roughness = {p.delta:g} m); use a larger roughness, a larger single_particle.rtol "
                            f"or single_particle.method etd4")
    if status == 1:
        log.warning("flight at f = %g Hz did not touch down within single_particle.max_time = %g s; "
                    "d_max is over that window", f, max_time)
    x = ys * np.exp(1j * omega * ts) if record else np.zeros(0, complex)
    return Flight(float(f), True, phi_d, max(float(dm), 0.0), float(tdm), float(tend), int(status), int(ns),
                  int(nrj), ts.copy() if record else np.zeros(0), x)


def d_max(p: Params, f: float, **kw) -> float:
    """Maximal surface-to-wall distance [m] of the flight at ``f`` Hz (0 if no detachment)."""
    return flight(p, f, **kw).d_max


def d_max_curve(p: Params, freqs, **kw) -> np.ndarray:
    """d_max at each frequency of ``freqs``."""
    return np.array([d_max(p, float(f), **kw) for f in np.atleast_1d(freqs)])


def critical_frequency(p: Params, f_min: float = 2.0, f_max: float = 5.0, n: int = 61,
                       xtol: float = 1e-7, curve: Optional[tuple] = None, **kw) -> dict:
    """f_c where d_max(f) = 2r on the upper (seed's) branch, by brentq on the highest sign
    change of d_max − 2r found on an ``n``-point scan of [f_min, f_max] (capped at the
    detachment frequency, above which d_max = 0).  Returns a dict with ``f_c`` (None when
    d_max < 2r everywhere on the scan), ``lower_crossing`` and the scan."""
    from scipy.optimize import brentq

    if curve is None:
        freqs = np.linspace(f_min, f_max, n)
        dm = d_max_curve(p, freqs, **kw)
    else:
        freqs, dm = curve
    target = 2.0 * p.r
    s = dm - target
    up = [i for i in range(len(s) - 1) if s[i] >= 0 > s[i + 1]]
    lo_cross = [i for i in range(len(s) - 1) if s[i] < 0 <= s[i + 1]]

    def fun(f):
        return d_max(p, f, **kw) - target

    f_c = None
    if up:
        i = up[-1]
        f_c = brentq(fun, freqs[i], freqs[i + 1], xtol=xtol, rtol=1e-12)
    f_low = None
    if lo_cross:
        i = lo_cross[0]
        f_low = brentq(fun, freqs[i], freqs[i + 1], xtol=xtol, rtol=1e-12)
    return {"f_c": f_c, "lower_crossing": f_low, "freqs": freqs, "d_max": dm}


def analyse(cfg) -> dict:
    """Everything the ``single-particle`` command reports for a Config: the d_max(f) curve,
    f_c at the nominal parameters, its uncertainty, the detachment angle at f_c.

    Uncertainty: f_c is recomputed at each end of every range the config gives
    (bead.radius_min/radius_max — the criterion 2r moves with r — and fluid.viscosity_range);
    per range the larger deviation from the nominal f_c counts, the ranges are combined in
    quadrature (``critical_frequency_uncertainty_hz``); ``critical_frequency_range_hz`` is the
    span of all these f_c (the effect of viscosity is asymmetric)."""
    t0 = time.perf_counter()
    sp = cfg.single_particle
    kw = {"method": sp.method, "rtol": sp.rtol, "max_time": sp.max_time}
    p = params_from_config(cfg)
    f_det = detachment_frequency(p)
    res = critical_frequency(p, sp.f_min, sp.f_max, sp.n_frequencies, **kw)
    f_c = res["f_c"]
    if f_c is None:
        log.warning("d_max < 2r on the whole scan [%g, %g] Hz: no critical frequency", sp.f_min, sp.f_max)
    # uncertainty from the bead-size (and viscosity) range: f_c at the ends of each range
    variations = []
    ranges = []
    if cfg.bead.radius_min is not None or cfg.bead.radius_max is not None:
        ranges.append(("bead.radius", [v for v in (cfg.bead.radius_min, cfg.bead.radius_max) if v is not None],
                       lambda v: params_from_config(cfg, radius=v)))
    if cfg.fluid.viscosity_range is not None:
        ranges.append(("fluid.viscosity", list(cfg.fluid.viscosity_range),
                       lambda v: params_from_config(cfg, viscosity=v)))
    unc_sq = 0.0
    for key, vals, make in ranges:
        fcs = []
        for v in vals:
            pv = make(v)
            rv = critical_frequency(pv, sp.f_min, sp.f_max, max(11, sp.n_frequencies // 3), **kw)
            fcs.append(rv["f_c"])
            variations.append({"key": key, "value": v, "critical_frequency_hz": rv["f_c"]})
        good = [x for x in fcs if x is not None]
        if f_c is not None and good:
            dev = max(abs(x - f_c) for x in good)
            unc_sq += dev**2
    unc = math.sqrt(unc_sq) if (f_c is not None and variations) else None
    vals_fc = [v["critical_frequency_hz"] for v in variations if v["critical_frequency_hz"] is not None]
    f_range = [min(vals_fc + [f_c]), max(vals_fc + [f_c])] if (f_c is not None and vals_fc) else None
    phi_c = detachment_angle(p, f_c) if f_c is not None else None
    fl_c = flight(p, f_c, **kw) if f_c is not None else None
    out = {
        "critical_frequency_hz": f_c,
        "critical_frequency_uncertainty_hz": unc,
        "uncertainty_from": [k for k, _, _ in ranges],
        "critical_frequency_range_hz": f_range,
        "variations": variations,
        "detachment_angle_deg": math.degrees(phi_c) if phi_c is not None else None,
        "flight_time_at_fc_s": fl_c.t_end if fl_c is not None else None,
        "d_max_at_fc_m": fl_c.d_max if fl_c is not None else None,
        "criterion_m": 2.0 * p.r,
        "lower_crossing_hz": res["lower_crossing"],
        "detachment_frequency_hz": f_det,
        "paper_critical_frequency_hz": 3.642,
        "paper_uncertainty_hz": 0.060,
        "method": sp.method,
        "method_at_fc": resolve_method(p, f_c, sp.method) if f_c is not None else None,
        "rtol": sp.rtol,
        "curve": [{"f_hz": float(f), "d_max_m": float(d)} for f, d in zip(res["freqs"], res["d_max"])],
    }
    out["elapsed_s"] = time.perf_counter() - t0
    return out
