#!/usr/bin/env python
"""Cost of the Navier–Stokes tube flow: set-up time, memory of the stored operators and time per
step (wall and CPU) on given grids, at the seed's tube (R = 11.865 mm, water, 3.5 Hz), on a
random divergence-free field of ~1 mm/s (noise at every mode).

Usage::

    OPENBLAS_NUM_THREADS=1 python scripts/fluid_cost.py --length 0.0422 --grid 40,96,64 [--grid ...] [--steps 5] [--json]
        [--backend numpy|torch] [--device cpu|cuda] [--advection-precision f64|f32|both] [--repeats N]

With ``--backend torch`` the step runs on PyTorch tensors (dem_drum.fluid.torchflow) on ``--device``;
each timed step ends with the wall impulse read back to the host, so the time includes the device's
work (no asynchronous tail).  ``--backend both`` times numpy and torch on each grid in one run and
reports their ratio.  ``--advection-precision both`` times the advective term in double and in single
precision (``fluid.grid.advection_precision``) on each grid, alternated ``--repeats`` times on two
flows built side by side, and reports the ratio of the medians and the largest relative difference
of the two fields after the timed steps.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="fluid_cost.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--length", type=float, default=0.0422, help="section length [m] (0.0422)")
    p.add_argument("--grid", action="append", default=[], help="nr,ntheta,nz (repeatable)")
    p.add_argument("--steps", type=int, default=5)
    p.add_argument("--threads", type=int, default=None, help="FFT threads (scipy.fft workers)")
    p.add_argument("--json", action="store_true")
    p.add_argument("--backend", choices=("numpy", "torch", "both"), default="numpy")
    p.add_argument("--device", default="cpu", help="torch device: cpu, cuda, cuda:N (cpu)")
    p.add_argument("--advection-precision", choices=("f64", "f32", "both"), default="f64",
                   help="precision of the advective term (fluid.grid.advection_precision); both: f64 against f32")
    p.add_argument("--repeats", type=int, default=3, help="alternations with --advection-precision both (3)")
    args = p.parse_args(argv)
    if args.repeats < 1:
        print(f"fluid_cost.py: error: --repeats: must be at least 1, got {args.repeats}", file=sys.stderr)
        return 2
    from dem_drum.fluid import auto_dt

    R, nu, rho, om = 0.011865, 1.0016e-3 / 998.2, 998.2, 2 * math.pi * 3.5
    rows = []
    for g in args.grid or ["40,96,64"]:
        try:
            nr, nt, nz = (int(x) for x in g.split(","))
        except ValueError:
            print(f"fluid_cost.py: error: --grid: expected nr,ntheta,nz, got {g!r}", file=sys.stderr)
            return 2
        dt = auto_dt(R, args.length, nt, nz, om, 0.01, 0.2)
        if args.advection_precision == "both":
            new = [_time_precisions(args, R, nu, rho, om, nr, nt, nz, dt)]
        else:
            new = []
            for backend in (("numpy", "torch") if args.backend == "both" else (args.backend,)):
                new.append(_time_one(args, backend, R, nu, rho, om, nr, nt, nz, dt))
                if args.backend == "both" and backend == "torch":
                    new[-1]["speedup_vs_numpy"] = new[-2]["ms_per_step_wall"] / new[-1]["ms_per_step_wall"]
        rows += new
        if not args.json:
            for r in new:
                print(_describe(r, args.length, dt))
    if args.json:
        print(json.dumps(rows))
    return 0


def _describe(r: dict, length: float, dt: float) -> str:
    """One row as a line of text."""
    head = f"L = {1e3 * length:.1f} mm  {r['nr']}x{r['ntheta']}x{r['nz']}"
    if "ratio_f64_over_f32" in r:
        return (f"{head} {r['backend']}: ms/step CPU f64 {r['ms_per_step_cpu_f64']} / f32 {r['ms_per_step_cpu_f32']}: "
                f"f64/f32 = {r['ratio_f64_over_f32']:.3f}; fields differ by {r['max_rel_difference']:.2g} after "
                f"{r['steps_each']} steps")
    return (f"{head} (M={r['M']}, K={r['K']}) {r['backend']}: dt_auto = {dt * 1e3:.2f} ms, set-up "
            f"{r['build_wall_s']:.1f} s wall / {r['build_cpu_s']:.1f} s CPU, operators {r['operators_MB']:.0f} MB, "
            f"{r['ms_per_step_wall']:.1f} ms/step wall, {r['ms_per_step_cpu']:.1f} ms/step CPU")


def _time_precisions(args, R, nu, rho, om, nr, nt, nz, dt) -> dict:
    """f64 against f32 advection on one grid: two flows from the same field under the same
    wall-shell force, stepped alternately ``args.steps`` at a time, ``args.repeats`` times."""
    import statistics

    import numpy as np

    from dem_drum.fluid.solver import tube_flow

    rng = np.random.default_rng(0)
    u0 = 0.01 * rng.standard_normal((3, nr, nt, nz))
    f = np.zeros((3, nr, nt, nz))
    f[:, -6:] = 1e-2 * rng.standard_normal((3, 6, nt, nz))
    fl = {}
    for prec in ("f64", "f32"):
        kw = {"device": args.device} if args.backend == "torch" else {}
        fl[prec] = tube_flow(R, args.length, nu, rho, nr, nt, nz, dt, omega_max=om, workers=args.threads,
                             advection_precision=prec, backend=args.backend, **kw)
        fl[prec].set_velocity(u0 * (1 - (fl[prec].r / R) ** 2)[None, :, None, None])
        fl[prec].step(om, 0.0, f)
    cpu = {"f64": [], "f32": []}
    for _ in range(args.repeats):
        for prec in ("f64", "f32"):
            c0 = time.process_time()
            for _ in range(args.steps):
                fl[prec].step(om, 0.0, f)
            cpu[prec].append(1e3 * (time.process_time() - c0) / args.steps)
    a, b = fl["f64"].velocity(), fl["f32"].velocity()
    med = {k: statistics.median(v) for k, v in cpu.items()}
    return {"backend": args.backend, "length_m": args.length, "nr": nr, "ntheta": nt, "nz": nz, "dt_s": dt,
            "steps_each": 1 + args.steps * args.repeats, "repeats": args.repeats,
            "ms_per_step_cpu_f64": [round(x, 2) for x in cpu["f64"]],
            "ms_per_step_cpu_f32": [round(x, 2) for x in cpu["f32"]],
            "ratio_f64_over_f32": med["f64"] / med["f32"],
            "max_rel_difference": float(np.abs(a - b).max() / np.abs(a).max())}


def _time_one(args, backend, R, nu, rho, om, nr, nt, nz, dt) -> dict:
    import numpy as np

    from dem_drum.fluid import TubeFlow

    kw = {}
    if backend == "torch":
        from dem_drum.fluid.torchflow import TorchTubeFlow as flow

        kw["device"] = args.device
    else:
        flow = TubeFlow
    t0, c0 = time.perf_counter(), time.process_time()
    fl = flow(R, args.length, nu, rho, nr, nt, nz, dt, omega_max=om, workers=args.threads, **kw)
    build_wall, build_cpu = time.perf_counter() - t0, time.process_time() - c0
    rng = np.random.default_rng(0)
    fl.set_velocity(0.001 * rng.standard_normal((3, nr, nt, nz)) * (1 - (fl.r / R) ** 2)[None, :, None, None])
    fl.step(om)
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(args.steps):
        fl.step(om)
    wall, cpu = (time.perf_counter() - t0) / args.steps, (time.process_time() - c0) / args.steps
    return {"backend": backend, "device": args.device if backend == "torch" else "cpu",
            "length_m": args.length, "nr": nr, "ntheta": nt, "nz": nz, "M": fl.M, "K": fl.K,
            "dt_s": dt, "first_spacing_um": 1e6 * (fl.r[-1] - fl.r[-2]),
            "wall_spacing_theta_mm": 1e3 * 2 * math.pi * R / nt, "spacing_z_mm": 1e3 * args.length / nz,
            "build_wall_s": build_wall, "build_cpu_s": build_cpu,
            "operators_MB": sum(o.nbytes for o in fl._ops) / 1e6,
            "ms_per_step_wall": 1e3 * wall, "ms_per_step_cpu": 1e3 * cpu,
            "max_divergence_1_s": fl.max_divergence()}


if __name__ == "__main__":
    sys.exit(main())
