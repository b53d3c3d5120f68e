"""The N = 1 limit case: one DEM bead released at the detachment point, against the seed's
single-particle model (:mod:`dem_drum.single_particle`).

The bead starts on the rough wall at R̃ = R − r − δ, at the detachment angle φ_d
(sin φ_d = ω²R̃/g, seed eq. 9) on the ascending side, co-moving with the wall (velocity
ω ẑ × x, spin ω ẑ), so the wall's normal force is zero there by construction.  The DEM then
integrates gravity less buoyancy, Stokes drag with Brenner's factor and centrifugal buoyancy
(seed eqs. 4–8) plus the wall contact, at the default time-step rule, and samples the
surface-to-wall distance d = R − r − |x_⊥| every 8 steps until the bead is back on the wall
(d ≤ δ after having risen above 2δ); d_max is compared with the model's.

Assumptions: the tube is made periodic and 4 mm long so that no end plug interferes; the
fluid rotates rigidly with the tube (the seed's assumption).  The model's flight is the
reference (dopri5, rtol 1e-10: converged far below the DEM's error).

Command line: ``python scripts/limit_case.py [--f 3.5] [--json] [--config CONFIG] [--set k=v]
[--safety S]`` (:func:`main`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np

from .errors import DemDrumError

__all__ = ["limit_case", "main"]

#: the d sampling interval [steps]: the sampling error of d near the maximum is ~1e-5 relative
SAMPLE_EVERY = 8


def limit_case(f_hz: float = 3.5, cfg=None, safety=None, dt=None, method="dopri5", rtol=1e-10) -> dict:
    """Run the N = 1 comparison at ``f_hz`` [Hz] (seed parameters unless ``cfg`` is given).
    ``safety`` (``time.safety``) or ``dt`` [s] override the time step.

    Returns a dict: ``f_hz``, ``engine``, ``dmax_dem_m`` and ``dmax_model_m`` [m],
    ``rel_error`` = |d_DEM − d_model| / d_model, ``dt_s``, ``steps``, ``t_flight_s`` (DEM, None
    when the bead did not land within 10 model flight times) and ``t_flight_model_s``, plus
    ``wall_s``/``cpu_s`` (timings, for work-precision studies).  Raises DemDrumError when the
    bead does not detach at ``f_hz``."""
    from . import single_particle as sp
    from .config import Config
    from .dem.factory import make_engine, resolve_engine

    if cfg is None:
        cfg = Config()
    over = {"tube.periodic": True, "tube.length": 0.004, "rotation.kind": "constant", "rotation.frequency": f_hz}
    if safety is not None:
        over["time.safety"] = float(safety)
    if dt is not None:
        over["time.dt"] = float(dt)
    cfg = cfg.replace(**over)
    p = sp.params_from_config(cfg)
    fl = sp.flight(p, f_hz, method=method, rtol=rtol)
    if not fl.detached:
        raise DemDrumError(f"the bead does not detach at f = {f_hz} Hz")
    w = 2.0 * math.pi * f_hz
    Rt = p.R_tilde
    x0 = np.array([[Rt * math.cos(fl.phi_d), Rt * math.sin(fl.phi_d), 0.5 * cfg.tube.length]])
    v0 = w * np.array([[-x0[0, 1], x0[0, 0], 0.0]])
    eng = make_engine(cfg, 1)
    eng.set_state(dict(position=x0, velocity=v0, angular_velocity=np.array([[0.0, 0.0, w]]),
                       radius=np.array([cfg.bead.radius])))
    from .dem.schedule import RotationSchedule
    from .fluid.factory import make_fluid

    # the water of the config: rigid rotation (the model's assumption), or the coupled fluid
    water = make_fluid(cfg, RotationSchedule.from_config(cfg.rotation), eng.dt)
    R, r, delta = cfg.tube.radius, cfg.bead.radius, cfg.tube.roughness
    t0 = time.perf_counter()
    c0 = time.process_time()
    dmax, steps, t_land = 0.0, 0, None
    risen = False
    max_steps = int(10.0 * max(fl.t_end, 1e-3) / eng.dt) + 1000
    while steps < max_steps:
        water.advance(eng, steps, SAMPLE_EVERY)
        steps += SAMPLE_EVERY
        x = eng.positions()[0]
        d = R - r - math.hypot(x[0], x[1])
        if d > dmax:
            dmax = d
        if d > 2.0 * delta:
            risen = True
        if risen and d <= delta:
            t_land = steps * eng.dt
            break
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    return {
        "f_hz": float(f_hz),
        "engine": resolve_engine(cfg, "cpu"),
        "fluid": cfg.fluid.model,
        "dmax_dem_m": float(dmax),
        "dmax_model_m": float(fl.d_max),
        "rel_error": float(abs(dmax - fl.d_max) / fl.d_max),
        "dt_s": float(eng.dt),
        "steps": int(steps),
        "t_flight_s": float(t_land) if t_land is not None else None,
        "t_flight_model_s": float(fl.t_end),
        "wall_s": float(wall),
        "cpu_s": float(cpu),
    }


def main(argv=None) -> int:
    """Command line: prints the comparison (``--json``: the dict of :func:`limit_case`).
    Exit status 0, 1 when the bead never detaches at ``--f``, 2 for bad input."""
    ap = argparse.ArgumentParser(prog="limit_case.py", description=__doc__.splitlines()[0])
    ap.add_argument("--f", type=float, default=3.5, help="rotation frequency [Hz] (default 3.5)")
    ap.add_argument("--json", action="store_true", help="print JSON")
    ap.add_argument("--config", default=None, help="YAML config (default: the seed's parameters)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--safety", type=float, default=None, help="time.safety (dt = safety·t_c)")
    args = ap.parse_args(argv)
    from .config import load_config, parse_overrides

    try:
        cfg = load_config(args.config, parse_overrides(args.overrides))
        res = limit_case(args.f, cfg, safety=args.safety)
    except DemDrumError as e:
        print(f"limit_case.py: error: {e}", file=sys.stderr)
        return e.exit_code
    if args.json:
        print(json.dumps(res))
    else:
        print(f"f = {res['f_hz']} Hz: d_max DEM {res['dmax_dem_m'] * 1e6:.3f} µm, model "
              f"{res['dmax_model_m'] * 1e6:.3f} µm, relative error {res['rel_error']:.2e} "
              f"(dt = {res['dt_s']:.3g} s, {res['steps']} steps, {res['wall_s']:.1f} s)")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
