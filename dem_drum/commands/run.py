"""``dem-drum run``, ``dem-drum export`` and ``dem-drum bench``: the many-bead DEM."""

from __future__ import annotations

import argparse
import json
import logging
import pathlib
import time

log = logging.getLogger(__name__)


def _add_arch(p: argparse.ArgumentParser) -> None:
    p.add_argument("--arch", choices=("cpu", "gpu"), default="cpu",
                   help="Taichi backend: cpu (default, all cores) or gpu (CUDA)")
    p.add_argument("--debug", action="store_true",
                   help="debug mode: Taichi bounds checks and per-step containment checks (slow)")


def register(sub) -> None:
    from ..cli import add_config_args

    p = sub.add_parser(
        "run", help="run the many-bead DEM scene CONFIG, writing OUT.h5 (+ OUT.yaml, OUT.ckpt.h5)",
        description=("Run the discrete-element simulation described by CONFIG: beads in the rotating, "
                     "water-filled tube, with the rotation schedule, initial state and output cadences of the "
                     "config.  Writes the HDF5 output OUT.h5 (schema: docs/hdf5_schema.md), the resolved "
                     "config OUT.yaml and a checkpoint OUT.ckpt.h5.  Ctrl-C writes a checkpoint and stops; "
                     "--resume continues exactly where it stopped (or extends a finished run when "
                     "time.duration is raised)."))
    add_config_args(p)
    p.add_argument("-o", "--output", metavar="OUT.h5", default=None,
                   help="output file (default: out/<config name>.h5)")
    _add_arch(p)
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--resume", action="store_true", help="continue from OUT.ckpt.h5, appending to OUT.h5")
    mode.add_argument("--overwrite", action="store_true", help="replace an existing OUT.h5 (never done otherwise)")
    p.add_argument("--branch-from", metavar="CKPT.h5", default=None,
                   help="start OUT.h5 from another run's checkpoint (beads, springs, water) at its time, under "
                        "CONFIG, which may differ from that run's only in rotation.* (agreeing with it up to the "
                        "checkpoint's time), time.duration and the output cadences: e.g. a state grown at one "
                        "frequency continued at another")
    p.add_argument("--no-progress", dest="progress", action="store_false",
                   help="no progress bar (it shows simulated time, steps/s and particle-steps/s)")
    p.add_argument("--no-summary", dest="summary", action="store_false",
                   help="do not print the run's summary (mode amplitude, growth so far, wall gap, the water) "
                        "nor write OUT_plots/ (space-time picture of the axial profile, A_rms)")
    p.set_defaults(func=_run)

    e = sub.add_parser(
        "export", help="export the snapshots of OUT.h5 as VTU files + PVD/XDMF time series for ParaView",
        description=("Write one .vtu file per bead snapshot of OUT.h5 (points with radius, velocity and speed), "
                     "a .pvd collection of them and an .xdmf time series that reads OUT.h5 directly; open "
                     "either in ParaView (e.g. with the 'Point Gaussian' representation, scale by radius)."))
    e.add_argument("h5", metavar="OUT.h5", help="a dem-drum run output")
    e.add_argument("-o", "--output", metavar="DIR", default=None, help="output directory (default: OUT_vtk/)")
    e.add_argument("--overwrite", action="store_true", help="replace existing exported files")
    e.set_defaults(func=_export)

    b = sub.add_parser(
        "bench", help="time the DEM on CONFIG's initial state: particle-steps per second after warm-up",
        description=("Build CONFIG's initial state (or, with --from, a run's checkpoint) and engine, run "
                     "--warmup steps (compilation, first neighbour lists), then time --steps steps at the "
                     "schedule's frequency and "
                     "report particle-steps/s, and the process's CPU time per particle-step (on a shared "
                     "machine much steadier than the wall clock) with the load average.  --json prints "
                     "{n, steps, seconds, particle_steps_per_s, cpu_seconds, cpu_ns_per_particle_step, "
                     "load_1min, arch, engine, loops, threads, precision, dt, warmup_steps, setup_seconds, "
                     "simulated_seconds_per_hour, fluid, start, start_t_s} and, with the coupled water, "
                     "fluid_share, fluid_substeps, fluid_dt, fluid_grid, fluid_backend, fluid_device, fluid_energy_start_J (the water's "
                     "kinetic energy in the tube's frame before the warm-up).  --phases (the numba engine) times "
                     "the DEM's phases too, with the same kernels stepped from Python (bit-identical): "
                     "dem_ms_per_step {kick_drift, neighbour_rebuild, contacts, final_kick} and dem_rebuilds (the "
                     "neighbour-list rebuilds in the timed steps)."))
    add_config_args(b)
    b.add_argument("--steps", type=int, required=True, metavar="S", help="timed steps")
    b.add_argument("--warmup", type=int, default=None, metavar="W",
                   help="untimed steps before (default: min(S, 200))")
    b.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    b.add_argument("--phases", action="store_true",
                   help="also time the DEM's phases (numba engine: kicks and drift, rebuilds, contacts, final kick)")
    b.add_argument("--from", dest="start_from", metavar="CKPT.h5", default=None,
                   help="time from a run's checkpoint (beads, springs and, with its fluid config, the water) "
                        "instead of the initial state; CONFIG may differ from that run's in fluid.* (e.g. "
                        "--set fluid.model=rigid for the same beads in rigid water), rotation.*, time.* and "
                        "the output cadences")
    _add_arch(b)
    b.set_defaults(func=_bench)


def _default_output(config: str) -> pathlib.Path:
    return pathlib.Path("out") / (pathlib.Path(config).stem + ".h5")


def _run(args) -> int:
    from ..cli import load_from_args
    from ..config import ConfigError
    from ..dem.runner import run

    cfg = load_from_args(args)
    out = pathlib.Path(args.output) if args.output else _default_output(args.config)
    try:
        if args.branch_from is not None and args.resume:
            from ..errors import InputError
            raise InputError("--branch-from starts a new output: it cannot be combined with --resume "
                             "(resume the branch itself with --resume alone)")
        path = run(cfg, out, resume=args.resume, overwrite=args.overwrite, arch=args.arch,
                   progress=args.progress, debug=args.debug, branch_from=args.branch_from)
    except ConfigError as e:  # raised while building the scene: name the config file too
        raise (e.with_source(args.config) if not e.source else e) from None
    print(f"wrote {path}")
    if args.summary:
        _summary(path)
    return 0


def _summary(path) -> None:
    """The few numbers that matter after a run, and its pictures (``dem-drum analyze`` does more)."""
    from .analyze import analyze, plot

    res = analyze(path)
    ts = res["timeseries"]
    gap = res["_mean_wall_gap"]
    lines = [f"summary of {path} (t = {res.get('t_start', 0.0):.4g} … {res['t_end']:.4g} s, {int(res['n_beads'])} beads):",
             f"  A_rms/mean {ts['a_rms_relative'][0]:.3g} -> {ts['a_rms_relative'][-1]:.3g} "
             f"(Poisson level {res['homogeneous_level']:.3g})",
             f"  mode q = {res['q_mode'] / 100:.3g} cm^-1: amplitude/mean {ts['mode_amplitude_relative'][0]:.3g} -> "
             f"{ts['mode_amplitude_relative'][-1]:.3g}",
             f"  mean wall gap {1e6 * gap[0]:.3g} -> {1e6 * gap[-1]:.3g} um"]
    fit = res.get("quench", {}).get("fit")
    if fit:
        w = fit["t_end"] - fit["t_start"]
        lines.append(f"  growth after the quench: sigma = {fit['sigma']:.3g} +- {fit['sigma_err']:.2g} 1/s over {w:.3g} s "
                     f"({fit['sigma'] * w:+.2g} e-folds; one is needed for a verdict)")
    if "fluid" in res:
        fl = res["fluid"]
        lines.append(f"  water: kinetic energy {fl['kinetic_energy_final']:.3g} J, rms u_z a bead radius from the wall "
                     f"{1e3 * fl['wall_axial_velocity_rms_final']:.3g} mm/s")
    outdir = path.with_name(path.stem + "_plots")
    files = plot(res, outdir)
    lines.append(f"  pictures: {', '.join(str(p) for p in files)}")
    print("\n".join(lines))



def _export(args) -> int:
    from ..dem.io import export_vtk

    res = export_vtk(args.h5, args.output, overwrite=args.overwrite)
    print(f"wrote {len(res['vtu'])} VTU files, {res['pvd']} and {res['xdmf']}")
    if "water_pvd" in res:
        print(f"wrote {len(res['water_vtu'])} VTU files of the water and {res['water_pvd']}")
    return 0


def _threads(arch: str, engine: str = "taichi"):
    if engine == "numba":
        import numba

        return int(numba.get_num_threads())
    try:
        from taichi.lang import impl

        if arch == "cpu":
            return int(impl.current_cfg().cpu_max_num_threads)
    except Exception:  # noqa: BLE001 - informative only
        pass
    return None


def _load():
    """The 1-minute load average (None where the OS has none): wall-clock speed on a shared
    machine depends on it, CPU time per particle-step much less."""
    try:
        import os

        return round(os.getloadavg()[0], 2)
    except (AttributeError, OSError):
        return None


class _PhaseTimer:
    """An engine whose ``advance`` runs :meth:`NumbaEngine.advance_profiled` (the same kernels in
    the same order, bit-identical) and sums the seconds per phase while ``on``; everything else
    is the engine's.  The fluid objects call ``advance`` through it unchanged."""

    PHASES = ("kick_drift", "neighbour_rebuild", "contacts", "final_kick")

    def __init__(self, eng):
        self._eng = eng
        self.on = False
        self.seconds = dict.fromkeys(self.PHASES, 0.0)
        self.steps = 0
        self.rebuilds = 0

    def __getattr__(self, name):
        return getattr(self._eng, name)

    def advance(self, omega_wall, omega_fluid, **seam):
        if not self.on:
            return self._eng.advance(omega_wall, omega_fluid, **seam)
        p = self._eng.advance_profiled(omega_wall, omega_fluid, **seam)
        for k in self.PHASES:
            self.seconds[k] += p[k]
        self.steps += int(p["steps"])
        self.rebuilds += int(p["rebuilds"])


def _bench(args) -> int:
    from ..cli import load_from_args
    from ..config import ConfigError
    from ..dem.initial import initial_state
    from ..dem.schedule import RotationSchedule
    from ..fluid.factory import make_fluid

    if args.steps < 1:
        raise ConfigError("--steps", f"must be at least 1, got {args.steps}")
    warm = min(args.steps, 200) if args.warmup is None else args.warmup
    if warm < 0:
        raise ConfigError("--warmup", f"must be >= 0, got {warm}")
    cfg = load_from_args(args)
    fluid_state, step0, ck = None, 0, None
    try:
        sched = RotationSchedule.from_config(cfg.rotation)
        if args.start_from is not None:
            from ..dem.runner import checkpoint_start

            state, fluid_state, step0, ck = checkpoint_start(cfg, args.start_from)
        else:
            state = initial_state(cfg, sched)
    except ConfigError as e:
        raise (e.with_source(args.config) if not e.source else e) from None
    n = len(state["radius"])
    from ..dem.factory import make_engine, resolve_engine

    t0 = time.perf_counter()
    kind = resolve_engine(cfg, args.arch)
    eng = make_engine(cfg, n, arch=args.arch, debug=args.debug)
    eng.set_state(state)
    if args.phases:
        if not hasattr(eng, "advance_profiled"):
            raise ConfigError("--phases", f"times the numba engine's phases only; this scene runs the {kind} engine")
        eng = _PhaseTimer(eng)
    dt = eng.dt
    if ck is not None:
        from ..dem.runner import _same_dt

        _same_dt(eng, ck, args.start_from)
    try:
        fluid = make_fluid(cfg, sched, dt)
    except ConfigError as e:
        raise (e.with_source(args.config) if not e.source else e) from None
    if fluid_state is not None:
        fluid.set_state(fluid_state)
    e_water = fluid.flow.kinetic_energy() if hasattr(fluid, "flow") else None
    if warm:
        fluid.advance(eng, step0, warm)
    eng.positions()  # synchronise (the GPU runs asynchronously)
    t_setup = time.perf_counter() - t0
    f0 = getattr(fluid, "fluid_seconds", 0.0)
    if args.phases:
        eng.on = True
    t1 = time.perf_counter()
    c1 = time.process_time()
    fluid.advance(eng, step0 + warm, args.steps)
    eng.positions()
    sec = time.perf_counter() - t1
    cpu = time.process_time() - c1
    eng.check_finite()
    res = dict(n=n, steps=args.steps, seconds=sec, particle_steps_per_s=n * args.steps / sec,
               simulated_seconds_per_hour=args.steps * dt / sec * 3600.0,
               arch=args.arch, engine=kind, loops=getattr(eng, "rows_kind", kind),
               threads=_threads(args.arch, kind), precision=cfg.precision, dt=dt,
               warmup_steps=warm, setup_seconds=t_setup, cpu_seconds=cpu,
               cpu_ns_per_particle_step=1e9 * cpu / (n * args.steps), load_1min=_load(), fluid=cfg.fluid.model,
               start="initial state" if ck is None else str(args.start_from), start_t_s=step0 * dt)
    if args.phases:
        res["dem_ms_per_step"] = {k: 1e3 * v / eng.steps for k, v in eng.seconds.items()}
        res["dem_rebuilds"] = eng.rebuilds
    if hasattr(fluid, "fluid_seconds"):
        res.update(fluid_share=(fluid.fluid_seconds - f0) / sec, fluid_substeps=fluid.substeps,
                   fluid_energy_start_J=e_water,
                   fluid_dt=fluid.flow.dt, fluid_grid=[fluid.flow.nr, fluid.flow.ntheta, fluid.flow.nz],
                   fluid_backend=cfg.fluid.grid.backend, fluid_device=cfg.fluid.grid.device)
    if args.json:
        print(json.dumps(res))
    else:
        share = f", fluid {100 * res['fluid_share']:.0f} %" if "fluid_share" in res else ""
        print(f"{n} beads, {args.steps} steps (dt = {dt:.3g} s) in {sec:.3f} s: "
              f"{res['particle_steps_per_s']:.4g} particle-steps/s, "
              f"{res['simulated_seconds_per_hour']:.3g} simulated s per hour{share} "
              f"[{args.arch}, {res['engine']} engine ({res['loops']} loops), {res['threads']} threads, {cfg.precision}; "
              f"setup+warm-up {t_setup:.1f} s; {res['cpu_ns_per_particle_step']:.4g} CPU ns per particle-step, "
              f"load {res['load_1min']}]")
        if args.phases:
            print("DEM ms per step: " + ", ".join(f"{k} {v:.3f}" for k, v in res["dem_ms_per_step"].items())
                  + f"; {res['dem_rebuilds']} neighbour rebuilds")
    return 0
