"""A fresh run's water taken from another run's checkpoint (``fluid.initial_water``).

The question it serves: does a small seeded mode grow in water that the beads have already spun
up, as it does in water that starts in rigid rotation?  Spin-up of the coupled water takes tens
of seconds (the core's lead over the wall rises for 40 s at 3.75 Hz), longer than a seeded mode
needs to show its rate, so a new run of beads placed with a small seed is started in the water
of a long run's checkpoint.

What is taken.  The checkpoint's spectral state û(r; m, k) of u, the water's velocity relative to
rigid rotation with the wall, in the tube's frame (:mod:`dem_drum.fluid.solver`), from a
periodic section of the same tube radius, water (ν, ρ) and cross-section grid (n_r × n_θ).

* ``fluid.initial_water_axial: mean`` (default) keeps only the axially uniform part, k = 0: the
  spun-up mean flow of the long run without the axial imprint of the pattern its beads formed.
  Each Fourier mode is divergence-free and zero at the wall by itself, so the kept field is too.
  That part, û(r; m, 0) = the z-average of u's m-th azimuthal mode, does not depend on the
  section's length, so the checkpoint's section may have another length and n_z: the water of
  a 40.0 mm run starts a 42.2 mm one (at the same radial and azimuthal nodes the field is the
  same; the new run's k ≠ 0 modes start at zero).
* ``all`` keeps every mode; the length and n_z must then be equal too.

Where it is put.  The field is fixed to the beads' frame, not the tube's: its structure follows
gravity (the bed lies at the bottom in the lab).  A point at lab angle Θ lies at tube angle
θ = Θ − φ_c in the checkpoint (φ_c the wall's angle there, from its schedule) and θ′ = Θ − φ₀ in
the new run (φ₀ = its wall's angle at t = 0), so u′(θ′) = u(θ′ + φ₀ − φ_c), that is
û′_m = û_m e^{im(φ₀ − φ_c)}; the cylindrical components are unchanged by a turn about the axis.
The lab-frame water the beads feel at t = 0 is therefore the checkpoint's at its time.

Only a fresh run uses it; a resumed or branched run takes its water from its own checkpoint.
"""

from __future__ import annotations

import math
import pathlib

import numpy as np

from ..errors import InputError

__all__ = ["start_water", "turned_spectrum"]

KEY = "fluid.initial_water"


def turned_spectrum(uh: np.ndarray, m: np.ndarray, angle: float, axial: str) -> np.ndarray:
    """û_m e^{im·angle} (compact layout (3, nr, M+1, 2K+1), ``m`` the azimuthal modes (M+1,)),
    with ``axial == "mean"`` only the k = 0 column kept (the others zero)."""
    out = np.array(uh, dtype=complex)
    if axial == "mean":
        out[..., 1:] = 0.0
    a = math.fmod(float(angle), 2.0 * math.pi)
    out *= np.exp(1j * np.asarray(m, dtype=float) * a)[None, None, :, None]
    return out


def start_water(cfg, fluid, schedule) -> dict:
    """Set ``fluid`` (a :class:`~dem_drum.fluid.coupled.CoupledFluid` on a periodic section) to
    the water of the checkpoint ``cfg.fluid.initial_water`` (module docstring).  Returns the
    provenance written into the output's attributes: the file as given, its time and the turn
    applied.  Every mismatch is an InputError naming the key."""
    from ..config import config_from_dict, yaml_load
    from ..dem.io import read_checkpoint
    from ..dem.schedule import RotationSchedule

    path = pathlib.Path(cfg.fluid.initial_water)
    if not path.is_file():
        raise InputError(f"{KEY}: {path}: no such checkpoint (file not found)")
    if not cfg.tube.periodic:
        raise InputError(f"{KEY}: the water of a checkpoint starts periodic sections only (tube.periodic: true)")
    try:
        ck = read_checkpoint(path)
    except InputError as e:
        raise InputError(f"{KEY}: {e}") from None
    fst = ck["state"].get("fluid")
    if not isinstance(fst, dict) or "flow" not in fst or "plugs" in fst["flow"]:
        raise InputError(f"{KEY}: {path}: holds no water of a periodic section (a rigid-water or closed-tube run?)")
    flow = fluid.flow
    axial = cfg.fluid.initial_water_axial
    g = np.asarray(fst["flow"]["grid"], dtype=float)
    mine = flow.grid_signature()
    # (R, L, ν, ρ, nr, nθ, nz): with the mean part only, L and nz (indices 1 and 6) may differ
    same = np.ones(mine.size, dtype=bool) if axial == "all" else np.isin(np.arange(mine.size), (1, 6), invert=True)
    if g.shape != (mine.size + 1,) or not np.array_equal(g[:-1][same], mine[same]):
        what = "tube or grid" if axial == "all" else "tube radius, water or cross-section grid"
        raise InputError(f"{KEY}: {path}: its water lies on another {what} (R, L, ν, ρ, nr, nθ, nz = "
                         f"{', '.join(f'{x:.6g}' for x in g[:-1])} against {', '.join(f'{x:.6g}' for x in mine)})")
    uh = np.asarray(fst["flow"]["uh"])
    if axial == "mean":                     # the k = 0 column onto this section's axial modes
        col = uh[..., :1]
        uh = np.zeros(flow.uh.shape, dtype=complex)
        uh[..., :1] = col
    old = config_from_dict(yaml_load(ck["config_yaml"]), source=str(path))
    phi_c = float(RotationSchedule.from_config(old.rotation).angle(ck["t"]))
    phi_0 = float(schedule.angle(0.0))
    turn = math.fmod(phi_0 - phi_c, 2.0 * math.pi)
    flow.set_spectral(turned_spectrum(uh, flow.m, turn, axial), project=False)
    return {"initial_water": str(cfg.fluid.initial_water), "initial_water_t": float(ck["t"]),
            "initial_water_axial": axial, "initial_water_turn": turn}
