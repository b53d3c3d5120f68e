"""The axial modes' growth against the rotation frequency, rigid and coupled water side by side,
from the per-run JSON files that `dem-drum dispersion` writes (each with its mode spectrum,
:func:`dem_drum.dispersion.mode_spectrum`).

    python scripts/growth_summary.py RUN.json [RUN.json …] -o DIR

Writes DIR/growth_summary.json (one row per run: fluid, f, section length, duration, the seeded
mode, each mode's amplitudes, gain and late rate, the fastest mode that grew, and per fluid the
bracket of :func:`dem_drum.dispersion.growth_bracket`) and DIR/growth_summary.png: the largest
unseeded mode at the end over the noise level (the modes' median amplitude after the transient;
a gain alone misleads for a mode that starts near zero) and the fastest mode's late rate against f, one line per fluid model and section,
with the seed's f_c = 3.641 ± 0.035 Hz shaded; and, for the coupled runs, the dispersion relation
from the noise: every unseeded mode's late rate σ_late against its wavenumber q (filled: the
modes that grew), with the seed's q_low and q_high and the wavenumbers of the inertial modes
resonant with gravity's m = 1 forcing (:func:`dem_drum.fluid.theory.resonant_wavelengths`, the
tube radius from the run's config beside its JSON); and the seeded mode's rate σ against f with
the seed's own estimate of f_c, the parabola through the rates where modes grew extrapolated to
σ = 0 (:func:`dem_drum.dispersion.extrapolated_threshold`, per fluid and section, in the JSON's
``thresholds``).  Several realisations at one frequency are fitted together.
"""

import argparse
import json
import math
import os
import sys

SEED_FC_HZ, SEED_FC_ERR_HZ = 3.641, 0.035


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="per-run JSON files of dem-drum dispersion")
    ap.add_argument("-o", "--output", required=True)
    a = ap.parse_args(argv)
    from dem_drum.analysis import SEED_Q_HIGH, SEED_Q_LOW
    from dem_drum.config import ConfigError, load_config
    from dem_drum.dispersion import extrapolated_threshold, fastest_mode, growth_bracket, spectrum_verdict
    from dem_drum.fluid.theory import resonant_wavelengths

    rows = []
    for path in a.runs:
        try:
            with open(path) as fh:
                d = json.load(fh)
            spec = d["analysis"]["spectrum"]
        except (OSError, ValueError, KeyError, TypeError) as e:
            print(f"growth_summary.py: error: {path}: not a dispersion run's JSON with a mode spectrum ({e})",
                  file=sys.stderr)
            return 2
        seeded = d.get("mode")
        L = spec[0]["wavelength_m"] * spec[0]["n"]
        unseeded = [m for m in spec if m["n"] != seeded and m["gain"] is not None]
        fm = fastest_mode(spec)
        verdict = spectrum_verdict(spec)
        radius = None
        cpath = os.path.splitext(path)[0] + ".yaml"
        if os.path.exists(cpath):
            try:
                radius = float(load_config(cpath).tube.radius)
            except ConfigError as e:
                print(f"growth_summary.py: error: {cpath}: {e}", file=sys.stderr)
                return 2
        rows.append({"file": os.path.relpath(path), "fluid": d["fluid"], "f_hz": d["f_hz"], "length_m": L,
                     "tube_radius_m": radius,
                     "seeded_mode": seeded, "t_end_s": verdict.get("t_end_s"),
                     "seeded_sigma_per_s": d.get("sigma_per_s"), "seeded_sigma_err_per_s": d.get("sigma_err_per_s"),
                     "max_unseeded_gain": max((m["gain"] for m in unseeded), default=None),
                     # the largest unseeded mode at the end over the modes' noise level at the start
                     "max_unseeded_over_noise": max((m["A_end"] / m["noise_level"] for m in unseeded), default=None),
                     "fastest_mode": None if fm is None else {k: fm[k] for k in (
                         "n", "wavelength_m", "gain", "sigma_late_per_s", "sigma_late_err_per_s")},
                     "modes": [{k: m[k] for k in ("n", "wavelength_m", "A_transient", "A_end", "gain",
                                                  "sigma_late_per_s", "grew")}
                               for m in spec],
                     "modes_grew": verdict.get("modes_grew")})
    groups = sorted({(r["fluid"], round(r["length_m"], 6)) for r in rows})
    brackets = {f"{fl} {1e3 * L:.1f} mm": growth_bracket([r for r in rows if (r["fluid"], round(r["length_m"], 6))
                                                          == (fl, L)]) for fl, L in groups}
    thresholds = {}
    for fl, L in groups:
        key = f"{fl} {1e3 * L:.1f} mm"
        sel = [r for r in rows if (r["fluid"], round(r["length_m"], 6)) == (fl, L)
               and r["seeded_sigma_per_s"] is not None and r["seeded_sigma_err_per_s"] is not None]
        thresholds[key] = extrapolated_threshold([r["f_hz"] for r in sel], [r["seeded_sigma_per_s"] for r in sel],
                                                 [r["seeded_sigma_err_per_s"] for r in sel],
                                                 brackets[key]["highest_growth_hz"])
    os.makedirs(a.output, exist_ok=True)
    radii = sorted({r["tube_radius_m"] for r in rows if r["tube_radius_m"]})
    q_inertial = [2 * math.pi / (lam * radii[0]) for lam in resonant_wavelengths(2)] if len(radii) == 1 else []
    out = {"seed_f_c_hz": SEED_FC_HZ, "seed_f_c_err_hz": SEED_FC_ERR_HZ, "seed_q_low_per_m": SEED_Q_LOW,
           "seed_q_high_per_m": SEED_Q_HIGH, "inertial_mode_q_per_m": q_inertial, "runs": rows, "brackets": brackets,
           "thresholds": thresholds}
    jpath = os.path.join(a.output, "growth_summary.json")
    with open(jpath, "w") as fh:
        json.dump(out, fh, indent=1)

    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 4, figsize=(20, 3.8))
    for fl, L in groups:
        sel = sorted((r for r in rows if (r["fluid"], round(r["length_m"], 6)) == (fl, L)), key=lambda r: r["f_hz"])
        ends = sorted({round(r["t_end_s"], 1) for r in sel if r["t_end_s"] is not None})
        lab = (f"{'coupled' if fl == 'navier_stokes' else fl} water, {1e3 * L:.1f} mm, "
               + "/".join(f"{e:g}" for e in ends) + " s")
        st = "o-" if fl == "navier_stokes" else "s--"
        axs[0].plot([r["f_hz"] for r in sel], [r["max_unseeded_over_noise"] for r in sel], st, label=lab)
        axs[1].plot([r["f_hz"] for r in sel], [r["fastest_mode"]["sigma_late_per_s"] if r["fastest_mode"] else 0.0
                                              for r in sel], st, label=lab)
    coupled = sorted((r for r in rows if r["fluid"] == "navier_stokes"), key=lambda r: (r["length_m"], r["f_hz"]))
    ax = axs[2]
    for i, r in enumerate(coupled):
        ms = [m for m in r["modes"] if m["n"] != r["seeded_mode"] and m["sigma_late_per_s"] is not None]
        q = [2 * math.pi * m["n"] / r["length_m"] for m in ms]
        col = f"C{i % 10}"
        ax.plot(q, [m["sigma_late_per_s"] for m in ms], "-", color=col, lw=0.8,
                label=f"{r['f_hz']:g} Hz, {1e3 * r['length_m']:.1f} mm, {r['t_end_s']:.1f} s" if r["t_end_s"] else None)
        for qq, m in zip(q, ms):
            ax.plot(qq, m["sigma_late_per_s"], "o", color=col, mfc=col if m["grew"] else "none", ms=4)
    for qv, lab in ((SEED_Q_LOW, "seed q_low, q_high"), (SEED_Q_HIGH, None)):
        ax.axvline(qv, color="k", lw=0.8, ls="--", label=lab)
    for j, qv in enumerate(q_inertial):
        ax.axvline(qv, color="C3", lw=0.8, ls=":", label="inertial modes (3.98 R, 1.91 R)" if j == 0 else None)
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_xlabel("q [1/m]")
    ax.set_ylabel("σ_late of each unseeded mode [1/s]")
    ax.set_title("coupled water: every mode's late rate (filled: grew)", fontsize=8)
    ax.legend(fontsize=6)
    ax = axs[3]
    for i, (fl, L) in enumerate(groups):
        key = f"{fl} {1e3 * L:.1f} mm"
        sel = [r for r in rows if (r["fluid"], round(r["length_m"], 6)) == (fl, L) and r["seeded_sigma_per_s"] is not None]
        if not sel:
            continue
        col = f"C{i % 10}"
        ax.errorbar([r["f_hz"] for r in sel], [r["seeded_sigma_per_s"] for r in sel],
                    [r["seeded_sigma_err_per_s"] or 0.0 for r in sel], fmt="o" if fl == "navier_stokes" else "s",
                    ms=4, capsize=2, color=col, mfc=col, label=f"{'coupled' if fl == 'navier_stokes' else fl}, {1e3 * L:.1f} mm")
        th = thresholds[key]
        if th["f_c_extrapolated_hz"] is not None:
            fe, ee, ex = th["f_c_extrapolated_hz"], th["f_c_extrapolated_err_hz"], th["extrapolation"]
            fit = [r for r in sel if r["f_hz"] <= max(ex["frequencies_hz"]) * (1 + 1e-12)]
            c = np.polyfit([r["f_hz"] for r in fit], [r["seeded_sigma_per_s"] for r in fit], ex["degree"],
                           w=[1.0 / r["seeded_sigma_err_per_s"] for r in fit])
            ff = np.linspace(min(ex["frequencies_hz"]), fe, 50)
            ax.plot(ff, np.polyval(c, ff), "-", color=col, lw=0.8)
            ax.axvspan(fe - ee, fe + ee, color=col, alpha=0.2)
            ax.axvline(fe, color=col, lw=0.8, label=f"f_c = {fe:.3f} ± {ee:.3f} Hz (extrapolated as the seed does)")
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_ylabel("σ of the seeded mode [1/s]")
    ax.set_title("the seeded mode's rate; the fit through the rates where modes grew", fontsize=8)
    ax.legend(fontsize=6)
    for ax in (axs[0], axs[1], axs[3]):
        ax.axvspan(SEED_FC_HZ - SEED_FC_ERR_HZ, SEED_FC_HZ + SEED_FC_ERR_HZ, color="0.85", label="seed's f_c")
        ax.set_xlabel("rotation frequency [Hz]")
    axs[0].axhline(3.0, color="0.5", lw=0.8, ls=":")
    axs[0].set_yscale("log")
    axs[0].set_ylabel("largest unseeded mode at the end / noise level")
    axs[1].axhline(0.0, color="0.5", lw=0.8)
    axs[1].set_title("a point at 0: no mode grew", fontsize=8)
    axs[1].set_ylabel("σ_late, fastest grown mode [1/s]")
    axs[0].legend(fontsize=7)
    fig.tight_layout()
    ppath = os.path.join(a.output, "growth_summary.png")
    fig.savefig(ppath, dpi=110)
    plt.close(fig)
    print(jpath)
    return 0


if __name__ == "__main__":
    sys.exit(main())
