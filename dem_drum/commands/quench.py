"""``dem-drum quench CONFIG --to F …``: the seed's quench experiment on the DEM (Figs. 4 and 5).

One independent DEM run per final frequency F (``rotation.kind: quench``: f = --from until
--quench-time, then F), each writing DIR/quench_F<F>.h5, in parallel through Dask (a
LocalCluster of --workers processes, or an existing --scheduler; --serial runs them in this
process).  A failed run is reported and the others go on; a rerun skips the complete ones.
Then the growth of the mode --q after the quench in every run, the growth rate sigma of eq.
(1), sigma(F) with the seed's parabola and f_c: quench_summary.{json,h5}, fig4_growth.png,
fig5_sigma.png.  Library code: dem_drum.protocols.run_quench.
"""

from __future__ import annotations

import argparse
import logging
import math

from ..cli import add_config_args, load_from_args

log = logging.getLogger(__name__)

HELP = "the seed's quench: independent DEM runs to each final frequency (Dask), growth rates, f_c, Figs. 4-5"

EPILOG = "Exit status: 0 ok, 1 some run failed, 2 bad input, 3 unstable."


def register(sub) -> None:
    p = sub.add_parser("quench", help=HELP, description=__doc__.split("\n\n", 1)[1].replace("``", ""),
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_config_args(p)
    p.add_argument("--from", dest="f_from", type=float, default=4.0, help="initial frequency [Hz] (4.0)")
    p.add_argument("--to", dest="f_to", type=float, nargs="+", required=True, help="final frequencies [Hz]")
    p.add_argument("--duration", type=float, default=None, help="simulated time after the quench [s] (config's)")
    p.add_argument("--quench-time", type=float, default=None, help="time at --from before the quench [s] (config's)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="existing Dask scheduler to use")
    p.add_argument("--workers", type=int, default=None, help="LocalCluster workers (default: min(runs, CPUs))")
    p.add_argument("--serial", action="store_true", help="run in this process, without Dask")
    from ..protocols import add_script_args

    add_script_args(p, "quench_out", verbose=False)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..errors import InputError
    from ..protocols import configure_script_logging, load_run_fn, require_dask, run_quench

    configure_script_logging(args.verbose)
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers: must be >= 1, got {args.workers}")
    if not args.serial:
        require_dask()
    cfg = load_from_args(args)
    s = run_quench(cfg, args.f_from, args.f_to, args.outdir, duration=args.duration, quench_time=args.quench_time,
                   run_fn=load_run_fn(args.engine), scheduler=args.scheduler, n_workers=args.workers,
                   serial=args.serial, arch=args.arch, q_mode=args.q_mode, rebin=args.rebin,
                   plots=not args.no_plots, overwrite=args.overwrite)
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
