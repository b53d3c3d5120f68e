"""The seeded mode's growth rate against the wavelength, from dispersion runs on sections of
different lengths (one seeded wavelength each), beside the water's own response to the layer's
turning weight at the same wavelengths (:mod:`dem_drum.fluid.response`).

    python scripts/section_scan.py RUN.json [RUN.json …] --windows 0.3 1 2 4 6 \\
        [--response water_response.json] -o DIR

Each RUN.json is a `dem-drum dispersion` run's JSON (it keeps the seeded mode's A(t)); several
runs of one length are realisations.  :func:`dem_drum.dispersion.section_scan` gives each run's
rates per window; writes DIR/section_scan.json, DIR/section_scan.md (one table) and
DIR/section_scan.png (σ per window against λ; below, the water's gain G(λ) with its viscous
resonance and the seed's wavelengths).  A file that is not a run's JSON, or windows outside a run,
exit 2 with one line.
"""

import argparse
import json
import os
import sys


def _fmt(r, w):
    s, e = w["sigma_per_s"], w["sigma_err_per_s"]
    return "–" if s is None else f"{s:+.3f} ± {e:.3f}"


def table(rows, edges) -> str:
    head = ["λ [mm]", "f [Hz]", "beads"] + [f"{a:g}–{b:g} s" for a, b in zip(edges, edges[1:])] + [
        f"A ratio {edges[0]:g}–{edges[-1]:g} s"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        out.append("| " + " | ".join([f"{1e3 * r['wavelength_m']:.1f}", f"{r['f_hz']:g}", f"{r['n_beads']}"]
                                     + [_fmt(r, w) for w in r["windows"]] + [f"×{r['amplitude_ratio']:.2f}"]) + " |")
    return "\n".join(out) + "\n"


def plot(rows, edges, response, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2 if response else 1, 1, figsize=(7, 6.5 if response else 4), sharex=True,
                             squeeze=False)
    ax = axes[0, 0]
    lams = [1e3 * r["wavelength_m"] for r in rows]
    span = max(lams) - min(lams) if len(lams) > 1 else 1.0
    nwin = len(edges) - 1
    for j in range(nwin):
        dx = (j - 0.5 * (nwin - 1)) * 0.012 * span
        xs, ys, es = [], [], []
        for r, lam in zip(rows, lams):
            w = r["windows"][j]
            if w["sigma_per_s"] is not None:
                xs.append(lam + dx)
                ys.append(w["sigma_per_s"])
                es.append(w["sigma_err_per_s"])
        ax.errorbar(xs, ys, yerr=es, fmt="o", ms=4, capsize=2, label=f"{edges[j]:g}–{edges[j + 1]:g} s")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_ylabel("σ of the seeded mode [1/s]")
    f = sorted({r["f_hz"] for r in rows})
    ax.set_title(f"seeded sections, {', '.join(f'{x:g}' for x in f)} Hz, coupled water: σ per window")
    ax.legend(fontsize=8, ncol=2)
    if response:
        bx = axes[1, 0]
        pts = sorted(response["points"], key=lambda p: p["wavelength_m"])
        bx.semilogy([1e3 * p["wavelength_m"] for p in pts], [p["gain"] for p in pts], "-", color="C7",
                    label=f"water alone, {response['profile']} forcing")
        bx.set_ylabel("gain G")
        bx.set_xlabel("λ [mm]")
        bx.legend(fontsize=8)
    for a in axes[:, 0]:
        if response:
            v = response["viscous_resonance"]["wavelength_m"]
            a.axvline(1e3 * v, color="C3", ls="--", lw=0.8)
            for s in response.get("seed_wavelengths_m", []):
                a.axvline(1e3 * s, color="C2", ls=":", lw=0.8)
    lo, hi = min(lams) - 0.1 * span, max(lams) + 0.1 * span
    axes[-1, 0].set_xlim(lo, hi)
    if not response:
        ax.set_xlabel("λ [mm]")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="section_scan.py", description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", metavar="RUN.json")
    p.add_argument("--windows", type=float, nargs="+", required=True, metavar="T")
    p.add_argument("--response", default=None, metavar="JSON", help="scripts/water_response.py's JSON")
    p.add_argument("-o", "--out", required=True, metavar="DIR")
    args = p.parse_args(argv)
    from dem_drum.dispersion import section_scan
    from dem_drum.errors import InputError

    try:
        data = []
        for f in args.runs:
            try:
                with open(f) as fh:
                    data.append(json.load(fh))
            except (OSError, ValueError) as exc:
                raise InputError(f"{f}: cannot read a run's JSON ({exc})")
        response = None
        if args.response:
            try:
                with open(args.response) as fh:
                    response = json.load(fh)
                response["points"], response["viscous_resonance"]["wavelength_m"]
            except (OSError, ValueError, KeyError, TypeError) as exc:
                raise InputError(f"{args.response}: not a water_response.py JSON ({exc})")
        rows = section_scan(data, args.windows, names=[f if not os.path.isabs(f) else os.path.basename(f) for f in args.runs])
    except InputError as exc:
        print(f"section_scan.py: error: {exc}", file=sys.stderr)
        return 2
    os.makedirs(args.out, exist_ok=True)
    out = {"windows_s": list(args.windows), "rows": rows}
    if response:
        out["response"] = {"file": os.path.basename(args.response), "profile": response.get("profile"),
                           "viscous_resonance_m": response["viscous_resonance"]["wavelength_m"]}
    with open(os.path.join(args.out, "section_scan.json"), "w") as fh:
        json.dump(out, fh, indent=1)
    md = table(rows, args.windows)
    with open(os.path.join(args.out, "section_scan.md"), "w") as fh:
        fh.write(md)
    plot(rows, args.windows, response, os.path.join(args.out, "section_scan.png"))
    print(md, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
