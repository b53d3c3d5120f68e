#!/usr/bin/env python
"""Scaling of the dem_drum engine with the bead count N, memory per bead, and a step profile.

Scene: the seed's experiment (``configs/breu2003_full.yaml``: wall monolayer at 85 % of close
packing, Brenner drag, closed tube, polydisperse 280-300 um beads) at a constant 3.6 Hz.  The
full 400 mm tube holds ~3.4e5 beads; smaller N use a proportionally shorter tube (same
monolayer density, so the same work per bead).  Each N runs in its own process (fresh Taichi
runtime, clean memory figures): build the initial state, ``set_state`` + a few warm-up steps
(compilation, first neighbour list), then STEPS timed steps.

Per N it records: particle-steps/s (wall clock), CPU seconds, the engine's device memory per
bead (``Engine.bytes_per_bead``) and the process' peak RSS growth per bead.  With
``--profile`` it also splits a step into neighbour-list build, contacts + walls, integration +
drag (per-bead kicks) [and, for the Taichi engine (its kernel profiler), other kernels and host
time; the numba engine is timed by ``NumbaEngine.advance_profiled``].

Usage::

    python scripts/bench_scaling.py                              # CPU, N = 1e3 ... 3.4e5
    python scripts/bench_scaling.py --n 1000 10000 --steps-budget 5e6
    python scripts/bench_scaling.py --profile --n 20000 343000   # profile breakdown
    python scripts/bench_scaling.py --arch gpu --n 343000 --profile   # on a CUDA machine

Writes ``docs/figures/scaling_<tag>.json`` and ``.png`` (tag = arch by default).  Other
processes on the machine slow the runs: the load average is recorded with each point.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_CONFIG = REPO / "configs" / "breu2003_full.yaml"
FULL_LENGTH = 0.400

#: kernel-name prefixes (Taichi appends _c<id>_<k>_kernel_...) -> profile category
CATEGORIES = (
    ("contacts + walls (k_forces)", ("k_forces",)),
    ("integration + drag (kicks/drift)", ("k_kick", "k_kick_kick_drift", "k_kick_drift", "k_steps")),
    ("neighbour list build", ("fill", "scan", "scatter", "assign", "rows_to_orig", "count", "cells", "sort",
                              "build", "insertion", "carry", "k_neigh", "grow", "reorder", "permute", "clear")),
)


def log(msg: str) -> None:
    print(f"[bench_scaling] {msg}", file=sys.stderr, flush=True)


def _category(name: str) -> str:
    base = name.split("_c")[0] if "_c" in name else name
    for cat, prefixes in CATEGORIES:
        if any(base == p or base.startswith(p) for p in prefixes):
            return cat
    return "other kernels (copies, checks, observables)"


def _kernel_summary() -> dict:
    """Per-kernel count / min / median / total [ms] from Taichi's kernel profiler."""
    import numpy as np
    from taichi.lang import impl

    prog = impl.get_runtime().prog
    prog.sync_kernel_profiler()
    prog.update_kernel_profiler()
    by: dict = {}
    for r in prog.get_kernel_profiler_records():
        by.setdefault(r.name, []).append(r.kernel_time)
    out = {}
    for k, v in by.items():
        a = np.asarray(v)
        out[k] = {"count": int(a.size), "min_ms": float(a.min()), "median_ms": float(np.median(a)),
                  "total_ms": float(a.sum())}
    return out


def child(args: argparse.Namespace) -> int:
    """One N: print one JSON line."""
    import logging
    import resource

    import numpy as np

    logging.basicConfig(level=logging.WARNING)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    from dem_drum.config import load_config, parse_overrides
    from dem_drum.dem.factory import make_engine, resolve_engine
    from dem_drum.dem.initial import initial_state

    overrides = parse_overrides(args.set)
    overrides.update({"rotation.kind": "constant", "rotation.frequency": args.frequency,
                      "tube.length": args.length})
    cfg = load_config(args.config, overrides)
    t0 = time.perf_counter()
    state = initial_state(cfg)
    t_init = time.perf_counter() - t0
    n = len(state["radius"])
    kind = resolve_engine(cfg, args.arch)
    if kind == "taichi":
        import taichi as ti  # noqa: F401  (imported by the engine; here for the profiler API)

    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    t0 = time.perf_counter()
    eng = make_engine(cfg, n, arch=args.arch)
    eng.set_state(state)
    omega = 2.0 * math.pi * cfg.rotation.frequency
    warm = args.warmup
    eng.advance(np.full(warm, omega), np.full(warm, omega))
    eng.positions()
    t_setup = time.perf_counter() - t0
    if args.profile and kind == "taichi":
        ti.profiler.clear_kernel_profiler_info()
    ow = np.full(args.steps, omega)
    c0 = time.process_time()
    t1 = time.perf_counter()
    phases = None
    if args.profile and kind == "numba":
        phases = eng.advance_profiled(ow, ow)     # the same computation, timed per phase
    else:
        eng.advance(ow, ow)
    eng.positions()  # synchronise (GPU runs asynchronously)
    sec = time.perf_counter() - t1
    cpu = time.process_time() - c0
    eng.check_finite()
    rss2 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    obs = eng.observables(omega)
    res = {
        "n": n, "tube_length_m": cfg.tube.length, "steps": args.steps, "dt": eng.dt, "arch": args.arch,
        "engine": kind, "loops": getattr(eng, "rows_kind", kind),
        "precision": cfg.precision, "seconds": sec, "cpu_seconds": cpu,
        "particle_steps_per_s": n * args.steps / sec,
        "engine_bytes_per_bead": float(eng.bytes_per_bead()),
        "rss_growth_bytes_per_bead": (rss2 - rss1) / n,
        "peak_rss_bytes": rss2, "rss_before_engine_bytes": rss1, "rss_at_start_bytes": rss0,
        "initial_state_s": t_init, "setup_and_warmup_s": t_setup, "warmup_steps": warm,
        "contact_count": obs.get("contact_count"), "wall_contact_count": obs.get("wall_contact_count"),
        "max_overlap_over_d": obs["max_overlap"] / (2.0 * float(np.mean(state["radius"]))),
        "loadavg_1min": os.getloadavg()[0],
        "threads": int(os.environ.get("TI_CPU_MAX_NUM_THREADS", "0")) or os.cpu_count(),
    }
    vl = getattr(eng, "vlist", None)
    if vl is not None:
        for attr in ("cap", "version", "builds", "n_builds"):
            if hasattr(vl, attr):
                try:
                    res[f"vlist_{attr}"] = int(getattr(vl, attr))
                except (TypeError, ValueError):
                    pass
    if phases is not None:
        res["profile"] = {k: {"total_ms": 1e3 * phases[k], "per_step_us": 1e6 * phases[k] / args.steps,
                              "fraction": phases[k] / sec}
                          for k in ("kick_drift", "neighbour_rebuild", "contacts", "final_kick")}
    elif args.profile:
        ks = _kernel_summary()
        cats: dict = {}
        for name, v in ks.items():
            c = cats.setdefault(_category(name), {"total_ms": 0.0, "min_based_ms": 0.0, "launches": 0})
            c["total_ms"] += v["total_ms"]
            c["min_based_ms"] += v["count"] * v["min_ms"]
            c["launches"] += v["count"]
        ktot = sum(c["total_ms"] for c in cats.values()) / 1e3
        cats["host (Python, launches, syncs)"] = {"total_ms": max(sec - ktot, 0.0) * 1e3, "min_based_ms": None,
                                                  "launches": 0}
        for c in cats.values():
            c["per_step_us"] = c["total_ms"] * 1e3 / args.steps
            c["fraction"] = c["total_ms"] / (sec * 1e3)
        res["profile"] = cats
        res["kernels"] = ks
        t_min = sum(v["count"] * v["min_ms"] for v in ks.values()) / 1e3
        # each kernel at its fastest launch: what the step costs without other processes
        res["particle_steps_per_s_min_based"] = n * args.steps / t_min if t_min > 0 else None
    print(json.dumps(res))
    return 0


def run_one(args: argparse.Namespace, n_target: int, steps: int) -> dict | None:
    length = FULL_LENGTH * n_target / args.full_n
    if n_target >= args.full_n:
        length = FULL_LENGTH
    cmd = [sys.executable, str(Path(__file__).resolve()), "--_child", "--config", str(args.config),
           "--length", repr(length), "--steps", str(steps), "--warmup", str(args.warmup),
           "--frequency", repr(args.frequency), "--arch", args.arch]
    for s in args.set:
        cmd += ["--set", s]
    if args.profile:
        cmd.append("--profile")
    env = dict(os.environ)
    if args.threads:
        env["TI_CPU_MAX_NUM_THREADS"] = str(args.threads)
    if args.profile:
        env["TI_KERNEL_PROFILER"] = "1"
    log(f"N ~ {n_target} (L = {length * 1e3:.2f} mm), {steps} steps")
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=args.timeout, cwd=REPO, env=env)
    except subprocess.TimeoutExpired:
        log(f"N ~ {n_target}: timed out after {args.timeout} s")
        return None
    if out.returncode != 0:
        log(f"N ~ {n_target}: failed ({out.returncode}): {out.stderr.strip()[-1500:]}")
        return None
    return json.loads(out.stdout.strip().splitlines()[-1])


def _min_based(r: dict):
    """Throughput with every kernel at its fastest launch (needs the profile)."""
    if r.get("particle_steps_per_s_min_based"):
        return r["particle_steps_per_s_min_based"]
    ks = r.get("kernels")
    if not ks:
        return None
    t = sum(v["count"] * v["min_ms"] for v in ks.values()) / 1e3
    return r["n"] * r["steps"] / t if t > 0 else None


def plot(results: list[dict], path: Path, title: str, rss_slope: float | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ns = [r["n"] for r in results]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    a1.loglog(ns, [r["particle_steps_per_s"] for r in results], "o-", label="wall clock")
    mb = [_min_based(r) for r in results]
    if all(m is not None for m in mb):
        a1.loglog(ns, mb, "s--", label="each kernel at its fastest launch")
    ys = [r["particle_steps_per_s"] for r in results] + [m for m in mb if m is not None]
    # a decade or more on the axis: run-to-run noise of ±20 % should not look like a trend
    top = max(ys)
    a1.set_ylim(min(min(ys), top) / 3.0, top * 3.0)
    a1.legend()
    a1.set_xlabel("beads N")
    a1.set_ylabel("particle-steps / s")
    a1.grid(True, which="both", alpha=0.3)
    a1.set_title("throughput")
    a2.semilogx(ns, [r["engine_bytes_per_bead"] for r in results], "o-", label="engine fields")
    if rss_slope is not None:
        a2.axhline(rss_slope, color="C1", ls="--", label=f"process RSS slope {rss_slope:.0f} B")
    a2.axhline(500, color="grey", lw=0.8, ls=":", label="goal 500 B")
    a2.set_ylim(0, max([500.0, rss_slope or 0.0] + [r["engine_bytes_per_bead"] for r in results]) * 1.15)
    a2.set_xlabel("beads N")
    a2.set_ylabel("bytes per bead")
    a2.grid(True, which="both", alpha=0.3)
    a2.legend()
    a2.set_title("memory")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", type=Path, default=DEFAULT_CONFIG)
    ap.add_argument("--n", type=float, nargs="+", default=[1e3, 3e3, 1e4, 3e4, 1e5, 3.43e5],
                    help="target bead counts (the tube length is scaled; >= --full-n gives the full tube)")
    ap.add_argument("--full-n", type=float, default=3.43e5, help="beads in the full 400 mm tube of CONFIG")
    ap.add_argument("--frequency", type=float, default=3.6, help="rotation frequency [Hz]")
    ap.add_argument("--steps-budget", type=float, default=2e7, help="particle-steps per point (steps = budget/N)")
    ap.add_argument("--min-steps", type=int, default=200)
    ap.add_argument("--max-steps", type=int, default=3000)
    ap.add_argument("--warmup", type=int, default=20)
    ap.add_argument("--arch", default="cpu", choices=["cpu", "gpu"])
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--set", action="append", default=[], help="config override KEY=VALUE (repeatable)")
    ap.add_argument("--profile", action="store_true", help="kernel profiler breakdown per N")
    ap.add_argument("--tag", default=None, help="output name: docs/figures/scaling_<tag>.json/.png (default: arch)")
    ap.add_argument("--out-dir", type=Path, default=REPO / "docs" / "figures")
    ap.add_argument("--no-plot", action="store_true")
    ap.add_argument("--timeout", type=float, default=1200.0)
    ap.add_argument("--_child", dest="child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--length", type=float, default=FULL_LENGTH, help=argparse.SUPPRESS)
    ap.add_argument("--steps", type=int, default=200, help=argparse.SUPPRESS)
    ap.add_argument("--replot", type=Path, default=None, help="only redraw the PNG of an existing JSON")
    args = ap.parse_args(argv)
    if args.child:
        return child(args)
    if args.replot:
        doc = json.loads(args.replot.read_text())
        m = doc["meta"]
        plot(doc["results"], args.replot.with_suffix(".png"),
             f"{m['scene']}; {m['arch']}, {m['cores']} cores, {m['date_utc']}", m.get("rss_slope_bytes_per_bead"))
        return 0

    results = []
    for nt in args.n:
        steps = int(min(max(args.steps_budget / nt, args.min_steps), args.max_steps))
        r = run_one(args, int(nt), steps)
        if r is not None:
            results.append(r)
            log(f"  N = {r['n']}: {r['particle_steps_per_s']:.3g} particle-steps/s, "
                f"{r['engine_bytes_per_bead']:.0f} B/bead (engine), load {r['loadavg_1min']:.1f}")
    rss_slope = None
    if len(results) >= 2:
        import numpy as np

        ns = np.array([r["n"] for r in results], float)
        rss = np.array([r["peak_rss_bytes"] for r in results], float)
        rss_slope = float(np.polyfit(ns, rss, 1)[0])  # bytes per extra bead (runtime overhead removed)
    tag = args.tag or args.arch
    meta = {
        "scene": f"{os.path.relpath(args.config, REPO)} at {args.frequency} Hz (constant), tube length scaled with N",
        "date_utc": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "cores": os.cpu_count(), "platform": platform.platform(), "arch": args.arch,
        "command": "python scripts/bench_scaling.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "note": "other processes on the machine slow the runs; loadavg_1min is recorded per point",
        "rss_slope_bytes_per_bead": rss_slope,
    }
    doc = {"meta": meta, "results": results}
    if not results:
        log("no point ran; nothing written")
        return 1
    args.out_dir.mkdir(parents=True, exist_ok=True)
    jpath = args.out_dir / f"scaling_{tag}.json"
    jpath.write_text(json.dumps(doc, indent=2) + "\n")
    log(f"wrote {jpath}")
    if not args.no_plot:
        ppath = args.out_dir / f"scaling_{tag}.png"
        plot(results, ppath, f"{meta['scene']}; {args.arch}, {meta['cores']} cores, {meta['date_utc']}", rss_slope)
        log(f"wrote {ppath}")
    print(json.dumps(doc, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
