"""The quasi-static sweep (the seed's Figs. 2 and 3): building the schedule of ONE DEM run
(:func:`sweep_plan`, :func:`sweep_config`), cutting its output into steps
(:func:`segment_steps`) and summarising each step and the transitions between them
(:func:`sweep_summary`, :func:`transition_frequencies`)."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Callable, Optional, Sequence

import numpy as np

from .. import analysis as an
from ..config import Config
from ..errors import InputError

log = logging.getLogger(__name__)

#: frequencies are rounded to this many decimals when building schedules (the seed's motor
#: steps are 1/60 Hz; 1e-9 Hz removes float drift of f_from + k·df without changing anything)
_F_DECIMALS = 9


# --------------------------------------------------------------------------------------------
# Sweep: building the schedule
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SweepPlan:
    """The steps of a quasi-static sweep: ``frequency`` [Hz], ``branch`` ("up"/"down") and
    ``durations`` [s] of each step (the seed: 5 min each)."""

    frequency: tuple
    branch: tuple
    durations: tuple

    @property
    def n_steps(self) -> int:
        return len(self.frequency)

    @property
    def starts(self) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum(self.durations)[:-1]])

    @property
    def ends(self) -> np.ndarray:
        return np.cumsum(np.asarray(self.durations, dtype=np.float64))

    @property
    def duration(self) -> float:
        return float(np.sum(self.durations))

    def steps(self) -> list:
        """The ``rotation.steps`` list [[f, duration], …]."""
        return [[float(f), float(d)] for f, d in zip(self.frequency, self.durations)]

    def to_dict(self) -> dict:
        return {"frequency": list(self.frequency), "branch": list(self.branch), "durations": list(self.durations)}


def sweep_plan(f_from: float, f_to: float, df: float, wait: float, order: str = "up-down") -> SweepPlan:
    """Frequencies of the seed's sweep: f_from, f_from + df, …, f_to ("up"), then back
    f_to − df, …, f_from ("down"), every step ``wait`` seconds.  ``order="down-up"`` starts at
    f_to and goes down first; ``"up"``/``"down"`` make a one-way sweep.  The extreme step
    belongs to the first branch.  (f_to − f_from)/df must be an integer (to 1e-6)."""
    for name, v in (("--from", f_from), ("--to", f_to)):
        if not (math.isfinite(v) and v >= 0):
            raise InputError(f"{name}: must be a non-negative frequency [Hz], got {v!r}")
    if not (math.isfinite(df) and df > 0):
        raise InputError(f"--step: must be a positive frequency step [Hz], got {df!r}")
    if not (math.isfinite(wait) and wait > 0):
        raise InputError(f"--wait: must be a positive time [s], got {wait!r}")
    lo, hi = min(f_from, f_to), max(f_from, f_to)
    nf = (hi - lo) / df
    n = int(round(nf))
    if abs(nf - n) > 1e-6 * max(1.0, nf):
        raise InputError(f"--step: ({hi:g} - {lo:g}) / {df:g} = {nf:.6g} is not an integer number of steps")
    up = [round(lo + k * df, _F_DECIMALS) for k in range(n + 1)]
    if order == "up-down":
        fr, br = up + up[-2::-1], ["up"] * len(up) + ["down"] * (len(up) - 1)
    elif order == "down-up":
        dn = up[::-1]
        fr, br = dn + dn[-2::-1], ["down"] * len(dn) + ["up"] * (len(dn) - 1)
    elif order == "up":
        fr, br = up, ["up"] * len(up)
    elif order == "down":
        fr, br = up[::-1], ["down"] * len(up)
    else:
        raise InputError(f"--order: must be up-down, down-up, up or down, got {order!r}")
    return SweepPlan(tuple(fr), tuple(br), (float(wait),) * len(fr))


def sweep_config(cfg: Config, plan: SweepPlan) -> Config:
    """The DEM config of the sweep: ``rotation.kind: steps`` with the plan's steps and
    ``time.duration`` = the whole sweep.  The initial state keeps ``cfg.initial`` (co-rotating
    at the first step's frequency when ``initial.co_rotating``)."""
    return cfg.replace(**{"rotation.kind": "steps", "rotation.steps": plan.steps(),
                          "rotation.frequency": plan.frequency[0], "time.duration": plan.duration})


def plan_from_config(cfg: Config) -> Optional[SweepPlan]:
    """Recover the sweep plan from a run's config (``rotation.kind: steps`` with equal step
    durations; branches from the sign of the frequency change, the first step taking the
    branch of the second).  None when the run is not a steps schedule."""
    if cfg is None or cfg.rotation.kind != "steps" or not cfg.rotation.steps:
        return None
    fr = [float(s[0]) for s in cfg.rotation.steps]
    d = [float(s[1]) for s in cfg.rotation.steps]
    br = []
    for i, f in enumerate(fr):
        ref = fr[i] - fr[i - 1] if i > 0 else (fr[1] - fr[0] if len(fr) > 1 else 1.0)
        br.append("up" if ref >= 0 else "down")
    return SweepPlan(tuple(fr), tuple(br), tuple(d))


def segment_steps(t: np.ndarray, ends: Sequence[float], average: float, starts: Optional[Sequence[float]] = None,
                  rel_tol: float = 1e-3) -> list:
    """For each step ending at ``ends[i]``: the indices of the last k output rows of the step,
    k = max(1, round(``average`` / Δt_out)) with Δt_out the median output interval (the seed:
    20 images in 0.8 s).  A row belongs to step i when start_i < t ≤ end_i (the row at a
    step's end still shows that step's state; the frequency change acts after it; the
    engine's output instants are whole numbers of time steps, so t can fall a hair before the
    nominal cadence); ``rel_tol``·Δt_out absorbs round-off.  ``starts`` default to the
    previous step's end (−∞ for the first).  Returns a list of index arrays (empty: step not
    reached)."""
    t = np.asarray(t, dtype=np.float64)
    if not (average > 0):
        raise InputError(f"--average: must be positive [s], got {average!r}")
    dt_out = float(np.median(np.diff(t))) if t.size >= 2 else float(average)
    k = max(1, int(round(average / dt_out))) if dt_out > 0 else 1
    tol = rel_tol * dt_out
    out = []
    for i, e in enumerate(ends):
        lo = starts[i] if starts is not None else (ends[i - 1] if i else -np.inf)
        idx = np.nonzero((t > lo + tol) & (t <= e + tol))[0]
        out.append(idx[-k:])
    return out


# --------------------------------------------------------------------------------------------
# Sweep: analysis
# --------------------------------------------------------------------------------------------


def sweep_summary(data: dict, *, average: float = 0.8, plan: Optional[SweepPlan] = None, rebin: int = 1,
                  threshold: float = 3.0, q_mode: float = an.SEED_Q_LOW, end_threshold: float = 0.2,
                  intensity: bool = True) -> dict:
    """Per-step summary of a steps run (``data`` from :func:`dem_drum.analysis.read_output`).

    For step i the count profiles of the rows in the last ``average`` s are averaged
    (optionally summed over ``rebin`` adjacent bins first).  Reported per step: frequency,
    branch, number of rows averaged, the averaged profile, its power spectrum, dominant q,
    A_rms (beads/bin) and relative A_rms = A_rms/mean (the order parameter, dimensionless
    like the seed's normalised intensities), the homogeneous level (Poisson, one image:
    1/√n̄ relative), the end-accumulation index, the ring count/spacing and the amplitude of
    mode ``q_mode`` (rounded to an allowed q in a periodic tube).  When snapshots fall in the
    averaging window, also the averaged normalised transmitted intensity (the seed's
    observable), its A_rms (``intensity_a_rms``) and the homogeneous level of that
    (``intensity_homogeneous_level``: the last snapshot's beads at uniformly random z).  ``threshold`` × homogeneous level defines "patterned".
    Returns a JSON-ready dict (arrays as lists) with ``steps`` (list of dicts), ``profiles``
    (n_steps × bins, numpy), ``q``/``power`` and ``transitions``.
    """
    ts = data["timeseries"]
    cfg = data.get("config")
    if plan is None:
        plan = plan_from_config(cfg)
    if plan is None:
        raise InputError(f"{data.get('path', '?')}: not a steps run (rotation.kind != steps); no sweep to summarise")
    L = an.output_length(data)
    periodic = an.output_periodic(data)
    t = np.asarray(ts["t"], dtype=np.float64)
    prof = np.asarray(ts["profile"], dtype=np.float64)
    _check_rebin(rebin, prof.shape[1])
    if not (threshold > 0):
        raise InputError(f"--threshold: must be positive, got {threshold!r}")
    if rebin > 1:
        prof = an.rebin_profile(prof, rebin)
    bins = prof.shape[1]
    freq_rec = np.asarray(ts.get("frequency", np.full(t.shape, np.nan)), dtype=np.float64)
    segs = segment_steps(t, plan.ends, average, plan.starts)
    snaps = data.get("snapshots") or {}
    st_t = np.asarray(snaps.get("t", []), dtype=np.float64)
    position = _snapshot_positions(data) if intensity else None
    have_pos = position is not None and st_t.size > 0 and "radius" in snaps
    ssegs = segment_steps(st_t, plan.ends, average, plan.starts) if have_pos else None
    qm = an.nearest_allowed_q(q_mode, L, periodic)
    steps, profiles, inten_profiles = [], [], []
    for i, idx in enumerate(segs):
        f = plan.frequency[i]
        rec = {"index": i, "frequency": f, "branch": plan.branch[i], "t_end": float(plan.ends[i]),
               "n_rows": int(idx.size)}
        if idx.size == 0:
            rec["reached"] = False
            steps.append(rec)
            profiles.append(np.full(bins, np.nan))
            continue
        rec["reached"] = True
        fr = freq_rec[idx]
        if np.all(np.isfinite(fr)) and np.max(np.abs(fr - f)) > 1e-6 * max(1.0, f):
            log.warning("step %d: recorded frequency %.6g Hz differs from the schedule's %.6g Hz", i, fr.mean(), f)
        p = prof[idx].mean(axis=0)
        profiles.append(p)
        n_beads = float(prof[idx[-1]].sum())
        rec.update(an.profile_summary(p, L, periodic=periodic, q_mode=qm))
        rec["a_rms_relative_single"] = float(np.mean(an.a_rms(prof[idx], relative=True)))
        rec["n_beads"] = n_beads
        rec["homogeneous_level"] = an.poisson_a_rms(n_beads, bins, relative=True) if n_beads > 0 else math.nan
        rec["patterned"] = bool(rec["a_rms_relative"] > threshold * rec["homogeneous_level"])
        if have_pos and ssegs[i].size:
            radius = np.asarray(snaps["radius"], dtype=np.float64)
            R = float(data["attrs"].get("tube_radius", cfg.tube.radius if cfg else math.nan))
            ii = [an.transmitted_intensity(position(k), radius, R, L, bins,
                                           periodic=periodic) for k in ssegs[i]]
            ip = np.mean(ii, axis=0)
            inten_profiles.append(ip)
            rec["intensity_a_rms"] = an.a_rms(ip)
            rec["intensity_images"] = int(len(ii))
            # homogeneous level of the intensity: the same beads (same x, y) at uniformly
            # random z, one image
            pos = position(ssegs[i][-1]).copy()
            pos[:, 2] = np.random.default_rng(12345 + i).uniform(0, L, pos.shape[0])
            rec["intensity_homogeneous_level"] = an.a_rms(
                an.transmitted_intensity(pos, radius, R, L, bins, periodic=periodic))
        else:
            inten_profiles.append(None)
        steps.append(rec)
    profiles = np.array(profiles)
    q, power = an.power_spectrum(np.nan_to_num(profiles / np.nanmean(profiles, axis=1, keepdims=True)), L)
    freqs = np.array([s["frequency"] for s in steps])
    arms = np.array([s.get("a_rms_relative", np.nan) for s in steps])
    hom = np.array([s.get("homogeneous_level", np.nan) for s in steps])
    E = np.array([s.get("end_accumulation", np.nan) for s in steps])
    trans = transition_frequencies(freqs, arms, plan.branch, threshold * hom, end_index=E,
                                   end_threshold=end_threshold, periodic=periodic)
    return {
        "path": data.get("path"), "length": L, "periodic": periodic, "bins": bins, "rebin": rebin,
        "average": average, "threshold": threshold, "q_mode": qm, "plan": plan.to_dict(),
        "steps": steps, "profiles": profiles, "q": q, "power": power,
        "intensity_profiles": inten_profiles if any(x is not None for x in inten_profiles) else None,
        "transitions": trans,
    }


def _check_rebin(rebin: int, bins: int) -> None:
    if int(rebin) != rebin or rebin < 1 or bins % rebin:
        raise InputError(f"--rebin {rebin}: must be a positive integer dividing the {bins} profile bins")


def _snapshot_positions(data: dict) -> Optional[Callable]:
    """k → bead positions (N, 3) float64 of snapshot k: from memory when the snapshots were
    read, else read one at a time from the file (a full-size run's snapshots are GBs)."""
    snaps = data.get("snapshots") or {}
    if "position" in snaps:
        return lambda k: np.asarray(snaps["position"][k], dtype=np.float64)
    path = data.get("path")
    if not path:
        return None
    import h5py

    try:
        with h5py.File(path, "r") as fh:
            if "snapshots/position" not in fh or fh["snapshots/position"].shape[0] == 0:
                return None
    except OSError:
        return None

    def read(k):
        with h5py.File(path, "r") as fh:
            return np.asarray(fh["snapshots/position"][int(k)], dtype=np.float64)

    return read


def transition_frequencies(freqs: Sequence[float], order_parameter: Sequence[float], branch: Sequence[str],
                           threshold, *, end_index: Optional[Sequence[float]] = None, end_threshold: float = 0.2,
                           periodic: bool = False) -> list:
    """Transitions along each branch, in the order the steps were run.

    A pattern transition is a crossing of the order parameter (relative A_rms) through
    ``threshold`` (a number or one per step: ``threshold`` × the homogeneous level) between
    consecutive steps of the same branch; its frequency is the linear interpolation of the
    crossing, and its ``kind`` is ``onset`` (homogeneous → patterned) or ``decay``.  An
    end-accumulation transition is where |E| crosses ``end_threshold`` (not for periodic
    tubes).  Returns a list of dicts {branch, kind, f_before, f_after, f_cross, quantity}.
    """
    f = np.asarray(freqs, dtype=np.float64)
    a = np.asarray(order_parameter, dtype=np.float64)
    th = np.broadcast_to(np.asarray(threshold, dtype=np.float64), a.shape)
    out = []

    def scan(values, thr, quantity, kinds):
        for i in range(1, len(f)):
            v0, v1 = values[i - 1] - thr[i - 1], values[i] - thr[i]
            if not (np.isfinite(v0) and np.isfinite(v1)) or (v0 > 0) == (v1 > 0):
                continue
            fc = f[i - 1] + (f[i] - f[i - 1]) * (v0 / (v0 - v1))
            out.append({"branch": branch[i], "kind": kinds[0] if v1 > 0 else kinds[1],
                        "f_before": float(f[i - 1]), "f_after": float(f[i]), "f_cross": float(fc),
                        "quantity": quantity})

    scan(a, th, "a_rms_relative", ("onset", "decay"))
    if end_index is not None and not periodic:
        e = np.abs(np.asarray(end_index, dtype=np.float64))
        scan(e, np.full(e.shape, end_threshold), "end_accumulation", ("end_accumulation", "end_release"))
    return out
