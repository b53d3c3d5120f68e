#!/usr/bin/env python
"""The seed's quench experiment on the DEM (Figs. 4 and 5), runs in parallel through Dask.

    python scripts/quench.py CONFIG --from 4.0 --to 3.45 3.5 3.55 3.6 [--duration 300] [-o DIR]
                             [--scheduler tcp://HOST:8786 | --workers N | --serial]

One independent DEM run per final frequency F (``rotation.kind: quench``: f = --from until
--quench-time, then F), each writing DIR/quench_F<F>.h5; a failed run is reported and the others
go on; a rerun skips the complete ones.  Then the growth of the mode --q after the quench in
every run, the growth rate σ of eq. (1), σ(F) with the seed's parabola and f_c:
quench_summary.{json,h5}, fig4_growth.png, fig5_sigma.png.
Library code: dem_drum.protocols.run_quench.  Exit codes: 0 ok, 1 some run failed, 2 bad input.
"""

import argparse
import math
import sys



def main(argv=None) -> int:
    from dem_drum.protocols import add_script_args, configure_script_logging

    p = argparse.ArgumentParser(prog="quench.py", description=__doc__.split("\n\n")[0])
    p.add_argument("config", metavar="CONFIG", help="YAML scene (SI units)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--from", dest="f_from", type=float, default=4.0, help="initial frequency [Hz] (4.0)")
    p.add_argument("--to", dest="f_to", type=float, nargs="+", required=True, help="final frequencies [Hz]")
    p.add_argument("--duration", type=float, default=None, help="simulated time after the quench [s] (config's)")
    p.add_argument("--quench-time", type=float, default=None, help="time at --from before the quench [s] (config's)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="existing Dask scheduler to use")
    p.add_argument("--workers", type=int, default=None, help="LocalCluster workers (default: min(runs, CPUs))")
    p.add_argument("--serial", action="store_true", help="run in this process, without Dask")
    add_script_args(p, "quench_out")
    args = p.parse_args(argv)
    configure_script_logging(args.verbose)
    from dem_drum.config import load_config, parse_overrides
    from dem_drum.errors import DemDrumError, InputError
    from dem_drum.protocols import load_run_fn, require_dask, run_quench

    try:
        if args.workers is not None and args.workers < 1:
            raise InputError(f"--workers: must be >= 1, got {args.workers}")
        if not args.serial:
            require_dask()
        cfg = load_config(args.config, parse_overrides(args.overrides))
        s = run_quench(cfg, args.f_from, args.f_to, args.outdir, duration=args.duration,
                       quench_time=args.quench_time, run_fn=load_run_fn(args.engine), scheduler=args.scheduler,
                       n_workers=args.workers, serial=args.serial, arch=args.arch, q_mode=args.q_mode,
                       rebin=args.rebin, plots=not args.no_plots,
                      overwrite=args.overwrite)
    except DemDrumError as e:
        print(f"quench.py: error: {e}", file=sys.stderr)
        return e.exit_code
    failed = [j for j in s["jobs"] if j["status"] == "failed"]
    for j in s["jobs"]:
        print(f"{j['name']}: {j['status']}" + (f" ({j['error']})" if j["error"] else ""))
    for r in s["sigma"]["runs"]:
        print(f"F = {r['f_final']:.4g} Hz: sigma = {r['sigma']:.4g} +- {r['sigma_err']:.2g} 1/s"
              + ("" if r["significant"] else " (not significant)"))
    fc = s["sigma"]["f_c"]
    print(f"f_c = {fc:.4g} +- {s['sigma']['f_c_err']:.2g} Hz" if fc is not None and math.isfinite(fc)
          else f"f_c not determined: {s['sigma']['note']}")
    print("wrote " + ", ".join(s["files"]))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
