"""The simulation loop: ``run(cfg, out_path, …)``.

1. Build the rotation schedule (bad schedules fail before anything is written), the initial
   state (``dem_drum.dem.initial``) and the :class:`~dem_drum.dem.engine.Engine`.
2. Advance in chunks between output events.  Events are counted in steps: with the engine's
   time step dt, the time series is written every n_out = round(``output.cadence``/dt) steps,
   snapshots every round(``output.snapshot_cadence``/dt), checkpoints every
   round(``output.checkpoint_cadence``/dt) (cadences are simulated seconds, like Dedalus'
   ``sim_dt``), and once more at the end of the run.  The simulated time is t = k·dt (never
   accumulated).  Chunk boundaries are also placed at multiples of a fixed chunk length that
   depends only on N (≈ 2e6/N steps, 10…2000), so the sequence of ``Engine.advance`` calls is
   the same for an uninterrupted and a resumed run.
3. At every time-series row: ``Engine.check_finite()`` (non-finite state → UnstableError,
   exit 3), the axial profile (``output.bins`` bins over [0, L]) and ``Engine.observables()``.
4. A progress bar (tqdm, stderr) with simulated time, steps/s and particle-steps/s.
5. Ctrl-C (SIGINT) sets a flag; at the next chunk boundary the runner writes a checkpoint,
   closes the output (``complete`` stays False) and re-raises KeyboardInterrupt (the CLI exits
   with 130 and one line; ``--resume`` continues).  A second Ctrl-C aborts at once (the last
   regular checkpoint stays valid).
6. ``resume=True`` continues from ``OUT.ckpt.h5``: the engine's full state is restored, the
   output is reopened in append mode and rows written after the checkpoint are dropped, so the
   result is identical to an uninterrupted run.  The config must equal the checkpoint's except
   for the keys in :data:`RESUME_MUTABLE` (e.g. a longer ``time.duration`` extends a finished
   run); anything else is refused with the differing keys named.
7. ``branch_from=CKPT`` starts a *new* output from another run's checkpoint (at its step k₀,
   t₀ = k₀·dt) under a config that may differ from that run's in the rotation schedule, the
   water's axis filter and advective precision and the keys of :data:`RESUME_MUTABLE` (:data:`BRANCH_MUTABLE`): e.g.
   the state grown at one frequency continued at another (a hysteresis step of the seed's
   sweeps without re-running the first part).  The new
   schedule must agree with the old one up to t₀ — the wall rate of every step before k₀
   equal, the wall's angle at t₀ equal to 1e-12 rad — and nothing else of the config may
   differ (the differing keys are named).  The beads, their contact springs and the water are
   the checkpoint's, the water's step included (the sub-cycling's rule goes on adapting it from
   there; ``dt: auto`` of the new schedule, which may be smaller when it holds a frequency
   step, is not applied), so the branch is exactly the run that the new config would have given
   from t = 0 with the rigid water, and with the coupled water whenever both configs give the
   same fluid step.  The output starts at k₀ and records the checkpoint it branched from
   (``branched_from``, ``branched_at_step``, ``branched_at_t``) and, for a checkpoint written
   by ``dem-drum reseed`` (:mod:`dem_drum.dem.reseed`), its ``reseed_*`` record.
8. A fresh run (neither resumed nor branched) with ``fluid.initial_water`` starts its coupled
   water from that checkpoint's (dem_drum.fluid.initial_water; rigid water has no state and
   ignores the key) and records it in the output's attributes (``initial_water``,
   ``initial_water_t``, ``initial_water_axial``, ``initial_water_turn``).

Files: ``OUT.h5`` (``docs/hdf5_schema.md``), ``OUT.ckpt.h5`` (atomic), ``OUT.yaml`` (the
resolved config).  An existing ``OUT.h5`` or checkpoint is never overwritten unless
``overwrite=True``.
"""

from __future__ import annotations

import logging
import math
import pathlib
import signal
import threading
import time as _time
from typing import Callable, Optional

import numpy as np

from ..config import Config, config_from_dict, dump_config
from ..errors import InputError
from .initial import initial_state
from .io import OutputWriter, axial_profile, checkpoint_path, config_path, read_checkpoint, write_checkpoint
from ..fluid.factory import make_fluid
from .schedule import RotationSchedule

__all__ = ["run", "RESUME_MUTABLE", "BRANCH_MUTABLE", "BENCH_MUTABLE", "chunk_length", "config_differences",
           "checkpoint_start"]

log = logging.getLogger(__name__)

#: dotted keys that may differ between a checkpoint's config and the one a resume runs with
RESUME_MUTABLE = ("time.duration", "output.cadence", "output.snapshot_cadence", "output.checkpoint_cadence",
                  "single_particle", "fluid.coupling.step_rule", "fluid.coupling.step_target")
#: and those a branch may change besides: the schedule, and the water's step-numerics that leave
#: the state's layout as it is (the axis filter and the precision of its advective term)
BRANCH_MUTABLE = RESUME_MUTABLE + ("rotation", "fluid.grid.axis_filter", "fluid.grid.advection_precision")
#: and those a timing from a checkpoint (``dem-drum bench --from``) may change besides: the water
#: (e.g. a coupled run's bead state timed with the rigid water)
BENCH_MUTABLE = BRANCH_MUTABLE + ("fluid",)


def chunk_length(n_beads: int) -> int:
    """Steps per ``Engine.advance`` call between events: ≈ 2e6/N, clipped to [10, 2000]
    (about a second of wall time per chunk at 2e6 particle-steps/s)."""
    return int(min(2000, max(10, 2_000_000 // max(n_beads, 1))))


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict):
            out.update(_flatten(v, key))
        else:
            out[key] = v
    return out


def config_differences(a: Config, b: Config, ignore=RESUME_MUTABLE) -> list[str]:
    """Dotted keys whose values differ between two configs, except those under ``ignore``."""
    fa, fb = _flatten(a.to_dict()), _flatten(b.to_dict())
    diff = []
    for k in sorted(set(fa) | set(fb)):
        if any(k == p or k.startswith(p + ".") for p in ignore):
            continue
        if fa.get(k) != fb.get(k):
            diff.append(k)
    return diff


def _read_same_config(path, cfg: Config, verb: str, ignore, allowed: str):
    """(checkpoint dict, its config) of the checkpoint ``path``, whose config must equal ``cfg``
    except under ``ignore``: otherwise an InputError naming the keys that differ."""
    import yaml

    ck = read_checkpoint(path)
    old = config_from_dict(yaml.safe_load(ck["config_yaml"]), f"{path}:config_yaml")
    diff = config_differences(old, cfg, ignore=ignore)
    if diff:
        shown = ", ".join(diff[:6]) + (" …" if len(diff) > 6 else "")
        raise InputError(f"{path}: cannot {verb} with a different config (differs in: {shown}; only {allowed} "
                         f"may change)")
    return ck, old


def _same_dt(eng, ck: dict, path) -> None:
    """The engine's time step must be the checkpoint's, bit for bit (InputError otherwise)."""
    if not math.isclose(eng.dt, ck["dt"], rel_tol=0, abs_tol=0):
        raise InputError(f"{path}: the engine's time step {eng.dt!r} differs from the checkpoint's {ck['dt']!r}")


def checkpoint_start(cfg: Config, path):
    """(bead state, fluid state or None, step k₀, the checkpoint's dict) to time ``cfg`` from a
    run's checkpoint ``path`` (``dem-drum bench --from``): its config must equal the checkpoint's
    except in :data:`BENCH_MUTABLE` (the water's model and grid, the schedule, durations and
    cadences); the water's state comes with it only when ``cfg`` has the coupled water with the
    checkpoint's fluid config (the axis filter aside), and is dropped for the rigid water.  Every
    mismatch is an InputError naming it."""
    path = pathlib.Path(path)
    if not path.exists():
        raise InputError(f"{path}: --from needs a checkpoint (file not found)")
    ck, old = _read_same_config(path, cfg, "time", BENCH_MUTABLE,
                                f"fluid.*, rotation.* and {', '.join(RESUME_MUTABLE)}")
    state = dict(ck["state"])
    fluid_state = state.pop("fluid", None)
    if cfg.fluid.model == "rigid":
        fluid_state = None
    else:
        diff = [k for k in config_differences(old, cfg, ignore=BRANCH_MUTABLE) if k.startswith("fluid")]
        if fluid_state is None or diff:
            why = "holds no water" if fluid_state is None else f"has another water ({', '.join(diff[:4])})"
            raise InputError(f"{path}: the checkpoint {why}; time it with its own fluid config or "
                             f"--set fluid.model=rigid")
    return state, fluid_state, int(ck["step"]), ck


def _branch_state(cfg: Config, schedule: RotationSchedule, path, out: pathlib.Path):
    """(bead state, fluid state or None, step k₀, the checkpoint's dict) of a branch from the
    checkpoint ``path`` (module docstring, item 7); every mismatch is an InputError naming it."""
    path = pathlib.Path(path)
    if not path.exists():
        raise InputError(f"{path}: --branch-from needs a checkpoint (file not found)")
    if path.resolve() == checkpoint_path(out).resolve():
        raise InputError(f"{path}: is this output's own checkpoint; give --resume to continue it")
    ck, old = _read_same_config(path, cfg, "branch", BRANCH_MUTABLE,
                                f"rotation.*, fluid.grid.axis_filter and {', '.join(RESUME_MUTABLE)}")
    step0, dt = int(ck["step"]), float(ck["dt"])
    t0 = step0 * dt
    if int(round(cfg.time.duration / dt)) <= step0:
        raise InputError(f"{path}: the checkpoint (t = {t0:.6g} s) is not before time.duration = "
                         f"{cfg.time.duration:g} s; nothing to run")
    before = RotationSchedule.from_config(old.rotation)
    w_old, w_new = before.step_omegas(0, step0, dt), schedule.step_omegas(0, step0, dt)
    if not np.array_equal(w_old, w_new):
        k = int(np.flatnonzero(w_old != w_new)[0])
        raise InputError(f"rotation: the new schedule differs from the checkpoint's before its time t = {t0:.6g} s "
                         f"(first at t = {(k + 0.5) * dt:.6g} s: {w_new[k] / (2 * math.pi):.6g} Hz against "
                         f"{w_old[k] / (2 * math.pi):.6g} Hz); a branch continues the same run from there")
    a_old, a_new = float(before.angle(t0)), float(schedule.angle(t0))
    if abs(a_old - a_new) > 1e-12 * max(1.0, abs(a_old)):
        raise InputError(f"rotation: the wall's angle at t = {t0:.6g} s differs from the checkpoint's "
                         f"({a_new!r} against {a_old!r} rad)")
    state = dict(ck["state"])
    fluid_state = state.pop("fluid", None)
    return state, fluid_state, step0, ck


def _steps(cadence: float, dt: float) -> int:
    return max(1, int(round(cadence / dt)))


class _SigintFlag:
    """First SIGINT sets ``.set``; a second one raises KeyboardInterrupt at once.  Installed only
    in the main thread; restores the previous handler on exit."""

    def __init__(self):
        self.set = False
        self._old = None

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self._old = signal.getsignal(signal.SIGINT)
            signal.signal(signal.SIGINT, self._handler)
        return self

    def _handler(self, signum, frame):
        if self.set:
            raise KeyboardInterrupt
        self.set = True
        log.warning("interrupt: writing a checkpoint at the next chunk boundary (Ctrl-C again to abort)")

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)


def _default_engine(cfg, n, arch, debug):
    from .factory import make_engine

    return make_engine(cfg, n, arch=arch, debug=debug)


def run(cfg: Config, out_path, *, resume: bool = False, overwrite: bool = False, arch: str = "cpu",
        progress: bool = False, debug: bool = False, branch_from=None,
        callback: Optional[Callable[[int, float], None]] = None,
        engine_factory: Optional[Callable] = None) -> pathlib.Path:
    """Run the scene ``cfg`` and write ``out_path`` (see the module docstring).

    ``callback(step, t)`` is called after every chunk (a hook for tests and drivers; raising
    KeyboardInterrupt from it behaves like Ctrl-C).  ``engine_factory(cfg, n, arch, debug)``
    replaces the Taichi engine (tests).  ``branch_from``: a checkpoint to start a new output
    from (item 7 of the module docstring).  Returns the output path."""
    out = pathlib.Path(out_path)
    ckpt = checkpoint_path(out)
    yml = config_path(out)
    factory = engine_factory or _default_engine
    schedule = RotationSchedule.from_config(cfg.rotation)

    if resume:
        if not out.exists():
            raise InputError(f"{out}: --resume needs an existing output (file not found)")
        if not ckpt.exists():
            raise InputError(f"{ckpt}: --resume needs the checkpoint (file not found)")
        ck, _old = _read_same_config(ckpt, cfg, "resume", RESUME_MUTABLE, ", ".join(RESUME_MUTABLE))
        state = dict(ck["state"])
        fluid_state = state.pop("fluid", None)
        n = int(np.asarray(state["radius"]).shape[0]) if "radius" in state else int(ck["attrs"]["n_beads"])
        eng = factory(cfg, n, arch, debug)
        _same_dt(eng, ck, ckpt)
        step0 = ck["step"]
        if step0 > int(round(cfg.time.duration / eng.dt)):
            raise InputError(f"{ckpt}: the checkpoint (t = {ck['t']:.6g} s) is beyond time.duration = "
                             f"{cfg.time.duration:g} s; nothing to resume")
        eng.set_state(state)
        dt = eng.dt
        fluid = make_fluid(cfg, schedule, dt)
        if fluid_state is not None:
            fluid.set_state(fluid_state)
        writer = OutputWriter(out, cfg, mode="append", truncate_step=step0)
        # rows that only existed because the previous run ended off-cadence
        n_out, n_snap = _steps(cfg.output.cadence, dt), _steps(cfg.output.snapshot_cadence, dt)
        if step0 % n_out:
            writer.truncate_after(step0 - 1, groups=("timeseries",))
        if step0 % n_snap:
            writer.truncate_after(step0 - 1, groups=("snapshots",))
        log.info("resuming %s at step %d (t = %.6g s)", out, step0, step0 * dt)
    else:
        existing = [p for p in (out, ckpt) if p.exists()]
        if existing and not overwrite:
            raise InputError(f"{existing[0]}: exists; give --overwrite to replace it or --resume to continue")
        fluid_state, step0, extra_attrs = None, 0, {}
        if branch_from is not None:
            state, fluid_state, step0, src = _branch_state(cfg, schedule, branch_from, out)
            extra_attrs = {"branched_from": str(pathlib.Path(branch_from)), "branched_at_step": int(step0)}
            # a state with an imposed mode (dem_drum.dem.reseed) carries its record on
            extra_attrs.update({k: v for k, v in src["attrs"].items() if k.startswith("reseed")})
        else:
            state = initial_state(cfg, schedule)
        n = len(state["radius"])
        eng = factory(cfg, n, arch, debug)
        eng.set_state(state)
        dt = eng.dt
        if branch_from is not None:
            _same_dt(eng, src, branch_from)
            extra_attrs["branched_at_t"] = float(step0 * dt)
        fluid = make_fluid(cfg, schedule, dt)     # before any file is touched: a bad fluid config fails here
        if fluid_state is not None:
            fluid.set_state(fluid_state)
        elif cfg.fluid.initial_water is not None and cfg.fluid.model == "navier_stokes":
            from ..fluid.initial_water import start_water

            extra_attrs.update(start_water(cfg, fluid, schedule))
        out.parent.mkdir(parents=True, exist_ok=True)
        for p in existing:
            p.unlink()
        coupled = hasattr(fluid, "observables")
        writer = OutputWriter(out, cfg, state["radius"], mode="create", dt=dt, attrs={"arch": arch, **extra_attrs},
                              fluid_grid=(fluid.flow.r, fluid.flow.theta, fluid.flow.z) if coupled else None)
    fresh = not resume
    yml.write_text(dump_config(cfg), encoding="utf-8")

    n_total = int(round(cfg.time.duration / dt))
    n_out = _steps(cfg.output.cadence, dt)
    n_snap = _steps(cfg.output.snapshot_cadence, dt)
    n_ckpt = _steps(cfg.output.checkpoint_cadence, dt)
    chunk = chunk_length(n)
    L, periodic, bins = cfg.tube.length, cfg.tube.periodic, cfg.output.bins
    log.info("%d beads, dt = %.4g s, %d steps to t = %g s; output every %d, snapshots every %d, "
             "checkpoints every %d steps", n, dt, n_total, cfg.time.duration, n_out, n_snap, n_ckpt)

    def record(k: int) -> None:
        t = k * dt
        eng.check_finite()
        obs = eng.observables(omega_wall=float(schedule.omega(t)))
        prof = axial_profile(eng.positions()[:, 2], L, bins, periodic)
        writer.append_row(t, k, schedule.frequency(t), prof, obs, fluid.omega(t) / (2 * math.pi))
        if writer.has_fluid:
            writer.append_fluid_row(t, k, fluid.observables(cfg.bead.radius))

    def snapshot(k: int) -> None:
        st = eng.get_state()
        writer.append_snapshot(k * dt, k, st["position"], st["velocity"])
        if writer.has_fluid:
            writer.append_fluid_snapshot(k * dt, k, fluid.flow.velocity(),
                                         fluid.volume_fraction(st["position"], st["radius"], k * dt))

    def checkpoint(k: int) -> None:
        st = eng.get_state()
        if hasattr(fluid, "get_state"):
            st["fluid"] = fluid.get_state()
        write_checkpoint(ckpt, st, step=k, t=k * dt, dt=dt, cfg=cfg,
                         extra={"n_beads": n, "schedule_kind": schedule.kind})

    def nxt(k: int, every: int) -> int:
        return (k // every + 1) * every

    bar = None
    k = step0
    wall0 = _time.perf_counter()
    fluid0 = getattr(fluid, "fluid_seconds", None)      # the coupled water's own wall time so far
    try:
        if fresh:
            record(step0)
            snapshot(step0)
            writer.flush()
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=n_total, initial=step0, unit="step", dynamic_ncols=True, leave=True,
                       desc=out.name, smoothing=0.1)
        with _SigintFlag() as sig:
            log.info("stepping from step %d (Ctrl-C writes a checkpoint and stops)", k)
            while k < n_total:
                k1 = min(nxt(k, n_out), nxt(k, n_snap), nxt(k, n_ckpt), nxt(k, chunk), n_total)
                fluid.advance(eng, k, k1 - k)
                k = k1
                wrote = False
                if k % n_out == 0 or k == n_total:
                    record(k)
                    wrote = True
                if k % n_snap == 0 or k == n_total:
                    snapshot(k)
                    wrote = True
                if wrote:
                    writer.flush()
                if k % n_ckpt == 0 and k < n_total:
                    checkpoint(k)
                if bar is not None:
                    el = max(_time.perf_counter() - wall0, 1e-9)
                    sps = (k - step0) / el
                    bar.set_postfix_str(f"t={k * dt:.4f}s f={schedule.frequency(k * dt):.3f}Hz "
                                        f"{sps:.3g} steps/s {sps * n:.3g} particle-steps/s", refresh=False)
                    bar.update(k - bar.n)
                if callback is not None:
                    try:
                        callback(k, k * dt)
                    except KeyboardInterrupt:
                        sig.set = True
                if sig.set and k < n_total:
                    checkpoint(k)
                    writer.close(complete=False)
                    log.warning("interrupted at t = %.6g s (step %d): checkpoint %s written; continue with --resume",
                                k * dt, k, ckpt)
                    raise KeyboardInterrupt
        checkpoint(k)
        el = _time.perf_counter() - wall0
        writer.f.attrs["wall_seconds"] = float(el)
        if k > step0:
            writer.f.attrs["particle_steps_per_s"] = float((k - step0) * n / max(el, 1e-9))
        if fluid0 is not None:
            share = (fluid.fluid_seconds - fluid0) / max(el, 1e-9)
            writer.f.attrs["fluid_share"] = float(share)
            writer.f.attrs["fluid_dt_final"] = float(fluid.flow.dt)
            log.info("the water took %.1f %% of the wall time; its step at the end %.3g s (%d DEM steps)",
                     100.0 * share, fluid.flow.dt, fluid.substeps)
        writer.close(complete=True)
        log.info("finished %s: %d steps of %d beads in %.3g s wall (%.3g particle-steps/s)", out, k - step0, n,
                 el, (k - step0) * n / max(el, 1e-9))
    finally:
        if bar is not None:
            bar.close()
        if writer.f is not None:
            writer.close(complete=False)
        close = getattr(eng, "close", None)
        if close is not None:
            close()
    return out
