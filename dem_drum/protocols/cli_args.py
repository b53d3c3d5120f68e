"""The command-line options and logging that ``dem-drum sweep`` and ``dem-drum quench`` share."""

from __future__ import annotations

import logging

log = logging.getLogger("dem_drum.protocols")


def add_script_args(p, outdir_default: str, verbose: bool = True) -> None:
    """The command-line options that ``dem-drum sweep`` and ``dem-drum quench`` share
    (``verbose=False``: without ``-v``, which the ``dem-drum`` parser itself has)."""
    p.add_argument("--q", dest="q_mode", type=float, default=149.0,
                   help="tracked mode [rad/m] (seed q_low: 149); rounded to an allowed mode if periodic")
    p.add_argument("--rebin", type=int, default=1, help="sum adjacent profile bins for the analysis (small scenes)")
    p.add_argument("-o", "--outdir", default=outdir_default, help=f"output directory ({outdir_default})")
    p.add_argument("--arch", default="cpu", choices=("cpu", "gpu"),
                   help="DEM backend: cpu (numba engine by default) or gpu (Taichi, CUDA)")
    p.add_argument("--engine", default=None, metavar="MODULE:FUNC",
                   help="run function with the signature of dem_drum.dem.runner.run (default: that)")
    p.add_argument("--overwrite", action="store_true",
                   help="rerun outputs in -o that are complete but come from a different config")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    if verbose:
        p.add_argument("-v", "--verbose", action="count", default=0)


def configure_script_logging(verbose: int) -> None:
    """Logging for the protocols: their progress (INFO) by default, Dask's own INFO chatter
    only with -vv."""
    logging.basicConfig(level=logging.WARNING - 10 * min(verbose + 1, 2), format="%(levelname)s %(message)s")
    log.setLevel(logging.DEBUG if verbose >= 2 else logging.INFO)
    if verbose < 2:
        logging.getLogger("distributed").setLevel(logging.WARNING)
