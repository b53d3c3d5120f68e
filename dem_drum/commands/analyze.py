"""``dem-drum analyze OUT.h5``: the seed's measures on a DEM run.

Per output row: dominant wavenumber, A_rms (relative to the mean count), end-accumulation
index, ring count, amplitude of the tracked mode.  Per frequency step (``rotation.kind:
steps`` runs, e.g. a sweep): the profile averaged over the last ``--average`` seconds and the
transition frequencies.  For ``rotation.kind: quench`` runs: the growth rate σ of the tracked
mode after the quench (eq. 1).  ``--json`` prints everything as JSON on stdout; ``--plot DIR``
writes the space–time image of the profile, the spectrum of the last profiles and A_rms(t).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from pathlib import Path

log = logging.getLogger(__name__)


def register(sub) -> None:
    p = sub.add_parser(
        "analyze", help="pattern measures of a run: wavenumber, A_rms, end accumulation, rings, per-step summaries",
        description=__doc__.split("\n\n", 1)[1] if "\n\n" in __doc__ else __doc__)
    p.add_argument("h5", metavar="OUT.h5", help="a dem-drum run output (docs/hdf5_schema.md)")
    p.add_argument("--json", action="store_true", help="print the full result as JSON on stdout")
    p.add_argument("--plot", metavar="DIR", default=None, help="write PNG plots into DIR")
    p.add_argument("--rebin", type=int, default=1, metavar="K", help="sum K adjacent bins first (small scenes)")
    p.add_argument("--average", type=float, default=0.8, metavar="T",
                   help="per-step profile averaged over the last T seconds of a step (seed: 0.8)")
    p.add_argument("--q", dest="q_mode", type=float, default=149.0, metavar="Q",
                   help="tracked mode [rad/m] (seed's q_low 1.49 cm^-1 = 149); rounded to an allowed mode if periodic")
    p.add_argument("--threshold", type=float, default=3.0,
                   help="patterned when A_rms/mean > THRESHOLD x homogeneous (Poisson) level (3)")
    p.set_defaults(func=_analyze)


def analyze(path, *, rebin: int = 1, average: float = 0.8, q_mode: float = 149.0, threshold: float = 3.0) -> dict:
    """The analysis as a JSON-ready dict (library entry point of the command)."""
    import numpy as np

    from .. import analysis as an
    from .. import protocols as pr
    from ..errors import InputError

    data = an.read_output(path, snapshots=False)  # bead positions are read one snapshot at a time
    ts = data["timeseries"]
    L = an.output_length(data)
    periodic = an.output_periodic(data)
    t = np.asarray(ts["t"], dtype=np.float64)
    if t.size == 0:
        raise InputError(f"{path}: no output rows yet")
    prof = np.asarray(ts["profile"], dtype=np.float64)
    if rebin < 1 or prof.shape[1] % rebin:
        raise InputError(f"--rebin {rebin}: must divide the {prof.shape[1]} profile bins")
    if rebin > 1:
        prof = an.rebin_profile(prof, rebin)
    q = an.nearest_allowed_q(q_mode, L, periodic)
    n_beads = float(prof[-1].sum())
    qd = np.array([an.dominant_wavenumber(p, L) for p in prof])
    rings = [an.ring_count_and_spacing(p, L, periodic=periodic) for p in prof]
    rows = {
        "t": t, "frequency": np.asarray(ts.get("frequency", np.full(t.shape, np.nan)), dtype=np.float64),
        "q_dominant": qd, "a_rms_relative": an.a_rms(prof, relative=True),
        "end_accumulation": (np.full(t.shape, np.nan) if periodic else an.end_accumulation_index(prof)),
        "ring_count": np.array([r.count for r in rings]), "ring_spacing": np.array([r.spacing for r in rings]),
        "mode_amplitude_relative": np.atleast_1d(an.mode_amplitude(prof, L, q, relative=True)),
    }
    cfg = data.get("config")
    out = {
        "path": str(path), "n_beads": n_beads, "length": L, "periodic": periodic, "bins": prof.shape[1],
        "rows": int(t.size), "t_start": float(t[0]), "t_end": float(t[-1]), "complete": bool(data["attrs"].get("complete", False)),
        "rotation": cfg.rotation.kind if cfg else None, "q_mode": q,
        "homogeneous_level": an.poisson_a_rms(n_beads, prof.shape[1], relative=True) if n_beads else math.nan,
        "final": an.profile_summary(prof[-1], L, periodic=periodic, q_mode=q),
        "timeseries": {k: v.tolist() for k, v in rows.items()},
    }
    if cfg is not None and cfg.rotation.kind == "steps":
        summ = pr.sweep_summary(data, average=average, rebin=rebin, threshold=threshold, q_mode=q_mode)
        out["steps"] = summ["steps"]
        out["transitions"] = summ["transitions"]
        out["_sweep"] = summ
    if cfg is not None and cfg.rotation.kind == "quench":
        qa = pr.quench_run_analysis(data, q_mode=q_mode, rebin=rebin)
        out["quench"] = {k: v for k, v in qa.items() if k not in ("t", "A", "final_summary")}
    fluid = _fluid_summary(data)
    if fluid is not None:
        out["fluid"] = fluid
    out["_profiles"] = prof
    out["_mean_wall_gap"] = np.asarray(ts["mean_wall_gap"], dtype=np.float64)
    return out


def _fluid_summary(data):
    """The coupled fluid's series (HDF5 ``fluid_series``), or None for a rigid-fluid run: the water's
    kinetic energy relative to rigid rotation [J], the rms axial velocity one bead radius from the
    wall [m/s] and the axial momentum [kg m/s], each at the end and as the largest over the run."""
    import numpy as np

    g = data.get("fluid_series") or {}
    if "t" not in g or g["t"].size == 0:
        return None
    out = {"t": g["t"].tolist()}
    for k in ("kinetic_energy", "wall_axial_velocity_rms", "axial_momentum"):
        v = np.asarray(g[k])
        out[k] = v.tolist()
        out[f"{k}_final"] = float(v[-1])
        out[f"{k}_max"] = float(np.max(np.abs(v)))
    return out


def _fmt(x, spec):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return format("–", ">" + spec.split(".")[0].lstrip("<>^"))    # nothing to show
    return format(x, spec)


def _why_not_significant(fit) -> str:
    """The reason a growth fit does not count: σ·(window) below one e-fold, or σ within its error."""
    window = fit["t_end"] - fit["t_start"]
    efolds = fit["sigma"] * window
    if abs(efolds) < 1.0:
        return f" (not significant: {efolds:+.2g} e-folds over the {window:.3g} s window, one is needed)"
    return f" (not significant: sigma within {fit['sigma_err']:.2g} of zero)"


def _print_text(res) -> None:
    w = sys.stdout.write
    w(f"{res['path']}: {int(res['n_beads'])} beads, L = {res['length'] * 100:.4g} cm"
      f"{' (periodic)' if res['periodic'] else ''}, {res['rows']} rows to t = {res['t_end']:.4g} s, "
      f"rotation {res['rotation']}{'' if res['complete'] else ', INCOMPLETE'}\n")
    w(f"homogeneous (Poisson) level of A_rms/mean: {res['homogeneous_level']:.3g}; tracked mode q = "
      f"{res['q_mode'] / 100:.4g} cm^-1\n")
    ts = res["timeseries"]
    n = len(ts["t"])
    idx = sorted(set([int(round(i)) for i in (list(range(0, n, max(1, n // 20))) + [n - 1])]))
    w("     t [s]   f [Hz]  q_dom [1/cm]  A_rms/mean     E   rings  A_q/mean\n")
    for i in idx:
        w(f"{ts['t'][i]:10.4g} {_fmt(ts['frequency'][i], '8.4g')} {_fmt(ts['q_dominant'][i] / 100, '13.4g')} "
          f"{ts['a_rms_relative'][i]:11.4g} {_fmt(ts['end_accumulation'][i], '6.3f')} {ts['ring_count'][i]:6d} "
          f"{ts['mode_amplitude_relative'][i]:9.4g}\n")
    if "steps" in res:
        w("per step (profile averaged over the last --average s):\n")
        w("  step branch  f [Hz]  rows  A_rms/mean  q_dom [1/cm]     E  rings  patterned\n")
        for s in res["steps"]:
            if not s.get("reached"):
                w(f"  {s['index']:4d} {s['branch']:>6} {s['frequency']:7.4g}     0  (not reached)\n")
                continue
            w(f"  {s['index']:4d} {s['branch']:>6} {s['frequency']:7.4g} {s['n_rows']:5d} {s['a_rms_relative']:11.4g} "
              f"{_fmt(s['q_dominant'] / 100, '13.4g')} {_fmt(s['end_accumulation'], '5.2f')} {s['ring_count']:6d}  "
              f"{s['patterned']}\n")
        for t in res["transitions"]:
            w(f"transition: {t['branch']} {t['kind']} at {t['f_cross']:.4g} Hz ({t['quantity']})\n")
        if not res["transitions"]:
            w("no transitions\n")
    if "fluid" in res:
        fl = res["fluid"]
        w(f"water (relative to rigid rotation): kinetic energy {fl['kinetic_energy_final']:.3g} J at the end "
          f"(largest {fl['kinetic_energy_max']:.3g} J); rms axial velocity one bead radius from the wall "
          f"{fl['wall_axial_velocity_rms_final']:.3g} m/s (largest {fl['wall_axial_velocity_rms_max']:.3g})\n")
    if "quench" in res:
        fit = res["quench"].get("fit")
        if fit:
            w(f"quench to {res['quench']['f_final']:.4g} Hz: sigma = {fit['sigma']:.4g} +- {fit['sigma_err']:.2g} 1/s "
              f"on [{fit['t_start']:.4g}, {fit['t_end']:.4g}] s after the quench"
              f"{'' if fit['significant'] else _why_not_significant(fit)}\n")
        else:
            w(f"quench: no growth fit ({res['quench'].get('fit_error')})\n")


def plot(res, outdir) -> list:
    """Space–time image of the relative profile, spectrum of the last profile, A_rms(t)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from .. import analysis as an
    from .. import protocols as pr

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    prof = res["_profiles"]
    ts = res["timeseries"]
    t = np.asarray(ts["t"])
    L = res["length"]
    rel = prof / np.maximum(prof.mean(axis=1, keepdims=True), 1e-300)
    paths = []
    fig, ax = plt.subplots(figsize=(7, 5))
    im = ax.imshow(rel, aspect="auto", origin="lower", cmap="gray_r",
                   extent=[0, L * 100, t[0], t[-1] if t[-1] > t[0] else t[0] + 1])
    fig.colorbar(im, ax=ax, label="concentration / mean")
    ax.set_xlabel("z [cm]")
    ax.set_ylabel("t [s]")
    ax.set_title("axial profile (dark = beads)")
    fig.tight_layout()
    paths.append(outdir / "spacetime.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4))
    k = max(1, min(len(t), 20))
    q, P = an.power_spectrum(rel[-k:], L)
    ax.semilogy(q[1:] / 100, np.maximum(P[:, 1:].mean(axis=0), 1e-300))
    ax.axvline(an.SEED_Q_LOW / 100, color="k", ls=":", lw=0.8, label="seed q_low, q_high")
    ax.axvline(an.SEED_Q_HIGH / 100, color="k", ls=":", lw=0.8)
    ax.set_xlabel("q [cm⁻¹]")
    ax.set_ylabel("power of concentration/mean")
    ax.set_title(f"spectrum, mean of the last {k} profiles")
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(outdir / "spectrum.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(t, ts["a_rms_relative"], label="A_rms / mean")
    ax.plot(t, ts["mode_amplitude_relative"], label=f"A(q = {res['q_mode'] / 100:.3g} cm⁻¹) / mean")
    ax.axhline(res["homogeneous_level"], color="k", ls=":", lw=0.8, label="homogeneous (Poisson)")
    ax.set_yscale("log")
    ax.set_xlabel("t [s]")
    ax2 = ax.twinx()
    ax2.plot(t, ts["frequency"], color="gray", lw=0.6)
    ax2.set_ylabel("f [Hz]", color="gray")
    ax.legend(fontsize=8)
    ax.set_title("order parameter")
    fig.tight_layout()
    paths.append(outdir / "arms.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    if "_sweep" in res:
        paths += pr.plot_sweep(res["_sweep"], outdir)
    return paths


def _analyze(args: argparse.Namespace) -> int:
    from ..protocols import _jsonable

    res = analyze(args.h5, rebin=args.rebin, average=args.average, q_mode=args.q_mode, threshold=args.threshold)
    files = plot(res, args.plot) if args.plot else []
    if args.json:
        public = {k: v for k, v in res.items() if not k.startswith("_")}
        public["plots"] = [str(p) for p in files]
        json.dump(_jsonable(public), sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        _print_text(res)
        if files:
            sys.stdout.write("wrote " + ", ".join(str(p) for p in files) + "\n")
    return 0
