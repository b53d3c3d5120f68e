"""Independent DEM runs through Dask distributed: :class:`Job`, :class:`JobResult`, the jobs of
a quench series or a parameter scan (:func:`quench_jobs`, :func:`parameter_jobs`), completeness
and reuse of outputs (:func:`is_complete`, :func:`stored_config_differences`) and
:func:`run_jobs` (a LocalCluster or an existing scheduler; one failed run never loses the
others).  The DEM is called through a ``run_fn`` with the signature of
``dem_drum.dem.runner.run`` (:func:`default_run_fn`, :func:`load_run_fn`)."""

from __future__ import annotations

import contextlib
import logging
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional, Sequence

from .. import analysis as an
from ..config import Config
from ..errors import DemDrumError, InputError

log = logging.getLogger(__name__)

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


def stored_config(path) -> Optional[Config]:
    """The config stored in output ``path`` (root attribute ``config_yaml``), None when it cannot
    be read."""
    import h5py
    import yaml

    from ..config import config_from_dict

    try:
        with h5py.File(os.fspath(path), "r") as fh:
            text = an._decode(fh.attrs.get("config_yaml"))
        return config_from_dict(yaml.safe_load(text))
    except Exception:  # noqa: BLE001 - unreadable or foreign: treat as unknown
        return None


def _config_differences(old: Config, cfg: Config) -> list:
    fa, fb = _flatten(old.to_dict()), _flatten(cfg.to_dict())
    return sorted(k for k in set(fa) | set(fb) if fa.get(k) != fb.get(k) and not k.startswith(_NOT_DEM))


def stored_config_differences(path, cfg: Config) -> Optional[list]:
    """Dotted keys where the config stored in output ``path`` (:func:`stored_config`) differs
    from ``cfg`` (the ``single_particle`` section, unused by the DEM, is ignored); [] when
    identical, None when the stored config cannot be read."""
    old = stored_config(path)
    return None if old is None else _config_differences(old, cfg)


#: config sections the DEM run does not use (ignored when deciding whether an output is reusable)
_NOT_DEM = ("single_particle.",)


def _mutable(key: str) -> bool:
    """A dotted key that a resume may change (:data:`dem_drum.dem.runner.RESUME_MUTABLE`)."""
    from ..dem.runner import RESUME_MUTABLE

    return any(key == m or key.startswith(m + ".") for m in RESUME_MUTABLE)


def extendable(job: "Job") -> bool:
    """A complete output that the job continues rather than repeats: its stored config differs
    from the job's only in keys a resume may change (a longer ``time.duration``, the output
    cadences), the job asks for more simulated time than is stored, and the final checkpoint is
    there.  The runner then resumes from that checkpoint and appends, exactly as an
    uninterrupted longer run would have written."""
    from ..dem.io import checkpoint_path

    old = stored_config(job.out_path)                # read once: the differences and the stored duration
    if old is None:
        return False
    diff = _config_differences(old, job.cfg)
    if not diff or not all(_mutable(k) for k in diff) or not os.path.exists(checkpoint_path(job.out_path)):
        return False
    return job.cfg.time.duration > old.time.duration


def _reusable(job: "Job", overwrite: bool) -> Optional[str]:
    """For a complete output: None if it can be reused (same config), else the reason it
    cannot (raises nothing); with ``overwrite`` a differing output is simply rerun."""
    diff = stored_config_differences(job.out_path, job.cfg)
    if diff == []:
        return None
    if diff and all(_mutable(k) for k in diff):
        from ..dem.io import checkpoint_path

        why = ("has no checkpoint to extend it from" if not os.path.exists(checkpoint_path(job.out_path))
               else "asks for no more simulated time than it holds")
        return (f"{job.out_path} exists from another run (differs in: {', '.join(diff)}) and {why}; "
                "give --overwrite or another -o")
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
            from ..dem.io import checkpoint_path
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


def worker_environment(n_workers: int, cpus: Optional[int] = None) -> dict:
    """The environment of ``n_workers`` local worker processes sharing this machine's ``cpus``
    cores (default: all): each gets ⌊cpus/n⌋ numba threads (at least one), and OpenMP threads that
    wait passively, since a spinning thread whose sibling lost its core makes every parallel
    region wait for a time slice (docs/running.md: the quick start beside one busy core took 50.7 s
    with spinning threads, 17–22 s with passive ones).  Variables the caller has set are left alone."""
    cpus = cpus or os.cpu_count() or 1
    env = {"NUMBA_NUM_THREADS": str(max(1, cpus // max(1, int(n_workers)))), "OMP_WAIT_POLICY": "PASSIVE"}
    return {k: v for k, v in env.items() if k not in os.environ}


@contextlib.contextmanager
def _environment(env: dict):
    """Set ``env`` in os.environ while the block runs (the worker processes started in it inherit
    it), then restore what was there."""
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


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
    overwritten; a complete one that the job only lengthens (:func:`extendable`: a longer
    ``time.duration``) is resumed from its final checkpoint and extended.
    """
    results: dict = {}
    todo = []
    for j in jobs:
        if is_complete(j.out_path) and not overwrite and extendable(j):
            log.info("%s: complete; extending it to t = %g s from its checkpoint", j.name, j.cfg.time.duration)
            todo.append(j)
        elif is_complete(j.out_path):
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
            with dask.config.set({"distributed.scheduler.allowed-failures": 0}), \
                    _environment(worker_environment(nw) if processes else {}):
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
        from ..dem.runner import run
    except ImportError as e:
        raise DemDrumError(f"the DEM runner dem_drum.dem.runner.run is not available ({e})") from None
    return run
