"""Runs' axial mode spectra side by side at the same time: every mode's amplitude over the noise
and its growth since the transient (:func:`dem_drum.dispersion.mode_spectrum`), each run read
up to the same ``--t-max`` — e.g. one scene with two contact laws or two drag laws, or a run
repeated on another machine.

    python scripts/compare_spectra.py RUN_A.h5 RUN_B.h5 [...] [--label A --label B ...]
        [--t-max T] [--transient 0.3] -o DIR

A run given as ``A.h5+B.h5[+C.h5 …]`` is a chain: B branched from (or continued) A at its first
time, and its rows replace A's from there on (one series, as if one run; the lengths must agree
and each part must start inside the one before).  T defaults to the shortest run's last time.  Writes DIR/spectra.json (per run: label, file,
the time read to, the noise level, the mode rows), DIR/spectra.md (one table: λ against each
run's A_end/noise and gain, the modes that grew in bold) and DIR/spectra.png (A_end/noise and
the gain against λ).  A file that is not a run's output, or a --t-max before the transient, exits
2 with one line.
"""

import argparse
import math
import os
import sys


def compare(paths, labels, t_max, transient):
    """The spectra of the runs ``paths`` up to ``t_max`` (None: the shortest run's end): a
    JSON-ready dict."""
    import numpy as np

    from dem_drum.dispersion import mode_spectrum, profile_series, spectrum_modes

    series = [profile_series(p) for p in paths]
    end = min(float(t[-1]) for _, t, _ in series)
    t_max = end if t_max is None else float(t_max)
    if t_max <= transient:
        raise ValueError(f"--t-max: {t_max:g} s is not after the transient ({transient:g} s)")
    runs = []
    for path, label, (L, t, p) in zip(paths, labels, series):
        sel = t <= t_max + 1e-9
        rows = mode_spectrum(t[sel], p[sel], L, transient=transient, n_max=spectrum_modes(L))
        runs.append({"label": label, "file": "+".join(os.path.basename(q) for q in path.split("+")), "length_m": L, "t_end_s": float(t[sel][-1]),
                     "noise_level": rows[0]["noise_level"], "modes": rows})
    return {"t_max_s": t_max, "transient_s": transient, "runs": runs}


def _table(res) -> str:
    runs = res["runs"]
    head = "| λ [mm] | " + " | ".join(f"{r['label']}: A_end/noise, gain" for r in runs) + " |"
    lines = [f"Spectra up to t = {res['t_max_s']:.3g} s (transient {res['transient_s']:g} s); "
             "bold: the mode grew (gain ≥ 3, ≥ 3× the noise, ≥ 1 e-fold late).", "", head,
             "|---|" + "---|" * len(runs)]
    for i, m in enumerate(runs[0]["modes"]):
        cells = []
        for r in runs:
            row = r["modes"][i] if i < len(r["modes"]) else None
            if row is None or not math.isfinite(row["gain"]):
                cells.append("–")
                continue
            c = f"{row['A_end'] / r['noise_level']:.1f}, ×{row['gain']:.1f}"
            cells.append(f"**{c}**" if row["grew"] else c)
        lines.append(f"| {1e3 * m['wavelength_m']:.1f} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _plot(res, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    k = len(res["runs"])
    for j, r in enumerate(res["runs"]):
        lam = np.array([1e3 * m["wavelength_m"] for m in r["modes"]])
        x = np.arange(lam.size) + (j - (k - 1) / 2) * 0.8 / k
        ax[0].bar(x, [m["A_end"] / r["noise_level"] for m in r["modes"]], width=0.8 / k, label=r["label"])
        ax[1].bar(x, [m["gain"] for m in r["modes"]], width=0.8 / k, label=r["label"])
    lam = [f"{1e3 * m['wavelength_m']:.1f}" for m in res["runs"][0]["modes"]]
    for a, y in zip(ax, ("A_end / noise", "gain since the transient")):
        a.set_xticks(np.arange(len(lam)), lam, rotation=60)
        a.set_xlabel("λ [mm]")
        a.set_ylabel(y)
        a.set_yscale("log")
        a.axhline(3.0, color="0.5", lw=0.8, ls="--")
    ax[0].legend(fontsize=8)
    fig.suptitle(f"axial modes at t = {res['t_max_s']:.3g} s")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="runs' HDF5 outputs (A.h5+B.h5: B continues A)")
    ap.add_argument("--label", action="append", default=None, help="a label per run (default: the file names)")
    ap.add_argument("--t-max", type=float, default=None, help="read every run up to this time [s]")
    ap.add_argument("--transient", type=float, default=0.3, help="start of the growth window [s] (0.3)")
    ap.add_argument("-o", "--outdir", required=True)
    a = ap.parse_args(argv)
    labels = a.label or [os.path.splitext(os.path.basename(p))[0] for p in a.runs]
    if len(labels) != len(a.runs):
        print(f"compare_spectra.py: --label: {len(labels)} labels for {len(a.runs)} runs", file=sys.stderr)
        return 2
    from dem_drum.errors import DemDrumError

    try:
        res = compare(a.runs, labels, a.t_max, a.transient)
    except (DemDrumError, OSError, KeyError, ValueError, TypeError) as e:      # a file that is not a run's output
        print(f"compare_spectra.py: {e}", file=sys.stderr)
        return 2
    from dem_drum.protocols import write_report

    table = _table(res)
    write_report(a.outdir, "spectra", res, table)
    _plot(res, os.path.join(a.outdir, "spectra.png"))
    print(table, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
