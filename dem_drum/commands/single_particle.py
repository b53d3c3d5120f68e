"""``dem-drum single-particle``: the seed's single-bead estimate of the critical frequency."""

from __future__ import annotations

import argparse
import json
import logging
import math
import os

from ..cli import add_config_args, load_from_args
from ..errors import InputError

log = logging.getLogger(__name__)

HELP = "single-bead model of the seed: d_max(f) and the critical frequency f_c where d_max = 2r"

DESCRIPTION = """\
The seed's single-particle model (Breu, Kruelle & Rehberg, eqs. 3-8): a bead co-rotating on
the tube wall detaches where the wall's normal force vanishes (sin phi_d = omega^2 R~/g),
falls through the rigidly rotating water (reduced gravity, Stokes drag with Brenner's wall
factor, centrifugal buoyancy) and lands on the wall again.  Its largest surface-to-wall
distance d_max(f) equals the bead diameter 2r at the critical frequency f_c.  Prints f_c with
the uncertainty from bead.radius_min/radius_max (and fluid.viscosity_range when set) and
compares it with the paper's 3.642 +- 0.060 Hz.  Scan range, integrator and tolerance come
from the config's single_particle section."""

EPILOG = """\
--plot DIR writes fig6a_trajectories.png, fig6b_dmax.png, single_particle.json and the
resolved config (config.yaml) into DIR, creating it if needed; these derived files are
OVERWRITTEN when they already exist there.  Exit status: 0 ok, 2 bad input, 3 unstable."""


def register(sub) -> None:
    p = sub.add_parser("single-particle", help=HELP, description=DESCRIPTION, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_config_args(p)
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the text summary")
    p.add_argument("--plot", metavar="DIR", default=None,
                   help="write the seed's Fig. 6 (a, b) as PNGs plus the resolved config into DIR (overwrites them)")
    p.set_defaults(func=run)


def _fmt(x, spec=".4f"):
    return "n/a" if x is None else format(x, spec)


def run(args) -> int:
    from ..config import ConfigError, dump_config
    from ..single_particle import analyse

    cfg = load_from_args(args)
    if args.plot is not None and os.path.exists(args.plot) and not os.path.isdir(args.plot):
        raise InputError(f"--plot {args.plot}: exists and is not a directory")
    try:
        out = analyse(cfg)
    except ConfigError as e:  # model-specific checks of config values: name the file too
        raise (e if e.source else e.with_source(args.config)) from None
    out["config"] = cfg.to_dict()
    if args.plot is not None:
        os.makedirs(args.plot, exist_ok=True)
        files = plot_figures(cfg, out, args.plot)
        with open(os.path.join(args.plot, "config.yaml"), "w", encoding="utf-8") as fh:
            fh.write(dump_config(cfg))
        with open(os.path.join(args.plot, "single_particle.json"), "w", encoding="utf-8") as fh:
            json.dump(out, fh, indent=1)
        out["files"] = files + [os.path.join(args.plot, "config.yaml"), os.path.join(args.plot, "single_particle.json")]
    if args.json:
        print(json.dumps(out))
        return 0
    fc, unc = out["critical_frequency_hz"], out["critical_frequency_uncertainty_hz"]
    lines = []
    if fc is None:
        lines.append(f"no critical frequency: d_max < 2r = {out['criterion_m'] * 1e6:.1f} um on the whole scan "
                     f"[{cfg.single_particle.f_min}, {cfg.single_particle.f_max}] Hz")
    else:
        pm = f" +- {unc:.3f}" if unc is not None else ""
        src = f" (from {', '.join(out['uncertainty_from'])})" if out["uncertainty_from"] else ""
        lines.append(f"critical frequency f_c = {fc:.3f}{pm} Hz{src}; paper (single-particle model): 3.642 +- 0.060 Hz")
        lines.append(f"  detachment angle at f_c: {_fmt(out['detachment_angle_deg'], '.2f')} deg above horizontal "
                     f"(ascending side); flight {_fmt(out['flight_time_at_fc_s'], '.4f')} s; "
                     f"d_max = 2r = {out['criterion_m'] * 1e6:.1f} um")
        for v in out["variations"]:
            lines.append(f"  {v['key']} = {v['value']:.6g}: f_c = {_fmt(v['critical_frequency_hz'], '.3f')} Hz")
    if out["lower_crossing_hz"] is not None:
        lines.append(f"  (d_max = 2r also at {out['lower_crossing_hz']:.3f} Hz on the rising low-frequency branch; "
                     f"not the seed's f_c)")
    method = out["method"]
    if method == "auto" and out["method_at_fc"]:
        method += f" ({out['method_at_fc']} at f_c)"
    lines.append(f"  the bead never leaves the wall above {out['detachment_frequency_hz']:.3f} Hz (omega^2 R~ = g); "
                 f"method {method}, rtol {out['rtol']:g}, {out['elapsed_s']:.2f} s")
    if args.plot is not None:
        lines.append(f"  wrote {', '.join(out['files'])}")
    print("\n".join(lines))
    return 0


def plot_figures(cfg, out: dict, outdir: str) -> list:
    """The seed's Fig. 6: (a) trajectories for ``single_particle.plot_frequencies`` in the tube
    cross-section, (b) d_max(f) with the 2r line and a close-up of the critical region."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from ..single_particle import critical_frequency, d_max_curve, flight, params_from_config

    sp = cfg.single_particle
    p = params_from_config(cfg)
    kw = {"method": sp.method, "rtol": sp.rtol, "max_time": sp.max_time}
    files = []

    # (a) trajectories ---------------------------------------------------------------------
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 5))
    th = np.linspace(0, 2 * np.pi, 721)
    R = p.R * 1e3
    ax1.plot(R * np.cos(th), R * np.sin(th), "k-", lw=1.2, label="tube wall")
    for f in sp.plot_frequencies:
        fl = flight(p, f, record=True, **kw)
        if not fl.detached or fl.x.size == 0:
            ax2.plot([], [], label=f"{f:g} Hz: no detachment")
            continue
        x = fl.x * 1e3
        ln, = ax1.plot(x.real, x.imag, lw=1.5, label=f"{f:g} Hz")
        ax1.plot([x.real[0]], [x.imag[0]], "o", color=ln.get_color(), ms=4)
        phi = np.degrees(np.unwrap(np.angle(fl.x)))
        d = (p.R - p.r - np.abs(fl.x)) * 1e6
        ax2.plot(phi, d, color=ln.get_color(),
                 label=f"{f:g} Hz: $\\varphi_d$ = {np.degrees(fl.phi_d):.1f}°, $d_{{max}}$ = {fl.d_max * 1e6:.0f} µm")
    ax2.axhline(2 * p.r * 1e6, color="k", ls="--", lw=1, label="2r")
    ax1.set_aspect("equal")
    ax1.set_xlabel("x [mm]")
    ax1.set_ylabel("y [mm]")
    ax1.set_title("(a) bead centre in the lab frame (tube turns counter-clockwise)")
    ax1.legend(fontsize=8, loc="lower left")
    ax2.set_xlabel("lab-frame angle φ of the bead centre [deg from +x]")
    ax2.set_ylabel("surface-to-wall distance d [µm]")
    ax2.set_title("the same flights, distance from the wall")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fa = os.path.join(outdir, "fig6a_trajectories.png")
    fig.savefig(fa, dpi=120)
    plt.close(fig)
    files.append(fa)

    # (b) d_max(f) --------------------------------------------------------------------------
    f = np.array([c["f_hz"] for c in out["curve"]])
    dm = np.array([c["d_max_m"] for c in out["curve"]])
    fig, ax = plt.subplots(figsize=(6.5, 4.8))
    ax.plot(f, dm * 1e6, "o-", ms=3, label="$d_{max}(f)$")
    ax.axhline(2 * p.r * 1e6, color="k", ls="--", lw=1, label=f"2r = {2 * p.r * 1e6:.0f} µm")
    fc = out["critical_frequency_hz"]
    if fc is not None:
        ax.axvline(fc, color="C3", lw=1, label=f"$f_c$ = {fc:.3f} Hz")
        ax.axvspan(3.642 - 0.060, 3.642 + 0.060, color="0.85", zorder=0, label="paper 3.642 ± 0.060 Hz")
    ax.set_xlabel("rotation frequency f [Hz]")
    ax.set_ylabel("$d_{max}$ [µm]")
    ax.set_title("(b) maximal distance from the wall")
    ax.legend(fontsize=8, loc="upper right")
    if fc is not None:
        ins = ax.inset_axes([0.53, 0.2, 0.43, 0.42])
        fz = np.linspace(fc - 0.08, fc + 0.08, 17)
        dz = d_max_curve(p, fz, **kw)
        ins.plot(fz, dz * 1e6, "o-", ms=2)
        ins.axhline(2 * p.r * 1e6, color="k", ls="--", lw=1)
        ins.axvline(fc, color="C3", lw=1)
        for v in out["variations"]:
            if v["key"] == "bead.radius" and v["critical_frequency_hz"] is not None:
                pv = params_from_config(cfg, radius=v["value"])
                ins.plot(fz, d_max_curve(pv, fz, **kw) * 1e6, lw=0.8, color="0.5")
                ins.axhline(2 * v["value"] * 1e6, color="0.5", ls=":", lw=0.8)
        ins.set_title("close-up (grey: r range)", fontsize=7)
        ins.tick_params(labelsize=6)
    fig.tight_layout()
    fb = os.path.join(outdir, "fig6b_dmax.png")
    fig.savefig(fb, dpi=120)
    plt.close(fig)
    files.append(fb)
    return files
