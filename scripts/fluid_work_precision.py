#!/usr/bin/env python
"""Work-precision of the Navier–Stokes tube flow on the spin-up problem: the largest error of the
azimuthal velocity against the exact Bessel series (relative to ΔωR, over 8 output times in
(0, 2 s]) for radial grids nr and time steps (auto and auto/4), with the wall time of each run.

Writes fluid_spinup_work_precision.{md,json,png} into OUTDIR (default docs/figures/)::

    OPENBLAS_NUM_THREADS=1 python scripts/fluid_work_precision.py [OUTDIR] [--config configs/fluid_spinup.yaml]
"""

from __future__ import annotations

import argparse
import json
import os
import sys


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="fluid_work_precision.py", description=__doc__.split("\n\n")[0])
    p.add_argument("outdir", nargs="?", default="docs/figures")
    p.add_argument("--config", default="configs/fluid_spinup.yaml")
    p.add_argument("--nr", default="8,12,16,24,32,40")
    args = p.parse_args(argv)
    from dem_drum.config import load_config
    from dem_drum.errors import DemDrumError
    from dem_drum.fluid.solver import auto_dt
    from dem_drum.fluid.validation import spinup

    try:
        base = load_config(args.config)
        rows = []
        f1 = max(base.rotation.frequency, base.rotation.final_frequency)
        import math
        g = base.fluid.grid
        dt_auto = auto_dt(base.tube.radius, base.tube.length, g.ntheta, g.nz, 2 * math.pi * f1,
                          2 * math.pi * abs(base.rotation.final_frequency - base.rotation.frequency) * base.tube.radius,
                          g.cfl)
        for nr in [int(x) for x in args.nr.split(",")]:
            for label, dt in (("auto", "auto"), ("auto/4", dt_auto / 4)):
                cfg = base.replace(**{"fluid.grid.nr": nr, "fluid.grid.dt": dt})
                out = spinup(cfg, samples=8)
                rows.append({"nr": nr, "dt_rule": label, "dt_s": out["dt_s"], "steps": out["steps"],
                             "first_spacing_um": 1e6 * (out["r_m"][-1] - out["r_m"][-2]),
                             "max_rel_error": out["max_rel_error"], "wall_s": out["wall_s"]})
                print(f"nr = {nr:3d} dt = {out['dt_s']:.3g} s: error {out['max_rel_error']:.3e}, wall {out['wall_s']:.2f} s")
    except DemDrumError as e:
        print(f"fluid_work_precision.py: error: {e}", file=sys.stderr)
        return e.exit_code
    os.makedirs(args.outdir, exist_ok=True)
    stem = os.path.join(args.outdir, "fluid_spinup_work_precision")
    with open(stem + ".json", "w") as fh:
        json.dump(rows, fh, indent=1)
    with open(stem + ".md", "w") as fh:
        fh.write("| nr | first spacing [µm] | dt [s] | steps | max error / (ΔωR) | wall [s] |\n")
        fh.write("|---:|---:|---:|---:|---:|---:|\n")
        for r in rows:
            fh.write(f"| {r['nr']} | {r['first_spacing_um']:.1f} | {r['dt_s']:.3g} ({r['dt_rule']}) | {r['steps']} | "
                     f"{r['max_rel_error']:.2e} | {r['wall_s']:.2f} |\n")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    for label, mk in (("auto", "o-"), ("auto/4", "s--")):
        rr = [r for r in rows if r["dt_rule"] == label]
        ax[0].semilogy([r["nr"] for r in rr], [r["max_rel_error"] for r in rr], mk, label=f"dt {label}")
        ax[1].loglog([r["wall_s"] for r in rr], [r["max_rel_error"] for r in rr], mk, label=f"dt {label}")
    ax[0].set_xlabel("nr (radial nodes in (0, R])")
    ax[0].set_ylabel("max |u_θ − exact| / (ΔωR)")
    ax[1].set_xlabel("wall time [s] (2 s of spin-up)")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
        a.legend()
    fig.suptitle("Spin-up of a periodic tube section: error against grid and cost")
    fig.tight_layout()
    fig.savefig(stem + ".png", dpi=120)
    print("wrote " + ", ".join(stem + e for e in (".md", ".json", ".png")))
    return 0


if __name__ == "__main__":
    sys.exit(main())
