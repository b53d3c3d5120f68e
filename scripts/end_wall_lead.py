"""How much of a coupled run's mean lead over the tube survives between end walls.

    python scripts/end_wall_lead.py RUN.h5 --window 40 50 --lengths 0.05 0.1 [--duration 30]
        [--nr 24] [--ntheta 8] [--dt 0.01] [--dz-over-delta 0.5] -o DIR

Takes the water's θ- and z-mean azimuthal flow U(r) relative to the wall from a coupled run's
snapshots (mean over the window [s]), and runs :func:`dem_drum.fluid.endwalls.end_wall_lead` with
the force that holds U in the periodic tube: once periodic, once between end walls at each length
[m], the water alone from rest.  Writes DIR/end_wall_lead.json (one object per case and the run's
U), DIR/end_wall_lead.md (the final core leads, their ratio to the periodic steady state and the
additive-rate estimate k_s/(k_s + 2√(νΩ)/H)) and DIR/end_wall_lead.png (the core lead against
time; the final lead profiles).  A file that is not a coupled run's output, or a window without
its snapshots, exits 2 with one line.
"""

import argparse
import json
import os
import sys


def mean_flow(path, window):
    """(r [m], U [m/s], frequency [Hz], R [m], ν [m²/s], ρ [kg/m³]) of a coupled run's output."""
    import numpy as np

    from dem_drum import analysis as an

    d = an.read_output(path, snapshots=False)
    fs = d.get("fluid_snapshots") or {}
    if "mean_velocity" not in fs or len(fs["mean_velocity"]) == 0:
        raise ValueError(f"{path}: no snapshots of the water's mean velocity (not a coupled run's output)")
    t = np.asarray(fs["t"], dtype=float)
    sel = (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)
    if not sel.any():
        raise ValueError(f"--window {window[0]:g} {window[1]:g}: no water snapshot in it ({t[0]:.4g} … {t[-1]:.4g} s)")
    U = np.asarray(fs["mean_velocity"], dtype=float)[sel, 1].mean(axis=0).mean(axis=-1)
    cfg = d["config"]
    if cfg.rotation.kind != "constant":
        raise ValueError(f"{path}: rotation.kind {cfg.rotation.kind!r}; the lead needs a run at one frequency")
    return (np.asarray(fs["r"], dtype=float), U, float(cfg.rotation.frequency), float(d["attrs"]["tube_radius"]),
            float(cfg.fluid.viscosity) / float(cfg.fluid.density), float(cfg.fluid.density))


def _table(res) -> str:
    lines = [f"{res['file']}: its mean lead U(r) over {res['window_s'][0]:g}–{res['window_s'][1]:g} s, held by "
             f"its force; the water alone from rest for {res['duration_s']:g} s", "",
             "| tube | grid (nr × nθ × nz) | step [s] | core lead at the end (z-mean / mid-length) | / periodic steady | "
             "shell (0.9 R) / periodic | end walls' share of the torque | estimate k_s/(k_s + k_E) | wall [s] |",
             "|---|---|---|---|---|---|---|---|---|"]
    for c in res["cases"]:
        name = "periodic" if not c["closed"] else f"closed, {1e3 * c['length_m']:g} mm"
        g = " × ".join(str(x) for x in c["grid"])
        lines.append(f"| {name} | {g} | {c['dt_s']:g} | {100 * c['core_lead'][-1]:.3f} % / {100 * c['core_lead_mid'][-1]:.3f} % | "
                     f"{c['ratio']:.3f} / {c['ratio_mid']:.3f} | {c['shell_ratio']:.3f} | {c['end_wall_share']:.3f} | "
                     f"{c['rate_estimate']:.3f} | {c['wall_s']:.0f} |")
    return "\n".join(lines) + "\n"


def _plot(res, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for c in res["cases"]:
        name = "periodic" if not c["closed"] else f"closed {1e3 * c['length_m']:g} mm"
        (ln,) = ax[0].plot(c["t_s"], 100 * np.asarray(c["core_lead"]), label=name)
        ax[1].plot(1e3 * np.asarray(c["r_m"]), 100 * np.asarray(c["final_profile"]), color=ln.get_color(), label=name)
    c0 = res["cases"][0]
    ax[1].plot(1e3 * np.asarray(c0["r_m"]), 100 * np.asarray(c0["target_profile"]), "k--", lw=1, label="U/(Ωr), the run's")
    ax[0].set_xlabel("t [s]")
    ax[0].set_ylabel(f"lead ū_θ/(Ωr) at r = {1e3 * c0['core_radius_m']:.2f} mm [%]")
    ax[1].set_xlabel("r [mm]")
    ax[1].set_ylabel("z-mean lead ū_θ/(Ωr) at the end [%]")
    for a in ax:
        a.legend(fontsize=7)
    fig.suptitle(res["file"], fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="a coupled run's HDF5 output at one frequency")
    ap.add_argument("--window", type=float, nargs=2, required=True, help="times [s] to average the run's mean flow over")
    ap.add_argument("--lengths", type=float, nargs="*", default=[], help="distances between the end walls [m]")
    ap.add_argument("--no-periodic", action="store_true", help="leave out the periodic case")
    ap.add_argument("--duration", type=float, default=30.0, help="simulated time from rest [s] (default 30)")
    ap.add_argument("--nr", type=int, default=24)
    ap.add_argument("--ntheta", type=int, default=8)
    ap.add_argument("--dt", type=float, default=0.01, help="the water's step [s] (default 0.01)")
    ap.add_argument("--dz-over-delta", type=float, default=0.5, help="axial spacing over the Ekman depth (default 0.5)")
    ap.add_argument("-o", "--outdir", required=True)
    a = ap.parse_args(argv)
    from dem_drum.errors import DemDrumError
    from dem_drum.fluid.endwalls import end_wall_lead

    try:
        if a.window[1] <= a.window[0]:
            raise ValueError(f"--window: {a.window[0]:g} {a.window[1]:g} is not increasing")
        if a.no_periodic and not a.lengths:
            raise ValueError("--no-periodic: give --lengths, else there is nothing to run")
        if any(x <= 0 for x in a.lengths):
            raise ValueError(f"--lengths: each must be > 0, got {a.lengths}")
        r, U, f, R, nu, rho = mean_flow(a.run, a.window)
        cases = []
        for L in ([] if a.no_periodic else [None]) + list(a.lengths):
            cases.append(end_wall_lead(R, nu, rho, f, r, U, length=L, nr=a.nr, ntheta=a.ntheta, dt=a.dt,
                                       duration=a.duration, dz_over_delta=a.dz_over_delta))
            print(f"{'periodic' if L is None else f'closed {1e3 * L:g} mm'}: core lead {100 * cases[-1]['core_lead'][-1]:.3f} %"
                  f" ({cases[-1]['wall_s']:.0f} s)", file=sys.stderr)
    except (DemDrumError, OSError, KeyError, ValueError, TypeError, FloatingPointError) as e:
        print(f"end_wall_lead.py: {e}", file=sys.stderr)
        return 2
    from dem_drum.protocols import write_report

    res = {"file": os.path.basename(a.run), "window_s": list(a.window), "duration_s": a.duration,
           "r_m": r.tolist(), "U_m_s": U.tolist(), "frequency_hz": f, "cases": cases}
    table = _table(res)
    write_report(a.outdir, "end_wall_lead", res, table)
    _plot(res, os.path.join(a.outdir, "end_wall_lead.png"))
    print(table, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
