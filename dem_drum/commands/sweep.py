"""``dem-drum sweep CONFIG``: the seed's quasi-static sweep on the DEM (Figs. 2 and 3).

ONE DEM run whose ``rotation.kind: steps`` schedule goes up from --from to --to and back down
(``--order``), every step lasting --wait seconds and continuing from the previous state.  Per
step the axial profile is averaged over the last --average seconds (the seed: 20 images in
0.8 s), and the transition frequencies are where A_rms/mean crosses --threshold times the
homogeneous (Poisson) level.  Writes DIR/sweep.h5 (the run), sweep_summary.{json,h5},
transitions.md, fig2_patterns.png and fig3_arms.png; a complete DIR/sweep.h5 of the same
config is analysed without rerunning.  Library code: :func:`dem_drum.protocols.run_sweep`.
"""

from __future__ import annotations

import argparse
import logging

from ..cli import add_config_args, load_from_args

log = logging.getLogger(__name__)

HELP = "the seed's quasi-static up/down sweep in one DEM run: per-step profiles, transitions, Figs. 2-3"

EPILOG = "Exit status: 0 ok, 1 the run failed, 2 bad input, 3 unstable."


def _description() -> str:
    """The module docstring without its title line and reST markup (for ``--help``)."""
    return __doc__.split("\n\n", 1)[1].replace("``", "").replace(":func:", "").replace("`", "")


def register(sub) -> None:
    p = sub.add_parser("sweep", help=HELP, description=_description(), epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_config_args(p)
    p.add_argument("--from", dest="f_from", type=float, default=2.4, help="lowest frequency [Hz] (2.4)")
    p.add_argument("--to", dest="f_to", type=float, default=4.0, help="highest frequency [Hz] (4.0)")
    p.add_argument("--step", dest="df", type=float, default=0.1, help="frequency step [Hz] (0.1)")
    p.add_argument("--wait", type=float, default=300.0, help="duration of every step [s] (seed: 300)")
    p.add_argument("--average", type=float, default=0.8, help="profile averaged over the last T s of a step (0.8)")
    p.add_argument("--order", default="up-down", choices=["up-down", "down-up", "up", "down"],
                   help="branch order (up-down)")
    p.add_argument("--threshold", type=float, default=3.0,
                   help="patterned when A_rms/mean > THRESHOLD x homogeneous (Poisson) level (3)")
    from ..protocols import add_script_args

    add_script_args(p, "sweep_out", verbose=False)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..protocols import configure_script_logging, load_run_fn, run_sweep

    configure_script_logging(args.verbose)
    cfg = load_from_args(args)
    s = run_sweep(cfg, args.f_from, args.f_to, args.df, args.wait, args.outdir, average=args.average,
                  order=args.order, run_fn=load_run_fn(args.engine), arch=args.arch, rebin=args.rebin,
                  threshold=args.threshold, q_mode=args.q_mode, plots=not args.no_plots, overwrite=args.overwrite)
    for t in s["transitions"]:
        print(f"{t['branch']:>4} {t['kind']:<17} at {t['f_cross']:.4g} Hz ({t['f_before']:.4g} -> {t['f_after']:.4g})")
    if not s["transitions"]:
        print("no transitions: the order parameter stays on one side of the threshold")
    print("wrote " + ", ".join(s["files"]))
    return 0
