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

Modules: :mod:`.sweep` (the sweep's schedule and per-step analysis), :mod:`.jobs`
(independent runs through Dask), :mod:`.quench` (growth rates and f_c), :mod:`.writers`
(JSON, HDF5 summaries, markdown), :mod:`.plots` (Figs. 2–5), :mod:`.cli_args` (the options
the commands share); this module runs the two protocols end to end (:func:`run_sweep`,
:func:`run_quench`) and re-exports the public names of the others.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Callable, Optional, Sequence

from .. import analysis as an
from ..config import Config
from ..errors import DemDrumError, InputError
# the public names of the package live in its modules; re-exported here (and the few private
# ones other modules of dem_drum use)
from .cli_args import add_script_args, configure_script_logging  # noqa: F401
from .jobs import (  # noqa: F401
    _NOT_DEM, Job, JobResult, _execute, _flatten, _reusable, default_run_fn, extendable, is_complete, load_run_fn, mark_complete,
    parameter_jobs, quench_jobs, require_dask, run_jobs, stored_config, stored_config_differences, worker_environment)
from .plots import _agg, plot_quench, plot_sweep  # noqa: F401
from .quench import quench_run_analysis, quench_summary
from .sweep import (  # noqa: F401
    _F_DECIMALS, SweepPlan, _check_rebin, _snapshot_positions, plan_from_config, segment_steps, sweep_config,
    sweep_plan, sweep_summary, transition_frequencies)
from .writers import _jsonable, transitions_markdown, write_json, write_quench_h5, write_report, write_sweep_h5  # noqa: F401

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
    "extendable",
    "mark_complete",
    "stored_config",
    "stored_config_differences",
    "run_jobs",
    "worker_environment",
    "quench_run_analysis",
    "quench_summary",
    "default_run_fn",
    "load_run_fn",
    "require_dask",
    "write_json",
    "write_report",
]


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
