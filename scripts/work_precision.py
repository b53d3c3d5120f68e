#!/usr/bin/env python
"""Work-precision study of the single-particle flight integrators.

For each integrator and tolerance: the relative error of d_max (max over f = 3.0, 3.6, 4.2 Hz
at the seed's δ = 1 µm), the error of f_c (brentq on [3.5, 3.7] Hz), the relative error of
d_max in the very stiff case δ = 1 nm (λ ≈ 1.5e5 at the wall) — each against a tight
reference (the numba Dormand–Prince at rtol 1e-12, which integrates the displacement from the
detachment point and so keeps the gap free of rounding; cross-checked with scipy's DOP853 at
rtol 1e-12, an independent 8th-order method) — and the wall time per flight / per f_c solve (numba compilation excluded).

Writes work_precision.md, work_precision.json and work_precision.png into OUTDIR
(default docs/figures/).  Usage::

    python scripts/work_precision.py [--config configs/breu2003_single.yaml] [OUTDIR] [--quick]
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import time

import numpy as np
from scipy.optimize import brentq

from dem_drum.config import load_config
from dem_drum.single_particle import d_max, flight, params_from_config

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FREQS = (3.0, 3.6, 4.2)
F_STIFF = 3.6
BRACKET = (3.5, 3.7)

CASES = {
    "dopri5": (1e-4, 1e-6, 1e-8, 1e-10),
    "etd4": (1e-4, 1e-6, 1e-8, 1e-10),
    "dop853": (1e-4, 1e-6, 1e-8, 1e-10),
    "lsoda": (1e-4, 1e-6, 1e-8, 1e-10),
    "radau": (1e-4, 1e-6, 1e-8),
}
# scipy BDF is left out: at δ = 1 nm one flight took 156 s at rtol 1e-4 (Python-level Newton)
QUICK = {"dopri5": (1e-5, 1e-8), "etd4": (1e-6,), "dop853": (1e-6,), "lsoda": (1e-6,), "radau": (1e-5,)}
LABEL = {
    "dopri5": "numba Dormand–Prince 5(4) (this package)",
    "etd4": "numba exponential ETDRK4 (this package)",
    "dop853": "scipy DOP853 (explicit 8th order)",
    "lsoda": "scipy LSODA (Adams/BDF switching)",
    "radau": "scipy Radau IIA (implicit, 5th order)",
    "bdf": "scipy BDF (implicit multistep)",
}


def f_c(p, method, rtol):
    target = 2 * p.r
    return brentq(lambda f: d_max(p, f, method=method, rtol=rtol) - target, *BRACKET, xtol=1e-11, rtol=1e-14)


def timed(fn, budget=0.5, reps=5):
    """(result, wall time): the minimum over up to ``reps`` repeats while the total stays under
    ``budget`` seconds — the machine is shared, the minimum is the least disturbed run."""
    best = None
    total = 0.0
    for _ in range(reps):
        t0 = time.perf_counter()
        res = fn()
        dt = time.perf_counter() - t0
        best = dt if best is None else min(best, dt)
        total += dt
        if total > budget:
            break
    return res, best


def measure(p, p_stiff, method, rtol, ref):
    dms, t_all = timed(lambda: [d_max(p, f, method=method, rtol=rtol) for f in FREQS])
    t_flight = t_all / len(FREQS)
    steps = flight(p, 3.6, method=method, rtol=rtol).n_steps
    fc, t_fc = timed(lambda: f_c(p, method, rtol))
    dm_stiff, t_stiff = timed(lambda: d_max(p_stiff, F_STIFF, method=method, rtol=rtol))
    return {
        "method": method,
        "rtol": rtol,
        "err_dmax_rel": float(max(abs(a / b - 1) for a, b in zip(dms, ref["dmax"]))),
        "err_fc_hz": float(abs(fc - ref["fc"])),
        "err_dmax_stiff_rel": float(abs(dm_stiff / ref["dmax_stiff"] - 1)),
        "time_flight_s": t_flight,
        "time_fc_s": t_fc,
        "time_stiff_s": t_stiff,
        "steps_3p6Hz": int(steps),
        "f_c_hz": fc,
    }


def plot(rows, outdir):
    """The log-log work-precision figure (three panels) from the measured rows."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 5.0))
    floor = 1e-16
    for method in dict.fromkeys(r["method"] for r in rows):
        rr = [r for r in rows if r["method"] == method]
        for ax, (tk, ek) in zip(axes, (("time_flight_s", "err_dmax_rel"), ("time_fc_s", "err_fc_hz"),
                                       ("time_stiff_s", "err_dmax_stiff_rel"))):
            ax.loglog([r[tk] for r in rr], [max(r[ek], floor) for r in rr], "o-", label=LABEL.get(method, method))
            for r in rr:
                ax.annotate(f"{r['rtol']:.0e}", (r[tk], max(r[ek], floor)), fontsize=6, xytext=(3, 3),
                            textcoords="offset points")
    axes[0].set(xlabel="wall time per flight [s]", ylabel="relative error of $d_{max}$",
                title="d_max at 3.0/3.6/4.2 Hz, δ = 1 µm")
    axes[1].set(xlabel="wall time per f_c solve [s]", ylabel="|f_c − f_c,ref| [Hz]", title="critical frequency")
    axes[2].set(xlabel="wall time per flight [s]", ylabel="relative error of $d_{max}$",
                title="stiff case δ = 1 nm (λ ≈ 1.5e5), 3.6 Hz")
    for ax in axes:
        ax.grid(True, which="major", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(os.path.join(outdir, "work_precision.png"), dpi=120)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("outdir", nargs="?", default=os.path.join(ROOT, "docs", "figures"))
    ap.add_argument("--config", default=os.path.join(ROOT, "configs", "breu2003_single.yaml"))
    ap.add_argument("--quick", action="store_true", help="few cases (smoke test)")
    ap.add_argument("--replot", action="store_true", help="only redraw the PNG from OUTDIR/work_precision.json")
    args = ap.parse_args(argv)
    if args.replot:
        with open(os.path.join(args.outdir, "work_precision.json"), encoding="utf-8") as fh:
            plot(json.load(fh)["rows"], args.outdir)
        return 0
    logging.basicConfig(level=logging.WARNING)
    os.makedirs(args.outdir, exist_ok=True)
    cfg = load_config(args.config)
    p = params_from_config(cfg)
    p_stiff = p.replace(delta=1e-9)

    d_max(p, 3.6)  # compile / load the numba cache outside the timings
    d_max(p, 3.6, method="etd4")
    t0 = time.perf_counter()
    ref_m, ref_rtol = "dopri5", 1e-12
    ref = {
        "dmax": [d_max(p, f, method=ref_m, rtol=ref_rtol) for f in FREQS],
        "fc": f_c(p, ref_m, ref_rtol),
        "dmax_stiff": d_max(p_stiff, F_STIFF, method=ref_m, rtol=ref_rtol),
    }
    chk = {
        "dmax": [d_max(p, f, method="dop853", rtol=1e-12) for f in FREQS],
        "fc": f_c(p, "dop853", 1e-12),
        "dmax_stiff": d_max(p_stiff, F_STIFF, method="dop853", rtol=1e-12),
    }
    ref_agreement = {
        "dmax_rel": float(max(abs(a / b - 1) for a, b in zip(chk["dmax"], ref["dmax"]))),
        "fc_hz": float(abs(chk["fc"] - ref["fc"])),
        "dmax_stiff_rel": float(abs(chk["dmax_stiff"] / ref["dmax_stiff"] - 1)),
    }
    print(f"reference ({ref_m}, rtol {ref_rtol:g}) in {time.perf_counter() - t0:.1f} s: f_c = {ref['fc']:.9f} Hz, "
          f"d_max = {[f'{x:.9e}' for x in ref['dmax']]}; dop853 at 1e-12 agrees to {ref_agreement}", flush=True)

    rows = []
    for method, tols in (QUICK if args.quick else CASES).items():
        for rtol in tols:
            row = measure(p, p_stiff, method, rtol, ref)
            rows.append(row)
            print(f"{method:7s} rtol {rtol:7.0e}: d_max err {row['err_dmax_rel']:.2e} ({row['time_flight_s'] * 1e3:8.2f} ms/flight, "
                  f"{row['steps_3p6Hz']} steps)  f_c err {row['err_fc_hz']:.2e} Hz ({row['time_fc_s']:.3f} s)  "
                  f"δ=1nm err {row['err_dmax_stiff_rel']:.2e} ({row['time_stiff_s'] * 1e3:.1f} ms)", flush=True)

    meta = {
        "config": os.path.relpath(args.config, ROOT) if args.config.startswith(ROOT) else args.config,
        "frequencies_hz": FREQS,
        "f_c_bracket_hz": BRACKET,
        "stiff_case": {"roughness_m": 1e-9, "f_hz": F_STIFF},
        "reference": {"method": ref_m, "rtol": ref_rtol, **ref},
        "reference_agreement_with_dop853_1e-12": ref_agreement,
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores (shared), "
                   f"python {platform.python_version()}",
    }
    with open(os.path.join(args.outdir, "work_precision.json"), "w", encoding="utf-8") as fh:
        json.dump({"meta": meta, "rows": rows}, fh, indent=1)

    lines = [
        "| method | rtol | steps (3.6 Hz) | d_max rel. error | time / flight [ms] | f_c error [Hz] | time / f_c [s] "
        "| d_max rel. error, δ = 1 nm | time, δ = 1 nm [ms] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['method']} | {r['rtol']:.0e} | {r['steps_3p6Hz']} | {r['err_dmax_rel']:.1e} | "
                     f"{r['time_flight_s'] * 1e3:.2f} | {r['err_fc_hz']:.1e} | {r['time_fc_s']:.3f} | "
                     f"{r['err_dmax_stiff_rel']:.1e} | {r['time_stiff_s'] * 1e3:.1f} |")
    md = "\n".join(lines) + "\n"
    md += (f"\nReference: {ref_m} at rtol {ref_rtol:g} (f_c = {ref['fc']:.6f} Hz); scipy's DOP853 at "
           f"rtol 1e-12 agrees with it to {ref_agreement['dmax_rel']:.1e} (d_max), {ref_agreement['fc_hz']:.1e} Hz "
           f"(f_c), {ref_agreement['dmax_stiff_rel']:.1e} (d_max at δ = 1 nm; DOP853's position is the absolute y, "
           f"whose rounding ~1e-18 m limits it when gaps are ~1e-9 m).  rtol: for dopri5 the local error relative "
           f"to the gap clipped to [δ, r] (position) and to the Stokes velocity (slip); for scipy their rtol "
           f"(relative to |y| ≈ R̃) with atol = rtol·(r, v_Stokes).  Machine: {meta['machine']}.\n")
    with open(os.path.join(args.outdir, "work_precision.md"), "w", encoding="utf-8") as fh:
        fh.write(md)

    plot(rows, args.outdir)
    print(f"wrote {args.outdir}/work_precision.{{md,json,png}}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
