"""``dem-drum dispersion``: growth rates σ(q, f) of seeded axial modes, one DEM run per
(f, q, fluid model), through Dask (library: :mod:`dem_drum.dispersion`)."""

from __future__ import annotations

import contextlib
import json
import logging
import os
import sys

log = logging.getLogger(__name__)


def register(sub) -> None:
    from ..cli import add_config_args

    p = sub.add_parser(
        "dispersion", help="growth rates sigma(q, f) of seeded axial modes: one run per (f, q, fluid), f_c per fluid",
        description=("From CONFIG's wall monolayer with its axial density modulated as 1 + a cos(q z) "
                     "(initial.modulation, on the randomised helical lattice), run the DEM at each constant "
                     "frequency --f for each mode --q and fluid model --fluid (independent runs through Dask: "
                     "a LocalCluster of --workers processes, an existing --scheduler, or --serial), fit the "
                     "growth rate sigma of the seeded mode after --transient, and report sigma(q, f) and, per "
                     "fluid model, the zero crossing f_c of sigma(q_low, f).  Writes, in -o DIR, every run's "
                     "OUT.h5, resolved config OUT.yaml and result OUT.json, dispersion.json and dispersion.png; "
                     "a rerun skips finished runs.  Exit 0 ok, 1 some run failed, 2 bad input."))
    add_config_args(p)
    p.add_argument("--f", dest="frequencies", type=float, nargs="+", required=True, metavar="F",
                   help="constant rotation frequencies [Hz]")
    p.add_argument("--q", dest="qs", type=float, nargs="+", required=True, metavar="Q",
                   help="seeded modes: mode numbers n >= 1 (q = 2 pi n / L; default) or, with --q-unit per_m, "
                        "wavenumbers [1/m] that fit the periodic length")
    p.add_argument("--q-unit", choices=("mode", "per_m"), default="mode", help="unit of --q (mode)")
    p.add_argument("--fluid", dest="fluids", nargs="+", default=["rigid"], metavar="MODEL",
                   help="fluid models (rigid, navier_stokes; default rigid)")
    p.add_argument("--amplitude", type=float, default=None, metavar="A",
                   help="seeded relative amplitude a (default: initial.modulation.amplitude)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="simulated seconds per run (time.duration)")
    p.add_argument("--transient", type=float, default=0.5, metavar="S",
                   help="seconds at the start of each run left out of the fit (0.5)")
    p.add_argument("--rebin", type=int, default=1, help="sum adjacent profile bins before the analysis (1)")
    par = p.add_mutually_exclusive_group()
    par.add_argument("--scheduler", default=None, metavar="ADDR", help="an existing Dask scheduler, e.g. tcp://host:8786")
    par.add_argument("--workers", type=int, default=None, metavar="N",
                     help="LocalCluster worker processes (default: min(runs, CPUs))")
    par.add_argument("--serial", action="store_true", help="run in this process, without Dask")
    p.add_argument("-o", "--outdir", default="dispersion_out", metavar="DIR", help="output directory (dispersion_out)")
    p.add_argument("--arch", choices=("cpu", "gpu"), default="cpu", help="DEM backend (cpu)")
    p.add_argument("--engine", default=None, metavar="MODULE:FUNC",
                   help="run function with the signature of dem_drum.dem.runner.run (default: that)")
    p.add_argument("--overwrite", action="store_true", help="rerun outputs in DIR that come from a different config")
    p.add_argument("--no-plots", action="store_true", help="no dispersion.png")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=_dispersion)


@contextlib.contextmanager
def _stdout_to_stderr():
    """Send stdout (Python's and file descriptor 1, inherited by child processes) to stderr."""
    saved = None
    try:
        sys.stdout.flush()
        fd = sys.stdout.fileno()
        saved = os.dup(fd)
        os.dup2(sys.stderr.fileno(), fd)
    except (OSError, ValueError, AttributeError):  # no real descriptor (an embedding, a test capture)
        fd = None
    try:
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        if saved is not None:
            sys.stdout.flush()
            os.dup2(saved, fd)
            os.close(saved)


def _dispersion(args) -> int:
    from ..cli import load_from_args
    from ..dispersion import format_table, run_dispersion
    from ..errors import InputError
    from ..protocols import _jsonable, load_run_fn, require_dask

    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers: must be >= 1, got {args.workers}")
    cfg = load_from_args(args)
    run_fn = load_run_fn(args.engine)
    if not args.serial:
        require_dask()
    if args.verbose < 2:
        logging.getLogger("distributed").setLevel(logging.WARNING)
    # libraries that print banners (Taichi, also in the Dask worker processes, which inherit the
    # file descriptor) must not spoil the --json object on stdout
    with _stdout_to_stderr():
        s = run_dispersion(cfg, args.frequencies, args.qs, args.outdir, fluids=args.fluids, q_unit=args.q_unit,
                           duration=args.duration, amplitude=args.amplitude, transient=args.transient,
                           run_fn=run_fn, scheduler=args.scheduler, n_workers=args.workers, serial=args.serial,
                           arch=args.arch, rebin=args.rebin, plots=not args.no_plots, overwrite=args.overwrite)
    if args.json:
        json.dump(_jsonable(s), sys.stdout)
        sys.stdout.write("\n")
    else:
        print(format_table(s))
        print("wrote " + ", ".join(s["files"]))
    return 1 if any(r["status"] == "failed" for r in s["runs"]) else 0
