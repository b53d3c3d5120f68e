"""Growth rates of seeded axial modes: σ(q, f) for each fluid model (``dem-drum dispersion``).

The seed measures σ by quenching a homogeneous layer and waiting for the q_low mode to grow
out of the noise (Breu, Kruelle & Rehberg 2003, Figs. 4–5; ∂A/∂t = σA, eq. 1).  Growth from
noise costs minutes of simulated time; here the mode is *seeded* instead: every run starts
from the wall monolayer whose axial density is 1 + a·cos(qz + φ) (``initial.modulation``,
``dem_drum.dem.seeding``), co-rotating at a *constant* frequency f, and σ is the rate at
which the amplitude of that mode changes.  In the linear regime that is the growth rate of
the mode whatever its start, so a seeded run measures in seconds what the quench measures in
minutes, and gives the decay rate (σ < 0) where the layer is stable.

One independent DEM run per (f, q, fluid model) (:func:`dispersion_jobs`), executed through
:func:`dem_drum.protocols.run_jobs` (Dask distributed: a LocalCluster or an existing
scheduler; a failed run does not lose the others; a rerun skips finished runs).  Per run
(:func:`run_analysis`): the relative amplitude A(t) of the seeded mode
(:func:`dem_drum.analysis.mode_amplitude` of the axial profile / its mean), and after the
transient ``transient`` [s] — the layer's response to the start (beads leaving the wall,
the wall gap settling) — the fit ln A = ln A₀ + σt of
:func:`dem_drum.analysis.fit_growth_rate` (its automatic window and error bar: statistical
and window-choice parts in quadrature; ``significant`` false when no window shows one e-fold
beyond the noise, then σ is the net trend over the whole post-transient series).

Per fluid model the critical frequency is the zero crossing of σ(q_low, f), q_low the
smallest q of the scan (:func:`zero_crossing`): a weighted polynomial fit σ(f) (a parabola as
in the seed's Fig. 5 when there are 4 or more frequencies, else a straight line) through
:func:`dem_drum.analysis.critical_frequency_from_growth`, its root inside the scanned range
and the uncertainty from the fit's covariance, δf_c² = J C Jᵀ, J = −(f_c^k)_k / σ'(f_c).
No crossing is reported (null, with the reason) when σ does not change sign in the range; a
crossing through rates that ``fit_growth_rate`` marks not significant carries a ``note``
saying so (a layer that merely freezes onto the wall has σ ≈ 0 without any threshold).
The seed itself measured no decay: its f_c is a parabola through the growth rates, extrapolated
to σ = 0.  That estimate is reported beside the crossing (:func:`extrapolated_threshold`: the
runs up to the highest frequency at which modes grew).

Outputs in ``outdir``: ``<run>.h5`` (the DEM output), ``<run>.yaml`` (its resolved config, from
the runner: any run can be repeated with ``dem-drum run <run>.yaml``), ``<run>.json`` (A(t) and
the fit), ``dispersion.json`` (the summary printed by ``--json``) and ``dispersion.png``
(σ against f for each q, σ against q for each f, every fluid model in the same figure).
"""

from __future__ import annotations

import logging
import math
import os
import time
from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np

from . import analysis as an
from . import protocols as pr
from .config import Config, ConfigError
from .errors import DemDrumError, InputError

log = logging.getLogger(__name__)

__all__ = ["FLUID_MODELS", "mode_wavenumber", "dispersion_jobs", "run_analysis", "spectrum_modes", "transport_analysis",
           "water_axial_spectrum", "water_mode_energy", "zero_crossing", "extrapolated_threshold", "growth_bracket", "spectrum_verdict",
           "dispersion_summary", "plot_dispersion", "run_dispersion", "format_table", "branch_modes", "last_rows",
           "window_rates", "profile_series", "section_scan", "mean_rotation", "relaxation_fit", "window_state"]

#: fluid models a scan may name (the config decides which exist: an unknown one is a
#: ConfigError on ``fluid.model`` when its jobs are built)
FLUID_MODELS = ("rigid", "navier_stokes")


def mode_wavenumber(cfg: Config, q: float, unit: str = "mode") -> tuple:
    """``(mode n or None, q [1/m])`` for a requested q: ``unit="mode"`` — q is the integer
    mode number n ≥ 1, q = 2πn/L; ``unit="per_m"`` — q in 1/m, which on a periodic section
    must be one of 2πn/L (to 1e-6).  InputError naming ``--q`` otherwise."""
    L = cfg.tube.length
    if not math.isfinite(q) or q <= 0:
        raise InputError(f"--q: must be positive, got {q!r}")
    if unit == "mode":
        if abs(q - round(q)) > 1e-9 or round(q) < 1:
            raise InputError(f"--q: {q:g} is not a mode number (an integer >= 1; give --q-unit per_m for 1/m)")
        n = int(round(q))
        return n, 2 * math.pi * n / L
    if unit != "per_m":
        raise InputError(f"--q-unit: must be 'mode' or 'per_m', got {unit!r}")
    if cfg.tube.periodic:
        x = q * L / (2 * math.pi)
        n = int(round(x))
        if n < 1 or abs(x - n) > 1e-6 * max(1.0, x):
            k = max(1, n)
            raise InputError(f"--q: {q:g} 1/m does not fit the periodic length {L:g} m (q L / 2 pi = {x:.6g}; "
                             f"nearest allowed: {2 * math.pi * k / L:.6g} 1/m, mode {k})")
        return n, 2 * math.pi * n / L
    return None, float(q)


def _tag(x: float) -> str:
    return f"{x:.4f}".rstrip("0").rstrip(".")


def dispersion_jobs(cfg: Config, frequencies: Sequence[float], qs: Sequence[float], outdir, *,
                    fluids: Sequence[str] = ("rigid",), q_unit: str = "mode", duration: Optional[float] = None,
                    amplitude: Optional[float] = None) -> list:
    """One :class:`dem_drum.protocols.Job` per (fluid, q, f): ``rotation.kind: constant`` at f,
    ``initial.modulation`` with the mode q (amplitude from the config or ``amplitude``),
    ``initial.arrangement: helical``, ``fluid.model`` = fluid, ``time.duration`` (default the
    config's).  Output ``outdir/disp_<fluid>_q<q>_f<f>.h5``; ``meta`` holds f_hz, q_per_m,
    mode and fluid.  Bad values: InputError naming the option, ConfigError naming the key."""
    if not frequencies:
        raise InputError("--f: give at least one frequency [Hz]")
    if not qs:
        raise InputError("--q: give at least one mode")
    if not fluids:
        raise InputError("--fluid: give at least one fluid model")
    for f in frequencies:
        if not (math.isfinite(f) and f > 0):
            raise InputError(f"--f: frequencies must be positive [Hz], got {f!r}")
    if len(set(frequencies)) != len(frequencies):
        raise InputError("--f: a frequency is given twice")
    for fl in fluids:
        if fl not in FLUID_MODELS:
            raise InputError(f"--fluid: unknown fluid model {fl!r} (known: {', '.join(FLUID_MODELS)})")
    if len(set(fluids)) != len(fluids):
        raise InputError("--fluid: a model is given twice")
    dur = cfg.time.duration if duration is None else float(duration)
    if not (math.isfinite(dur) and dur > 0):
        raise InputError(f"--duration: must be positive [s], got {duration!r}")
    amp = cfg.initial.modulation.amplitude if amplitude is None else float(amplitude)
    if not (math.isfinite(amp) and 0 < amp < 1):
        raise InputError(f"--amplitude: the seeded amplitude must be in (0, 1), got {amp!r}"
                         + (" (initial.modulation.amplitude is 0 in the config)" if amplitude is None else ""))
    modes = [mode_wavenumber(cfg, q, q_unit) for q in qs]
    if len({round(m[1], 9) for m in modes}) != len(modes):
        raise InputError("--q: a wavenumber is given twice")
    from .dem.seeding import check_fits

    jobs = []
    checked = set()
    for fl in fluids:
        for n, q in modes:
            for f in frequencies:
                over = {"rotation.kind": "constant", "rotation.frequency": float(f), "time.duration": dur,
                        "fluid.model": fl, "initial.arrangement": "helical",
                        "initial.modulation.amplitude": amp,
                        "initial.modulation.mode": n, "initial.modulation.wavenumber": None if n else q}
                try:
                    c = cfg.replace(**over)
                except ConfigError as e:
                    raise ConfigError(e.key, e.message, f"--fluid {fl} --q {q:g} --f {f:g}") from None
                if q not in checked:  # refuse an unplaceable layer before anything runs
                    check_fits(c)
                    checked.add(q)
                qtag = f"{n}" if n else _tag(q) + "pm"
                name = f"disp_{fl}_q{qtag}_f{_tag(f)}"
                jobs.append(pr.Job(name, c, os.path.join(os.fspath(outdir), name + ".h5"),
                                   {"f_hz": float(f), "q_per_m": float(q), "mode": n, "fluid": fl}))
    return jobs


def run_analysis(data: dict, *, q: float, transient: float = 0.5, rebin: int = 1, min_rise: float = 1.0) -> dict:
    """A(t) of mode ``q`` [1/m] (relative to the mean count) in one run's output and the fit of
    eq. (1) on t ≥ ``transient`` (module docstring).  Returns a JSON-ready dict: ``t``, ``A``,
    ``phase`` (arg of the mode, rad), ``fit`` (:class:`dem_drum.analysis.GrowthFit` as dict or
    None), ``fit_error``, ``A_start``/``A_end``, ``noise_floor`` (the Poisson mean |A| of N
    independent beads, √(π/N)), ``spectrum`` (every mode's growth, :func:`mode_spectrum`)."""
    ts = data["timeseries"]
    L = an.output_length(data)
    t = np.asarray(ts["t"], dtype=np.float64)
    prof = np.asarray(ts["profile"], dtype=np.float64)
    if rebin > 1:
        if prof.shape[1] % rebin:
            raise InputError(f"--rebin: {rebin} does not divide the {prof.shape[1]} profile bins")
        prof = an.rebin_profile(prof, rebin)
    nb = prof.shape[1]
    zc = (np.arange(nb) + 0.5) * (L / nb)
    mean = prof.mean(axis=1)
    c = 2.0 * ((prof - mean[:, None]) @ np.exp(-1j * q * zc)) / nb  # complex amplitude, for the phase
    A = np.asarray(an.mode_amplitude(prof, L, q, relative=True), dtype=np.float64).reshape(-1)
    keep = last_rows(t)
    if not keep.all():  # rows repeated by a resume: keep the last
        t, A, c, mean, prof = t[keep], A[keep], c[keep], mean[keep], prof[keep]
    n_beads = float(np.median(prof.sum(axis=1))) if prof.size else math.nan
    out = {"q_per_m": float(q), "t": t.tolist(), "A": A.tolist(), "phase": np.angle(c).tolist(),
           "transient_s": float(transient), "fit": None, "fit_error": None,
           "A_start": float(A[0]) if A.size else math.nan, "A_end": float(A[-1]) if A.size else math.nan,
           "n_beads": int(round(n_beads)) if math.isfinite(n_beads) else None,
           "noise_floor": math.sqrt(math.pi / n_beads) if n_beads > 0 else math.nan}
    sel = t >= transient - 1e-9
    try:
        out["fit"] = an.fit_growth_rate(t[sel], A[sel], min_rise=min_rise).to_dict()
    except ValueError as e:
        out["fit_error"] = str(e)
    if prof.size and t.size:
        out["spectrum"] = mode_spectrum(t, prof, L, transient=transient, n_max=spectrum_modes(L),
                                        min_rise=min_rise)
    return out


#: every run reports the growth of the axial modes n = 1 … max(SPECTRUM_MODES, ⌊L/SPECTRUM_MIN_WAVELENGTH_M⌋)
#: (q = 2πn/L): at least eight, and in a longer section every wavelength down to the 42.2 mm
#: section's eighth mode, so that sections of different lengths report the same wavelengths
SPECTRUM_MODES = 8
SPECTRUM_MIN_WAVELENGTH_M = 0.0422 / 8


def spectrum_modes(length: float) -> int:
    """The number of axial modes a run of section length ``length`` [m] reports."""
    return max(SPECTRUM_MODES, int(length / SPECTRUM_MIN_WAVELENGTH_M + 1e-9))



def last_rows(t) -> np.ndarray:
    """Boolean mask of the time-series rows to keep when a resumed run wrote some times twice:
    of each run of non-increasing times, the last row (all True for a clean series)."""
    t = np.asarray(t, dtype=np.float64)
    return np.concatenate([np.diff(t) > 0, [True]]) if t.size > 1 else np.ones(t.size, bool)


def profile_series(spec: str):
    """(L [m], t (n,) [s], axial profiles (n, bins)) of a run's HDF5 output, or of a chain
    ``A.h5+B.h5[+C.h5 …]``: each part branched from (or continued) the one before at its first
    time, and its rows replace the earlier parts' from there on (one series, as if one run).  Rows
    a resume wrote twice are kept once (:func:`last_rows`).  A part of another scene (length or
    bins), or one that does not start inside the part before, is a ValueError naming it."""
    def one(path):
        d = an.read_output(path, snapshots=False)
        t = np.asarray(d["timeseries"]["t"], dtype=float)
        p = np.asarray(d["timeseries"]["profile"], dtype=float)
        keep = last_rows(t)
        return an.output_length(d), t[keep], p[keep]

    parts = [one(p) for p in str(spec).split("+")]
    L, t, p = parts[0]
    for k, (Lk, tk, pk) in enumerate(parts[1:], start=1):
        if Lk != L or pk.shape[1] != p.shape[1]:
            raise ValueError(f"{spec}: part {k + 1} is another scene (length or bins differ)")
        if not (t[0] <= tk[0] <= t[-1] + 1e-9):
            raise ValueError(f"{spec}: part {k + 1} starts at {tk[0]:.6g} s, not within the part before "
                             f"({t[0]:.6g} … {t[-1]:.6g} s)")
        sel = t < tk[0] - 1e-9
        t, p = np.concatenate([t[sel], tk]), np.concatenate([p[sel], pk])
    return L, t, p


def _log_slope(t, A):
    """(slope, standard error) of the least-squares line through ln A(t) [1/s] (amplitudes
    floored at 1e-300)."""
    yl = np.log(np.maximum(A, 1e-300))
    X = np.vstack([t - t.mean(), np.ones_like(t)]).T
    coef = np.linalg.lstsq(X, yl, rcond=None)[0]
    s2 = float(((yl - X @ coef) ** 2).sum()) / max(t.size - 2, 1)
    return float(coef[0]), math.sqrt(s2 / float(((t - t.mean()) ** 2).sum()))


def _ar1_correlation_time(x: np.ndarray) -> float:
    """τ = (1 + ρ)/(1 − ρ) [rows], the number of rows per independent one of a first-order
    autoregressive series with lag-one correlation ρ (Bartlett, J. R. Stat. Soc. Suppl. 8, 27
    (1946)), ρ estimated from x with Kendall's bias correction ρ̂ + (1 + 3ρ̂)/n (Biometrika 41,
    403 (1954)), at most 0.99.  At least 1."""
    x = np.asarray(x, dtype=np.float64) - float(np.mean(x))
    n = x.size
    v = float(x @ x)
    if n < 3 or v <= 0.0:
        return 1.0
    rho = float(x[1:] @ x[:-1]) / v
    rho = min(max(rho + (1.0 + 3.0 * rho) / n, 0.0), 0.99)
    return (1.0 + rho) / (1.0 - rho)


def _window_edges(edges: Sequence[float]) -> list:
    """Window edges as floats, or InputError unless there are at least two, increasing."""
    edges = [float(e) for e in edges]
    if len(edges) < 2 or any(b <= a for a, b in zip(edges, edges[1:])):
        raise InputError(f"--windows: need at least two increasing times, got {edges}")
    return edges


def window_rates(t, A, edges: Sequence[float]) -> dict:
    """A mode's rate of change σ over successive windows [edges[i], edges[i+1]] of its relative
    amplitude A(t): per window the least-squares slope of ln A [1/s] and its standard error,
    inflated for the rows' correlation in time by √τ.  τ (``tau_rows``) is the correlation time,
    in rows, of the noise of ln A over all the windows together (the residuals of a cubic through
    ln A on [edges[0], edges[-1]], read as a first-order autoregressive series:
    :func:`_ar1_correlation_time`): one window is too short to measure its own noise's
    correlation, the whole series is not.  The runs' noise is close to that model (3.75 Hz,
    42.2 mm section: lag-one correlation 0.95, and 0.60 and 0.28 at 10 and 20 rows, against
    0.60 and 0.36 for the model).
    Then the weighted straight line through the windows' rates against their mid-times:
    ``trend_per_s2`` dσ/dt with its error propagated from the windows' (not from their scatter
    about the line: a transient's rates fall along a curve, and that is the signal).  A slow
    transient shows as rates falling towards zero (a negative trend several errors from zero for
    a positive σ); exponential growth of eq. (1) as equal rates (trend within its error of
    zero).  Windows with fewer than 6 rows are reported with ``sigma_per_s`` None.  JSON-ready."""
    t = np.asarray(t, dtype=np.float64)
    A = np.asarray(A, dtype=np.float64)
    edges = _window_edges(edges)
    every = (t >= edges[0] - 1e-9) & (t <= edges[-1] + 1e-9) & (A > 0)
    tau = 1.0
    if every.sum() >= 12:
        te, ye = t[every], np.log(A[every])
        x = (te - te.mean()) / max(float(np.ptp(te)), 1e-300)
        tau = _ar1_correlation_time(ye - np.polyval(np.polyfit(x, ye, 3), x))
    rows = []
    for a, b in zip(edges, edges[1:]):
        sel = (t >= a - 1e-9) & (t <= b + 1e-9) & (A > 0)
        row = {"window_s": [a, b], "rows": int(sel.sum()), "sigma_per_s": None, "sigma_err_per_s": None,
               "e_folds": None}
        if sel.sum() >= 6:
            tt = t[sel]
            slope, err = _log_slope(tt, A[sel])
            row.update(sigma_per_s=slope, sigma_err_per_s=err * math.sqrt(min(tau, tt.size / 2.0)),
                       e_folds=slope * (float(tt[-1]) - float(tt[0])))
        rows.append(row)
    ok = [r for r in rows if r["sigma_per_s"] is not None]
    out = {"windows": rows, "tau_rows": tau, "trend_per_s2": None, "trend_err_per_s2": None}
    if len(ok) >= 2:
        tm = np.array([0.5 * sum(r["window_s"]) for r in ok])
        sg = np.array([r["sigma_per_s"] for r in ok])
        w = 1.0 / np.maximum(np.array([r["sigma_err_per_s"] for r in ok]), 1e-150) ** 2     # finite for exact rows
        tb = float((w * tm).sum() / w.sum())
        sxx = float((w * (tm - tb) ** 2).sum())
        if sxx > 0:
            out["trend_per_s2"] = float((w * (tm - tb) * sg).sum() / sxx)
            out["trend_err_per_s2"] = math.sqrt(1.0 / sxx)
    return out


def section_scan(runs: Sequence[dict], edges: Sequence[float], names: Optional[Sequence[str]] = None) -> list:
    """The seeded mode's windowed rates (:func:`window_rates`) of dispersion runs on sections of
    different lengths — σ against the wavelength, one section per seeded wavelength (a periodic
    section of length L holds q = 2πn/L only, so a scan in λ is a scan in L).  ``runs``: the runs'
    JSON objects (``f_hz``, ``mode``, ``q_per_m``, ``fluid``, ``analysis`` with the seeded mode's
    ``t`` and ``A``).  Returns one row per run, sorted by wavelength: ``wavelength_m``
    (2π/q), ``length_m`` (mode·λ), ``f_hz``, ``fluid``, ``n_beads``, ``t_end_s``, the amplitude
    ratio over [edges[0], edges[-1]] and the windows' rates (and ``file``, from ``names``); a run
    that does not reach the last edge (within half its row spacing: the last row of a 6 s run may
    lie a DEM step short of 6 s) is an InputError naming it."""
    rows = []
    for i, d in enumerate(runs):
        try:
            a = d["analysis"]
            t, A = np.asarray(a["t"], dtype=float), np.asarray(a["A"], dtype=float)
            q, n = float(d["q_per_m"]), int(d["mode"])
        except (KeyError, TypeError) as exc:
            raise InputError(f"run {i + 1}: not a dispersion run's JSON (missing {exc})")
        tol = 0.5 * float(np.median(np.diff(t))) if t.size > 1 else 1e-6      # a row's time is a DEM step's multiple
        if t.size == 0 or t[-1] < edges[-1] - tol or t[0] > edges[0] + tol:
            raise InputError(f"run {i + 1} ({2e3 * math.pi / q:.1f} mm, {d.get('f_hz')} Hz): its A(t) covers "
                             f"{t[0] if t.size else 0:.3g} … {t[-1] if t.size else 0:.3g} s, not the windows "
                             f"{edges[0]:g} … {edges[-1]:g} s")
        ia, ib = int(np.argmin(np.abs(t - edges[0]))), int(np.argmin(np.abs(t - edges[-1])))
        lam = 2.0 * math.pi / q
        rows.append({"file": names[i] if names is not None else None, "wavelength_m": lam, "length_m": n * lam, "f_hz": d.get("f_hz"), "fluid": d.get("fluid"),
                     "n_beads": d.get("n_beads"), "t_end_s": float(t[-1]), "amplitude_ratio": float(A[ib] / A[ia]),
                     **window_rates(t, A, edges)})
    return sorted(rows, key=lambda r: r["wavelength_m"])


def mode_spectrum(t, prof, length: float, *, transient: float, n_max: int = SPECTRUM_MODES,
                  min_rise: float = 1.0) -> list:
    """The growth of every axial mode n = 1 … n_max (q = 2πn/L) of a run's profiles, seeded or
    not.  Per mode: the relative amplitude A_n at the transient's end (``A_transient``: the median
    of the first fifth of the rows after it, robust to one sample) and at the last row, the growth
    factor ``gain`` = A_end/A_transient, and ``sigma_late_per_s``: the least-squares slope of
    ln A_n over the second half of the rows after the transient, with its standard error (the
    rows are correlated in time, so it understates the error: read it with the gain).
    ``grew``: gain ≥ 3, A_end ≥ 3× the noise level (``noise_level``: the median A_transient of
    all the modes) and at least ``min_rise`` e-folds at σ_late over that half — an unseeded
    mode that rises out of the lattice's noise late in a run is caught here, where
    :func:`dem_drum.analysis.fit_growth_rate`'s automatic window (made for one seeded mode)
    picks a short noisy stretch of a mode at the noise floor.  JSON-ready rows."""
    t = np.asarray(t, dtype=np.float64)
    prof = np.asarray(prof, dtype=np.float64)
    sel = np.flatnonzero(t >= transient - 1e-9)
    rows = []
    for n in range(1, int(n_max) + 1):
        q = 2.0 * math.pi * n / length
        A = np.asarray(an.mode_amplitude(prof, length, q, relative=True), dtype=np.float64).reshape(-1)
        row = {"n": n, "q_per_m": q, "wavelength_m": length / n, "A_transient": math.nan, "A_end": float(A[-1]),
               "gain": math.nan, "sigma_late_per_s": None, "sigma_late_err_per_s": None, "late_window_s": None,
               "grew": False}
        if sel.size >= 10:
            a0 = float(np.median(A[sel[: max(2, sel.size // 5)]]))
            late = sel[sel.size // 2:]
            tl = t[late]
            slope, err = _log_slope(tl, A[late])
            gain = float(A[-1] / a0) if a0 > 0 else math.nan
            row.update(A_transient=a0, gain=gain, sigma_late_per_s=slope, sigma_late_err_per_s=err,
                       late_window_s=[float(tl[0]), float(tl[-1])])
        rows.append(row)
    # the noise level: the median amplitude of the modes at the transient's end (one of them is seeded)
    a_tr = [r["A_transient"] for r in rows if math.isfinite(r["A_transient"])]
    floor = float(np.median(a_tr)) if a_tr else math.nan
    for r in rows:
        w = r["late_window_s"]
        rise = r["sigma_late_per_s"] * (w[1] - w[0]) if w else 0.0      # e-folds over the late half
        r["noise_level"] = floor
        r["grew"] = bool(math.isfinite(r["gain"]) and r["gain"] >= 3.0 and r["A_end"] >= 3.0 * floor
                         and rise >= min_rise)
    return rows


def branch_modes(t, prof, length: float, *, t_branch: float, settle: float = 0.2,
                 n_max: int = SPECTRUM_MODES, t_before: float = 1.0) -> list:
    """What the axial modes do after a change of schedule at ``t_branch`` (a run continued at
    another frequency, e.g. by ``dem-drum run --branch-from``): per mode n = 1 … n_max the
    relative amplitude at the branch (``A_branch``: the median of the rows in the last 0.1 s
    before it) and at the last row, ``ratio`` = A_end/A_branch, and two least-squares rates of
    ln A_n with their standard errors: ``sigma_before_per_s`` over the ``t_before`` seconds
    before the branch and ``sigma_after_per_s`` from ``settle`` seconds after it (the ramp and
    the water's spin-up) to the end, with ``e_folds_after`` = σ_after × that window.  ``t`` and
    ``prof`` cover both parts (the rows of the run before the branch, then the branch's).
    A mode *decays* after the branch when it lost at least one e-fold at σ_after < 0; it
    *persists* otherwise.  JSON-ready rows."""
    t = np.asarray(t, dtype=np.float64)
    prof = np.asarray(prof, dtype=np.float64)

    def fit(sel):
        return _log_slope(t[sel], A[sel]) if sel.size >= 5 else (None, None)

    pre = np.flatnonzero((t <= t_branch + 1e-12) & (t >= t_branch - t_before))
    at = np.flatnonzero((t <= t_branch + 1e-12) & (t >= t_branch - 0.1))
    post = np.flatnonzero(t >= t_branch + settle - 1e-12)
    if at.size == 0 or post.size < 5:
        raise ValueError(f"branch_modes: need rows up to t = {t_branch:g} s and at least 5 rows after "
                         f"t = {t_branch + settle:g} s")
    window = float(t[post[-1]] - t[post[0]])
    rows = []
    for n in range(1, int(n_max) + 1):
        q = 2.0 * math.pi * n / length
        A = np.asarray(an.mode_amplitude(prof, length, q, relative=True), dtype=np.float64).reshape(-1)
        sb, eb = fit(pre)
        sa, ea = fit(post)
        a0 = float(np.median(A[at]))
        folds = sa * window if sa is not None else None
        rows.append({"n": n, "q_per_m": q, "wavelength_m": length / n, "A_branch": a0, "A_end": float(A[-1]),
                     "ratio": float(A[-1] / a0) if a0 > 0 else math.nan,
                     "sigma_before_per_s": sb, "sigma_before_err_per_s": eb,
                     "sigma_after_per_s": sa, "sigma_after_err_per_s": ea,
                     "after_window_s": [float(t[post[0]]), float(t[post[-1]])], "e_folds_after": folds,
                     "decays": bool(folds is not None and folds <= -1.0)})
    return rows


def fastest_mode(spectrum: Sequence[dict]) -> Optional[dict]:
    """The row of :func:`mode_spectrum` that grew (``grew``) with the largest σ_late, or None."""
    grow = [r for r in spectrum if r.get("grew")]
    return max(grow, key=lambda r: r["sigma_late_per_s"]) if grow else None


def spectrum_verdict(spectrum: Sequence[dict]) -> dict:
    """What :func:`growth_bracket` needs of one run's :func:`mode_spectrum`: ``modes_grew``
    (whether any mode grew) and ``t_end_s`` (the run's last time); empty when the spectrum has
    no late window (a run too short to judge)."""
    late = [m["late_window_s"] for m in spectrum if m.get("late_window_s")]
    if not late:
        return {}
    return {"modes_grew": any(m.get("grew") for m in spectrum), "t_end_s": float(late[0][1])}


def transport_analysis(data: dict, *, q: float) -> dict:
    """What moves the seeded mode q [rad/m], snapshot by snapshot of a run's output ``data``
    (:func:`dem_drum.analysis.read_output` with snapshots): the instantaneous growth rate from the
    beads' axial velocities (:func:`dem_drum.analysis.mode_transport`), split into the beads on
    the wall (gap to the wall < one radius) and the lifted ones (their fluxes add, so do their
    rates); and, for a coupled run, the rate the water's axial velocity beside the wall would
    give if the beads moved with it, σ_water = Re(−iq Û/2 / n̂), Û = (2/n_z)Σ_z ū_z(r_a, z)
    e^{−iqz} the mode of the θ-mean u_z at the radial node nearest R − a (u is relative to the
    wall's rigid rotation, which has no axial part, so it is the lab-frame axial velocity).
    ``sigma_seen`` is the same with the water's axial velocity the beads see (the coupling kernel's
    interpolation of the stored field at the beads, :mod:`dem_drum.fluid.kernel`), and
    ``sigma_seen_film`` with it times each bead's Stokes share 1/λ (a bead held by its wall film
    drifts at u/λ in steady state: :mod:`dem_drum.fluid.coupled`).  Returns lists over the
    snapshots: ``t``, ``amplitude``, ``phase``, ``sigma_inst`` (all beads), ``sigma_wall``,
    ``sigma_lifted``, ``wall_fraction``, ``sigma_water``, ``sigma_seen``, ``sigma_seen_film`` (the
    last three None without water)."""
    sn = data.get("snapshots") or {}
    if "position" not in sn or len(sn["position"]) == 0:
        raise InputError(f"{data.get('path', 'output')}: no bead snapshots to analyse")
    R = float(data["attrs"]["tube_radius"])
    rad = np.asarray(sn["radius"], dtype=np.float64)
    fs = data.get("fluid_snapshots") or {}
    has_water = "mean_velocity" in fs and len(fs["mean_velocity"]) > 0
    out = {k: [] for k in ("t", "amplitude", "phase", "sigma_inst", "sigma_wall", "sigma_lifted", "wall_fraction",
                           "sigma_water", "sigma_seen", "sigma_seen_film")}
    grid = schedule = share = None
    if has_water and "velocity" in fs:
        from .dem.schedule import RotationSchedule
        from .fluid.factory import _stokes_share
        from .fluid.frames import rotation_matrix
        from .fluid.kernel import TransferGrid, interpolate
        from .fluid.radial import half_grid, radial_weights

        cfg = data["config"]
        rr = np.asarray(fs["r"], dtype=np.float64)
        w = radial_weights(half_grid(rr.size)[0]) * R ** 2      # the solver's quadrature weights
        c = cfg.fluid.coupling
        grid = TransferGrid(rr[:-1], len(fs["theta"]), np.asarray(fs["z"], dtype=np.float64), cfg.tube.length, True,
                            w[:-1], c.kernel_width, c.kernel_width_radial)
        schedule = RotationSchedule.from_config(cfg.rotation)
        if cfg.forces.brenner and c.wall_lubrication == "wall":
            share = _stokes_share(R, cfg.tube.roughness, cfg.bead.radius)
        else:
            def share(x):
                return np.ones(len(x))
    for k in range(len(sn["position"])):
        x = np.asarray(sn["position"][k], dtype=np.float64)
        v = np.asarray(sn["velocity"][k], dtype=np.float64)
        z, vz = x[:, 2], v[:, 2]
        m = an.mode_transport(z, vz, q)
        e = np.exp(-1j * q * z)
        nh = e.mean()
        on = _on_wall(x, rad, R)
        parts = [float(np.real(-1j * q * (vz * e * sel).mean() / nh)) for sel in (on, ~on)]
        out["t"].append(float(sn["t"][k]))
        out["amplitude"].append(m["amplitude"])
        out["phase"].append(m["phase"])
        out["sigma_inst"].append(m["sigma_inst"])
        out["sigma_wall"].append(parts[0])
        out["sigma_lifted"].append(parts[1])
        out["wall_fraction"].append(float(on.mean()))
        sw = ss = sf = None
        if has_water and k < len(fs["mean_velocity"]):
            r, zf = np.asarray(fs["r"]), np.asarray(fs["z"])
            j = int(np.argmin(np.abs(r - (R - float(rad.mean())))))
            uz = np.asarray(fs["mean_velocity"][k][2, j], dtype=np.float64)
            U = 2.0 * (uz * np.exp(-1j * q * zf)).mean()
            sw = float(np.real(-1j * q * 0.5 * U / nh))
            if "velocity" in fs and grid is not None:
                phi = float(schedule.angle(float(sn["t"][k])))
                u_seen = interpolate(grid, x @ rotation_matrix(phi), np.asarray(fs["velocity"][k], np.float64)[:, :-1])[:, 2]
                ss = float(np.real(-1j * q * (u_seen * e).mean() / nh))
                sf = float(np.real(-1j * q * (share(x) * u_seen * e).mean() / nh))
        out["sigma_water"].append(sw)
        out["sigma_seen"].append(ss)
        out["sigma_seen_film"].append(sf)
    return out


def _on_wall(x: np.ndarray, rad: np.ndarray, R: float) -> np.ndarray:
    """The beads counted as on the wall: gap to it below one bead radius (positions x (N, 3))."""
    return (R - np.hypot(x[:, 0], x[:, 1]) - rad) < rad


def _water_snapshots(data: dict) -> dict:
    """The fluid's snapshots of a read output, or InputError when it has none."""
    fs = data.get("fluid_snapshots") or {}
    if "velocity" not in fs or len(fs["velocity"]) == 0:
        raise InputError(f"{data.get('path', 'output')}: no snapshots of the water's velocity to analyse")
    return fs


def water_axial_spectrum(data: dict, *, depths: Sequence[float] = (), n_max: Optional[int] = None) -> dict:
    """Where along the axis the coupled water's motion lives, snapshot by snapshot of a run's
    output ``data`` (:func:`dem_drum.analysis.read_output` with the fluid's snapshots): at the
    radial node nearest each depth below the wall (default: one bead radius, where the beads
    ride, and 2 mm), the axial velocity u_z(θ, z) (relative to the wall's rigid rotation, which
    has no axial part) is Fourier-transformed along z and its power averaged over θ, giving each
    axial mode's share E_n / Σ E of the energy for n = 0 … n_max (default: the solver's retained
    K = ⌊n_z/3⌋).  A numerical instability of the grid shows at its shortest retained modes; a
    physical one at the scales it selects: ``share_upper_half`` is the share of the modes
    n > n_max/2.  Returns ``t``, ``nodes`` ({label: r [m]}) and per label lists over snapshots of
    ``rms`` [m/s], ``share`` (n_max + 1 values) and ``share_upper_half``."""
    fs = _water_snapshots(data)
    R = float(data["attrs"]["tube_radius"])
    r = np.asarray(fs["r"], dtype=np.float64)
    nz = len(fs["z"])
    K = nz // 3 if n_max is None else int(n_max)
    if not 1 <= K <= nz // 2:
        raise InputError(f"n_max must be in 1 … {nz // 2}, got {K}")
    if not depths:
        depths = (float(data["config"].bead.radius), 2.0e-3)
    nodes = {}
    for dpt in depths:
        j = int(np.argmin(np.abs(r - (R - float(dpt)))))
        nodes[f"{dpt * 1e3:g} mm"] = j
    out = {"t": [float(x) for x in fs["t"]], "n_max": K, "nodes": {k: float(r[j]) for k, j in nodes.items()}}
    for lab, j in nodes.items():
        rms, share, up = [], [], []
        for k in range(len(fs["velocity"])):
            uz = np.asarray(fs["velocity"][k][2, j], dtype=np.float64)      # (ntheta, nz)
            E = (np.abs(np.fft.rfft(uz, axis=1)) ** 2).mean(axis=0)[: K + 1]
            tot = float(E.sum())
            rms.append(float(np.sqrt((uz ** 2).mean())))
            sh = E / tot if tot > 0 else np.zeros_like(E)
            share.append([float(x) for x in sh])
            up.append(float(sh[K // 2 + 1:].sum()))
        out[lab] = {"rms": rms, "share": share, "share_upper_half": up}
    return out


def water_mode_energy(data: dict, modes: Sequence[tuple] = ((1, 1), (1, 0), (0, 1), (0, 0))) -> dict:
    """The coupled water's kinetic energy per azimuthal × axial Fourier mode, snapshot by snapshot
    of a run's output ``data`` (:func:`dem_drum.analysis.read_output` with the fluid's snapshots):
    E_mn = (ρ/2)∫ |û_mn(r)|² 2πL r dr summed over the mode and its mirror images (±m, ±n), û the
    θ–z Fourier coefficient of u (relative to the wall's rigid rotation, all three components), the
    radial integral by the trapezoid rule over the stored nodes and the axis (u = 0 there except
    in m = 1, whose contribution below the first node, O(r₀²), is left out). The resonant mode of
    the layer's turning weight is (m, n) = (1, 1) on a section one wavelength long
    (:mod:`dem_drum.fluid.response`). Returns ``t``, ``total_j`` and per ``"m,n"`` lists of
    ``energy_j`` and ``share`` (of the total)."""
    fs = _water_snapshots(data)
    cfg = data["config"]
    rho, L = float(cfg.fluid.density), float(an.output_length(data))
    r = np.concatenate([[0.0], np.asarray(fs["r"], dtype=np.float64)])
    nth, nz = len(fs["theta"]), len(fs["z"])
    for m, n in modes:
        if not (0 <= m <= nth // 2 and 0 <= n <= nz // 2):
            raise InputError(f"mode (m, n) = ({m}, {n}) is outside the stored grid ({nth} x {nz})")
    out = {"t": [float(x) for x in fs["t"]], "total_j": [], "modes": {f"{m},{n}": {"energy_j": [], "share": []}
                                                                        for m, n in modes}}
    # each mode's cells in numpy's fft order (a mode and its mirror images, once each)
    cells = {(m, n): sorted({(mm % nth, nn % nz) for mm in (m, -m) for nn in (n, -n)}) for m, n in modes}
    w = 0.5 * rho * 2.0 * math.pi * L
    dr = np.diff(r)[:, None, None]
    for k in range(len(fs["velocity"])):
        u = np.asarray(fs["velocity"][k], dtype=np.float64)                 # (3, nr, ntheta, nz)
        U = np.fft.fft2(u, axes=(2, 3)) / (nth * nz)
        e = (np.abs(U) ** 2).sum(axis=0)                                    # (nr, ntheta, nz)
        e = np.concatenate([np.zeros((1,) + e.shape[1:]), e], axis=0)
        g = e * r[:, None, None]
        Er = 0.5 * ((g[1:] + g[:-1]) * dr).sum(axis=0) * w                  # (ntheta, nz) [J]
        tot = float(Er.sum())
        out["total_j"].append(tot)
        for m, n in modes:
            E = float(sum(Er[i, j] for i, j in cells[(m, n)]))
            out["modes"][f"{m},{n}"]["energy_j"].append(E)
            out["modes"][f"{m},{n}"]["share"].append(E / tot if tot > 0 else 0.0)
    return out


def mean_rotation(data: dict) -> dict:
    """How far the water and the beads turn ahead of the wall, snapshot by snapshot of a run's
    output ``data`` (:func:`dem_drum.analysis.read_output`; Ω(t) the wall's rate from the run's
    rotation schedule, gravity −ŷ).

    * ``water`` (a coupled run's snapshots): at each stored radial node the θ- and z-mean azimuthal
      velocity relative to the wall's rigid rotation over Ωr (``omega_ratio``, > 0 ahead of the
      wall), and the water's angular momentum ahead of rigid rotation as a fraction of rigid
      rotation's, ``angular_momentum_excess`` = ∫ū_θ r² dr / ∫Ωr³ dr (trapezoid over the nodes
      and the axis).
    * ``beads`` (bead snapshots): the mean azimuthal velocity relative to the wall, v_θ − Ωr, of
      the beads on the wall (gap to it below one bead radius, as :func:`transport_analysis`) and of
      the lifted ones, the lifted fraction, and the quartiles of the lifted beads' angle past the
      top of the tube in the direction of rotation [deg] (0 at the top, 90 half-way down the
      descending side); and where along the axis they lift, against the section's longest wave
      q = 2π/L (a dispersion section's seeded mode): with φ the phase of all beads' axial density
      mode ⟨e^{iqz}⟩, the lifted fraction at its crest (cos(qz − φ) > ½, a third of the length)
      and at its trough (cos(qz − φ) < −½), and the ratio of the wall beads' numbers there
      (``crest_lifted_fraction``, ``trough_lifted_fraction``, ``wall_crest_over_trough``; None
      where a region is empty).  A crest whose wall beads stop outnumbering the trough's while its
      lifted fraction rises is a ring grown up to the wall layer's packing.

    Either part is None when its snapshots are missing; both missing is an InputError."""
    from .dem.schedule import RotationSchedule

    cfg = data["config"]
    schedule = RotationSchedule.from_config(cfg.rotation)
    R = float(data["attrs"]["tube_radius"])
    out = {"water": None, "beads": None}
    fs = data.get("fluid_snapshots") or {}
    if "mean_velocity" in fs and len(fs["mean_velocity"]):
        r = np.asarray(fs["r"], dtype=np.float64)
        ra = np.concatenate([[0.0], r])
        w = {"t": [float(x) for x in fs["t"]], "r": r.tolist(), "omega_ratio": [], "angular_momentum_excess": []}
        for k, t in enumerate(w["t"]):
            om = float(schedule.omega(t))
            ut = np.asarray(fs["mean_velocity"][k][1], dtype=np.float64).mean(axis=-1)      # (nr,)
            w["omega_ratio"].append((ut / (om * r)).tolist() if om != 0 else [math.nan] * r.size)
            g = np.concatenate([[0.0], ut * r ** 2])
            num = float(0.5 * ((g[1:] + g[:-1]) * np.diff(ra)).sum())
            w["angular_momentum_excess"].append(num / (om * R ** 4 / 4.0) if om != 0 else math.nan)
        out["water"] = w
    sn = data.get("snapshots") or {}
    if "position" in sn and len(sn["position"]):
        rad = np.asarray(sn["radius"], dtype=np.float64)
        keys = ("t", "wall_slip_m_s", "lifted_slip_m_s", "lifted_fraction", "lifted_angle_quartiles_deg",
                "crest_lifted_fraction", "trough_lifted_fraction", "wall_crest_over_trough")
        b = {k: [] for k in keys}
        q = 2.0 * math.pi / float(cfg.tube.length)
        for k in range(len(sn["position"])):
            t = float(sn["t"][k])
            om = float(schedule.omega(t))
            x = np.asarray(sn["position"][k], dtype=np.float64)
            v = np.asarray(sn["velocity"][k], dtype=np.float64)
            rr = np.hypot(x[:, 0], x[:, 1])
            slip = (x[:, 0] * v[:, 1] - x[:, 1] * v[:, 0]) / np.maximum(rr, 1e-300) - om * rr
            wall = _on_wall(x, rad, R)
            b["t"].append(t)
            b["wall_slip_m_s"].append(float(slip[wall].mean()) if wall.any() else None)
            b["lifted_slip_m_s"].append(float(slip[~wall].mean()) if (~wall).any() else None)
            b["lifted_fraction"].append(float((~wall).mean()))
            phase = np.cos(q * x[:, 2] - np.angle(np.exp(1j * q * x[:, 2]).mean()))
            crest, trough = phase > 0.5, phase < -0.5
            b["crest_lifted_fraction"].append(float((~wall[crest]).mean()) if crest.any() else None)
            b["trough_lifted_fraction"].append(float((~wall[trough]).mean()) if trough.any() else None)
            nt = int((wall & trough).sum())
            b["wall_crest_over_trough"].append(float((wall & crest).sum()) / nt if nt else None)
            if (~wall).any():
                ang = np.degrees(np.arctan2(x[~wall, 1], x[~wall, 0])) - 90.0
                ang = (np.sign(om) if om != 0 else 1.0) * ang
                ang = (ang + 180.0) % 360.0 - 180.0
                b["lifted_angle_quartiles_deg"].append([float(a) for a in np.percentile(ang, [25, 50, 75])])
            else:
                b["lifted_angle_quartiles_deg"].append(None)
        out["beads"] = b
    if out["water"] is None and out["beads"] is None:
        raise InputError(f"{data.get('path', 'output')}: no snapshots of the beads or the water to analyse")
    return out


def relaxation_fit(t, y) -> dict:
    """The least-squares fit of a first-order relaxation y(t) = y_∞ + (y₀ − y_∞)·e^{−(t − t₀)/τ}
    (t₀ the first time) to a series: ``tau_s``, ``y_inf``, ``y0`` with their standard errors
    (``…_err``, from the fit's covariance scaled by its residual variance, so they are
    statistical errors for independent residuals; a snapshot series' correlated noise makes them
    a lower bound), ``rms_residual`` and ``settled``: whether the span holds three τ (else y_∞ is
    an extrapolation, and a straight line passes for a slow relaxation) and τ is determined to
    better than half itself (else a flat, noisy series passes for a fast relaxation).  τ is
    bounded to [10⁻³, 10³]·(t_end − t₀); a series that does not relax (its τ at a bound, or fewer
    than 5 finite points) gives None for the three values and a ``reason``.  The model is the late
    behaviour of a linear system's slowest mode, e.g. the mean azimuthal flow of a periodic tube
    after a change of its forcing (:func:`dem_drum.fluid.theory.viscous_spinup_time`)."""
    from scipy.optimize import curve_fit

    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    ok = np.isfinite(t) & np.isfinite(y)
    t, y = t[ok], y[ok]
    out = {"tau_s": None, "tau_err_s": None, "y_inf": None, "y_inf_err": None, "y0": None, "y0_err": None,
           "rms_residual": None, "points": int(t.size), "settled": False, "reason": None}
    if t.size < 5 or float(np.ptp(t)) <= 0.0:
        out["reason"] = f"{t.size} finite points: a relaxation fit needs at least 5 at different times"
        return out
    t0, span = float(t[0]), float(np.ptp(t))
    lo, hi = 1e-3 * span, 1e3 * span

    def model(tt, yinf, y0, tau):
        return yinf + (y0 - yinf) * np.exp(-(tt - t0) / tau)

    p0 = (float(np.mean(y[-max(2, t.size // 5):])), float(y[0]), span / 3.0)
    try:
        p, C = curve_fit(model, t, y, p0=p0, bounds=([-np.inf, -np.inf, lo], [np.inf, np.inf, hi]), maxfev=20000)
    except (RuntimeError, ValueError) as exc:
        out["reason"] = f"the fit did not converge ({exc})"
        return out
    if not (lo * 1.001 < p[2] < hi / 1.001) or not np.all(np.isfinite(C)):
        out["reason"] = f"no relaxation within the series (tau at its bound, {p[2]:.3g} s)"
        return out
    err = np.sqrt(np.maximum(np.diag(C), 0.0))
    out["settled"] = bool(span >= 3.0 * p[2] and err[2] < 0.5 * p[2])
    out.update(tau_s=float(p[2]), tau_err_s=float(err[2]), y_inf=float(p[0]), y_inf_err=float(err[0]),
               y0=float(p[1]), y0_err=float(err[1]), rms_residual=float(np.sqrt(np.mean((y - model(t, *p)) ** 2))))
    return out


def window_state(data: dict, edges: Sequence[float], *, core: float = 0.5, shell: float = 0.9) -> dict:
    """What the layer and the water do while a mode's windowed rate (:func:`window_rates`)
    changes: the snapshot series of :func:`mean_rotation` of a run's output ``data``, averaged
    over the windows [edges[i], edges[i+1]], and its slow relaxation over [edges[0], edges[-1]].

    * ``windows``: per window the number of snapshots and the means of the water's angular
      momentum excess, its lead ū_θ/(Ωr) at the radial node nearest ``core``·R (the core, which
      the beads' forcing reaches by diffusion from the wall) and at the node nearest ``shell``·R
      (the shell beside the layer, which the lifted beads drive), the beads' lifted fraction and
      the wall and lifted beads' azimuthal slip [m/s], and the lifted fractions at the crest and
      the trough of the section's longest wave with the wall beads' ratio there (None where the
      run stored no such snapshots).
    * ``relaxation``: :func:`relaxation_fit` of the core lead, of the angular momentum excess and
      of the lifted fraction over the whole span.
    * ``viscous_spinup_time_s``: R²/(j₁,₁²ν), the slowest decay time of the mean azimuthal flow of
      a periodic tube (:func:`dem_drum.fluid.theory.viscous_spinup_time`), the water's own time
      to answer a change of the beads' forcing; its ν is the config's fluid.viscosity/density.

    Raises InputError (from :func:`mean_rotation`) for an output without snapshots, and for
    windows that are not increasing."""
    from .fluid.theory import viscous_spinup_time

    edges = _window_edges(edges)
    mr = mean_rotation(data)
    R = float(data["attrs"]["tube_radius"])
    cfg = data["config"]
    series = {}
    w = mr["water"]
    if w is not None:
        r = np.asarray(w["r"], dtype=float)
        jc = int(np.argmin(np.abs(r - core * R)))
        om = np.asarray(w["omega_ratio"], dtype=float)
        tw = np.asarray(w["t"], dtype=float)
        series["core_lead"] = (tw, om[:, jc])
        js = int(np.argmin(np.abs(r - shell * R)))
        series["shell_lead"] = (tw, om[:, js])
        series["angular_momentum_excess"] = (tw, np.asarray(w["angular_momentum_excess"], dtype=float))
    names = ("angular_momentum_excess", "core_lead", "shell_lead", "lifted_fraction", "wall_slip_m_s", "lifted_slip_m_s",
             "crest_lifted_fraction", "trough_lifted_fraction", "wall_crest_over_trough")
    b = mr["beads"]
    if b is not None:
        tb = np.asarray(b["t"], dtype=float)
        for key in (k for k in names if k in b):                  # the beads' scalar series
            series[key] = (tb, np.array([math.nan if x is None else float(x) for x in b[key]]))
    rows = []
    for a, c in zip(edges, edges[1:]):
        row = {"window_s": [a, c], "snapshots": 0}
        for k in names:
            row[k] = None
            if k in series:
                tt, yy = series[k]
                sel = (tt >= a - 1e-9) & (tt <= c + 1e-9) & np.isfinite(yy)
                row["snapshots"] = max(row["snapshots"], int(sel.sum()))
                if sel.any():
                    row[k] = float(yy[sel].mean())
        rows.append(row)
    relax = {}
    for k in ("core_lead", "angular_momentum_excess", "lifted_fraction"):
        if k in series:
            tt, yy = series[k]
            sel = (tt >= edges[0] - 1e-9) & (tt <= edges[-1] + 1e-9)
            relax[k] = relaxation_fit(tt[sel], yy[sel])
    nu = float(cfg.fluid.viscosity) / float(cfg.fluid.density)
    return {"windows": rows, "relaxation": relax, "core_radius_m": (float(r[jc]) if w is not None else None),
            "shell_radius_m": (float(r[js]) if w is not None else None),
            "viscous_spinup_time_s": viscous_spinup_time(R, nu), "kinematic_viscosity_m2_s": nu}


def zero_crossing(f: Sequence[float], sigma: Sequence[float], sigma_err: Sequence[float]) -> dict:
    """The frequency where σ(f) crosses zero (module docstring): ``f_c_hz``, ``f_c_err_hz``,
    ``degree`` (2 from 4 points on, else 1), ``coeffs`` (numpy.polyfit order), ``reason``
    (None, or why there is no crossing: fewer than 2 frequencies, σ of one sign, no root of the
    fit in the range).  Of two roots in the range the one where σ falls with f (the seed's f_c)
    is taken."""
    f = np.asarray(f, dtype=np.float64)
    s = np.asarray(sigma, dtype=np.float64)
    e = np.asarray(sigma_err, dtype=np.float64)
    ok = np.isfinite(f) & np.isfinite(s) & np.isfinite(e) & (e > 0)
    f, s, e = f[ok], s[ok], e[ok]
    out = {"f_c_hz": None, "f_c_err_hz": None, "degree": None, "coeffs": None, "reason": None}
    if np.unique(f).size < 2:
        out["reason"] = f"{np.unique(f).size} frequency with a finite sigma: a crossing needs at least 2"
        return out
    if not (np.any(s > 0) and np.any(s < 0)):
        out["reason"] = (f"sigma does not change sign in {f.min():g}-{f.max():g} Hz "
                         f"(all {'positive' if np.all(s > 0) else 'negative or zero'})")
        return out
    degree = 2 if np.unique(f).size >= 4 else 1
    fit = an.critical_frequency_from_growth(f, s, e, degree=degree)
    coef = np.asarray(fit.coeffs)
    cov = np.asarray(fit.cov)
    roots = np.roots(coef) if abs(coef[0]) > 0 else np.roots(coef[1:])
    roots = roots[np.abs(np.imag(roots)) < 1e-12 * max(1.0, float(np.max(np.abs(roots))) if roots.size else 1.0)]
    roots = np.real(roots)
    lo, hi = float(f.min()), float(f.max())
    inside = [float(r) for r in roots if lo <= r <= hi]
    out.update(degree=degree, coeffs=[float(x) for x in coef])
    if not inside:
        out["reason"] = f"the weighted {'parabola' if degree == 2 else 'line'} has no root in {lo:g}-{hi:g} Hz"
        return out
    d = np.polyder(coef)
    falling = [r for r in inside if np.polyval(d, r) < 0]
    fc = max(falling) if falling else inside[0]
    slope = float(np.polyval(d, fc))
    J = -np.array([fc ** (degree - k) for k in range(degree + 1)]) / slope
    out["f_c_hz"] = fc
    out["f_c_err_hz"] = float(math.sqrt(max(J @ cov @ J, 0.0)))
    return out


def extrapolated_threshold(f: Sequence[float], sigma: Sequence[float], sigma_err: Sequence[float],
                           f_grew_max: Optional[float]) -> dict:
    """The seed's own estimate of f_c (Breu, Kruelle & Rehberg 2003, Fig. 5 and text): the growth
    rates σ(q_low, f) measured where the pattern grows, fitted by a parabola and extrapolated to
    σ = 0 — the seed saw no growth above 3.65 Hz and no decay rates, so its f_c is an
    extrapolation, not a sign change.  Here: the runs at frequencies up to ``f_grew_max`` (the
    highest frequency at which modes grew, :func:`growth_bracket`'s ``highest_growth_hz``, the
    lower end of its bracket when there is one), a weighted
    parabola (4 or more distinct frequencies, else a line) through
    :func:`dem_drum.analysis.critical_frequency_from_growth`, its falling root.  Several
    realisations per frequency are fitted together; when they scatter beyond their own error
    bars (χ²_red > 1) the covariance is scaled by χ²_red.

    Returns ``f_c_extrapolated_hz``, ``f_c_extrapolated_err_hz`` (None without a root) and
    ``extrapolation``: degree, the frequencies and number of runs fitted, χ²_red, and
    ``reason`` when there is no estimate."""
    out = {"f_c_extrapolated_hz": None, "f_c_extrapolated_err_hz": None,
           "extrapolation": {"degree": None, "frequencies_hz": [], "n_runs": 0, "chi2_red": None, "reason": None}}
    ex = out["extrapolation"]
    if f_grew_max is None:
        ex["reason"] = "no frequency at which modes grew"
        return out
    f = np.asarray(f, dtype=np.float64)
    s = np.asarray(sigma, dtype=np.float64)
    e = np.asarray(sigma_err, dtype=np.float64)
    ok = np.isfinite(f) & np.isfinite(s) & np.isfinite(e) & (e > 0) & (f <= f_grew_max * (1 + 1e-12))
    f, s, e = f[ok], s[ok], e[ok]
    nf = np.unique(f).size
    ex.update(frequencies_hz=[float(x) for x in np.unique(f)], n_runs=int(f.size))
    if nf < 2:
        ex["reason"] = f"{nf} frequency with growth and a finite sigma: the extrapolation needs at least 2"
        return out
    degree = 2 if nf >= 4 else 1
    ex["degree"] = degree
    if f.size < degree + 2:
        ex["reason"] = f"{f.size} runs for a degree-{degree} fit: need at least {degree + 2}"
        return out
    fit = an.critical_frequency_from_growth(f, s, e, degree=degree)
    ex["chi2_red"] = float(fit.chi2_red)
    if not math.isfinite(fit.f_c):
        ex["reason"] = f"the weighted {'parabola' if degree == 2 else 'line'} has no falling root"
        return out
    out["f_c_extrapolated_hz"] = float(fit.f_c)
    # the covariance scaled by χ²_red > 1 scales the propagated error by its square root
    out["f_c_extrapolated_err_hz"] = float(fit.f_c_err) * math.sqrt(max(1.0, float(fit.chi2_red)))
    return out


def dispersion_summary(runs: Sequence[dict]) -> dict:
    """``runs`` (one dict per finished run, with f_hz, q_per_m, fluid, sigma_per_s,
    sigma_err_per_s) → per fluid model the zero crossing of σ(q_low, f), q_low the smallest q
    of that model's runs, and the frequencies between which the modes stop growing
    (:func:`growth_bracket`)."""
    fluids = {}
    for fl in sorted({r["fluid"] for r in runs}):
        rr = [r for r in runs if r["fluid"] == fl and r.get("sigma_per_s") is not None]
        if not rr:
            fluids[fl] = {"q_low_per_m": None, "f_c_hz": None, "f_c_err_hz": None, "reason": "no finished run"}
            continue
        qlow = min(r["q_per_m"] for r in rr)
        sel = sorted((r for r in rr if math.isclose(r["q_per_m"], qlow, rel_tol=1e-9)), key=lambda r: r["f_hz"])
        zc = zero_crossing([r["f_hz"] for r in sel], [r["sigma_per_s"] for r in sel],
                           [r["sigma_err_per_s"] for r in sel])
        weak = [r["f_hz"] for r in sel if not r.get("significant")]
        zc["note"] = None
        if zc["f_c_hz"] is not None and weak:
            # a crossing through rates that show less than one e-fold is no evidence of a threshold
            zc["note"] = ("rests on growth rates marked not significant (less than one e-fold in the fit window) at "
                          + ", ".join(f"{f:g}" for f in weak) + " Hz: not evidence of an instability threshold")
        gb = growth_bracket([r for r in runs if r["fluid"] == fl])
        ext = extrapolated_threshold([r["f_hz"] for r in sel], [r["sigma_per_s"] for r in sel],
                                     [r["sigma_err_per_s"] for r in sel], gb["highest_growth_hz"])
        fluids[fl] = {"q_low_per_m": qlow, **zc, **gb, **ext}
    return fluids


def growth_bracket(runs: Sequence[dict]) -> dict:
    """Where the axial modes stop growing, from the runs of one fluid model whose mode spectrum
    was taken (:func:`mode_spectrum`; seeded or not; each run's ``modes_grew``: whether any mode
    grew, and ``t_end_s``: its last time): ``growth_bracket_hz`` = [the highest frequency at
    which some mode grew, the lowest above it at which none did] when every frequency with
    growth lies below every frequency without (the seed's sense: rings below f_c), else None with
    ``growth_bracket_note`` saying why.  A frequency counts as growing when any of its runs had a
    mode that grew.  A run without growth is evidence only over its own length:
    ``no_growth_within_s`` is the shortest of those runs at or above the bracket's upper end.
    ``highest_growth_hz``: the highest frequency at which some mode grew (None if none did),
    with or without a bracket."""
    by_f = {}
    for r in runs:
        if r.get("modes_grew") is None:
            continue
        f = float(r["f_hz"])
        g, e = by_f.get(f, (False, []))
        by_f[f] = (g or bool(r["modes_grew"]), e + ([float(r["t_end_s"])] if r.get("t_end_s") is not None else []))
    out = {"growth_bracket_hz": None, "no_growth_within_s": None, "growth_bracket_note": None,
           "highest_growth_hz": None}
    if not by_f:
        out["growth_bracket_note"] = "no run with a mode spectrum"
        return out
    up = sorted(f for f, (g, _) in by_f.items() if g)
    none = sorted(f for f, (g, _) in by_f.items() if not g)
    out["highest_growth_hz"] = up[-1] if up else None
    if not up or not none:
        out["growth_bracket_note"] = ("a mode grew at every frequency run" if up else "no mode grew at any frequency run")
        return out
    if up[-1] > none[0]:
        out["growth_bracket_note"] = (f"growth at {', '.join(f'{f:g}' for f in up)} Hz and none at "
                                      f"{', '.join(f'{f:g}' for f in none)} Hz interleave: no single threshold")
        return out
    out["growth_bracket_hz"] = [up[-1], none[0]]
    ends = [e for f in none if f >= up[-1] for e in by_f[f][1]]
    out["no_growth_within_s"] = min(ends) if ends else None
    return out


def plot_dispersion(runs: Sequence[dict], fluids: dict, path) -> str:
    """σ against f for each q (left) and σ against q for each f (right: the dispersion
    relation), every fluid model in the same figure (markers/lines per model); the zero
    crossings f_c as vertical bands."""
    plt = pr._agg()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.5))
    markers = {"rigid": "o", "navier_stokes": "s"}
    styles = {"rigid": "-", "navier_stokes": "--"}
    qs = sorted({r["q_per_m"] for r in runs})
    fs = sorted({r["f_hz"] for r in runs})
    cmap = plt.get_cmap("viridis")
    for fl in sorted({r["fluid"] for r in runs}):
        m, ls = markers.get(fl, "^"), styles.get(fl, ":")
        for i, q in enumerate(qs):
            rr = sorted((r for r in runs if r["fluid"] == fl and r["q_per_m"] == q and r["sigma_per_s"] is not None),
                        key=lambda r: r["f_hz"])
            if rr:
                ax.errorbar([r["f_hz"] for r in rr], [r["sigma_per_s"] for r in rr],
                            [r["sigma_err_per_s"] or 0.0 for r in rr], fmt=m + ls, capsize=2,
                            color=cmap(i / max(1, len(qs) - 1)), label=f"{fl}, q = {q / 100:.3g} cm⁻¹")
        for i, f in enumerate(fs):
            rr = sorted((r for r in runs if r["fluid"] == fl and r["f_hz"] == f and r["sigma_per_s"] is not None),
                        key=lambda r: r["q_per_m"])
            if rr:
                bx.errorbar([r["q_per_m"] / 100 for r in rr], [r["sigma_per_s"] for r in rr],
                            [r["sigma_err_per_s"] or 0.0 for r in rr], fmt=m + ls, capsize=2,
                            color=plt.get_cmap("plasma")(i / max(1, len(fs) - 1)), label=f"{fl}, f = {f:g} Hz")
        fc = fluids.get(fl, {})
        if fc.get("f_c_hz") is not None:
            ax.axvspan(fc["f_c_hz"] - fc["f_c_err_hz"], fc["f_c_hz"] + fc["f_c_err_hz"], alpha=0.15, color="r")
            ax.axvline(fc["f_c_hz"], color="r", ls=ls, lw=0.8,
                       label=f"{fl}: f_c = {fc['f_c_hz']:.4g} ± {fc['f_c_err_hz']:.2g} Hz")
        if fc.get("f_c_extrapolated_hz") is not None:
            fe, ee = fc["f_c_extrapolated_hz"], fc["f_c_extrapolated_err_hz"]
            ax.axvspan(fe - ee, fe + ee, alpha=0.12, color="b")
            ax.axvline(fe, color="b", ls=ls, lw=0.8, label=f"{fl}: f_c = {fe:.4g} ± {ee:.2g} Hz (extrapolated)")
    ax.axvline(3.641, color="k", ls=":", lw=0.8, label="seed f_c = 3.641 Hz")
    bx.axvline(an.SEED_Q_LOW / 100, color="k", ls=":", lw=0.8, label="seed q_low")
    for a in (ax, bx):
        a.axhline(0, color="k", lw=0.5)
        a.set_ylabel("σ [s⁻¹]")
        a.legend(fontsize=7)
    ax.set_xlabel("f [Hz]")
    ax.set_title("growth rate of the seeded mode against f", fontsize=9)
    bx.set_xlabel("q [cm⁻¹]")
    bx.set_title("dispersion relation σ(q) at each f", fontsize=9)
    fig.tight_layout()
    fig.savefig(os.fspath(path), dpi=110)
    plt.close(fig)
    return os.fspath(path)


def format_table(summary: dict) -> str:
    """The runs and the zero crossings as a plain-text table."""
    lines = [f"{'fluid':<14} {'f [Hz]':>7} {'q [1/m]':>9} {'mode':>4} {'sigma [1/s]':>12} {'+-':>9} "
             f"{'window [s]':>13} {'sig.':>4} {'N':>7} {'wall [s]':>8}  status"]
    for r in summary["runs"]:
        s = r.get("sigma_per_s")
        w = r.get("window_s")
        lines.append(f"{r['fluid']:<14} {r['f_hz']:>7.4g} {r['q_per_m']:>9.4g} {str(r.get('mode') or '-'):>4} "
                     + (f"{s:>12.4g} {r['sigma_err_per_s']:>9.2g} " if s is not None else f"{'-':>12} {'-':>9} ")
                     + (f"{w[0]:>6.3g}-{w[1]:<6.3g} " if w else f"{'-':>13} ")
                     + f"{('yes' if r.get('significant') else 'no'):>4} {str(r.get('n_beads') or '-'):>7} "
                     + f"{r.get('wall_s') or 0.0:>8.1f}  {r['status']}" + (f" ({r['error']})" if r.get("error") else ""))
    grown = [r for r in summary["runs"] if r.get("fastest_mode")]
    for r in grown:
        m = r["fastest_mode"]
        lines.append(f"{r['fluid']} {r['f_hz']:.4g} Hz: fastest-growing mode n = {m['n']} (wavelength "
                     f"{1e3 * m['wavelength_m']:.3g} mm, q = {m['q_per_m']:.4g} 1/m): x{m['gain']:.3g}, "
                     f"sigma_late = {m['sigma_late_per_s']:.3g} 1/s")
    for fl, fc in summary["fluids"].items():
        if fc.get("f_c_hz") is not None:
            lines.append(f"{fl}: f_c = {fc['f_c_hz']:.4g} +- {fc['f_c_err_hz']:.2g} Hz "
                         f"(zero crossing of sigma(q = {fc['q_low_per_m']:.4g} 1/m, f), degree {fc['degree']})"
                         + (f"; {fc['note']}" if fc.get("note") else ""))
        else:
            lines.append(f"{fl}: f_c = null ({fc.get('reason')})")
        if fc.get("f_c_extrapolated_hz") is not None:
            ex = fc["extrapolation"]
            lines.append(f"{fl}: f_c = {fc['f_c_extrapolated_hz']:.4g} +- {fc['f_c_extrapolated_err_hz']:.2g} Hz "
                         f"extrapolated as the seed does (degree {ex['degree']} through {ex['n_runs']} runs at "
                         + ", ".join(f"{x:g}" for x in ex["frequencies_hz"]) + " Hz, where modes grew)")
        if fc.get("growth_bracket_hz"):
            lo, hi = fc["growth_bracket_hz"]
            within = fc.get("no_growth_within_s")
            lines.append(f"{fl}: modes grow at {lo:g} Hz and none at {hi:g} Hz and above"
                         + (f" (within {within:.3g} s)" if within is not None else "") + ": the threshold lies between")
    return "\n".join(lines)


def run_dispersion(cfg: Config, frequencies: Sequence[float], qs: Sequence[float], outdir, *,
                   fluids: Sequence[str] = ("rigid",), q_unit: str = "mode", duration: Optional[float] = None,
                   amplitude: Optional[float] = None, transient: float = 0.5, run_fn: Optional[Callable] = None,
                   scheduler: Optional[str] = None, n_workers: Optional[int] = None, serial: bool = False,
                   processes: bool = True, arch: str = "cpu", rebin: int = 1, plots: bool = True,
                   overwrite: bool = False) -> dict:
    """The whole scan (module docstring): jobs → :func:`dem_drum.protocols.run_jobs` → per run
    :func:`run_analysis` (``<run>.json``) → :func:`dispersion_summary` → ``dispersion.json``
    and ``dispersion.png``.  Returns the summary: ``runs`` (f_hz, q_per_m, mode, fluid,
    sigma_per_s, sigma_err_per_s, window_s, significant, n_beads, wall_s, status, error,
    files), ``fluids`` (per model: q_low_per_m, f_c_hz, f_c_err_hz, reason, …) and
    ``files``."""
    if not (math.isfinite(transient) and transient >= 0):
        raise InputError(f"--transient: must be >= 0 [s], got {transient!r}")
    if rebin < 1:
        raise InputError(f"--rebin: must be >= 1, got {rebin}")
    jobs = dispersion_jobs(cfg, frequencies, qs, outdir, fluids=fluids, q_unit=q_unit, duration=duration,
                           amplitude=amplitude)
    if transient >= jobs[0].cfg.time.duration:
        raise InputError(f"--transient: {transient:g} s leaves nothing of the {jobs[0].cfg.time.duration:g} s runs to fit")
    outdir = pr._prepare_outdir(outdir)
    fn = run_fn or pr.default_run_fn()

    def report(r):
        (log.error if r.status == "failed" else log.info)(
            f"{r.name}: {r.status}" + (f" ({r.error})" if r.error else "") + (f" in {r.seconds:.1f} s" if r.seconds else ""))

    t0 = time.time()
    results = pr.run_jobs(jobs, fn, scheduler=scheduler, n_workers=n_workers, serial=serial, processes=processes,
                          arch=arch, on_result=report, overwrite=overwrite)
    runs = []
    for j, r in zip(jobs, results):
        row = {**j.meta, "sigma_per_s": None, "sigma_err_per_s": None, "window_s": None, "significant": False,
               "n_beads": None, "wall_s": r.seconds, "status": r.status, "error": r.error,
               "files": {"h5": j.out_path, "config": os.fspath(Path(j.out_path).with_suffix(".yaml"))}}
        jpath = Path(j.out_path).with_suffix(".json")
        if r.status != "failed":
            try:
                data = an.read_output(j.out_path, snapshots=False)
                ra = run_analysis(data, q=j.meta["q_per_m"], transient=transient, rebin=rebin)
                if r.status == "skipped" and jpath.exists():  # the wall time of the run that made it
                    try:
                        import json

                        row["wall_s"] = json.loads(jpath.read_text()).get("wall_s", r.seconds)
                    except (OSError, ValueError):
                        pass
                fit = ra["fit"]
                row.update(n_beads=ra["n_beads"], A_start=ra["A_start"], A_end=ra["A_end"],
                           noise_floor=ra["noise_floor"])
                spec = ra.get("spectrum") or []
                fm = fastest_mode(spec)
                row["fastest_mode"] = None if fm is None else {k: fm[k] for k in (
                    "n", "q_per_m", "wavelength_m", "gain", "sigma_late_per_s", "sigma_late_err_per_s")}
                row.update(spectrum_verdict(spec))
                if fit:
                    row.update(sigma_per_s=fit["sigma"], sigma_err_per_s=fit["sigma_err"],
                               window_s=[fit["t_start"], fit["t_end"]], significant=fit["significant"])
                else:
                    row["error"] = f"fit: {ra['fit_error']}"
                pr.write_json(jpath, {**row, "config_yaml_path": row["files"]["config"], "analysis": ra})
                row["files"]["json"] = os.fspath(jpath)
            except DemDrumError as e:
                row.update(status="failed", error=f"analysis: {e}")
        runs.append(row)
    fluids_out = dispersion_summary([r for r in runs if r["status"] != "failed"] or runs)
    for fl in fluids:
        fluids_out.setdefault(fl, {"q_low_per_m": None, "f_c_hz": None, "f_c_err_hz": None, "reason": "no finished run"})
    summary = {"runs": runs, "fluids": fluids_out, "transient_s": transient, "wall_s": time.time() - t0,
               "files": []}
    if plots and any(r["sigma_per_s"] is not None for r in runs):
        summary["files"].append(plot_dispersion(runs, fluids_out, outdir / "dispersion.png"))
    summary["files"].append(os.fspath(outdir / "dispersion.json"))
    pr.write_json(outdir / "dispersion.json", summary)
    return summary
