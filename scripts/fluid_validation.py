#!/usr/bin/env python
"""Validate the Navier–Stokes tube flow against exact solutions: spin-up or a Kelvin mode.

Usage::

    python scripts/fluid_validation.py spinup configs/fluid_spinup.yaml [--set key=value ...] [--json]
    python scripts/fluid_validation.py kelvin configs/fluid_kelvin.yaml [--set ...] [--nr-list 16,24] [--json]

The runs and the quantities printed are described in dem_drum.fluid.validation.
"""

from __future__ import annotations

import argparse
import json
import sys


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="fluid_validation.py", description=__doc__.split("\n\n")[0])
    p.add_argument("case", choices=("spinup", "kelvin"))
    p.add_argument("config", metavar="CONFIG", help="YAML scene (SI units)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--samples", type=int, default=8, help="spinup: output times in (0, time.duration] (8)")
    p.add_argument("--amplitude", type=float, default=1e-4, help="kelvin: peak speed / (Omega R) (1e-4)")
    p.add_argument("--nr-list", default="", help="kelvin: comma-separated nr values for a convergence table")
    p.add_argument("--threads", type=int, default=None, help="FFT threads (scipy.fft workers)")
    args = p.parse_args(argv)
    from dem_drum.config import load_config, parse_overrides
    from dem_drum.errors import DemDrumError, InputError
    from dem_drum.fluid.validation import kelvin, spinup

    try:
        cfg = load_config(args.config, parse_overrides(args.overrides))
        if args.case == "spinup":
            if args.samples < 1:
                raise InputError(f"--samples: must be >= 1, got {args.samples}")
            out = spinup(cfg, samples=args.samples, workers=args.threads)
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
    elif args.case == "spinup":
        print(f"spin-up R = {out['radius_m']:.5g} m, nu = {out['nu_m2_s']:.3g} m2/s, "
              f"df = {out['f_final_hz'] - out['f_initial_hz']:.4g} Hz on {out['nr']}x{out['ntheta']}x{out['nz']}, "
              f"dt = {out['dt_s']:.3g} s")
        for t, e in zip(out["t_s"], out["rel_error_per_time"]):
            print(f"  t = {t:8.4f} s   max|u - exact|/(dw R) = {e:.3e}")
        print(f"max_rel_error = {out['max_rel_error']:.3e}, wall {out['wall_s']:.2f} s")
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
