#!/usr/bin/env python
"""Noise floor of the seeded-mode observables on a wall monolayer (docs/dispersion.md):
for CONFIG's tube and bead count, the relative amplitude |A| of modes 1..3 and A_rms/mean of
the --bins-bin axial profile, averaged over --seeds initial states, for the helical layer
without modulation, the row lattice, and the Poisson expectation of N independent beads;
then the measured amplitude of a seeded mode (--amplitude) against a.

    python scripts/seeded_noise_floor.py configs/dispersion_section.yaml --seeds 12 --json
"""

import argparse
import json
import math
import sys

import numpy as np


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("config")
    p.add_argument("--seeds", type=int, default=12)
    p.add_argument("--bins", type=int, default=512)
    p.add_argument("--amplitude", type=float, default=0.1)
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    from dem_drum import analysis as an
    from dem_drum.config import load_config
    from dem_drum.dem import seeding
    from dem_drum.dem.initial import initial_state

    base = load_config(a.config, {"initial.modulation.amplitude": 0.0, "rotation.kind": "constant"})
    L = base.tube.length
    out = {"config": a.config, "length_m": L, "bins": a.bins, "seeds": a.seeds}
    for arr in ("helical", "lattice"):
        amps, arms = [], []
        for s in range(1, a.seeds + 1):
            cfg = base.replace(**{"initial.arrangement": arr, "initial.seed": s})
            z = initial_state(cfg)["position"][:, 2]
            prof = an.axial_profile(z, L, a.bins, periodic=base.tube.periodic)
            for m in (1, 2, 3):
                amps.append(an.mode_amplitude(prof, L, 2 * math.pi * m / L, relative=True))
            arms.append(an.a_rms(prof, relative=True))
        n = len(z)
        out[arr] = {"n_beads": n, "mean_abs_A": float(np.mean(amps)), "mean_abs_A_err": float(np.std(amps) / math.sqrt(len(amps))),
                    "a_rms_relative": float(np.mean(arms)), "a_rms_relative_err": float(np.std(arms) / math.sqrt(len(arms)))}
    n_s = seeding.helical_capacity(base.replace(**{"initial.arrangement": "helical"}))
    fl = seeding.mode_noise_floor(n, n_s)
    out["helical"].update(n_sites=n_s, predicted_mean_abs_A=fl["mean_abs"], p0=fl["p0"],
                          predicted_a_rms_relative=math.sqrt((1 - fl["p0"]) * a.bins / n))
    out["poisson"] = {"mean_abs_A": fl["poisson_mean_abs"], "a_rms_relative": an.poisson_a_rms(n, a.bins, relative=True)}
    seeded, comp = [], []
    for s in range(1, a.seeds + 1):
        cfg = base.replace(**{"initial.arrangement": "helical", "initial.seed": s,
                              "initial.modulation.amplitude": a.amplitude, "initial.modulation.mode": 1})
        z = initial_state(cfg)["position"][:, 2]
        prof = an.axial_profile(z, L, a.bins, periodic=base.tube.periodic)
        seeded.append(an.mode_amplitude(prof, L, 2 * math.pi / L, relative=True))
        comp.append(2 * np.mean(np.exp(-2j * math.pi * z / L)))  # unbinned complex amplitude
    comp = np.array(comp)
    out["seeded_mode1"] = {"a": a.amplitude, "mean": float(np.mean(seeded)), "std": float(np.std(seeded, ddof=1)),
                           "std_re": float(np.std(comp.real, ddof=1)), "std_im": float(np.std(comp.imag, ddof=1)),
                           "predicted_std": fl["component"]}
    if a.json:
        json.dump(out, sys.stdout, indent=1)
        print()
    else:
        for k, v in out.items():
            print(k, v)
    return 0


if __name__ == "__main__":
    sys.exit(main())
