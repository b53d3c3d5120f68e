"""Seeded-mode runs side by side: the same scene with the water in rigid rotation and with the
coupled Navier–Stokes water, on the same time window.

    python scripts/compare_fluids.py RIGID COUPLED [--q-mode 1] [--t-max T] [--transient 0.3] -o DIR

RIGID and COUPLED are each a run's HDF5 output or the run's result JSON that ``dem-drum
dispersion`` keeps (its ``analysis`` holds t and A(t) of the seeded mode; such a run contributes
its A(t) and fit, without the wall gap and the water).  Writes DIR/comparison.json (per run: the seeded mode's A(t), the fit of eq. (1) on
[transient, t_max] with dem_drum.dispersion.run_analysis, mean wall gap, and the coupled water's
kinetic energy and rms u_z beside the wall) and DIR/comparison.png.
"""

import argparse
import json
import math
import os
import sys

import numpy as np


def main(argv=None) -> int:
    from dem_drum import analysis as an
    from dem_drum.dispersion import run_analysis
    from dem_drum.protocols import _jsonable

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rigid")
    ap.add_argument("coupled")
    ap.add_argument("--q-mode", type=int, default=1)
    ap.add_argument("--t-max", type=float, default=None, help="end of the common window [s] (default: the shorter run)")
    ap.add_argument("--transient", type=float, default=0.3)
    ap.add_argument("--own-windows", action="store_true",
                    help="fit and draw each run over its whole length instead of the common window")
    ap.add_argument("-o", "--output", required=True)
    a = ap.parse_args(argv)
    runs, kept = {}, {}
    paths = {"rigid": a.rigid, "navier_stokes": a.coupled}
    for name, path in paths.items():
        if path.endswith(".json"):
            with open(path) as fh:
                kept[name] = json.load(fh)
            if "analysis" not in kept[name] or "t" not in kept[name]["analysis"]:
                print(f"compare_fluids.py: error: {path}: no 'analysis' with t and A (a dispersion run's JSON)",
                      file=sys.stderr)
                return 2
        else:
            runs[name] = an.read_output(path, snapshots=False)
    ends = [float(d["timeseries"]["t"][-1]) for d in runs.values()] + [float(k["analysis"]["t"][-1]) for k in kept.values()]
    t_end = min(ends)
    t_max = t_end if a.t_max is None else min(a.t_max, t_end)
    out = {"t_max_s": None if a.own_windows else t_max, "transient_s": a.transient, "runs": {}}
    if a.own_windows:
        t_max = math.inf
    for name, k in kept.items():
        t = np.asarray(k["analysis"]["t"], dtype=np.float64)
        A = np.asarray(k["analysis"]["A"], dtype=np.float64)
        keep = t <= t_max + 1e-9
        t, A = t[keep], A[keep]
        r = {"t": t.tolist(), "A": A.tolist(), "A_start": float(A[0]), "fit": None, "fit_error": None,
             "source": os.path.basename(paths[name])}
        sel = t >= a.transient - 1e-9
        try:
            r["fit"] = an.fit_growth_rate(t[sel], A[sel]).to_dict()
        except ValueError as e:
            r["fit_error"] = str(e)
        out["runs"][name] = r
    for name, d in runs.items():
        ts = d["timeseries"]
        keep = np.asarray(ts["t"]) <= t_max + 1e-9
        for k in list(ts):
            if isinstance(ts[k], np.ndarray) and ts[k].shape[:1] == keep.shape:
                ts[k] = ts[k][keep]
        L = an.output_length(d)
        q = 2.0 * math.pi * a.q_mode / L
        r = run_analysis(d, q=q, transient=a.transient)
        r["mean_wall_gap_m"] = np.asarray(ts["mean_wall_gap"]).tolist()
        fs = d.get("fluid_series") or {}
        if "t" in fs:
            kf = np.asarray(fs["t"]) <= t_max + 1e-9
            r["water"] = {k: np.asarray(v)[kf].tolist() for k, v in fs.items()}
        r["config"] = d["attrs"].get("config_yaml")
        out["runs"][name] = r
    os.makedirs(a.output, exist_ok=True)
    with open(os.path.join(a.output, "comparison.json"), "w") as fh:
        json.dump(_jsonable(out), fh, indent=1)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8))
    for name, r in out["runs"].items():
        ax[0].plot(r["t"], r["A"], label=name)
        if "mean_wall_gap_m" in r:
            ax[1].plot(r["t"], 1e6 * np.asarray(r["mean_wall_gap_m"]), label=name)
        if "water" in r:
            ax[2].plot(r["water"]["t"], 1e3 * np.asarray(r["water"]["wall_axial_velocity_rms"]), label="rms u_z beside the wall")
    ax[0].set(xlabel="t [s]", ylabel="seeded mode amplitude / mean", title=f"mode {a.q_mode}")
    ax[1].set(xlabel="t [s]", ylabel="mean wall gap [µm]")
    ax[2].set(xlabel="t [s]", ylabel="[mm/s]", title="the coupled water")
    for x in ax:
        x.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(a.output, "comparison.png"), dpi=110)
    for name, r in out["runs"].items():
        f = r["fit"]
        print(f"{name}: A {r['A_start']:.4g} -> {r['A'][-1]:.4g}; sigma = "
              + (f"{f['sigma']:.4g} +- {f['sigma_err']:.2g} 1/s ({'significant' if f['significant'] else 'not significant'})"
                 if f else str(r["fit_error"])))
    return 0


if __name__ == "__main__":
    sys.exit(main())
