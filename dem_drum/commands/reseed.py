"""``dem-drum reseed CKPT.h5 --mode N --amplitude A -o NEW.ckpt.h5``: an axial density mode
imposed on a run's checkpoint (``dem_drum.dem.reseed``), for a growth rate of the settled
state: ``dem-drum run CONFIG --branch-from NEW.ckpt.h5 -o BRANCH.h5`` continues it."""

from __future__ import annotations

import json
import math


def register(sub) -> None:
    from ..dem.reseed import MAX_SWEEPS

    p = sub.add_parser(
        "reseed", help="impose an axial density mode 1 + a cos(qz + phi) on a run's checkpoint",
        description=("Move every bead of the periodic section's checkpoint CKPT.h5 along the axis by the monotone "
                     "map z = zeta + (a/q) sin(q zeta + phi), which multiplies the line density by "
                     "1 + a cos(q zeta + phi); relax the overlaps this makes (wall beads slide along the wall), drop "
                     "the bead pairs' springs, keep velocities, the wall's springs and the water, and write a "
                     "full checkpoint of the same run and time to NEW.ckpt.h5.  Continue it with "
                     "'dem-drum run CONFIG --branch-from NEW.ckpt.h5 -o BRANCH.h5' (CONFIG: the run's OUT.yaml); "
                     "the branch records the seed in its reseed_* attributes.  Prints the amplitudes of the mode "
                     "before and after (after the relaxation), the largest shift and overlaps; --json as one "
                     "object.  Exit 0 ok, 2 bad input."))
    p.add_argument("checkpoint", metavar="CKPT.h5", help="a run's checkpoint (OUT.ckpt.h5)")
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--mode", type=int, default=None, metavar="N", help="mode number n >= 1 (q = 2 pi n / L)")
    which.add_argument("--q", type=float, default=None, metavar="Q", help="wavenumber [1/m] (one of 2 pi n / L)")
    p.add_argument("--amplitude", type=float, required=True, metavar="A",
                   help="the relative amplitude a of the imposed modulation, 0 < a < 1")
    p.add_argument("--phase", type=float, default=None, metavar="PHI",
                   help="phase phi [rad] (default: the state's own phase of the mode, so that the seed adds to it)")
    p.add_argument("-o", "--output", metavar="NEW.ckpt.h5", required=True, help="the new checkpoint")
    p.add_argument("--overwrite", action="store_true", help="replace an existing NEW.ckpt.h5")
    p.add_argument("--max-sweeps", type=int, default=MAX_SWEEPS, metavar="K",
                   help=f"the relaxation's sweeps before it gives up ({MAX_SWEEPS})")
    p.add_argument("--json", action="store_true", help="print the record as one JSON object")
    p.set_defaults(func=_reseed)


def _reseed(args) -> int:
    from ..dem.reseed import reseed_checkpoint
    from ..errors import InputError

    if args.max_sweeps < 1:
        raise InputError(f"--max-sweeps: must be >= 1, got {args.max_sweeps}")
    rec = reseed_checkpoint(args.checkpoint, args.output, mode=args.mode, q=args.q, amplitude=args.amplitude,
                            phase=args.phase, overwrite=args.overwrite, max_sweeps=args.max_sweeps)
    if args.json:
        print(json.dumps(rec))
        return 0
    print(f"mode {rec['reseed_mode']} (q = {rec['reseed_q_per_m']:.6g} 1/m, wavelength "
          f"{2e3 * math.pi / rec['reseed_q_per_m']:.4g} mm) at t = {rec['reseed_t']:.6g} s: amplitude "
          f"{rec['reseed_amplitude_before']:.4g} -> {rec['reseed_amplitude_after']:.4g} of the mean "
          f"(imposed a = {rec['reseed_amplitude']:.4g} at phase {rec['reseed_phase']:+.4f} rad)")
    print(f"largest axial shift {rec['reseed_max_shift_m'] * 1e6:.4g} um; largest pair overlap "
          f"{rec['reseed_overlap_mapped_m'] * 1e6:.4g} um after the map, {rec['reseed_overlap_after_m'] * 1e6:.4g} um "
          f"after {rec['reseed_sweeps']} relaxation sweeps (tolerance {rec['reseed_overlap_tolerance_m'] * 1e6:.4g} um)")
    print(f"wrote {args.output}")
    return 0
