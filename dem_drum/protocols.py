"""The seed's experimental protocols on the DEM: the quasi-static sweep (Figs. 2 and 3) and
the quench from the homogeneous 4 Hz state (Figs. 4 and 5).  ``dem-drum sweep`` and
``dem-drum quench`` (:mod:`dem_drum.commands.sweep`, :mod:`dem_drum.commands.quench`) are thin
command lines over this module.

* Sweep — ONE DEM run whose ``rotation.kind: steps`` schedule is the list of [f, wait]
  pairs up (f_from → f_to) then down (or down then up), each step continuing from the
  previous state (:func:`sweep_plan`, :func:`sweep_config`).  Per step the profile is
  averaged over the last ``average`` seconds of the step (the seed: 20 images in 0.8 s)
  (:func:`segment_steps`, :func:`sweep_summary`), and the transition frequencies are where
  the order parameter crosses a threshold relative to the homogeneous level
  (:func:`transition_frequencies`).
* Quench — independent runs ``rotation.kind: quench`` from ``frequency`` (4 Hz) to each
  final frequency F (:func:`quench_jobs`), executed through Dask distributed
  (:func:`run_jobs`: a LocalCluster by default or an existing scheduler; every run writes its
  own file; a failed run is reported and does not lose the others; a rerun skips finished
  ones).  Growth of the chosen mode and σ(F) → f_c (:func:`quench_summary`).

The DEM is called through a ``run_fn`` with the signature of
``dem_drum.dem.runner.run(cfg, out_path, *, resume=False, overwrite=False, arch="cpu",
progress=False) -> Path`` (dependency injection: tests use a fake).
"""

from __future__ import annotations

import json
import logging
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np

from . import analysis as an
from .config import Config
from .errors import DemDrumError, InputError

log = logging.getLogger(__name__)

__all__ = [
    "SweepPlan",
    "sweep_plan",
    "sweep_config",
    "segment_steps",
    "sweep_summary",
    "transition_frequencies",
    "Job",
    "JobResult",
    "quench_jobs",
    "parameter_jobs",
    "is_complete",
    "mark_complete",
    "stored_config_differences",
    "run_jobs",
    "quench_run_analysis",
    "quench_summary",
    "default_run_fn",
    "load_run_fn",
    "require_dask",
    "write_json",
]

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


# --------------------------------------------------------------------------------------------
# Independent runs through Dask
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Job:
    """One independent DEM run: a ``name`` (also the Dask key), its ``cfg`` and output path;
    ``meta`` is carried into the result (e.g. the final frequency)."""

    name: str
    cfg: Config
    out_path: str
    meta: dict = field(default_factory=dict)


@dataclass
class JobResult:
    """What happened to a job: ``status`` is ``done``, ``skipped`` (already complete) or
    ``failed`` (``error`` holds the one-line reason); ``seconds`` is the wall time."""

    name: str
    out_path: str
    status: str
    error: Optional[str] = None
    seconds: float = 0.0
    meta: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"name": self.name, "out_path": self.out_path, "status": self.status, "error": self.error,
                "seconds": self.seconds, "meta": self.meta}


def quench_jobs(cfg: Config, f_from: float, f_to: Sequence[float], outdir, *, duration: Optional[float] = None,
                quench_time: Optional[float] = None) -> list:
    """One job per final frequency F: ``rotation.kind: quench``, ``rotation.frequency``
    = f_from (the seed: 4.0 Hz, homogeneous), ``rotation.final_frequency`` = F,
    ``rotation.quench_time`` (default: the config's) and ``time.duration`` = quench_time +
    ``duration`` (default: the config's duration after the quench).  Output
    ``outdir/quench_F<F>.h5``."""
    if not (math.isfinite(f_from) and f_from >= 0):
        raise InputError(f"--from: must be a non-negative frequency [Hz], got {f_from!r}")
    if not f_to:
        raise InputError("--to: give at least one final frequency")
    tq = cfg.rotation.quench_time if quench_time is None else float(quench_time)
    if not (math.isfinite(tq) and tq >= 0):
        raise InputError(f"--quench-time: must be >= 0 [s], got {tq!r}")
    dur = cfg.time.duration if duration is None else float(duration)
    if not (math.isfinite(dur) and dur > 0):
        raise InputError(f"--duration: must be positive [s], got {dur!r}")
    jobs, seen = [], set()
    for F in f_to:
        if not (math.isfinite(F) and F >= 0):
            raise InputError(f"--to: must be non-negative frequencies [Hz], got {F!r}")
        name = f"quench_F{F:.4f}".rstrip("0").rstrip(".")
        if name in seen:
            raise InputError(f"--to: frequency {F:g} given twice")
        seen.add(name)
        c = cfg.replace(**{"rotation.kind": "quench", "rotation.frequency": float(f_from),
                           "rotation.final_frequency": float(F), "rotation.quench_time": tq,
                           "time.duration": tq + dur})
        jobs.append(Job(name, c, os.path.join(os.fspath(outdir), name + ".h5"),
                        {"f_from": float(f_from), "f_final": float(F), "quench_time": tq}))
    return jobs


def parameter_jobs(cfg: Config, key: str, values: Sequence, outdir, *, prefix: str = "scan") -> list:
    """Independent runs of ``cfg`` with the dotted ``key`` set to each of ``values`` (seeds,
    parameter scans) for :func:`run_jobs`; output ``outdir/<prefix>_<key>=<value>.h5``.
    Each config is validated (ConfigError names the key)."""
    if not values:
        raise InputError(f"{key}: give at least one value")
    jobs, seen = [], set()
    for v in values:
        c = cfg.replace(**{key: v})
        tag = f"{v:g}" if isinstance(v, float) else str(v)
        name = f"{prefix}_{key.split('.')[-1]}={tag}".replace("/", "_").replace(" ", "")
        if name in seen:
            raise InputError(f"{key}: value {v!r} given twice")
        seen.add(name)
        jobs.append(Job(name, c, os.path.join(os.fspath(outdir), name + ".h5"), {"key": key, "value": v}))
    return jobs


def is_complete(path) -> bool:
    """A run's output is complete when it opens as a dem_drum file and its root attribute
    ``complete`` is true (set by the runner, or by :func:`run_jobs` after the run function
    returned).  Missing, unreadable or partial files are not complete."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        return False
    try:
        import h5py

        with h5py.File(path, "r") as fh:
            if an._decode(fh.attrs.get("schema")) != an.SCHEMA:
                return False
            return bool(fh.attrs.get("complete", False))
    except OSError:
        return False


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, dict):
            out.update(_flatten(v, key))
        else:
            out[key] = v
    return out


def stored_config_differences(path, cfg: Config) -> Optional[list]:
    """Dotted keys where the config stored in output ``path`` (root attribute ``config_yaml``)
    differs from ``cfg`` (the ``single_particle`` section, unused by the DEM, is ignored); []
    when identical, None when the stored config cannot be read."""
    import h5py
    import yaml

    from .config import config_from_dict

    try:
        with h5py.File(os.fspath(path), "r") as fh:
            text = an._decode(fh.attrs.get("config_yaml"))
        old = config_from_dict(yaml.safe_load(text))
    except Exception:  # noqa: BLE001 - unreadable or foreign: treat as unknown
        return None
    fa, fb = _flatten(old.to_dict()), _flatten(cfg.to_dict())
    return sorted(k for k in set(fa) | set(fb) if fa.get(k) != fb.get(k) and not k.startswith(_NOT_DEM))


#: config sections the DEM run does not use (ignored when deciding whether an output is reusable)
_NOT_DEM = ("single_particle.",)


def _reusable(job: "Job", overwrite: bool) -> Optional[str]:
    """For a complete output: None if it can be reused (same config), else the reason it
    cannot (raises nothing); with ``overwrite`` a differing output is simply rerun."""
    diff = stored_config_differences(job.out_path, job.cfg)
    if diff == []:
        return None
    shown = "unreadable stored config" if diff is None else "differs in: " + ", ".join(diff[:5]) + (
        " …" if len(diff) > 5 else "")
    return f"{job.out_path} exists from another run ({shown}); give --overwrite or another -o"


def mark_complete(path) -> None:
    """Set the root attribute ``complete = True`` (if the runner did not)."""
    import h5py

    with h5py.File(os.fspath(path), "a") as fh:
        fh.attrs["complete"] = True


def _execute(run_fn: Callable, job: Job, arch: str, overwrite: bool = False) -> JobResult:
    """Run one job (in a Dask worker or in-process); exceptions become a failed JobResult
    so that one run cannot lose the others."""
    t0 = time.time()
    path = job.out_path
    try:
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        try:
            from .dem.io import checkpoint_path
        except ImportError:  # the engine's naming: OUT.ckpt.h5 next to OUT.h5
            def checkpoint_path(p):
                p = Path(p)
                return p.with_name(p.stem + ".ckpt.h5")
        ckpt = checkpoint_path(path)
        exists = os.path.exists(path)
        resume = exists and os.path.exists(ckpt) and not overwrite
        run_fn(job.cfg, path, resume=resume, overwrite=exists and not resume, arch=arch, progress=False)
        if not os.path.isfile(path):
            raise DemDrumError(f"the run function returned but {path} does not exist")
        if not is_complete(path):
            mark_complete(path)
        return JobResult(job.name, path, "done", None, time.time() - t0, dict(job.meta))
    except BaseException as e:  # noqa: BLE001 - report everything, including UnstableError
        if isinstance(e, KeyboardInterrupt):
            raise
        msg = f"{type(e).__name__}: {e}".splitlines()[0] if str(e) else type(e).__name__
        return JobResult(job.name, path, "failed", msg, time.time() - t0, dict(job.meta))


def require_dask():
    """Import dask.distributed or raise a one-line DemDrumError saying how to install it."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise DemDrumError("dask.distributed is not installed: pip install 'dem_drum[parallel]' "
                           "(or run with --serial)") from None
    return distributed


def run_jobs(jobs: Sequence[Job], run_fn: Callable, *, scheduler: Optional[str] = None,
             n_workers: Optional[int] = None, processes: bool = True, serial: bool = False,
             arch: str = "cpu", on_result: Optional[Callable] = None, overwrite: bool = False) -> list:
    """Run independent jobs; returns one :class:`JobResult` per job, in the jobs' order.

    Finished jobs (:func:`is_complete`, with the same stored config) are skipped without
    starting anything; a complete output of a *different* config is reported ``failed``
    (never silently reused or overwritten) unless ``overwrite``, which reruns it.  The rest
    run through Dask distributed: on the scheduler at ``scheduler`` (an address such as
    ``tcp://host:8786``) when given, else on a LocalCluster of ``n_workers`` workers (default:
    min(jobs, CPU count)), one thread each, in separate processes unless ``processes=False``
    (the DEM's Taichi runtime is per process).  ``serial=True`` runs in this process without
    Dask.  A job whose run raises (or whose worker dies: on a LocalCluster it is not retried)
    is reported ``failed`` with a one-line reason; the others go on.  ``on_result`` is called with each JobResult as it
    arrives.  An incomplete earlier output is resumed when its checkpoint exists, otherwise
    overwritten.
    """
    results: dict = {}
    todo = []
    for j in jobs:
        if is_complete(j.out_path):
            why = _reusable(j, overwrite)
            if why is None:
                r = JobResult(j.name, j.out_path, "skipped", None, 0.0, dict(j.meta))
                log.info("%s: complete, skipped", j.name)
            elif overwrite:
                todo.append(j)
                continue
            else:
                r = JobResult(j.name, j.out_path, "failed", why, 0.0, dict(j.meta))
            results[j.name] = r
            if on_result:
                on_result(r)
        else:
            todo.append(j)
    if len({j.name for j in jobs}) != len(jobs):
        raise InputError("job names must be unique")
    if todo and serial:
        for j in todo:
            r = _execute(run_fn, j, arch, overwrite)
            results[j.name] = r
            if on_result:
                on_result(r)
    elif todo:
        distributed = require_dask()
        cluster = None
        if scheduler:
            try:
                client = distributed.Client(scheduler, timeout="10s")
            except (OSError, TimeoutError) as e:
                raise InputError(f"--scheduler {scheduler}: cannot connect ({e})") from None
        else:
            import dask

            nw = n_workers or max(1, min(len(todo), os.cpu_count() or 1))
            # a run that kills its worker (segfault, out of memory) is failed at once instead of
            # being retried on 3 more workers (dask's default allowed-failures)
            with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
                cluster = distributed.LocalCluster(n_workers=nw, threads_per_worker=1, processes=processes,
                                                   dashboard_address=":0", silence_logs=logging.ERROR)
            client = distributed.Client(cluster)
        try:
            futs = {}
            for j in todo:
                fut = client.submit(_execute, run_fn, j, arch, overwrite, key=f"dem_drum-{j.name}-{os.getpid()}-{time.time_ns()}",
                                    pure=False, retries=0)
                futs[fut.key] = (fut, j)
            for fut in distributed.as_completed([v[0] for v in futs.values()]):
                j = futs[fut.key][1]
                try:
                    r = fut.result()
                except Exception as e:  # worker died (KilledWorker), cancelled, …
                    r = JobResult(j.name, j.out_path, "failed", f"{type(e).__name__}: {e}".splitlines()[0],
                                  0.0, dict(j.meta))
                results[j.name] = r
                if on_result:
                    on_result(r)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    for r in results.values():
        if r.status == "failed":
            log.error("%s failed: %s", r.name, r.error)
    return [results[j.name] for j in jobs]


def add_script_args(p, outdir_default: str, verbose: bool = True) -> None:
    """The command-line options that ``dem-drum sweep`` and ``dem-drum quench`` share
    (``verbose=False``: without ``-v``, which the ``dem-drum`` parser itself has)."""
    p.add_argument("--q", dest="q_mode", type=float, default=149.0,
                   help="tracked mode [rad/m] (seed q_low: 149); rounded to an allowed mode if periodic")
    p.add_argument("--rebin", type=int, default=1, help="sum adjacent profile bins for the analysis (small scenes)")
    p.add_argument("-o", "--outdir", default=outdir_default, help=f"output directory ({outdir_default})")
    p.add_argument("--arch", default="cpu", choices=("cpu", "gpu"),
                   help="DEM backend: cpu (numba engine by default) or gpu (Taichi, CUDA)")
    p.add_argument("--engine", default=None, metavar="MODULE:FUNC",
                   help="run function with the signature of dem_drum.dem.runner.run (default: that)")
    p.add_argument("--overwrite", action="store_true",
                   help="rerun outputs in -o that are complete but come from a different config")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    if verbose:
        p.add_argument("-v", "--verbose", action="count", default=0)


def configure_script_logging(verbose: int) -> None:
    """Logging for the protocols: their progress (INFO) by default, Dask's own INFO chatter
    only with -vv."""
    logging.basicConfig(level=logging.WARNING - 10 * min(verbose + 1, 2), format="%(levelname)s %(message)s")
    log.setLevel(logging.DEBUG if verbose >= 2 else logging.INFO)
    if verbose < 2:
        logging.getLogger("distributed").setLevel(logging.WARNING)


def load_run_fn(spec: Optional[str]) -> Optional[Callable]:
    """``"module:function"`` → that function (a run function with the signature of
    ``dem_drum.dem.runner.run``); None → None (the default engine).  InputError if missing."""
    import importlib

    if spec is None:
        return None
    mod, _, fn = spec.partition(":")
    try:
        return getattr(importlib.import_module(mod), fn)
    except (ImportError, AttributeError, ValueError) as e:
        raise InputError(f"--engine {spec}: cannot load ({e})") from None


def default_run_fn():
    """The DEM's entry point ``dem_drum.dem.runner.run``; a one-line DemDrumError when the
    engine is not available in this installation."""
    try:
        from .dem.runner import run
    except ImportError as e:
        raise DemDrumError(f"the DEM runner dem_drum.dem.runner.run is not available ({e})") from None
    return run


# --------------------------------------------------------------------------------------------
# Quench: analysis
# --------------------------------------------------------------------------------------------


def quench_run_analysis(data: dict, *, q_mode: float = an.SEED_Q_LOW, rebin: int = 1,
                        quench_time: Optional[float] = None, final_frequency: Optional[float] = None) -> dict:
    """Growth of mode q after the quench in one run: A(t) = relative amplitude of the mode
    (:func:`dem_drum.analysis.mode_amplitude` / mean count; q rounded to an allowed mode in a
    periodic tube), t measured from the quench, and the fit of eq. (1)
    (:func:`dem_drum.analysis.fit_growth_rate` with ``direction="growth"``: only growth counts
    as significant; a decaying initial structure gives σ ≤ 0, not significant).  Returns a JSON-ready dict (``t``, ``A`` as
    lists; ``fit`` None when fewer than 6 rows follow the quench or the fit fails)."""
    cfg = data.get("config")
    ts = data["timeseries"]
    L = an.output_length(data)
    periodic = an.output_periodic(data)
    tq = quench_time if quench_time is not None else (cfg.rotation.quench_time if cfg else 0.0)
    F = final_frequency if final_frequency is not None else (cfg.rotation.final_frequency if cfg else math.nan)
    t = np.asarray(ts["t"], dtype=np.float64)
    prof = np.asarray(ts["profile"], dtype=np.float64)
    _check_rebin(rebin, prof.shape[1])
    if rebin > 1:
        prof = an.rebin_profile(prof, rebin)
    q = an.nearest_allowed_q(q_mode, L, periodic)
    A = np.asarray(an.mode_amplitude(prof, L, q, relative=True), dtype=np.float64).reshape(-1)
    sel = t >= tq - 1e-9
    tt, AA = t[sel] - tq, A[sel]
    if tt.size > 1 and np.any(np.diff(tt) <= 0):  # e.g. rows repeated by a resume: keep the last
        keep = np.concatenate([np.diff(tt) > 0, [True]])
        tt, AA = tt[keep], AA[keep]
    out = {"path": data.get("path"), "f_final": float(F), "quench_time": float(tq), "q": float(q),
           "t": tt.tolist(), "A": AA.tolist(), "fit": None, "fit_error": None}
    try:
        out["fit"] = an.fit_growth_rate(tt, AA, direction="growth").to_dict()
    except ValueError as e:
        out["fit_error"] = str(e)
    if tt.size:
        out["final_summary"] = an.profile_summary(prof[sel][-1], L, periodic=periodic, q_mode=q)
    return out


def quench_summary(runs: Sequence[dict], *, bootstrap: int = 500) -> dict:
    """σ(F) of the runs that show significant growth (σ > 0), and the seed's parabola fit
    extrapolated to σ = 0 (:func:`dem_drum.analysis.critical_frequency_from_growth`).  With
    fewer than 3 growing runs (2 for a line) f_c is not computed (``f_c`` NaN, ``note`` says
    why)."""
    rows = []
    for r in runs:
        fit = r.get("fit")
        rows.append({"f_final": r["f_final"], "sigma": fit["sigma"] if fit else math.nan,
                     "sigma_err": fit["sigma_err"] if fit else math.nan,
                     "significant": bool(fit and fit["significant"]), "path": r.get("path")})
    rows.sort(key=lambda x: x["f_final"])
    grow = [x for x in rows if x["significant"] and x["sigma"] > 0 and x["sigma_err"] > 0]
    out = {"runs": rows, "f_c": math.nan, "f_c_err": math.nan, "fit": None, "note": None}
    if len(grow) >= 3:
        f = np.array([x["f_final"] for x in grow])
        s = np.array([x["sigma"] for x in grow])
        e = np.array([x["sigma_err"] for x in grow])
        fit = an.critical_frequency_from_growth(f, s, e, bootstrap=bootstrap)
        out.update(f_c=fit.f_c, f_c_err=fit.f_c_err, fit=fit.to_dict())
        if not math.isfinite(fit.f_c):
            out["note"] = "the parabola has no root where sigma decreases to 0"
    else:
        out["note"] = f"{len(grow)} run(s) with significant growth; the parabola needs at least 3"
    return out


# --------------------------------------------------------------------------------------------
# Output helpers
# --------------------------------------------------------------------------------------------


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def write_json(path, obj) -> None:
    """Write ``obj`` as JSON (numpy converted, NaN/inf → null), atomically."""
    path = os.fspath(path)
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(_jsonable(obj), fh, indent=1)
    os.replace(tmp, path)


def _agg():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def write_sweep_h5(summary: dict, path) -> None:
    """Per-step results of a sweep as HDF5: datasets frequency, branch, a_rms_relative,
    homogeneous_level, q_dominant, end_accumulation, ring_count, mode_amplitude, n_rows,
    profiles (n_steps × bins, averaged counts), q and power (spectra of profile/mean)."""
    import h5py

    st = summary["steps"]
    with h5py.File(os.fspath(path), "w") as fh:
        fh.attrs["schema"] = "dem_drum.sweep_summary"
        fh.attrs["schema_version"] = 1
        fh.attrs["source"] = str(summary.get("path"))
        for k in ("length", "bins", "rebin", "average", "threshold", "q_mode"):
            fh.attrs[k] = summary[k]
        fh.attrs["periodic"] = bool(summary["periodic"])
        fh["frequency"] = np.array([s["frequency"] for s in st], dtype=np.float64)
        fh["branch"] = np.array([s["branch"] for s in st], dtype="S4")
        for k in ("a_rms_relative", "homogeneous_level", "q_dominant", "end_accumulation", "mode_amplitude",
                  "ring_spacing", "a_rms"):
            fh[k] = np.array([s.get(k, np.nan) for s in st], dtype=np.float64)
        fh["ring_count"] = np.array([s.get("ring_count", -1) for s in st], dtype=np.int64)
        fh["n_rows"] = np.array([s["n_rows"] for s in st], dtype=np.int64)
        fh["profiles"] = summary["profiles"]
        fh["q"] = summary["q"]
        fh["power"] = summary["power"]
        if summary.get("intensity_profiles") is not None:
            ip = [x if x is not None else np.full(summary["bins"], np.nan) for x in summary["intensity_profiles"]]
            fh["intensity_profiles"] = np.array(ip)


def transitions_markdown(summary: dict) -> str:
    """The table of transition frequencies (markdown) plus the per-step table."""
    lines = ["| branch | transition | between [Hz] | crossing f [Hz] | quantity |",
             "|---|---|---|---|---|"]
    for t in summary["transitions"]:
        lines.append(f"| {t['branch']} | {t['kind']} | {t['f_before']:.4g} → {t['f_after']:.4g} | "
                     f"{t['f_cross']:.4g} | {t['quantity']} |")
    if not summary["transitions"]:
        lines.append("| – | none: the order parameter never crosses the threshold | | | |")
    lines += ["", f"Threshold: relative A_rms > {summary['threshold']:g} × homogeneous (Poisson) level; "
              "end accumulation: |E| > 0.2.", "",
              "| step | branch | f [Hz] | rows | A_rms/mean | homog. level | q_dom [cm⁻¹] | E | rings "
              "| A_rms(I) | homog. A_rms(I) |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in summary["steps"]:
        if not s.get("reached"):
            lines.append(f"| {s['index']} | {s['branch']} | {s['frequency']:.4g} | 0 | not reached | | | | | | |")
            continue
        lines.append(f"| {s['index']} | {s['branch']} | {s['frequency']:.4g} | {s['n_rows']} | "
                     f"{s['a_rms_relative']:.4g} | {s['homogeneous_level']:.3g} | {s['q_dominant'] / 100:.3g} | "
                     f"{s['end_accumulation']:.3f} | {s['ring_count']} | {s.get('intensity_a_rms', math.nan):.4g} | "
                     f"{s.get('intensity_homogeneous_level', math.nan):.4g} |")
    return "\n".join(lines) + "\n"


def plot_sweep(summary: dict, outdir, prefix: str = "") -> list:
    """Fig. 2 (profiles offset by frequency, up and down, and their power spectra) and
    Fig. 3 (A_rms against f, up and down: the hysteresis loops).  Returns the PNG paths."""
    plt = _agg()
    outdir = Path(outdir)
    st = summary["steps"]
    L = summary["length"]
    prof = summary["profiles"]
    use_int = summary.get("intensity_profiles") is not None and all(
        x is not None for x, s in zip(summary["intensity_profiles"], st) if s.get("reached"))
    bins = prof.shape[1]
    zc = (np.arange(bins) + 0.5) * L / bins * 100  # cm
    fr = np.array([s["frequency"] for s in st])
    df = np.min(np.diff(np.unique(fr))) if np.unique(fr).size > 1 else 0.1
    paths = []
    fig, axes = plt.subplots(2, 2, figsize=(10, 9))
    for col, br in enumerate(("up", "down")):
        idx = [i for i, s in enumerate(st) if s["branch"] == br and s.get("reached")]
        ax, axs = axes[0, col], axes[1, col]
        if not idx:
            ax.set_title(f"{br}: no steps")
            continue
        if use_int:
            curves = [np.asarray(summary["intensity_profiles"][i]) - 1.0 for i in idx]
            ylab = "normalised intensity I/I_hom"
        else:
            curves = [prof[i] / np.mean(prof[i]) - 1.0 for i in idx]
            ylab = "concentration / mean"
        amp = max(np.nanmax(np.abs(c)) for c in curves) or 1.0
        scale = 0.9 * df / amp
        for i, c in zip(idx, curves):
            ax.plot(zc, fr[i] + scale * c, lw=0.7)
        ax.set_title(f"({'ab'[col]}) {'increasing' if br == 'up' else 'decreasing'} f: {ylab} − 1,\n"
                     f"offset by f, {scale:.3g} Hz per unit", fontsize=9)
        ax.set_ylabel("f [Hz]")
        ax.set_xlim(0, L * 100)
        # spectra of the curves shown above (intensity when available, else concentration)
        q, Pc = an.power_spectrum(np.nan_to_num(np.array(curves)), L)
        pmax = float(np.nanmax(Pc[:, 1:])) or 1.0
        ps = 1.8 * df / pmax
        for i, Pi in zip(idx, Pc):
            axs.plot(q[1:] / 100, fr[i] + ps * Pi[1:], lw=0.7)
        axs.axvline(an.SEED_Q_LOW / 100, color="k", ls=":", lw=0.8)
        axs.axvline(an.SEED_Q_HIGH / 100, color="k", ls=":", lw=0.8)
        axs.set_xlim(0, min(q[-1], max(800.0, 10 * q[1])) / 100)
        axs.set_title(f"({'cd'[col]}) power spectra ({br}); dotted: seed's q_low, q_high", fontsize=9)
        axs.set_xlabel("q [cm⁻¹]")
        axs.set_ylabel("f [Hz] (offset power)")
    axes[0, 0].set_xlabel("z [cm]")
    axes[0, 1].set_xlabel("z [cm]")
    fig.tight_layout()
    p2 = outdir / f"{prefix}fig2_patterns.png"
    fig.savefig(p2, dpi=110)
    plt.close(fig)
    paths.append(p2)

    has_int = any("intensity_a_rms" in s for s in st)
    if has_int:
        fig, (ax, axi) = plt.subplots(1, 2, figsize=(11, 4.5))
    else:
        fig, ax = plt.subplots(figsize=(6, 4.5))
    def branch_idx(br, key):
        """Steps of a branch in run order, joined to the step before the branch's first one
        (the turning point belongs to the first branch; drawing it on both closes the loop)."""
        idx = [i for i, s in enumerate(st) if s["branch"] == br and key in s]
        if idx and idx[0] > 0 and key in st[idx[0] - 1]:
            idx = [idx[0] - 1] + idx
        return idx

    for br, mk in (("up", "^-"), ("down", "v-")):
        idx = branch_idx(br, "a_rms_relative")
        if idx:
            ax.plot(fr[idx], [st[i]["a_rms_relative"] for i in idx], mk, label=f"{br}", ms=5)
    idx = [i for i, s in enumerate(st) if s.get("reached")]
    if idx:
        hom = np.array([st[i]["homogeneous_level"] for i in idx])
        order = np.argsort(fr[idx])
        ax.plot(fr[idx][order], hom[order], "k:", lw=1, label="homogeneous (Poisson) level")
        ax.plot(fr[idx][order], summary["threshold"] * hom[order], "k--", lw=0.8, label="threshold")
    for t in summary["transitions"]:
        if t["quantity"] == "a_rms_relative":
            ax.axvline(t["f_cross"], color="C0" if t["branch"] == "up" else "C1", lw=0.6, alpha=0.6)
    ax.set_xlabel("f [Hz]")
    ax.set_ylabel("A_rms / mean of the bead counts")
    ax.set_title("Fig. 3: amplitude of the pattern (counts)")
    ax.legend(fontsize=8)
    if has_int:
        for br, mk in (("up", "^-"), ("down", "v-")):
            idx = branch_idx(br, "intensity_a_rms")
            if idx:
                axi.plot(fr[idx], [st[i]["intensity_a_rms"] for i in idx], mk, label=br, ms=5)
        idx = [i for i, s in enumerate(st) if "intensity_homogeneous_level" in s]
        if idx:
            axi.plot(fr[idx], [st[i]["intensity_homogeneous_level"] for i in idx], "k.", ms=4,
                     label="same beads at random z (one image)")
        axi.set_xlabel("f [Hz]")
        axi.set_ylabel("A_rms of the normalised intensity")
        axi.set_title("the seed's observable (synthetic transmitted light)")
        axi.legend(fontsize=8)
    fig.tight_layout()
    p3 = outdir / f"{prefix}fig3_arms.png"
    fig.savefig(p3, dpi=110)
    plt.close(fig)
    paths.append(p3)
    return paths


def plot_quench(runs: Sequence[dict], qsum: dict, outdir, prefix: str = "") -> list:
    """Fig. 4 (growth of the chosen mode after the quench, fitted exponential, semi-log inset
    of the fit window) and Fig. 5 (σ(f), parabola and f_c).  Returns the PNG paths."""
    plt = _agg()
    outdir = Path(outdir)
    runs = sorted(runs, key=lambda r: r["f_final"])
    n = max(1, len(runs))
    ncol = min(3, n)
    nrow = int(math.ceil(n / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.4 * nrow), squeeze=False)
    for k, r in enumerate(runs):
        ax = axes[k // ncol][k % ncol]
        t, A = np.asarray(r["t"]), np.asarray(r["A"])
        ax.plot(t, A, ".", ms=2)
        fit = r.get("fit")
        title = f"{r['f_final']:.4g} Hz"
        if fit:
            tw = np.linspace(fit["t_start"], fit["t_end"], 50)
            ax.plot(tw, fit["A0"] * np.exp(fit["sigma"] * tw), "r-", lw=1.2)
            title += f": σ = {fit['sigma']:.3g} ± {fit['sigma_err']:.2g} s⁻¹" + ("" if fit["significant"] else " (n.s.)")
        if fit and fit["significant"]:
            ins = ax.inset_axes([0.12, 0.52, 0.4, 0.4])
            w = (t >= fit["t_start"]) & (t <= fit["t_end"])
            ins.semilogy(t[w], A[w], ".", ms=1.5)
            ins.semilogy(tw, fit["A0"] * np.exp(fit["sigma"] * tw), "r-", lw=1)
            from matplotlib.ticker import LogFormatterSciNotation, NullFormatter

            ins.yaxis.set_major_formatter(LogFormatterSciNotation())
            ins.yaxis.set_minor_formatter(NullFormatter())
            ins.tick_params(labelsize=6)
            ins.set_title("fit window, semi-log", fontsize=6)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("t after quench [s]")
        ax.set_ylabel(f"A(q = {r['q'] / 100:.3g} cm⁻¹) / mean")
    for k in range(len(runs), nrow * ncol):
        axes[k // ncol][k % ncol].axis("off")
    fig.tight_layout()
    p4 = outdir / f"{prefix}fig4_growth.png"
    fig.savefig(p4, dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4.5))
    rows = qsum["runs"]
    sig = [x for x in rows if x["significant"] and x["sigma"] > 0]
    ns = [x for x in rows if not (x["significant"] and x["sigma"] > 0) and np.isfinite(x["sigma"])]
    if sig:
        ax.errorbar([x["f_final"] for x in sig], [x["sigma"] for x in sig], [x["sigma_err"] for x in sig],
                    fmt="o", label="growth (fitted)")
    if ns:
        ax.errorbar([x["f_final"] for x in ns], [x["sigma"] for x in ns], [x["sigma_err"] for x in ns],
                    fmt="x", color="gray", label="no significant growth")
    if qsum.get("fit"):
        c = np.array(qsum["fit"]["coeffs"])
        fs = [x["f_final"] for x in rows]
        lo, hi = min(fs), max(max(fs), qsum["f_c"] if np.isfinite(qsum["f_c"]) else max(fs))
        ff = np.linspace(lo - 0.02, hi + 0.02, 200)
        ax.plot(ff, np.polyval(c, ff), "r-", lw=1, label="parabola")
        if np.isfinite(qsum["f_c"]):
            ax.axvspan(qsum["f_c"] - qsum["f_c_err"], qsum["f_c"] + qsum["f_c_err"], color="r", alpha=0.15)
            ax.axvline(qsum["f_c"], color="r", ls="--", lw=0.8,
                       label=f"f_c = {qsum['f_c']:.4g} ± {qsum['f_c_err']:.2g} Hz")
    ax.axhline(0, color="k", lw=0.5)
    ax.axvline(3.641, color="k", ls=":", lw=0.8, label="seed f_c = 3.641 Hz")
    ax.set_xlabel("f [Hz]")
    ax.set_ylabel("σ [s⁻¹]")
    ax.set_title("Fig. 5: growth rate" + (f" ({qsum['note']})" if qsum.get("note") else ""), fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    p5 = outdir / f"{prefix}fig5_sigma.png"
    fig.savefig(p5, dpi=110)
    plt.close(fig)
    return [p4, p5]


def write_quench_h5(runs: Sequence[dict], qsum: dict, path) -> None:
    """σ(F) table and each run's A(t) as HDF5 (groups /runs/<F>)."""
    import h5py

    with h5py.File(os.fspath(path), "w") as fh:
        fh.attrs["schema"] = "dem_drum.quench_summary"
        fh.attrs["schema_version"] = 1
        fh.attrs["f_c"] = qsum["f_c"]
        fh.attrs["f_c_err"] = qsum["f_c_err"]
        rows = qsum["runs"]
        fh["f_final"] = np.array([x["f_final"] for x in rows], dtype=np.float64)
        fh["sigma"] = np.array([x["sigma"] for x in rows], dtype=np.float64)
        fh["sigma_err"] = np.array([x["sigma_err"] for x in rows], dtype=np.float64)
        fh["significant"] = np.array([x["significant"] for x in rows], dtype=bool)
        g = fh.create_group("runs")
        for r in runs:
            h = g.create_group(f"{r['f_final']:.6g}")
            h["t"] = np.asarray(r["t"], dtype=np.float64)
            h["A"] = np.asarray(r["A"], dtype=np.float64)
            h.attrs["q"] = r["q"]


# --------------------------------------------------------------------------------------------
# The two protocols end to end (what the commands call)
# --------------------------------------------------------------------------------------------


def _prepare_outdir(outdir) -> Path:
    outdir = Path(outdir)
    if outdir.exists() and not outdir.is_dir():
        raise InputError(f"-o {outdir}: exists and is not a directory")
    outdir.mkdir(parents=True, exist_ok=True)
    return outdir


def run_sweep(cfg: Config, f_from: float, f_to: float, df: float, wait: float, outdir, *, average: float = 0.8,
              order: str = "up-down", run_fn: Optional[Callable] = None, arch: str = "cpu", rebin: int = 1,
              threshold: float = 3.0, q_mode: float = an.SEED_Q_LOW, plots: bool = True,
              progress: bool = False, overwrite: bool = False) -> dict:
    """The whole sweep: plan → ONE DEM run (``outdir/sweep.h5``; skipped when already
    complete, resumed from its checkpoint when incomplete) → per-step summary
    (``sweep_summary.json``/``.h5``, ``transitions.md``) → Figs. 2 and 3 (PNG).  A complete
    ``sweep.h5`` of a different config is an InputError unless ``overwrite``.
    Returns the summary (without the big arrays) plus the output paths."""
    plan = sweep_plan(f_from, f_to, df, wait, order)
    if not (average > 0) or average > wait:
        raise InputError(f"--average: must be in (0, wait={wait:g}] s, got {average!r}")
    if cfg.output.cadence > average:
        log.warning("output.cadence %.3g s > --average %.3g s: each step is averaged over one row or none",
                    cfg.output.cadence, average)
    scfg = sweep_config(cfg, plan)
    outdir = _prepare_outdir(outdir)
    out = outdir / "sweep.h5"
    job = Job("sweep", scfg, str(out))
    why = _reusable(job, overwrite) if is_complete(out) else "incomplete"
    if why is None:
        log.info("%s is complete (same config): analysing it without rerunning", out)
    else:
        if is_complete(out) and not overwrite:
            raise InputError(why)
        fn = run_fn or default_run_fn()
        r = _execute(fn, job, arch, overwrite)
        if r.status != "done":
            raise DemDrumError(f"sweep run failed: {r.error}")
    data = an.read_output(out, snapshots=False)  # positions are read per snapshot when needed
    summ = sweep_summary(data, average=average, plan=plan, rebin=rebin, threshold=threshold, q_mode=q_mode)
    write_sweep_h5(summ, outdir / "sweep_summary.h5")
    (outdir / "transitions.md").write_text(transitions_markdown(summ), encoding="utf-8")
    files = [str(out), str(outdir / "sweep_summary.h5"), str(outdir / "transitions.md")]
    if plots:
        files += [str(p) for p in plot_sweep(summ, outdir)]
    small = {k: v for k, v in summ.items() if k not in ("profiles", "q", "power", "intensity_profiles")}
    for s in small["steps"]:
        s.pop("positions", None)
    small["files"] = files + [str(outdir / "sweep_summary.json")]
    write_json(outdir / "sweep_summary.json", small)
    return small


def run_quench(cfg: Config, f_from: float, f_to: Sequence[float], outdir, *, duration: Optional[float] = None,
               quench_time: Optional[float] = None, run_fn: Optional[Callable] = None, scheduler: Optional[str] = None,
               n_workers: Optional[int] = None, serial: bool = False, processes: bool = True, arch: str = "cpu",
               q_mode: float = an.SEED_Q_LOW, rebin: int = 1, plots: bool = True, bootstrap: int = 500,
               overwrite: bool = False) -> dict:
    """The whole quench protocol: one job per final frequency (``outdir/quench_F<F>.h5``),
    run through Dask (:func:`run_jobs`), then the growth of mode ``q_mode`` in every finished
    run, σ(F) and f_c (``quench_summary.json``/``.h5``, Figs. 4 and 5).  Failed runs are listed
    in the summary (``jobs``) and left out of the analysis."""
    jobs = quench_jobs(cfg, f_from, f_to, outdir, duration=duration, quench_time=quench_time)
    outdir = _prepare_outdir(outdir)
    fn = run_fn or default_run_fn()

    def report(r: JobResult):
        msg = f"{r.name}: {r.status}" + (f" ({r.error})" if r.error else "") + (f" in {r.seconds:.1f} s" if r.seconds else "")
        (log.error if r.status == "failed" else log.info)(msg)

    results = run_jobs(jobs, fn, scheduler=scheduler, n_workers=n_workers, serial=serial, processes=processes,
                       arch=arch, on_result=report, overwrite=overwrite)
    runs = []
    for j, r in zip(jobs, results):
        if r.status == "failed":
            continue
        try:
            data = an.read_output(j.out_path, snapshots=False)
            runs.append(quench_run_analysis(data, q_mode=q_mode, rebin=rebin, quench_time=j.meta["quench_time"],
                                            final_frequency=j.meta["f_final"]))
        except DemDrumError as e:
            r.status, r.error = "failed", f"analysis: {e}"
            log.error("%s: analysis failed: %s", j.name, e)
    qsum = quench_summary(runs, bootstrap=bootstrap)
    files = []
    if runs:
        write_quench_h5(runs, qsum, outdir / "quench_summary.h5")
        files.append(str(outdir / "quench_summary.h5"))
        if plots:
            files += [str(p) for p in plot_quench(runs, qsum, outdir)]
    summary = {"f_from": f_from, "jobs": [r.to_dict() for r in results], "sigma": qsum,
               "runs": [{k: v for k, v in r.items() if k not in ("t", "A")} for r in runs],
               "files": files + [str(outdir / "quench_summary.json")]}
    write_json(outdir / "quench_summary.json", summary)
    return summary
