#!/usr/bin/env python
"""Error against time step and wall time for the DEM.

Two measures, each against the automatic step dt = safety·t_c for several ``time.safety``:

1. the N = 1 limit case (dem_drum.limit_case): relative error of d_max at 3.5 Hz against
   the single-particle model (an independent, tightly converged reference);
2. a many-bead statistic: the mean surface-to-wall gap ⟨R − |x_⊥| − r⟩ of a 150-bead wall
   monolayer (seed parameters, periodic 4 mm section) 30 ms after the drum drops from 4 Hz to
   3.5 Hz, where beads detach and fall; reference: the smallest step (Richardson-style
   self-convergence, so its own error is not shown).

Writes a markdown table to stdout and ``docs/figures/dem_work_precision.png``;
``--json`` prints the rows as JSON instead.

    python scripts/dem_work_precision.py [--safety 0.2 0.1 0.05 0.025 0.0125] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def many_bead(safety: float, t_end: float = 0.03, n: int = 150) -> dict:
    from dem_drum.config import load_config
    from dem_drum.dem.factory import make_engine
    from dem_drum.dem.initial import initial_state

    cfg = load_config(None, {"tube.periodic": True, "tube.length": 0.004, "initial.kind": "monolayer",
                             "initial.n_beads": n, "rotation.frequency": 4.0, "time.safety": safety})
    st = initial_state(cfg)
    eng = make_engine(cfg, len(st["radius"]))
    eng.set_state(st)
    steps = int(round(t_end / eng.dt))
    w = np.full(steps, 2 * math.pi * 3.5)
    t0 = time.perf_counter()
    c0 = time.process_time()
    eng.advance(w, w)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    obs = eng.observables()
    return {"safety": safety, "dt_s": eng.dt, "steps": steps, "t_end_s": steps * eng.dt,
            "mean_wall_gap_m": obs["mean_wall_gap"], "wall_s": wall, "cpu_s": cpu}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--safety", type=float, nargs="+", default=[0.2, 0.1, 0.05, 0.025, 0.0125])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--png", default=os.path.join(ROOT, "docs", "figures", "dem_work_precision.png"))
    args = ap.parse_args(argv)
    from dem_drum.limit_case import limit_case

    rows = []
    for s in sorted(args.safety, reverse=True):
        lc = limit_case(3.5, safety=s)
        mb = many_bead(s)
        rows.append({"safety": s, "dt_limit_s": lc["dt_s"], "dmax_rel_error": lc["rel_error"],
                     "limit_wall_s": lc["wall_s"], "limit_cpu_s": lc["cpu_s"], "dt_many_s": mb["dt_s"],
                     "mean_wall_gap_m": mb["mean_wall_gap_m"], "many_wall_s": mb["wall_s"],
                     "many_cpu_s": mb["cpu_s"]})
        print(f"safety {s}: limit-case error {lc['rel_error']:.3e}, gap {mb['mean_wall_gap_m']:.6e} m", file=sys.stderr)
    ref = rows[-1]["mean_wall_gap_m"]
    for r in rows:
        r["gap_rel_error"] = abs(r["mean_wall_gap_m"] - ref) / abs(ref) if r is not rows[-1] else None
    if args.json:
        print(json.dumps(rows))
    else:
        print("| safety (dt/t_c) | dt limit case [s] | d_max rel. error | wall / CPU [s] | dt 150 beads [s] | "
              "⟨gap⟩ [µm] | rel. error vs finest | wall / CPU [s] |")
        print("|---|---|---|---|---|---|---|---|")
        for r in rows:
            ge = f"{r['gap_rel_error']:.2e}" if r["gap_rel_error"] is not None else "(reference)"
            print(f"| {r['safety']} | {r['dt_limit_s']:.3g} | {r['dmax_rel_error']:.2e} | "
                  f"{r['limit_wall_s']:.2f} / {r['limit_cpu_s']:.2f} | {r['dt_many_s']:.3g} | "
                  f"{r['mean_wall_gap_m'] * 1e6:.4f} | {ge} | {r['many_wall_s']:.2f} / {r['many_cpu_s']:.2f} |")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(1, 2, figsize=(10, 4))
        dt = [r["dt_limit_s"] for r in rows]
        ax[0].loglog(dt, [r["dmax_rel_error"] for r in rows], "o-", label="N = 1: d_max vs single-particle model")
        mb = [r for r in rows if r["gap_rel_error"]]
        ax[0].loglog([r["dt_many_s"] for r in mb], [r["gap_rel_error"] for r in mb], "s-",
                     label="150 beads: ⟨gap⟩ vs finest dt")
        x = np.array([min(dt), max(dt)])
        ax[0].loglog(x, rows[0]["dmax_rel_error"] * (x / max(dt)) ** 2, "k:", label="∝ dt²")
        ax[0].axhline(0.01, color="grey", lw=0.8)
        ax[0].set_xlabel("time step dt [s]")
        ax[0].set_ylabel("relative error")
        ax[0].legend(fontsize=8)
        ax[1].loglog([r["limit_cpu_s"] for r in rows], [r["dmax_rel_error"] for r in rows], "o-", label="N = 1")
        ax[1].loglog([r["many_cpu_s"] for r in mb], [r["gap_rel_error"] for r in mb], "s-", label="150 beads")
        ax[1].set_xlabel("CPU time of the run [s] (2 cores; wall time is noisier on a shared machine)")
        ax[1].set_ylabel("relative error")
        ax[1].legend(fontsize=8)
        fig.tight_layout()
        os.makedirs(os.path.dirname(args.png), exist_ok=True)
        fig.savefig(args.png, dpi=120)
        print(f"wrote {args.png}", file=sys.stderr)
    except Exception as e:  # pragma: no cover - plotting is optional
        print(f"no plot: {e}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
