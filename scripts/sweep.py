#!/usr/bin/env python
"""The seed's quasi-static sweep on the DEM (Figs. 2 and 3).

    python scripts/sweep.py CONFIG --from 2.4 --to 4.0 --step 0.1 --wait 300 [--average 0.8] [-o DIR]

ONE DEM run whose ``rotation.kind: steps`` schedule goes up from --from to --to and back down
(``--order``), every step lasting --wait seconds and continuing from the previous state.  Per
step the axial profile is averaged over the last --average seconds (the seed: 20 images in
0.8 s).  Writes DIR/sweep.h5 (the run), sweep_summary.{json,h5}, transitions.md and
fig2_patterns.png, fig3_arms.png.  A complete DIR/sweep.h5 is analysed without rerunning.
Library code: dem_drum.protocols.run_sweep.  Exit codes: 0 ok, 1 run failed, 2 bad input.
"""

import argparse
import sys


def main(argv=None) -> int:
    from dem_drum.protocols import add_script_args, configure_script_logging

    p = argparse.ArgumentParser(prog="sweep.py", description=__doc__.split("\n\n")[0])
    p.add_argument("config", metavar="CONFIG", help="YAML scene (SI units)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="config override (YAML value), repeatable")
    p.add_argument("--from", dest="f_from", type=float, default=2.4, help="lowest frequency [Hz] (2.4)")
    p.add_argument("--to", dest="f_to", type=float, default=4.0, help="highest frequency [Hz] (4.0)")
    p.add_argument("--step", dest="df", type=float, default=0.1, help="frequency step [Hz] (0.1)")
    p.add_argument("--wait", type=float, default=300.0, help="duration of every step [s] (seed: 300)")
    p.add_argument("--average", type=float, default=0.8, help="profile averaged over the last T s of a step (0.8)")
    p.add_argument("--order", default="up-down", choices=["up-down", "down-up", "up", "down"])
    p.add_argument("--threshold", type=float, default=3.0,
                   help="patterned when A_rms/mean > THRESHOLD × homogeneous (Poisson) level (3)")
    add_script_args(p, "sweep_out")
    args = p.parse_args(argv)
    configure_script_logging(args.verbose)
    from dem_drum.config import load_config, parse_overrides
    from dem_drum.errors import DemDrumError
    from dem_drum.protocols import load_run_fn, run_sweep

    try:
        cfg = load_config(args.config, parse_overrides(args.overrides))
        s = run_sweep(cfg, args.f_from, args.f_to, args.df, args.wait, args.outdir, average=args.average,
                      order=args.order, run_fn=load_run_fn(args.engine), arch=args.arch, rebin=args.rebin,
                      threshold=args.threshold, q_mode=args.q_mode, plots=not args.no_plots,
                      overwrite=args.overwrite)
    except DemDrumError as e:
        print(f"sweep.py: error: {e}", file=sys.stderr)
        return e.exit_code
    for t in s["transitions"]:
        print(f"{t['branch']:>4} {t['kind']:<17} at {t['f_cross']:.4g} Hz ({t['f_before']:.4g} -> {t['f_after']:.4g})")
    if not s["transitions"]:
        print("no transitions: the order parameter stays on one side of the threshold")
    print("wrote " + ", ".join(s["files"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
