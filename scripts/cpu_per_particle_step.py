"""CPU time per particle-step of the DEM engine on a config's initial state (for before/after
comparisons of two checkouts on a shared machine: CPU time is steadier than wall time there).

    PYTHONPATH=<checkout> NUMBA_NUM_THREADS=1 python scripts/cpu_per_particle_step.py CONFIG STEPS [--coupled]

prints one JSON object: n, cpu_ns_per_pstep, wall_pstep_per_s (after 100 steps of warm-up).
``--coupled``: the engine is handed the water's velocity at each bead (here zero beyond the
rigid rotation, so that the beads move exactly as without it and only the seam's own cost is
measured) and returns the drag impulses, as a coupled fluid's sub-steps do (the fluid solver
itself is not run).
Run it alternately in the two checkouts (e.g. `git worktree add ../old <commit>`), several times.
"""

import json
import math
import sys
import time

import numpy as np

from dem_drum.config import load_config
from dem_drum.dem.factory import make_engine
from dem_drum.dem.initial import initial_state


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else argv
    coupled = "--coupled" in args
    args = [a for a in args if a != "--coupled"]
    if len(args) != 2:
        print("usage: cpu_per_particle_step.py CONFIG STEPS [--coupled]", file=sys.stderr)
        return 2
    cfg, steps = load_config(args[0]), int(args[1])
    st = initial_state(cfg)
    eng = make_engine(cfg, len(st["radius"]))
    eng.set_state(st)
    w = 2.0 * math.pi * cfg.rotation.frequency
    kw = {}
    if coupled:
        kw = dict(fluid_velocity=np.zeros((eng.n, 3)), drag_impulse=np.zeros((eng.n, 3)))
    eng.advance(np.full(100, w), np.full(100, w), **kw)
    ws = np.full(steps, w)
    c, t = time.process_time(), time.perf_counter()
    eng.advance(ws, ws, **kw)
    c, t = time.process_time() - c, time.perf_counter() - t
    print(json.dumps({"n": eng.n, "coupled": coupled, "cpu_ns_per_pstep": 1e9 * c / (eng.n * steps), "wall_pstep_per_s": eng.n * steps / t}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
