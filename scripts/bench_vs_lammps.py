#!/usr/bin/env python
"""dem_drum against LAMMPS' GRANULAR package on the same scene, on this machine, in one run.

The scene is ``../shared/bench`` (README there): 20,000 beads (d = 0.29 mm) from ``drum20k.npz``
settling in an axially periodic section of the rotating tube, Hooke + history, e = 0.9, mu = 0.5,
Stokes drag, dt = 1e-5 s, 2 x STEPS steps (phase 1 "falling", phase 2 "settled").

What it does:

1. LAMMPS: installs ``lammps[mpi]`` into its own cache venv (``~/.cache/dem_drum/lammps-venv``,
   not a dependency of dem_drum) if it is absent, writes the npz as a LAMMPS data file, runs
   ``mpirun -np RANKS lmp -in in.drum_bench`` for each requested rank count and parses the two
   "Loop time" lines and the last thermo row of each run (kinetic energy, largest pair overlap).
2. dem_drum: drives ``dem_drum.dem.engine.Engine`` on ``configs/bench_drum20k.yaml`` for the same
   2 x STEPS steps in a child process (so the Taichi runtime and its thread count are its own),
   timing each phase after a warm-up compile, and measures the same observables; optionally also
   runs ``dem-drum bench`` (the user-facing command) for the falling phase.
3. Prints one JSON object: both figures per phase, the ratios, KE and largest overlap of each code
   after settling, cores, load average, date.

Particle-steps/s = N * STEPS / (wall time of the phase).  Other processes on the machine slow both
codes; only the ratio measured in one invocation is meaningful (CPU seconds per particle-step are
reported too: less sensitive to other processes).

Physics: without rotation (``--wall-omega 0``) both codes settle the same bed.  With the wall
rotating they differ, because LAMMPS' rotating region wall acts without a tangential spring
(friction = dashpot + Coulomb only; docs/performance.md, section 3) while dem_drum's wall has
the spring of ``gran/hooke/history``.

Usage::

    python scripts/bench_vs_lammps.py                      # 2 ranks, dem_drum on all cores
    python scripts/bench_vs_lammps.py --ranks 2 1 --json out.json
    python scripts/bench_vs_lammps.py --no-dem             # LAMMPS only
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DEFAULT_BENCH_DIR = (REPO / ".." / "shared" / "bench").resolve()
DEFAULT_CONFIG = REPO / "configs" / "bench_drum20k.yaml"
DEFAULT_VENV = Path(os.environ.get("DEM_DRUM_LAMMPS_VENV", Path.home() / ".cache" / "dem_drum" / "lammps-venv"))


#: stated tolerance of the physics check (settled bed, step 4000, against LAMMPS): kinetic energy
#: and largest pair overlap, relative (docs/performance.md §0.1 and §3)
PHYSICS_TOL_KE = 0.10
PHYSICS_TOL_OVERLAP = 0.05

def log(msg: str) -> None:
    print(f"[bench_vs_lammps] {msg}", file=sys.stderr, flush=True)


# ------------------------------------------------------------------------------------------
# LAMMPS
# ------------------------------------------------------------------------------------------


def ensure_lammps(venv: Path) -> tuple[Path, Path]:
    """Return (lmp, mpirun) from ``venv``, creating it with ``pip install lammps[mpi]`` if needed."""
    lmp, mpirun = venv / "bin" / "lmp", venv / "bin" / "mpirun"
    if lmp.exists() and mpirun.exists():
        return lmp, mpirun
    log(f"installing lammps[mpi] into {venv} (once)")
    venv.parent.mkdir(parents=True, exist_ok=True)
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    subprocess.run([str(venv / "bin" / "python"), "-m", "pip", "install", "-q", "lammps[mpi]"], check=True)
    if not (lmp.exists() and mpirun.exists()):
        raise SystemExit(f"lammps[mpi] installed into {venv} but bin/lmp or bin/mpirun is missing")
    return lmp, mpirun


def lammps_version(lmp: Path) -> str:
    try:
        out = subprocess.run([str(lmp), "-h"], capture_output=True, text=True, timeout=60).stdout
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"
    m = re.search(r"Large-scale Atomic/Molecular Massively Parallel Simulator - (.+)", out)
    return m.group(1).strip() if m else "unknown"


def write_lammps_data(npz: Path, out: Path) -> int:
    """Write the npz packing as a LAMMPS ``atom_style sphere`` data file; returns N."""
    z = np.load(npz)
    pos = np.asarray(z["positions"], dtype=float)
    d, rho = float(z["diameter"]), float(z["density"])
    R, L = float(z["tube_radius"]), float(z["axial_period"])
    Rb = 1.01 * R
    n = len(pos)
    with open(out, "w") as fh:
        fh.write("LAMMPS data file written by dem_drum scripts/bench_vs_lammps.py from drum20k.npz\n\n")
        fh.write(f"{n} atoms\n1 atom types\n\n")
        fh.write(f"{-Rb!r} {Rb!r} xlo xhi\n{-Rb!r} {Rb!r} ylo yhi\n0 {L!r} zlo zhi\n\n")
        fh.write("Atoms # sphere\n\n")
        for i, (x, y, zz) in enumerate(pos.tolist(), start=1):
            fh.write(f"{i} 1 {d!r} {rho!r} {x!r} {y!r} {zz!r} 0 0 0\n")
    return n


_LOOP = re.compile(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms")
_CPU = re.compile(r"([0-9.]+)% CPU use with (\d+) MPI tasks x (\d+) OpenMP threads")


def parse_lammps_log(text: str) -> list[dict]:
    """Per ``run``: loop time, steps, atoms, and the last thermo row (step atoms ke maxov cpu)."""
    runs, rows = [], []
    for line in text.splitlines():
        c = _CPU.search(line)
        if c and runs:
            # "x% CPU use" follows its run's "Loop time" line: CPU seconds of all ranks together
            r = runs[-1]
            r["cpu_use_percent"] = float(c.group(1))
            r["cpu_seconds"] = r["loop_time_s"] * r["procs"] * int(c.group(3)) * float(c.group(1)) / 100.0
            r["cpu_ns_per_particle_step"] = r["cpu_seconds"] / (r["n"] * r["steps"]) * 1e9
            continue
        m = _LOOP.search(line)
        if m:
            t, procs, steps, atoms = float(m.group(1)), int(m.group(2)), int(m.group(3)), int(m.group(4))
            last = rows[-1] if rows else None
            runs.append({
                "loop_time_s": t, "procs": procs, "steps": steps, "n": atoms,
                "particle_steps_per_s": atoms * steps / t,
                "final_step": last[0] if last else None,
                "kinetic_energy_J": last[2] if last else None,
                "max_overlap_over_d": last[3] if last else None,
            })
            rows = []
            continue
        parts = line.split()
        if len(parts) == 5:
            try:
                vals = [float(p) for p in parts]
            except ValueError:
                continue
            rows.append(vals)
    return runs


def run_lammps(lmp: Path, mpirun: Path, bench_dir: Path, npz: Path, ranks: int, steps: int,
               workdir: Path, timeout: float, omega: float | None = None, skin: float | None = None) -> dict:
    """One LAMMPS run of ``in.drum_bench`` (2 x ``steps``); ``omega`` replaces the wall's angular
    velocity [rad/s] and ``skin`` the neighbour skin [m] in a copy of the input (None: as
    shipped, 3.14159 rad/s and 2.9e-5 m)."""
    data = workdir / "drum20k.data"
    if not data.exists():
        write_lammps_data(npz, data)
    inp = workdir / "in.drum_bench"
    text = (bench_dir / "in.drum_bench").read_text()
    if omega is not None:
        text, k = re.subn(r"^variable\s+omega\s+equal\s+\S+", f"variable        omega equal {omega!r}", text, flags=re.M)
        if k != 1:
            raise SystemExit("in.drum_bench: could not set the wall's omega (no 'variable omega equal' line)")
    if skin is not None:
        text, k = re.subn(r"^neighbor\s+\S+\s+bin", f"neighbor        {skin!r} bin", text, flags=re.M)
        if k != 1:
            raise SystemExit("in.drum_bench: could not set the neighbour skin (no 'neighbor ... bin' line)")
    m = re.search(r"^neighbor\s+(\S+)\s+bin", text, flags=re.M)
    inp.write_text(text)
    logf = workdir / f"log.np{ranks}.lammps"
    cmd = [str(mpirun), "-np", str(ranks), str(lmp), "-in", inp.name, "-var", "nrun", str(steps),
           "-var", "thermoevery", str(max(1, steps // 4)), "-log", logf.name, "-screen", "none"]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    log(f"LAMMPS: {' '.join(cmd[:3])} lmp ... ({ranks} rank(s), 2 x {steps} steps)")
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=workdir, env=env, check=True, timeout=timeout)
    wall = time.perf_counter() - t0
    runs = parse_lammps_log(logf.read_text())
    if len(runs) != 2:
        raise SystemExit(f"expected two 'Loop time' lines in {logf}, found {len(runs)}")
    return {"ranks": ranks, "skin_m": float(m.group(1)) if m else None,
            "falling": runs[0], "settled": runs[1], "process_wall_s": wall,
            "command": " ".join(["mpirun", "-np", str(ranks), "lmp", "-in", "in.drum_bench", "-var", "nrun", str(steps)])}


# ------------------------------------------------------------------------------------------
# dem_drum
# ------------------------------------------------------------------------------------------


def run_dem(config: Path, steps: int, threads: int | None, extra_sets: list[str], timeout: float) -> dict:
    """Run :func:`dem_child` in a fresh interpreter (its own Taichi runtime and thread count)."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "--_dem-child", "--config", str(config),
           "--steps", str(steps)]
    if threads:
        cmd += ["--threads", str(threads)]
    for s in extra_sets:
        cmd += ["--set", s]
    log(f"dem_drum: Engine on {config.name}, 2 x {steps} steps" + (f", {threads} threads" if threads else ""))
    env = dict(os.environ)
    if threads:
        env["TI_CPU_MAX_NUM_THREADS"] = str(threads)
        env["NUMBA_NUM_THREADS"] = str(threads)
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=REPO, env=env)
    if out.returncode != 0:
        sys.stderr.write(out.stderr[-4000:])
        raise SystemExit(f"dem_drum child failed with exit code {out.returncode}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def dem_bench_cli(config: Path, steps: int, timeout: float) -> dict | None:
    """``dem-drum bench CONFIG --steps S --json`` (the falling phase as the user sees it)."""
    exe = Path(sys.executable).with_name("dem-drum")
    cmd = [str(exe) if exe.exists() else "dem-drum", "bench", str(config), "--steps", str(steps), "--json"]
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=REPO)
    except (OSError, subprocess.TimeoutExpired) as e:
        log(f"dem-drum bench not run: {e}")
        return None
    if out.returncode != 0:
        log(f"dem-drum bench failed ({out.returncode}): {out.stderr.strip().splitlines()[-1:]}")
        return None
    try:
        res = json.loads(out.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        return None
    res["command"] = " ".join(["dem-drum", "bench", os.path.relpath(config, REPO), "--steps", str(steps), "--json"])
    return res


def pair_max_overlap(pos: np.ndarray, radius: np.ndarray, period: float | None) -> float:
    """Largest pair overlap / mean diameter (LAMMPS' ``maxov``: (d - min pair distance)/d), with
    the minimum image along z when ``period`` is given."""
    from scipy.spatial import cKDTree

    p = np.array(pos, dtype=float)
    p[:, :2] -= p[:, :2].min(axis=0)
    if period:
        p[:, 2] = np.mod(p[:, 2], period)
        span = p[:, :2].max(axis=0) + 1.0
        tree = cKDTree(p, boxsize=np.array([2 * span[0] + 1.0, 2 * span[1] + 1.0, period]))
    else:
        tree = cKDTree(p)
    pairs = tree.query_pairs(2 * float(radius.max()), output_type="ndarray")
    if len(pairs) == 0:
        return 0.0
    dvec = p[pairs[:, 0]] - p[pairs[:, 1]]
    if period:
        dvec[:, 2] -= period * np.round(dvec[:, 2] / period)
    dist = np.linalg.norm(dvec, axis=1)
    ov = radius[pairs[:, 0]] + radius[pairs[:, 1]] - dist
    return float(max(ov.max(), 0.0) / (2 * float(radius.mean())))


def dem_child(args: argparse.Namespace) -> int:
    """Child process: Engine on the bench config, 2 x ``steps`` steps, one JSON line on stdout.

    The wall turns at the config's frequency; the fluid is at rest (omega_fluid = 0), as LAMMPS'
    ``fix viscous`` drags towards rest.  Warm-up: ``set_state`` (first neighbour list) and one
    step compile the kernels; the falling phase then times steps 2..S (rate scaled by S - 1),
    the settled phase steps S+1..2S — the same steps as LAMMPS' two runs."""
    import logging
    import math

    logging.basicConfig(level=logging.WARNING)
    from dem_drum.config import load_config, parse_overrides
    from dem_drum.dem.factory import make_engine, resolve_engine
    from dem_drum.dem.initial import initial_state

    cfg = load_config(args.config, parse_overrides(args.set))
    state = initial_state(cfg)
    n = len(state["radius"])
    omega = 2.0 * math.pi * cfg.rotation.frequency
    eng = make_engine(cfg, n, arch="cpu")
    t0 = time.perf_counter()
    eng.set_state(state)
    ow, of = np.full(1, omega), np.zeros(1)
    eng.advance(ow, of)
    eng.positions()
    setup = time.perf_counter() - t0
    res = {"n": n, "dt": eng.dt, "precision": cfg.precision, "setup_and_compile_s": setup,
           "engine": resolve_engine(cfg, "cpu"), "loops": getattr(eng, "rows_kind", None),
           "neighbor_skin_d": cfg.neighbor.skin,
           "threads": int(os.environ.get("TI_CPU_MAX_NUM_THREADS", "0")) or os.cpu_count(),
           "omega_wall_rad_s": omega, "omega_fluid_rad_s": 0.0}
    try:
        res["bytes_per_bead"] = float(eng.bytes_per_bead())
    except Exception:  # noqa: BLE001 - informative only
        pass
    for phase, steps in (("falling", args.steps - 1), ("settled", args.steps)):
        ow, of = np.full(steps, omega), np.zeros(steps)
        c0 = time.process_time()
        t1 = time.perf_counter()
        eng.advance(ow, of)
        eng.positions()  # synchronise
        sec = time.perf_counter() - t1
        cpu = time.process_time() - c0
        st = eng.get_state()
        v, r = st["velocity"], st["radius"]
        m = cfg.bead.density * 4.0 / 3.0 * math.pi * r ** 3
        obs = eng.observables(omega)
        res[phase] = {
            "steps": steps, "seconds": sec, "cpu_seconds": cpu,
            "particle_steps_per_s": n * steps / sec, "final_step": int(eng.step),
            "cpu_ns_per_particle_step": cpu / (n * steps) * 1e9,
            # LAMMPS' thermo 'ke' is translational; velocities here are the engine's stored ones
            "kinetic_energy_J": 0.5 * float(np.sum(m * np.sum(v * v, axis=1))),
            "max_overlap_over_d": pair_max_overlap(st["position"], r, cfg.tube.length if cfg.tube.periodic else None),
            "max_overlap_incl_wall_over_d": float(obs["max_overlap"]) / (2.0 * float(r.mean())),
            "contact_count": obs.get("contact_count"),
        }
    print(json.dumps(res))
    return 0


# ------------------------------------------------------------------------------------------


def machine_info() -> dict:
    info = {"cores": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
            "date_utc": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")}
    try:
        info["loadavg_1min_at_start"] = os.getloadavg()[0]
    except OSError:
        pass
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                info["cpu"] = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return info


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bench-dir", type=Path, default=DEFAULT_BENCH_DIR, help="folder with in.drum_bench and drum20k.npz")
    ap.add_argument("--config", type=Path, default=DEFAULT_CONFIG)
    ap.add_argument("--steps", type=int, default=2000, help="steps per phase (default 2000, as the shared scene)")
    ap.add_argument("--ranks", type=int, nargs="+", default=[2], help="LAMMPS MPI rank counts to run (default 2)")
    ap.add_argument("--threads", type=int, default=None, help="dem_drum CPU threads (default: all cores)")
    ap.add_argument("--set", action="append", default=[], help="config override for dem_drum (KEY=VALUE)")
    ap.add_argument("--lammps-venv", type=Path, default=DEFAULT_VENV)
    ap.add_argument("--no-lammps", action="store_true")
    ap.add_argument("--no-dem", action="store_true")
    ap.add_argument("--wall-omega", type=float, default=None,
                    help="wall angular velocity [rad/s] for both codes (default: the scene's pi); 0 gives the "
                         "non-rotating physics check")
    ap.add_argument("--lammps-skin", type=float, nargs="+", default=[None],
                    help="LAMMPS neighbour skins [m] to run (default: as shipped, 2.9e-5); the ratios are "
                         "also given against the fastest of them")
    ap.add_argument("--cli", action="store_true", help="also time `dem-drum bench` for the falling phase")
    ap.add_argument("--json", type=Path, default=None, help="also write the JSON here")
    ap.add_argument("--timeout", type=float, default=900.0, help="per child process [s]")
    ap.add_argument("--_dem-child", dest="dem_child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.dem_child:
        return dem_child(args)

    npz = args.bench_dir / "drum20k.npz"
    if not npz.exists() or not (args.bench_dir / "in.drum_bench").exists():
        raise SystemExit(f"{args.bench_dir}: drum20k.npz / in.drum_bench not found (--bench-dir)")
    result: dict = {"scene": "drum20k (../shared/bench)", "steps_per_phase": args.steps,
                    "machine": machine_info(), "note": ("other processes on the machine slow both codes; "
                                                        "compare the ratios, measured in this one run")}
    if not args.no_lammps:
        lmp, mpirun = ensure_lammps(args.lammps_venv)
        result["lammps_version"] = lammps_version(lmp)
        with tempfile.TemporaryDirectory(prefix="dem_drum_lammps_") as tmp:
            result["lammps"] = [run_lammps(lmp, mpirun, args.bench_dir, npz, r, args.steps, Path(tmp), args.timeout,
                                           args.wall_omega, sk) for r in args.ranks for sk in args.lammps_skin]
    if not args.no_dem:
        sets = list(args.set)
        if args.wall_omega is not None:
            import math

            sets.append(f"rotation.frequency={args.wall_omega / (2.0 * math.pi)!r}")
        result["wall_omega_rad_s"] = args.wall_omega if args.wall_omega is not None else 3.14159
        result["dem_drum"] = run_dem(args.config, args.steps, args.threads, sets, args.timeout)
        if args.cli:
            result["dem_drum_bench_cli"] = dem_bench_cli(args.config, args.steps, args.timeout)
    if "lammps" in result and "dem_drum" in result:
        ratios = {}
        for lr in result["lammps"]:
            key = f"vs_lammps_{lr['ranks']}ranks" + (f"_skin{lr['skin_m']:.3g}" if len(args.lammps_skin) > 1 else "")
            ratios[key] = {ph: result["dem_drum"][ph]["particle_steps_per_s"] / lr[ph]["particle_steps_per_s"]
                           for ph in ("falling", "settled")}
        for r in args.ranks:        # against LAMMPS' best skin, phase by phase
            runs = [lr for lr in result["lammps"] if lr["ranks"] == r]
            ratios[f"vs_best_lammps_{r}ranks"] = {
                ph: result["dem_drum"][ph]["particle_steps_per_s"] / max(lr[ph]["particle_steps_per_s"] for lr in runs)
                for ph in ("falling", "settled")}
        result["ratio"] = ratios
        # CPU time per particle-step (less sensitive to other processes than wall time; MPI
        # ranks that wait for a descheduled partner still burn CPU, so LAMMPS' is inflated too)
        cpu_ratio = {}
        for lr in result["lammps"]:
            if all("cpu_ns_per_particle_step" in lr[ph] for ph in ("falling", "settled")):
                cpu_ratio[f"vs_lammps_{lr['ranks']}ranks" + (f"_skin{lr['skin_m']:.3g}" if len(args.lammps_skin) > 1
                                                            else "")] = {
                    ph: lr[ph]["cpu_ns_per_particle_step"] / result["dem_drum"][ph]["cpu_ns_per_particle_step"]
                    for ph in ("falling", "settled")}
        result["cpu_time_ratio"] = cpu_ratio
        ref = result["lammps"][0]["settled"]
        dd = result["dem_drum"]["settled"]
        ke_rel = dd["kinetic_energy_J"] / ref["kinetic_energy_J"] - 1.0
        ov_rel = dd["max_overlap_over_d"] / ref["max_overlap_over_d"] - 1.0
        result["physics_settled"] = {
            "lammps_ke_J": ref["kinetic_energy_J"], "dem_drum_ke_J": dd["kinetic_energy_J"],
            "lammps_max_overlap_over_d": ref["max_overlap_over_d"],
            "dem_drum_max_overlap_over_d": dd["max_overlap_over_d"],
            "ke_rel_diff": ke_rel, "max_overlap_rel_diff": ov_rel,
            # the settled bed is chaotic: the KE of two correct codes differs by a few % at step 4000
            "tolerance": {"ke_rel": PHYSICS_TOL_KE, "max_overlap_rel": PHYSICS_TOL_OVERLAP},
            "agrees": abs(ke_rel) <= PHYSICS_TOL_KE and abs(ov_rel) <= PHYSICS_TOL_OVERLAP,
        }
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
