#!/usr/bin/env python
"""The water's steady response to the bead layer's turning weight against the axial wavelength:
where do the inertial modes resonate with it, and how far are the seed's ring wavelengths from
that (dem_drum.fluid.response)?

    python scripts/water_response.py configs/fluid_kelvin.yaml --wavelengths 0.0422 0.0466 … \
        [--range 0.015 0.07 56] [--profile uniform|wall] [--width 3e-4] [--duration 25] \
        [--mean-flow RUN.h5 [--mean-flow-time T] [--mean-flow-scale S]] [--set key=value …] -o DIR

The tube's radius, the water, the rotation frequency (rotation.frequency) and the grid
(fluid.grid.nr, ntheta, nz, cfl) come from the config; each wavelength is one periodic section of
that length, forced from rest. Writes DIR/water_response.json (each wavelength's gain
G = <|u|^2>/(F0/Omega)^2 and the theory's resonances), DIR/water_response.md (the table) and
DIR/water_response.png (G against lambda/R with the inviscid and viscous resonances and the
seed's 42.2 and 19.7 mm). Bad input exits 2 with one line.

``--mean-flow RUN.h5``: force the water on the mean azimuthal flow U(r) of a coupled run instead of
on rest — its snapshot nearest ``--mean-flow-time`` (default: the last), averaged over θ and z,
times ``--mean-flow-scale`` (default 1) — held steady by the body force that balances its viscous
decay (dem_drum.fluid.response, "On a mean flow"); the gain then counts what the force adds to U.
"""

from __future__ import annotations

import argparse
import math
import os
import sys

#: the seed's ring wavelengths [m] (2π/q_low, 2π/q_high)
SEED_WAVELENGTHS = (2.0 * math.pi / 148.9, 2.0 * math.pi / 319.0)


def table(res) -> str:
    lines = [f"Water's response to the m = 1 weight turning at -Omega, {res['frequency_hz']} Hz, R = "
             f"{res['radius_m'] * 1e3:.3f} mm, forcing profile {res['profile']}, grid {res['grid']}",
             "", "| lambda [mm] | lambda/R | gain G | fluctuation | E(0.6 T)/E(T) | wall [s] |",
             "|---|---|---|---|---|---|"]
    for p in res["points"]:
        lines.append(f"| {p['wavelength_m'] * 1e3:.2f} | {p['wavelength_over_R']:.3f} | {p['gain']:.4g} | "
                     f"{p['fluctuation']:.1e} | {p['settled']:.3f} | {p['wall_s']:.1f} |")
    v = res["viscous_resonance"]
    lines += ["", f"Inviscid resonances: {', '.join(f'{x * 1e3:.2f} mm' for x in res['inviscid_resonances_m'])}; "
              f"viscous (first radial order): {v['wavelength_m'] * 1e3:.2f} mm, sigma = {v['sigma_per_s']:.4f} 1/s, "
              f"half-width in k {v['half_width_k_per_m']:.2f} 1/m.",
              f"Peak of the computed curve: {res['peak_wavelength_m'] * 1e3:.2f} mm (gain {res['peak_gain']:.4g})."]
    for i, fit in enumerate(res["lorentzians"]):
        if fit:
            th = f" (theory {v['half_width_k_per_m']:.2f})" if i == 0 else ""
            lines.append(f"Resonance {i + 1}, Lorentzian through the {fit['points']} points within 5 % of its highest: "
                         f"centre {fit['wavelength_m'] * 1e3:.2f} mm, gain {fit['gain']:.4g}, "
                         f"half-width in k {fit['half_width_k_per_m']:.2f} 1/m{th}.")
    lines.append("")
    return "\n".join(lines)


def run_mean_flow(path, t=None, scale=1.0):
    """(r, U) [m, m/s]: the θ- and z-mean azimuthal velocity of a coupled run's water (its
    ``fluid_snapshots/mean_velocity``) at the snapshot nearest ``t`` (None: the last), times
    ``scale``; and a JSON-ready note of where it came from.  ValueError if the file has none."""
    import h5py
    import numpy as np

    try:
        with h5py.File(path, "r") as h:
            s = h["fluid_snapshots"]
            ts = s["t"][:]
            i = len(ts) - 1 if t is None else int(np.argmin(np.abs(ts - t)))
            U = np.asarray(s["mean_velocity"][i, 1], dtype=float).mean(axis=-1) * scale
            r = np.asarray(s["r"][:], dtype=float)
            omega = 2.0 * math.pi * float(h["timeseries/frequency"][-1]) if "timeseries/frequency" in h else None
    except (OSError, KeyError) as e:
        raise ValueError(f"{path}: no water snapshots to read a mean flow from ({e})")
    if ts.size == 0:
        raise ValueError(f"{path}: no water snapshots to read a mean flow from")
    info = {"file": os.path.basename(path), "t_s": float(ts[i]), "scale": scale,
            "max_u_theta_m_s": float(np.abs(U).max())}
    if omega:
        info["max_u_theta_over_omega_r"] = float(np.max(np.abs(U[r > 0]) / (omega * r[r > 0])))
    return (r, U), info


def plot(res, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    R = res["radius_m"]
    pts = sorted(res["points"], key=lambda p: p["wavelength_m"])
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    ax.semilogy([p["wavelength_m"] / R for p in pts], [p["gain"] for p in pts], "o-", ms=3, label="tube flow")
    for i, lam in enumerate(res["inviscid_resonances_m"]):
        ax.axvline(lam / R, color="C1", ls="--", lw=1, label="inviscid resonance" if i == 0 else None)
    ax.axvline(res["viscous_resonance"]["wavelength_m"] / R, color="C2", ls=":", lw=1.5,
               label="viscous resonance (1st radial)")
    for i, lam in enumerate(SEED_WAVELENGTHS):
        ax.axvline(lam / R, color="k", lw=1, alpha=0.6, label="seed's 42.2 / 19.7 mm" if i == 0 else None)
    ax.set_xlabel("axial wavelength λ / R")
    ax.set_ylabel("gain ⟨|u|²⟩ / (F₀/Ω)²")
    ax.set_title(f"water's response to the m = 1 weight at ω = −Ω, {res['frequency_hz']} Hz ({res['profile']})")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="water_response.py", description=__doc__.split("\n\n")[0])
    p.add_argument("config", metavar="CONFIG", help="YAML scene (SI units)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--wavelengths", type=float, nargs="*", default=[], help="section lengths [m]")
    p.add_argument("--range", type=float, nargs=3, metavar=("LO", "HI", "N"), help="N wavelengths from LO to HI [m]")
    p.add_argument("--profile", default="uniform", help="radial shape of the forcing: uniform or wall")
    p.add_argument("--width", type=float, default=3.0e-4, help="wall profile's width [m] (3e-4: the bead layer)")
    p.add_argument("--duration", type=float, default=25.0, help="simulated seconds per wavelength (25)")
    p.add_argument("--average", type=float, default=0.2, help="fraction of the run averaged (0.2)")
    p.add_argument("--mean-flow", default=None, metavar="RUN.h5", help="a coupled run's output: force on its mean flow")
    p.add_argument("--mean-flow-time", type=float, default=None, metavar="T", help="the snapshot nearest T [s] (last)")
    p.add_argument("--mean-flow-scale", type=float, default=1.0, metavar="S", help="U times S (1)")
    p.add_argument("-o", "--outdir", required=True)
    args = p.parse_args(argv)
    from dem_drum.cli import quiet_taichi

    quiet_taichi()
    import numpy as np

    from dem_drum.config import load_config, parse_overrides
    from dem_drum.errors import DemDrumError
    from dem_drum.fluid.response import PROFILES, forced_response, lorentzian_fit, viscous_resonance
    from dem_drum.fluid.theory import resonant_wavelengths
    from dem_drum.protocols.writers import write_report

    try:
        cfg = load_config(args.config, parse_overrides(args.overrides))
    except DemDrumError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    lams = list(args.wavelengths)
    if args.range:
        lo, hi, n = args.range
        if not (0 < lo < hi) or n < 2 or n != int(n):
            print("error: --range: expected 0 < LO < HI and an integer N >= 2", file=sys.stderr)
            return 2
        lams += list(np.linspace(lo, hi, int(n)))
    if not lams or min(lams) <= 0:
        print("error: --wavelengths/--range: give at least one wavelength > 0 [m]", file=sys.stderr)
        return 2
    if args.profile not in PROFILES:
        print(f"error: --profile: {args.profile!r} is not one of {', '.join(PROFILES)}", file=sys.stderr)
        return 2
    if not (args.duration > 0 and 0 < args.average <= 1 and args.width > 0):
        print("error: --duration and --width must be > 0 and --average in (0, 1]", file=sys.stderr)
        return 2
    R, f = cfg.tube.radius, cfg.rotation.frequency
    nu, rho = cfg.fluid.viscosity / cfg.fluid.density, cfg.fluid.density
    g = cfg.fluid.grid
    mean, mean_info = None, None
    if args.mean_flow:
        try:
            mean, mean_info = run_mean_flow(args.mean_flow, args.mean_flow_time, args.mean_flow_scale)
        except ValueError as e:
            print(f"error: --mean-flow: {e}", file=sys.stderr)
            return 2
    pts = []
    for lam in sorted(lams):
        r = forced_response(R, float(lam), nu, rho, f, nr=g.nr, ntheta=g.ntheta, nz=g.nz, profile=args.profile,
                            width=args.width, duration=args.duration, cfl=g.cfl, average=args.average,
                            backend=g.backend, device=g.device, mean_flow=mean)
        print(f"lambda = {lam * 1e3:7.2f} mm  gain {r['gain']:.4g}  ({r['wall_s']:.1f} s)", flush=True)
        pts.append(r)
    best = max(pts, key=lambda q: q["gain"])
    res = {"what": "the water's steady response to an m = 1 body force turning at -Omega in the tube's frame, "
                   "modulated as cos(2 pi z / lambda), per wavelength (dem_drum.fluid.response)",
           "config": os.path.basename(args.config), "overrides": args.overrides, "radius_m": R, "frequency_hz": f,
           "nu_m2_s": nu, "profile": args.profile, "grid": [g.nr, g.ntheta, g.nz], "cfl": g.cfl,
           "duration_s": args.duration, "inviscid_resonances_m": [float(x) * R for x in resonant_wavelengths(2)],
           "viscous_resonance": viscous_resonance(R, nu, f), "seed_wavelengths_m": list(SEED_WAVELENGTHS),
           "peak_wavelength_m": best["wavelength_m"], "peak_gain": best["gain"],
           "mean_flow": mean_info, "points": pts}
    # each inviscid resonance's highest computed point within 10 %, and a Lorentzian around it
    res["lorentzians"] = []
    for lam in res["inviscid_resonances_m"]:
        near = [q for q in pts if abs(q["wavelength_m"] / lam - 1.0) <= 0.1]
        res["lorentzians"].append(lorentzian_fit(pts, max(near, key=lambda q: q["gain"])["wavelength_m"])
                                  if near else None)
    write_report(args.outdir, "water_response", res, table(res))
    plot(res, os.path.join(args.outdir, "water_response.png"))
    print(table(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
