#!/usr/bin/env python
"""Validate the Navier–Stokes tube flow against exact solutions: spin-up, the closed tube's end
plugs, a Kelvin mode, or the two-way coupling on a settling cloud of beads.

Usage::

    python scripts/fluid_validation.py spinup configs/fluid_spinup.yaml [--set key=value ...] [--json]
    python scripts/fluid_validation.py closed configs/fluid_closed.yaml [--set ...] [--json]
    python scripts/fluid_validation.py kelvin configs/fluid_kelvin.yaml [--set ...] [--nr-list 16,24] [--json]
    python scripts/fluid_validation.py cloud configs/fluid_cloud.yaml [--set ...] [--beads 200] [--radii 3e-3,4.5e-3] [--json]

The runs and the quantities printed are described in dem_drum.fluid.validation.
"""

from __future__ import annotations

import argparse
import json
import sys


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="fluid_validation.py", description=__doc__.split("\n\n")[0])
    p.add_argument("case", choices=("spinup", "closed", "kelvin", "cloud"))
    p.add_argument("config", metavar="CONFIG", help="YAML scene (SI units)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--samples", type=int, default=8, help="spinup: output times in (0, time.duration] (8)")
    p.add_argument("--amplitude", type=float, default=1e-4, help="kelvin: peak speed / (Omega R) (1e-4)")
    p.add_argument("--nr-list", default="", help="kelvin: comma-separated nr values for a convergence table")
    p.add_argument("--beads", type=int, default=200, help="cloud: beads per cloud (200)")
    p.add_argument("--radii", default="3e-3,4.5e-3", help="cloud: the two cloud radii [m] (3e-3,4.5e-3)")
    p.add_argument("--seed", type=int, default=1, help="cloud: seed of the random configuration (1)")
    p.add_argument("--threads", type=int, default=None, help="FFT threads (scipy.fft workers)")
    args = p.parse_args(argv)
    from dem_drum.cli import quiet_taichi

    quiet_taichi()
    from dem_drum.config import load_config, parse_overrides
    from dem_drum.errors import DemDrumError, InputError
    from dem_drum.fluid.validation import closed, cloud, kelvin, spinup

    try:
        cfg = load_config(args.config, parse_overrides(args.overrides))
        if args.case == "spinup":
            if args.samples < 1:
                raise InputError(f"--samples: must be >= 1, got {args.samples}")
            out = spinup(cfg, samples=args.samples, workers=args.threads)
        elif args.case == "closed":
            if cfg.tube.periodic:
                raise InputError(f"{args.config}: tube.periodic must be false for the closed tube")
            out = closed(cfg, workers=args.threads)
        elif args.case == "cloud":
            try:
                radii = [float(x) for x in args.radii.split(",") if x.strip()]
            except ValueError:
                raise InputError(f"--radii: expected two comma-separated radii [m], got {args.radii!r}") from None
            if len(radii) != 2 or not (0 < radii[0] < radii[1]):
                raise InputError(f"--radii: expected two radii 0 < R1 < R2, got {args.radii!r}")
            if args.beads < 2:
                raise InputError(f"--beads: must be >= 2, got {args.beads}")
            try:
                out = cloud(cfg, n_beads=args.beads, radii=radii, seed=args.seed)
            except ValueError as e:
                raise InputError(str(e)) from None
        else:
            try:
                nrs = [int(x) for x in args.nr_list.split(",") if x.strip()]
            except ValueError:
                raise InputError(f"--nr-list: expected comma-separated integers, got {args.nr_list!r}") from None
            if not (0 < args.amplitude < 0.1):
                raise InputError(f"--amplitude: must be in (0, 0.1), got {args.amplitude}")
            out = kelvin(cfg, amplitude=args.amplitude, nr_list=nrs, workers=args.threads)
    except DemDrumError as e:
        print(f"fluid_validation.py: error: {e}", file=sys.stderr)
        return e.exit_code
    if args.json:
        print(json.dumps(out))
    elif args.case == "closed":
        print(f"closed tube R = {out['radius_m']:.5g} m, H = {out['length_m']:.5g} m on {out['nr']}x{out['ntheta']}x"
              f"{out['nz']} (+{out['plug_cells']} plug cells), dt = {out['dt_s']:.3g} s")
        print(f"  Stokes mode between the plugs: rate {out['stokes_mode_rate_per_s']:.5g} 1/s, exact "
              f"{out['stokes_mode_exact_per_s']:.5g} ({out['stokes_mode_rel_error']:+.2%})")
        print(f"  Ekman spin-up (E = {out['ekman_number']:.3g}, sqrt(Omega dt) = {out['sqrt_omega_dt']:.3f}): rate "
              f"{out['spinup_rate_per_s']:.4g} 1/s, Greenspan-Howard {out['greenspan_howard_rate_per_s']:.4g} "
              f"(ratio {out['spinup_ratio']:.3f}); wall {out['wall_s']:.1f} s")
    elif args.case == "spinup":
        print(f"spin-up R = {out['radius_m']:.5g} m, nu = {out['nu_m2_s']:.3g} m2/s, "
              f"df = {out['f_final_hz'] - out['f_initial_hz']:.4g} Hz on {out['nr']}x{out['ntheta']}x{out['nz']}, "
              f"dt = {out['dt_s']:.3g} s")
        for t, e in zip(out["t_s"], out["rel_error_per_time"]):
            print(f"  t = {t:8.4f} s   max|u - exact|/(dw R) = {e:.3e}")
        print(f"max_rel_error = {out['max_rel_error']:.3e}, wall {out['wall_s']:.2f} s")
    elif args.case == "cloud":
        print(f"cloud of {out['n_beads']} beads (a = {1e6 * out['bead_radius_m']:.0f} um) in a still tube R = "
              f"{1e3 * out['tube_radius_m']:.1f} mm, eta = {out['viscosity_pa_s']:.3g} Pa s, kernel sigma = "
              f"{1e3 * out['kernel_width_m']:.2f} mm, grid {out['nr']}x{out['ntheta']}x{out['nz']}; U_s = "
              f"{out['U_stokes_m_s']:.3e} m/s, Re_cloud = {out['reynolds_cloud']:.1e}")
        for r in out["runs"]:
            print(f"  R_c = {1e3 * r['R_c_m']:.2f} mm: U/U_s = {r['U_over_Us']:.4f} (Nitsche-Batchelor "
                  f"{r['nitsche_batchelor_over_Us']:.4f}, unbounded kernel reference 1 + "
                  f"{r['interaction_ref_over_Us']:.4f} + self {out['self_interaction_over_Us']:.4f}), "
                  f"{r['wall_s']:.1f} s wall")
        print(f"  difference U(R1) - U(R2): {out['delta_U_over_Us']:.4f} U_s against {out['delta_U_ref_over_Us']:.4f} "
              f"(kernel reference, {100 * out['rel_error_vs_ref']:+.2f} %) and "
              f"{out['delta_U_nitsche_batchelor_over_Us']:.4f} (Nitsche-Batchelor, "
              f"{100 * out['rel_error_vs_nitsche_batchelor']:+.2f} %)")
        print(f"  the rest (wall + unsteady) per cloud: {', '.join(f'{x:.4f}' for x in out['wall_and_unsteady_over_Us'])} U_s "
              f"(first-order wall reflection ~ -k N a/R_t with k = O(1): {out['wall_first_order_estimate_over_Us']:.3f} k)")
    else:
        print(f"Kelvin m=1 retrograde, kR = {out['kR']:.4f}, E = {out['ekman']:.3g} on "
              f"{out['nr']}x{out['ntheta']}x{out['nz']}, dt = {out['dt_s']:.3g} s")
        print(f"  omega/Omega measured {out['omega_over_Omega_measured']:.6f}, inviscid "
              f"{out['omega_over_Omega_theory']:.6f} ({100 * out['rel_error_vs_inviscid']:+.3f} %), "
              f"viscous theory {out['omega_over_Omega_viscous_theory']:.6f} ({100 * out['rel_error_vs_viscous']:+.3f} %)")
        print(f"  decay rate {out['decay_rate_per_s']:.4f} 1/s, theory {out['decay_rate_theory_per_s']:.4f} "
              f"(Stokes layer {out['decay_rate_stokes_layer_estimate_per_s']:.4f} + interior "
              f"{out['decay_rate_interior_per_s']:.4f}); E^1/2 Omega = {out['sqrt_E_Omega_per_s']:.4f} 1/s")
        for c in out["convergence"]:
            print(f"  nr = {c['nr']:3d} (first spacing {1e6 * c['first_spacing_m']:.1f} um): omega/Omega "
                  f"{c['omega_over_Omega_measured']:.6f}, decay {c['decay_rate_per_s']:.4f} 1/s")
        print(f"  wall {out['wall_s']:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
