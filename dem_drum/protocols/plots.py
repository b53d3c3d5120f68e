"""The protocols' figures: Figs. 2 and 3 of a sweep (:func:`plot_sweep`), Figs. 4 and 5 of a
quench series (:func:`plot_quench`); matplotlib with the Agg backend, imported on use."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

from .. import analysis as an

def _agg():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_sweep(summary: dict, outdir, prefix: str = "") -> list:
    """Fig. 2 (profiles offset by frequency, up and down, and their power spectra) and
    Fig. 3 (A_rms against f, up and down: the hysteresis loops).  Returns the PNG paths."""
    plt = _agg()
    outdir = Path(outdir)
    st = summary["steps"]
    L = summary["length"]
    prof = summary["profiles"]
    use_int = summary.get("intensity_profiles") is not None and all(
        x is not None for x, s in zip(summary["intensity_profiles"], st) if s.get("reached"))
    bins = prof.shape[1]
    zc = (np.arange(bins) + 0.5) * L / bins * 100  # cm
    fr = np.array([s["frequency"] for s in st])
    df = np.min(np.diff(np.unique(fr))) if np.unique(fr).size > 1 else 0.1
    paths = []
    fig, axes = plt.subplots(2, 2, figsize=(10, 9))
    for col, br in enumerate(("up", "down")):
        idx = [i for i, s in enumerate(st) if s["branch"] == br and s.get("reached")]
        ax, axs = axes[0, col], axes[1, col]
        if not idx:
            ax.set_title(f"{br}: no steps")
            continue
        if use_int:
            curves = [np.asarray(summary["intensity_profiles"][i]) - 1.0 for i in idx]
            ylab = "normalised intensity I/I_hom"
        else:
            curves = [prof[i] / np.mean(prof[i]) - 1.0 for i in idx]
            ylab = "concentration / mean"
        amp = max(np.nanmax(np.abs(c)) for c in curves) or 1.0
        scale = 0.9 * df / amp
        for i, c in zip(idx, curves):
            ax.plot(zc, fr[i] + scale * c, lw=0.7)
        ax.set_title(f"({'ab'[col]}) {'increasing' if br == 'up' else 'decreasing'} f: {ylab} − 1,\n"
                     f"offset by f, {scale:.3g} Hz per unit", fontsize=9)
        ax.set_ylabel("f [Hz]")
        ax.set_xlim(0, L * 100)
        # spectra of the curves shown above (intensity when available, else concentration)
        q, Pc = an.power_spectrum(np.nan_to_num(np.array(curves)), L)
        pmax = float(np.nanmax(Pc[:, 1:])) or 1.0
        ps = 1.8 * df / pmax
        for i, Pi in zip(idx, Pc):
            axs.plot(q[1:] / 100, fr[i] + ps * Pi[1:], lw=0.7)
        axs.axvline(an.SEED_Q_LOW / 100, color="k", ls=":", lw=0.8)
        axs.axvline(an.SEED_Q_HIGH / 100, color="k", ls=":", lw=0.8)
        axs.set_xlim(0, min(q[-1], max(800.0, 10 * q[1])) / 100)
        axs.set_title(f"({'cd'[col]}) power spectra ({br}); dotted: seed's q_low, q_high", fontsize=9)
        axs.set_xlabel("q [cm⁻¹]")
        axs.set_ylabel("f [Hz] (offset power)")
    axes[0, 0].set_xlabel("z [cm]")
    axes[0, 1].set_xlabel("z [cm]")
    fig.tight_layout()
    p2 = outdir / f"{prefix}fig2_patterns.png"
    fig.savefig(p2, dpi=110)
    plt.close(fig)
    paths.append(p2)

    has_int = any("intensity_a_rms" in s for s in st)
    if has_int:
        fig, (ax, axi) = plt.subplots(1, 2, figsize=(11, 4.5))
    else:
        fig, ax = plt.subplots(figsize=(6, 4.5))
    def branch_idx(br, key):
        """Steps of a branch in run order, joined to the step before the branch's first one
        (the turning point belongs to the first branch; drawing it on both closes the loop)."""
        idx = [i for i, s in enumerate(st) if s["branch"] == br and key in s]
        if idx and idx[0] > 0 and key in st[idx[0] - 1]:
            idx = [idx[0] - 1] + idx
        return idx

    for br, mk in (("up", "^-"), ("down", "v-")):
        idx = branch_idx(br, "a_rms_relative")
        if idx:
            ax.plot(fr[idx], [st[i]["a_rms_relative"] for i in idx], mk, label=f"{br}", ms=5)
    idx = [i for i, s in enumerate(st) if s.get("reached")]
    if idx:
        hom = np.array([st[i]["homogeneous_level"] for i in idx])
        order = np.argsort(fr[idx])
        ax.plot(fr[idx][order], hom[order], "k:", lw=1, label="homogeneous (Poisson) level")
        ax.plot(fr[idx][order], summary["threshold"] * hom[order], "k--", lw=0.8, label="threshold")
    for t in summary["transitions"]:
        if t["quantity"] == "a_rms_relative":
            ax.axvline(t["f_cross"], color="C0" if t["branch"] == "up" else "C1", lw=0.6, alpha=0.6)
    ax.set_xlabel("f [Hz]")
    ax.set_ylabel("A_rms / mean of the bead counts")
    ax.set_title("Fig. 3: amplitude of the pattern (counts)")
    ax.legend(fontsize=8)
    if has_int:
        for br, mk in (("up", "^-"), ("down", "v-")):
            idx = branch_idx(br, "intensity_a_rms")
            if idx:
                axi.plot(fr[idx], [st[i]["intensity_a_rms"] for i in idx], mk, label=br, ms=5)
        idx = [i for i, s in enumerate(st) if "intensity_homogeneous_level" in s]
        if idx:
            axi.plot(fr[idx], [st[i]["intensity_homogeneous_level"] for i in idx], "k.", ms=4,
                     label="same beads at random z (one image)")
        axi.set_xlabel("f [Hz]")
        axi.set_ylabel("A_rms of the normalised intensity")
        axi.set_title("the seed's observable (synthetic transmitted light)")
        axi.legend(fontsize=8)
    fig.tight_layout()
    p3 = outdir / f"{prefix}fig3_arms.png"
    fig.savefig(p3, dpi=110)
    plt.close(fig)
    paths.append(p3)
    return paths


def plot_quench(runs: Sequence[dict], qsum: dict, outdir, prefix: str = "") -> list:
    """Fig. 4 (growth of the chosen mode after the quench, fitted exponential, semi-log inset
    of the fit window) and Fig. 5 (σ(f), parabola and f_c).  Returns the PNG paths."""
    plt = _agg()
    outdir = Path(outdir)
    runs = sorted(runs, key=lambda r: r["f_final"])
    n = max(1, len(runs))
    ncol = min(3, n)
    nrow = int(math.ceil(n / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.4 * nrow), squeeze=False)
    for k, r in enumerate(runs):
        ax = axes[k // ncol][k % ncol]
        t, A = np.asarray(r["t"]), np.asarray(r["A"])
        ax.plot(t, A, ".", ms=2)
        fit = r.get("fit")
        title = f"{r['f_final']:.4g} Hz"
        if fit:
            tw = np.linspace(fit["t_start"], fit["t_end"], 50)
            ax.plot(tw, fit["A0"] * np.exp(fit["sigma"] * tw), "r-", lw=1.2)
            title += f": σ = {fit['sigma']:.3g} ± {fit['sigma_err']:.2g} s⁻¹" + ("" if fit["significant"] else " (n.s.)")
        if fit and fit["significant"]:
            ins = ax.inset_axes([0.12, 0.52, 0.4, 0.4])
            w = (t >= fit["t_start"]) & (t <= fit["t_end"])
            ins.semilogy(t[w], A[w], ".", ms=1.5)
            ins.semilogy(tw, fit["A0"] * np.exp(fit["sigma"] * tw), "r-", lw=1)
            from matplotlib.ticker import LogFormatterSciNotation, NullFormatter

            ins.yaxis.set_major_formatter(LogFormatterSciNotation())
            ins.yaxis.set_minor_formatter(NullFormatter())
            ins.tick_params(labelsize=6)
            ins.set_title("fit window, semi-log", fontsize=6)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("t after quench [s]")
        ax.set_ylabel(f"A(q = {r['q'] / 100:.3g} cm⁻¹) / mean")
    for k in range(len(runs), nrow * ncol):
        axes[k // ncol][k % ncol].axis("off")
    fig.tight_layout()
    p4 = outdir / f"{prefix}fig4_growth.png"
    fig.savefig(p4, dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4.5))
    rows = qsum["runs"]
    sig = [x for x in rows if x["significant"] and x["sigma"] > 0]
    ns = [x for x in rows if not (x["significant"] and x["sigma"] > 0) and np.isfinite(x["sigma"])]
    if sig:
        ax.errorbar([x["f_final"] for x in sig], [x["sigma"] for x in sig], [x["sigma_err"] for x in sig],
                    fmt="o", label="growth (fitted)")
    if ns:
        ax.errorbar([x["f_final"] for x in ns], [x["sigma"] for x in ns], [x["sigma_err"] for x in ns],
                    fmt="x", color="gray", label="no significant growth")
    if qsum.get("fit"):
        c = np.array(qsum["fit"]["coeffs"])
        fs = [x["f_final"] for x in rows]
        lo, hi = min(fs), max(max(fs), qsum["f_c"] if np.isfinite(qsum["f_c"]) else max(fs))
        ff = np.linspace(lo - 0.02, hi + 0.02, 200)
        ax.plot(ff, np.polyval(c, ff), "r-", lw=1, label="parabola")
        if np.isfinite(qsum["f_c"]):
            ax.axvspan(qsum["f_c"] - qsum["f_c_err"], qsum["f_c"] + qsum["f_c_err"], color="r", alpha=0.15)
            ax.axvline(qsum["f_c"], color="r", ls="--", lw=0.8,
                       label=f"f_c = {qsum['f_c']:.4g} ± {qsum['f_c_err']:.2g} Hz")
    ax.axhline(0, color="k", lw=0.5)
    ax.axvline(3.641, color="k", ls=":", lw=0.8, label="seed f_c = 3.641 Hz")
    ax.set_xlabel("f [Hz]")
    ax.set_ylabel("σ [s⁻¹]")
    ax.set_title("Fig. 5: growth rate" + (f" ({qsum['note']})" if qsum.get("note") else ""), fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    p5 = outdir / f"{prefix}fig5_sigma.png"
    fig.savefig(p5, dpi=110)
    plt.close(fig)
    return [p4, p5]
