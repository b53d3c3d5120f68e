"""What carries a seeded axial mode: its instantaneous growth rate from the beads' axial velocities,
snapshot by snapshot, split into wall and lifted beads, against what the coupled water would give.

    python scripts/mode_transport.py RUN.h5 [RUN2.h5 …] [--q-mode 1] -o DIR

For each run (a DEM output with bead snapshots; a coupled run adds the water's): the quantities of
:func:`dem_drum.dispersion.transport_analysis` — σ_inst = Re(ṅ/n̂) of the mode from one snapshot (a
kinematic identity), its wall / lifted parts, σ_water from the θ-mean u_z beside the wall, and
σ_seen / σ_seen_film from the water the beads see through the coupling kernel (times each bead's
Stokes share 1/λ); for a coupled run also the axial spectrum of the water's u_z beside the wall and
2 mm inside (:func:`dem_drum.dispersion.water_axial_spectrum`, ``water_spectrum``) and its
kinetic energy per azimuthal × axial mode (:func:`dem_drum.dispersion.water_mode_energy`,
``water_mode_energy``: (m, n) = (1, 1) is the resonant mode of a section one wavelength long), and
how far the water and the beads turn ahead of the wall (:func:`dem_drum.dispersion.mean_rotation`,
``mean_rotation``: the water's ū_θ/(Ωr) and angular momentum excess, the wall and lifted beads'
azimuthal slip and where the lifted ones are).  Writes
DIR/transport.json and DIR/transport.png (one panel per run) and, for each coupled run,
DIR/<run>_meridional.png: the beads' axial line density over the section and the
water's θ-mean axial velocity ū_z(r, z) with the meridional flow (ū_z, ū_r) in the outer 4 mm, at the
snapshots given by --at (default: the last).
"""

import argparse
import json
import math
import os
import sys


def main(argv=None) -> int:
    import numpy as np

    from dem_drum import analysis as an
    from dem_drum.dispersion import mean_rotation, transport_analysis, water_axial_spectrum, water_mode_energy
    from dem_drum.errors import DemDrumError
    from dem_drum.protocols import _jsonable

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="DEM outputs (HDF5) with bead snapshots")
    ap.add_argument("--q-mode", type=int, default=1, help="the mode: q = 2π·n/L (default 1)")
    ap.add_argument("--at", type=float, nargs="*", default=None, help="snapshot times for the flow maps [s]")
    ap.add_argument("-o", "--output", required=True)
    a = ap.parse_args(argv)
    if a.q_mode < 1:
        print("mode_transport.py: error: --q-mode must be >= 1", file=sys.stderr)
        return 2
    out = {"q_mode": a.q_mode, "runs": {}}
    maps = []
    try:
        for path in a.runs:
            d = an.read_output(path)
            if d.get("fluid_snapshots") and len(d["fluid_snapshots"].get("mean_velocity", [])):
                maps.append((_key(path, out["runs"]).replace(os.sep, "_"), d))
            L = float(d["attrs"]["tube_length"])
            q = 2.0 * math.pi * a.q_mode / L
            r = transport_analysis(d, q=q)
            key = _key(path, out["runs"])
            out["runs"][key] = {"q_per_m": q, "fluid": d["config"].fluid.model,
                                "f_hz": d["config"].rotation.frequency, **r}
            if len((d.get("fluid_snapshots") or {}).get("velocity", [])):
                out["runs"][key]["water_spectrum"] = water_axial_spectrum(d)
                out["runs"][key]["water_mode_energy"] = water_mode_energy(d)
            out["runs"][key]["mean_rotation"] = mean_rotation(d)
    except DemDrumError as e:
        print(f"mode_transport.py: error: {e}", file=sys.stderr)
        return 2
    os.makedirs(a.output, exist_ok=True)
    with open(os.path.join(a.output, "transport.json"), "w") as fh:
        json.dump(_jsonable(out), fh, indent=1)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(out["runs"])
    fig, axs = plt.subplots(1, n, figsize=(5.2 * n, 3.8), squeeze=False)
    for ax, (name, r) in zip(axs[0], out["runs"].items()):
        t = np.asarray(r["t"])
        for key, lab, st in (("sigma_inst", "beads (all)", "k-o"), ("sigma_wall", "beads on the wall", "b-s"),
                             ("sigma_lifted", "lifted beads", "c-^"),
                             ("sigma_seen_film", "water seen × 1/λ", "r--o"), ("sigma_water", "water at R − a", "m:")):
            y = r[key]
            if any(v is None for v in y):
                continue
            ax.plot(t[1:], np.asarray(y, float)[1:], st, ms=4, label=lab)
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.set_title(f"{r['fluid']}, {r['f_hz']:g} Hz, mode {a.q_mode}", fontsize=9)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("instantaneous σ of the mode [1/s]")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(a.output, "transport.png"), dpi=120)
    plt.close(fig)
    for name, d in maps:
        _meridional(plt, np, d, a.at, os.path.join(a.output, os.path.splitext(name)[0] + "_meridional.png"))
    print(os.path.join(a.output, "transport.json"))
    return 0


def _key(path, runs):
    """A run's name in the output: its file name, or folder/file name when another run has it."""
    name = os.path.basename(path)
    return name if name not in runs else os.path.join(os.path.basename(os.path.dirname(os.path.abspath(path))), name)


def _meridional(plt, np, d, at, path):
    fs, sn = d["fluid_snapshots"], d["snapshots"]
    R, L = float(d["attrs"]["tube_radius"]), float(d["attrs"]["tube_length"])
    ts = np.asarray(fs["t"])
    ks = [len(ts) - 1] if not at else [int(np.argmin(np.abs(ts - t))) for t in at]
    r, z = np.asarray(fs["r"]), np.asarray(fs["z"])
    keep = r > R - 4e-3
    fig, axs = plt.subplots(2, len(ks), figsize=(4.6 * len(ks), 5.6), squeeze=False,
                            gridspec_kw={"height_ratios": [1, 2.2]})
    for col, k in enumerate(ks):
        u = np.asarray(fs["mean_velocity"][k], dtype=np.float64)
        ks_b = int(np.argmin(np.abs(np.asarray(sn["t"]) - ts[k])))
        zb = np.asarray(sn["position"][ks_b])[:, 2]
        h, e = np.histogram(zb, bins=64, range=(0.0, L))
        ax = axs[0, col]
        ax.plot(0.5 * (e[1:] + e[:-1]) * 1e3, h / h.mean(), "k-")
        ax.set_ylabel("bead line density / mean")
        ax.set_title(f"t = {ts[k]:.2f} s", fontsize=9)
        ax.set_xlim(0, L * 1e3)
        ax = axs[1, col]
        zz = np.concatenate([z, [L]])
        uz = np.concatenate([u[2][keep], u[2][keep][:, :1]], axis=1)
        lim = float(np.abs(uz).max()) or 1.0
        pc = ax.pcolormesh(zz * 1e3, (R - r[keep]) * 1e3, uz * 1e3, cmap="RdBu_r", vmin=-lim * 1e3, vmax=lim * 1e3,
                           shading="gouraud")
        step = max(1, len(z) // 24)
        ax.quiver(z[::step] * 1e3, (R - r[keep]) * 1e3, u[2][keep][:, ::step], -u[0][keep][:, ::step],
                  scale=None, width=0.003)
        ax.invert_yaxis()
        ax.set_xlabel("z [mm]")
        ax.set_ylabel("distance from the wall [mm]")
        fig.colorbar(pc, ax=ax, label="θ-mean u_z [mm/s]")
    fig.tight_layout()
    fig.savefig(path, dpi=72)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
