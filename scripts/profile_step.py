#!/usr/bin/env python
"""Where one DEM step goes, for the Taichi and the numba engine on the same scene, in one run.

Default scene: the peer benchmark (``configs/bench_drum20k.yaml``, 20,000 beads settling in the
rotating tube section), falling phase (steps 2 … S) and settled phase (S + 1 … 2S), as
``scripts/bench_vs_lammps.py`` times them.  Each engine runs in its own process.

* numba: :meth:`dem_drum.dem.numba_engine.NumbaEngine.advance_profiled` — the step loop from
  Python with the same kernels (bit-identical to ``advance``), seconds per phase.
* taichi: Taichi's kernel profiler (``TI_KERNEL_PROFILER=1``): kernel time per category; the
  rest of the wall time is host time (Python and kernel launches: ~85 µs per parallel loop on
  this machine).

Usage::

    python scripts/profile_step.py                      # both engines, 2 x 2000 steps
    python scripts/profile_step.py --steps 1000 --engines numba --json out.json

Prints (and with ``--json`` writes) per engine and phase: wall seconds, particle-steps/s and
the breakdown in ms per step.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_CONFIG = REPO / "configs" / "bench_drum20k.yaml"


def _shown(path) -> str:
    """A config path as written into the JSON: relative to the repository when inside it."""
    p = Path(path).resolve()
    try:
        return str(p.relative_to(REPO.resolve()))
    except ValueError:
        return str(path)


TAICHI_CATEGORIES = (
    ("contacts", ("k_forces", "k_zero_forces")),
    ("kick_drift", ("k_kick", "k_kick_kick_drift", "k_kick_drift", "k_steps")),
    ("neighbour_rebuild", ("fill", "scan", "scatter", "assign", "permute_rows", "copy_rows", "clear_history")),
)


def _taichi_category(name: str) -> str:
    base = name.split("_c")[0] if "_c" in name else name
    for cat, prefixes in TAICHI_CATEGORIES:
        if any(base == p or base.startswith(p) for p in prefixes):
            return cat
    return "other_kernels"


def child(args) -> int:
    import logging

    import numpy as np

    logging.basicConfig(level=logging.WARNING)
    if args.engine == "taichi":
        os.environ["TI_KERNEL_PROFILER"] = "1"
    from dem_drum.config import load_config, parse_overrides
    from dem_drum.dem.factory import make_engine
    from dem_drum.dem.initial import initial_state

    sets = parse_overrides(args.set)
    sets["engine"] = args.engine
    cfg = load_config(args.config, sets)
    st = initial_state(cfg)
    n = len(st["radius"])
    omega = 2.0 * math.pi * cfg.rotation.frequency
    eng = make_engine(cfg, n)
    eng.set_state(st)
    eng.advance(np.full(1, omega), np.zeros(1))
    eng.positions()
    out = {"engine": args.engine, "loops": getattr(eng, "rows_kind", args.engine), "n": n, "config": _shown(args.config),
           "sets": args.set}
    for phase, steps in (("falling", args.steps - 1), ("settled", args.steps)):
        ow, of = np.full(steps, omega), np.zeros(steps)
        if args.engine == "numba":
            t0 = time.perf_counter()
            prof = eng.advance_profiled(ow, of)
            wall = time.perf_counter() - t0
            parts = {k: prof[k] for k in ("kick_drift", "neighbour_rebuild", "contacts", "final_kick")}
            rebuilds = prof["rebuilds"]
        else:
            import taichi as ti
            from taichi.lang import impl

            ti.profiler.clear_kernel_profiler_info()
            r0 = eng.vlist.rebuilds
            t0 = time.perf_counter()
            eng.advance(ow, of)
            eng.positions()
            wall = time.perf_counter() - t0
            prog = impl.get_runtime().prog
            prog.sync_kernel_profiler()
            prog.update_kernel_profiler()
            parts = {}
            for r in prog.get_kernel_profiler_records():
                c = _taichi_category(r.name)
                parts[c] = parts.get(c, 0.0) + r.kernel_time * 1e-3
            rebuilds = eng.vlist.rebuilds - r0
        parts["host_and_launch"] = max(wall - sum(parts.values()), 0.0)
        out[phase] = {"steps": steps, "wall_s": wall, "particle_steps_per_s": n * steps / wall,
                      "rebuilds": rebuilds, "ms_per_step": {k: 1e3 * v / steps for k, v in parts.items()}}
    print(json.dumps(out))
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", type=Path, default=DEFAULT_CONFIG)
    ap.add_argument("--steps", type=int, default=2000, help="steps per phase")
    ap.add_argument("--engines", nargs="+", default=["taichi", "numba"], choices=["taichi", "numba"])
    ap.add_argument("--set", action="append", default=[], help="config override KEY=VALUE (repeatable)")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--_child", dest="engine", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.engine:
        return child(args)
    res = {"date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "cores": os.cpu_count(),
           "load_1min": os.getloadavg()[0], "command": " ".join(["python", "scripts/profile_step.py"] + (argv or sys.argv[1:])),
           "engines": []}
    for e in args.engines:
        cmd = [sys.executable, str(Path(__file__).resolve()), "--_child", e, "--config", str(args.config),
               "--steps", str(args.steps)] + sum((["--set", s] for s in args.set), [])
        p = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO)
        if p.returncode != 0:
            sys.stderr.write(p.stderr[-4000:])
            raise SystemExit(f"profile child ({e}) failed with exit code {p.returncode}")
        r = json.loads(p.stdout.strip().splitlines()[-1])
        res["engines"].append(r)
        for ph in ("falling", "settled"):
            d = r[ph]
            parts = ", ".join(f"{k} {v:.3f}" for k, v in d["ms_per_step"].items())
            print(f"{e:7s} {ph:8s} {d['particle_steps_per_s'] / 1e6:6.2f} M particle-steps/s, "
                  f"{d['rebuilds']} rebuilds; ms/step: {parts}", file=sys.stderr)
    text = json.dumps(res, indent=2)
    print(text)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
