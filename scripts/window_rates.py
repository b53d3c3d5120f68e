"""Each axial mode's rate of change over successive windows of one run: does it grow at one rate
(eq. (1)), or relax (rates falling towards zero)?  :func:`dem_drum.dispersion.window_rates` per
mode n (q = 2πn/L), the errors inflated for the rows' correlation in time.

    python scripts/window_rates.py RUN.h5[+BRANCH.h5 …] --windows 0.3 5 10 15 20 [--modes 1 2 …] [--state] -o DIR

A run given as ``A.h5+B.h5`` is a chain (B continued A; :func:`dem_drum.dispersion.profile_series`).
``--modes`` defaults to every mode a run of that length reports
(:func:`dem_drum.dispersion.spectrum_modes`).  Writes DIR/window_rates.json (per mode: n, q,
wavelength, the windows' σ ± error and e-folds, the correlation time and the trend dσ/dt),
DIR/window_rates.md (one table) and DIR/window_rates.png (ln A against t with each window's
line).  ``--state`` (one run with snapshots, not a chain) adds what the layer and the water do
over the same windows (:func:`dem_drum.dispersion.window_state`: the water's lead over the tube
in the core and beside the layer, its angular momentum excess, the lifted fraction (also at the
crest and the trough of the section's longest wave), the beads'
slip) and the relaxation fits of the slow ones against the water's viscous spin-up time, as
``state`` in the JSON and a second table.  A file that is not a run's output, or windows outside the run, exit 2 with one line.
"""

import argparse
import math
import os
import sys


def rates(spec, windows, modes):
    """The windowed rates of the modes ``modes`` (None: all reported) of the run ``spec``."""
    import numpy as np

    from dem_drum import analysis as an
    from dem_drum.dispersion import profile_series, spectrum_modes, window_rates

    L, t, p = profile_series(spec)
    if windows[0] < t[0] - 1e-9 or windows[-1] > t[-1] + 1e-9:
        raise ValueError(f"--windows: {windows[0]:g} … {windows[-1]:g} s is outside the run "
                         f"({t[0]:.4g} … {t[-1]:.4g} s)")
    ns = list(modes) if modes else list(range(1, spectrum_modes(L) + 1))
    out = []
    for n in ns:
        q = 2.0 * math.pi * n / L
        A = np.asarray(an.mode_amplitude(p, L, q, relative=True), dtype=float).reshape(-1)
        r = window_rates(t, A, windows)
        out.append({"n": int(n), "q_per_m": q, "wavelength_m": L / n, **r})
    return {"file": "+".join(os.path.basename(q) for q in spec.split("+")), "length_m": L,
            "t_end_s": float(t[-1]), "windows_s": list(windows), "modes": out}, (t, p, L)


def _table(res) -> str:
    w = res["windows_s"]
    head = "| λ [mm] | " + " | ".join(f"σ {a:g}–{b:g} s [1/s]" for a, b in zip(w, w[1:])) + " | dσ/dt [1/s²] |"
    lines = [f"{res['file']}: each mode's rate per window (± 1 error, inflated for the rows' correlation)", "",
             head, "|---|" + "---|" * len(w)]
    for m in res["modes"]:
        cells = [("–" if x["sigma_per_s"] is None else f"{x['sigma_per_s']:+.4f} ± {x['sigma_err_per_s']:.4f}")
                 for x in m["windows"]]
        tr = "–" if m["trend_per_s2"] is None else f"{m['trend_per_s2']:+.2e} ± {m['trend_err_per_s2']:.1e}"
        lines.append(f"| {1e3 * m['wavelength_m']:.1f} | " + " | ".join(cells) + f" | {tr} |")
    return "\n".join(lines) + "\n"


def _state_table(st) -> str:
    def cell(x, scale=1.0, fmt="{:.2f}"):
        return "–" if x is None else fmt.format(scale * x)

    lines = ["", "The layer and the water per window (`dem_drum.dispersion.window_state`)", "",
             "| window [s] | snapshots | water's lead, core | shell | angular momentum excess | lifted fraction | "
             "wall slip [mm/s] | lifted slip [mm/s] | lifted at the crest / trough | wall beads crest/trough |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for w in st["windows"]:
        lines.append(f"| {w['window_s'][0]:g}–{w['window_s'][1]:g} | {w['snapshots']} | "
                     f"{cell(w['core_lead'], 100, '{:.2f} %')} | {cell(w['shell_lead'], 100, '{:.2f} %')} | "
                     f"{cell(w['angular_momentum_excess'], 100, '{:.2f} %')} | {cell(w['lifted_fraction'], 100, '{:.2f} %')} | "
                     f"{cell(w['wall_slip_m_s'], 1e3)} | {cell(w['lifted_slip_m_s'], 1e3)} | "
                     f"{cell(w['crest_lifted_fraction'], 100, '{:.1f} %')} / "
                     f"{cell(w['trough_lifted_fraction'], 100, '{:.1f} %')} | {cell(w['wall_crest_over_trough'], 1, '{:.3f}')} |")
    lines += ["", f"Relaxation y_inf + (y0 - y_inf) exp(-(t - t0)/tau) over the windows; the water's viscous "
                  f"spin-up time R²/(j₁,₁²ν) = {st['viscous_spinup_time_s']:.2f} s:", ""]
    for k, f in st["relaxation"].items():
        if f["tau_s"] is None:
            lines.append(f"- {k}: {f['reason']}")
        elif not f["settled"]:
            lines.append(f"- {k}: no relaxation resolved within the windows (a fitted tau of {f['tau_s']:.3g} "
                         f"± {f['tau_err_s']:.2g} s: the windows span fewer than three of it, or it is not "
                         f"determined to half itself)")
        else:
            lines.append(f"- {k}: tau = {f['tau_s']:.2f} ± {f['tau_err_s']:.2f} s, "
                         f"from {f['y0']:.4g} to {f['y_inf']:.4g} ± {f['y_inf_err']:.2g}")
    return "\n".join(lines) + "\n"


def _plot(res, series, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from dem_drum import analysis as an

    t, p, L = series
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for m in res["modes"]:
        A = np.asarray(an.mode_amplitude(p, L, m["q_per_m"], relative=True), dtype=float).reshape(-1)
        (line,) = ax.semilogy(t, A, lw=0.7, label=f"{1e3 * m['wavelength_m']:.1f} mm")
        for x in m["windows"]:
            if x["sigma_per_s"] is None:
                continue
            a, b = x["window_s"]
            sel = (t >= a) & (t <= b) & (A > 0)
            tc = float(t[sel].mean())
            y0 = float(np.exp(np.log(A[sel]).mean()))
            tt = np.array([a, b])
            ax.semilogy(tt, y0 * np.exp(x["sigma_per_s"] * (tt - tc)), color=line.get_color(), lw=2.0, alpha=0.6)
    for e in res["windows_s"]:
        ax.axvline(e, color="0.8", lw=0.6)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("A_n (relative to the mean)")
    ax.legend(fontsize=7, ncol=2)
    ax.set_title(res["file"], fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="a run's HDF5 output (A.h5+B.h5: B continues A)")
    ap.add_argument("--windows", type=float, nargs="+", required=True, help="window edges [s], increasing")
    ap.add_argument("--modes", type=int, nargs="+", default=None, help="mode numbers n (q = 2 pi n / L)")
    ap.add_argument("--state", action="store_true",
                    help="add the layer's and the water's state per window (one run with snapshots)")
    ap.add_argument("-o", "--outdir", required=True)
    a = ap.parse_args(argv)
    from dem_drum.errors import DemDrumError

    try:
        if a.state and "+" in a.run:
            raise ValueError("--state: give one run, not a chain")
        res, series = rates(a.run, a.windows, a.modes)
        if a.state:
            from dem_drum import analysis as an
            from dem_drum.dispersion import window_state

            res["state"] = window_state(an.read_output(a.run), a.windows)
    except (DemDrumError, OSError, KeyError, ValueError, TypeError) as e:
        print(f"window_rates.py: {e}", file=sys.stderr)
        return 2
    from dem_drum.protocols import write_report

    table = _table(res) + (_state_table(res["state"]) if "state" in res else "")
    write_report(a.outdir, "window_rates", res, table)
    _plot(res, series, os.path.join(a.outdir, "window_rates.png"))
    print(table, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
