"""The reference of every config key (``docs/config.md``), rendered from the config dataclasses.

The keys, their types and defaults come from walking :class:`dem_drum.config.Config`'s
dataclass fields (a nested section gives dotted keys, ``tube.radius``); the unit and meaning
of each key come from :data:`KEYS` below.  ``tests/test_config_reference.py`` fails when a
field has no entry here, when an entry names a key that does not exist, or when the
committed ``docs/config.md`` differs from :func:`render` — so the reference cannot drift
from the code.  Regenerate it with::

    python -m dem_drum.config_reference --write      # or: ... > docs/config.md

A new config key therefore needs one line in :data:`KEYS` (unit, meaning) and a rerun of
the command above.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any, Iterator, NamedTuple

from .config import Config

__all__ = ["KEYS", "SECTIONS", "ConfigKey", "config_keys", "format_default", "render", "main"]

#: where ``--write`` puts the rendered reference (relative to the repository root)
DOC_PATH = Path(__file__).resolve().parents[1] / "docs" / "config.md"

#: one sentence per section (the dotted prefix; "" = top-level keys)
SECTIONS: dict[str, str] = {
    "": "Top-level keys.",
    "tube": "The tube: a horizontal cylinder, axis z, rotating about +z.",
    "bead": "The glass beads.",
    "fluid": "The fluid filling the tube completely (water).",
    "fluid.grid": "Grid and time step of the Navier–Stokes fluid (`fluid.model: navier_stokes`; docs/fluid.md).",
    "fluid.coupling": "Two-way coupling of the beads to the Navier–Stokes fluid (docs/fluid.md, Coupling).",
    "single_particle": "The seed's single-particle model (`dem-drum single-particle`): the d_max(f) scan, the root "
                       "solve for f_c and the integrator.  Not used by the DEM.",
    "contact": "Contact law for bead–bead and bead–wall (and end-plug) contacts (docs/dem.md, Contacts).",
    "forces": "Which terms a DEM run is composed of; the defaults are the seed's model (eqs. 4–8).",
    "rotation": "The rotation schedule f(t) of the tube (docs/running.md, Rotation schedules).",
    "initial": "The DEM's initial state (docs/running.md, Initial states).",
    "initial.modulation": "A seeded axial mode of the initial bead density (docs/dispersion.md).",
    "time": "Time stepping of the DEM (dem_drum.dem.timestep).",
    "neighbor": "Neighbour search: cell grid and Verlet list.",
    "output": "What a DEM run writes and how often (simulated seconds; schema: docs/hdf5_schema.md).",
}

#: dotted key → (unit, meaning).  Unit "–": dimensionless; "": not a quantity (a switch, a name).
KEYS: dict[str, tuple[str, str]] = {
    # top level
    "gravity": ("m/s²", "|g|; gravity points along −y."),
    "precision": ("", "`f64` or `f32` (f32: Taichi engine only)."),
    "engine": ("", "DEM backend: `numba` (CPU, float64, the fast path), `taichi` (CPU or CUDA, f32/f64) or "
                   "`auto`: numba for `--arch cpu` with f64, else taichi."),
    # tube
    "tube.radius": ("m", "Inner radius R (the seed's bore: 23.73 mm)."),
    "tube.length": ("m", "Length L between the end plugs, or the axial period when `tube.periodic`."),
    "tube.roughness": ("m", "Wall roughness δ: a bead on the wall sits at R̃ = R − r − δ, and δ floors the gap "
                            "in Brenner's factor (seed: 1 µm)."),
    "tube.periodic": ("", "true: periodic along z (no end plugs); false: closed by plugs at z = 0 and z = L "
                          "that turn with the tube."),
    # bead
    "bead.radius": ("m", "Mean bead radius r (seed: diameters 280–300 µm)."),
    "bead.density": ("kg/m³", "Bead density ρ_p (glass)."),
    "bead.radius_min": ("m", "Smallest radius of the batch (null: `bead.radius`): the uncertainty of f_c in the "
                             "single-particle model, the lower end of a polydisperse pack."),
    "bead.radius_max": ("m", "Largest radius of the batch (null: `bead.radius`), as `bead.radius_min`."),
    "bead.polydisperse": ("", "true: DEM radii uniform in [radius_min, radius_max] (lattices built for the "
                              "largest); false: every bead has `bead.radius`."),
    # fluid
    "fluid.density": ("kg/m³", "Fluid density ρ_f (buoyancy, centrifugal buoyancy, added mass)."),
    "fluid.viscosity": ("Pa·s", "Dynamic viscosity η (Stokes drag 6πηr, Brenner's factor)."),
    "fluid.model": ("", "Motion of the fluid: `rigid` — rigid-body rotation with the tube (the seed's "
                        "assumption); `navier_stokes` — incompressible Navier–Stokes in the tube's frame, "
                        "two-way coupled to the beads (periodic sections)."),
    "fluid.spinup_time": ("s", "0: the fluid follows the tube's frequency at once; > 0: its angular velocity "
                               "relaxes towards the wall's with this time constant (a long tube: "
                               "R²/(j₁²ν) ≈ 9.6 s)."),
    "fluid.viscosity_range": ("Pa·s", "[min, max] bracketing `fluid.viscosity` (temperature range) for the "
                                      "uncertainty of f_c; null: none."),
    "fluid.initial_water": ("", "A coupled run's checkpoint (same periodic section and grid) whose water a fresh "
                                "run starts in, turned to keep its place relative to gravity; null: water at "
                                "rest relative to the wall. Resumed and branched runs, and rigid water, ignore it."),
    "fluid.initial_water_axial": ("", "`mean` (default): only the checkpoint water's axially uniform part "
                                      "(k = 0), without the imprint of its beads' pattern; `all`: every mode."),
    "fluid.grid.nr": ("", "Chebyshev nodes in (0, R], the last on the wall (clustered there: the boundary layer "
                          "√(ν/Ω) ≈ 0.21 mm holds several)."),
    "fluid.grid.ntheta": ("", "Fourier points in θ (2/3 of the modes kept)."),
    "fluid.grid.nz": ("", "Fourier points along the periodic axis (2/3 of the modes kept); in the closed tube the "
                          "axial spacings over the water between the end plugs."),
    "fluid.grid.plug_cells": ("", "Closed tube only: axial spacings of the solid slab that closes the solver's "
                                  "periodic domain; its faces are the two no-slip end walls."),
    "fluid.grid.plug_forcing": ("", "Closed tube only: `implicit` holds the end walls at rest exactly inside every "
                                    "substep (a face force from the solve's face-to-face response); `direct` masks "
                                    "the faces and the slab after each step (first-order splitting, Ekman layers "
                                    "too strong)."),
    "fluid.grid.dt": ("s", "The fluid's time step, or `auto`: cfl × the stable limit of the explicit Coriolis + "
                           "advection terms."),
    "fluid.grid.cfl": ("", "Fraction of the stable step that `dt: auto` takes (0, 1]."),
    "fluid.grid.velocity_scale": ("m/s", "Relative flow speed assumed by `dt: auto`; 0: estimated from the "
                                         "rotation schedule."),
    "fluid.grid.axis_filter": ("", "Drop the advective term's azimuthal modes finer in arc than a quarter of the "
                                   "wall's resolution (m > 4M r/R, only inside r < R/4), so that the axis does not "
                                   "limit the step."),
    "fluid.grid.advection_precision": ("", "`f32` or `f64`: the precision in which the advective term u × ω is "
                                           "formed on the grid (state, linear terms and solve stay double); "
                                           "f32 makes the water's step about 1.25× cheaper and changes the field "
                                           "by ~1e-7 of itself per step, far below the step's own error "
                                           "(docs/fluid.md §2, docs/performance.md §0.17)."),
    "fluid.grid.backend": ("", "`numpy`: numpy, scipy.fft and numba on the CPU; `torch`: the same scheme on PyTorch "
                               "tensors (needs PyTorch), on `fluid.grid.device`; the two agree to round-off."),
    "fluid.grid.device": ("", "Where the `torch` backend runs: `cpu`, `cuda` or `cuda:N`."),
    "fluid.coupling.kernel_width": ("m", "Width σ of the Gaussian transfer kernel along the wall (θ arc and z), "
                                         "cut at 3σ."),
    "fluid.coupling.kernel_width_radial": ("m", "Width across the wall (null: `kernel_width`); smaller than the "
                                                "boundary layer lets a bead on the wall sample the layer."),
    "fluid.coupling.substeps": ("", "DEM steps per fluid step, or `auto`: as many as fit in the fluid's step."),
    "fluid.coupling.wall_lubrication": ("", "Where the drag that Brenner's factor adds goes: `wall` (the film between "
                                            "bead and wall; the water gets the Stokes share 1/λ) or `fluid` (all of it)."),
    "fluid.coupling.self_correction": ("", "`stokes`: remove from the velocity a bead sees the steady-Stokes "
                                           "disturbance of its own smeared force, F/(6πη σ_e √π) (for steady settling "
                                           "in the bulk); `none` (default): keep it (docs/fluid.md §9)."),
    "fluid.coupling.hindered_settling": ("", "`richardson_zaki`: the Stokes part of each bead's drag times "
                                             "(1 − φ)^−n, φ the kernel-smoothed volume fraction at the bead (capped "
                                             "at 0.6), so that a homogeneous suspension settles at U_t(1 − φ)^n; "
                                             "`none` (default): the single-bead drag (docs/fluid.md §10)."),
    "fluid.coupling.hindered_exponent": ("", "Richardson–Zaki's n; null: Garside & Al-Dibouni's n(Re_t) at the "
                                             "single bead's terminal Reynolds number with the run's drag law."),
    "fluid.coupling.step_rule": ("", "How the fluid step follows the water: `target` retunes it to `step_target` "
                                     "of the explicit terms' stability limit when it leaves 2/3–4/3 of that; "
                                     "`doubling` halves it above 0.6 and doubles it below 0.2. May change on resume."),
    "fluid.coupling.step_target": ("–", "The `target` rule's q*: the fraction of the explicit terms' stability "
                                        "limit it retunes to (band 2q*/3 … 4q*/3; 0.7 default, at most 0.75). "
                                        "A step whose field fails the check is taken in shorter pieces. May "
                                        "change on resume."),
    # single particle
    "single_particle.f_min": ("Hz", "Lowest frequency of the d_max(f) scan that brackets f_c."),
    "single_particle.f_max": ("Hz", "Highest frequency of the scan."),
    "single_particle.n_frequencies": ("–", "Frequencies in the scan (3 … 100000)."),
    "single_particle.method": ("", "Flight integrator: `auto` (dopri5, or etd4 when the bead is overdamped far "
                                   "from the wall), `dopri5`, `etd4`, or scipy's `radau`, `bdf`, `lsoda`, "
                                   "`dop853`, `rk45`."),
    "single_particle.rtol": ("–", "Local error tolerance relative to the gap and the Stokes velocity (< 1e-2)."),
    "single_particle.plot_frequencies": ("Hz", "Frequencies of the trajectories drawn in Fig. 6a."),
    "single_particle.max_time": ("s", "Longest flight integrated."),
    # contact
    "contact.model": ("", "`hooke`: linear spring–dashpot with tangential history and Coulomb limit (LAMMPS "
                          "`gran/hooke/history`); `hooke_clamped`: the same with the normal force clamped at "
                          "zero (never attractive; Schwager & Pöschel 2007), γ_n recalibrated to rebound with "
                          "e; `hertz`: Hertz–Mindlin."),
    "contact.stiffness": ("N/m", "Normal stiffness k_n of the Hooke law (soft: sets the contact time t_c)."),
    "contact.tangential_ratio": ("–", "k_t / k_n (2/7)."),
    "contact.tangential_damping_ratio": ("–", "γ_t / γ_n."),
    "contact.restitution": ("–", "Normal coefficient of restitution e in (0, 1]; 0.1 models wet impacts at "
                                 "St ≈ 3 (Joseph et al. 2001; Gondret et al. 2002)."),
    "contact.friction": ("–", "Coulomb friction coefficient μ between beads."),
    "contact.wall_friction": ("–", "Coulomb friction coefficient between a bead and the wall or a plug."),
    "contact.youngs_modulus": ("Pa", "Young's modulus E of the Hertz law (glass)."),
    "contact.poisson_ratio": ("–", "Poisson ratio ν of the Hertz law, in (−1, 0.5)."),
    "contact.lammps_wall_damping": ("", "true: bead–wall damping as LAMMPS' `fix wall/gran` (the pair's γ_n per "
                                        "unit mass); false: wall impacts rebound with e too."),
    "contact.half_step_damping": ("", "true: dashpots use the half-step velocity as LAMMPS does (first order: "
                                      "e = 0.1 comes out 0.088 at t_c/20); false: the predicted end-of-step "
                                      "velocity (second order)."),
    "contact.wall_tangential_spring": ("", "false: wall/plug friction without the history spring, as LAMMPS "
                                           "2025's granular walls act (benchmark comparison only)."),
    # forces
    "forces.contacts": ("", "Bead–bead and bead–wall contacts."),
    "forces.gravity": ("", "Gravity less buoyancy, (ρ_p − ρ_f) V g along −y (seed eq. 4)."),
    "forces.drag": ("", "Stokes drag 6πηr (v_f − v) against the fluid (seed eq. 5)."),
    "forces.brenner": ("", "Brenner's wall factor λ(gap) on the drag (seed eqs. 6–7)."),
    "forces.brenner_table": ("", "numba engine: λ (and, beads of one radius, the drag kick's 1 − e^{−hc/m}) from a cubic table in r/gap, relative error ≤ 2e-9, 2.5× faster drag set-up; false: the closed form. Taichi always evaluates the closed form."),
    "forces.centrifugal_buoyancy": ("", "Centrifugal buoyancy −ρ_f V ω_f² x_⊥ (seed eq. 8)."),
    "forces.schiller_naumann": ("", "Schiller–Naumann correction 1 + 0.15 Re^0.687 of the drag."),
    "forces.added_mass": ("", "Added mass ½ρ_f V of the bead (with the fluid's acceleration)."),
    # rotation
    "rotation.kind": ("", "`constant` (f = frequency), `steps` (the [f, duration] list `rotation.steps`) or "
                          "`quench` (frequency until quench_time, then final_frequency)."),
    "rotation.frequency": ("Hz", "The frequency (`constant`), the frequency before the quench (`quench`)."),
    "rotation.final_frequency": ("Hz", "The frequency after the quench (`quench`)."),
    "rotation.quench_time": ("s", "When the quench starts (`quench`)."),
    "rotation.steps": ("Hz, s", "List of [frequency, duration] pairs (`steps`): the seed's quasi-static sweep."),
    "rotation.max_angular_acceleration": ("s⁻²", "Largest |dω/dt|: frequency changes are ramps at this rate "
                                                 "(the seed's motor: 1047 s⁻²)."),
    # initial
    "initial.kind": ("", "`monolayer` (beads on the wall, the seed's 4 Hz state), `suspension` (random in the "
                         "bulk), `bed` (dense pack at the bottom) or `file` (positions from `initial.file`)."),
    "initial.n_beads": ("–", "Number of beads; 0: from `initial.volume_fraction` (suspension, bed) or "
                             "`initial.packing_fraction` (monolayer)."),
    "initial.volume_fraction": ("–", "Beads' share of the tube volume when `n_beads` is 0 (seed: 2.5 %), "
                                     "below random close packing 0.64."),
    "initial.packing_fraction": ("–", "Monolayer density as a fraction of hexagonal close packing on the wall."),
    "initial.seed": ("–", "Random seed of the initial state (reproducible)."),
    "initial.file": ("", "`.npz` with `positions` (N, 3) [m] and optionally `radius` or `diameter` [m] "
                         "(`initial.kind: file`)."),
    "initial.co_rotating": ("", "true: beads start in rigid co-rotation with the tube (v = ω₀ ẑ × x, spin ω₀ ẑ); "
                                "false: at rest."),
    "initial.arrangement": ("", "Monolayer only: `lattice` (rows around the circumference) or `helical` (a randomly "
                                "oriented wall lattice whose sites all lie at different z, with random vacancies and "
                                "jitter: no barcode in the axial profile)."),
    "initial.modulation.amplitude": ("–", "a of the seeded axial density 1 + a·cos(qz + φ), in [0, 1); 0: off "
                                          "(needs `arrangement: helical`)."),
    "initial.modulation.mode": ("–", "q as the integer mode n ≥ 1, q = 2πn/L (or give `wavenumber`)."),
    "initial.modulation.wavenumber": ("1/m", "q directly; on a periodic section one of the allowed 2πn/L."),
    "initial.modulation.phase": ("rad", "φ of the seeded mode."),
    # time
    "time.dt": ("s", "Time step; `auto`: `time.safety`·t_c (t_c the stiffest contact's duration); a number is "
                     "used as given but refused above the stable limit."),
    "time.safety": ("–", "dt / t_c for `dt: auto`, in (0, 0.2]; the error falls as dt² (docs/dem.md)."),
    "time.duration": ("s", "Simulated time of the run."),
    "time.impact_velocity": ("m/s", "Largest expected impact speed for the Hertz time-step rule; 0: the largest "
                                    "of the Stokes settling speed, the wall speed at the schedule's highest f "
                                    "and 0.1 m/s."),
    # neighbor
    "neighbor.skin": ("bead diameters", "Verlet skin; the list is rebuilt when a bead has moved more than half "
                                        "of it."),
    "neighbor.max_neighbors": ("–", "Initial neighbour slots per bead (≥ 4; grown when needed, never truncated)."),
    "neighbor.sort_every": ("–", "List rebuilds between spatial re-sorts of the bead arrays."),
    "neighbor.list": ("", "Taichi engine: `full` (every pair in both rows, bit-reproducible) or `half` (each pair "
                          "once, atomic adds: not bit-reproducible); the numba engine always uses its "
                          "bit-reproducible half list."),
    # output
    "output.cadence": ("s", "Time-series rows (axial profile, observables) every this much simulated time."),
    "output.snapshot_cadence": ("s", "Bead snapshots (positions, velocities) every this much simulated time."),
    "output.checkpoint_cadence": ("s", "Checkpoints (exact resume) every this much simulated time."),
    "output.bins": ("–", "Bins of the axial profile (the seed's camera strip: 512)."),
}


class ConfigKey(NamedTuple):
    """One leaf of the config: dotted ``key``, the annotated ``type`` (as written in
    dem_drum/config.py) and its ``default``."""

    key: str
    type: str
    default: Any


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        return f.default_factory()  # type: ignore[misc]
    raise TypeError(f"config field {f.name} has no default")


def config_keys(cls=Config, prefix: str = "") -> Iterator[ConfigKey]:
    """Every leaf key of the config dataclass ``cls`` in declaration order; a field whose
    default is a dataclass (a section) is walked into, its keys prefixed ``section.``."""
    for f in dataclasses.fields(cls):
        d = _default(f)
        key = prefix + f.name
        if dataclasses.is_dataclass(d):
            yield from config_keys(type(d), key + ".")
        else:
            yield ConfigKey(key, f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type)), d)


def format_default(v: Any) -> str:
    """A default as it would be written in the YAML config."""
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(format_default(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _section(key: str) -> str:
    return key.rsplit(".", 1)[0] if "." in key else ""


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def render() -> str:
    """The markdown reference: one table per section (key, unit, default, type, meaning).
    Raises KeyError naming a key that has no entry in :data:`KEYS`."""
    keys = list(config_keys())
    missing = [k.key for k in keys if k.key not in KEYS]
    if missing:
        raise KeyError(f"config keys without an entry in dem_drum.config_reference.KEYS: {', '.join(missing)}")
    order: list[str] = []
    for k in keys:
        s = _section(k.key)
        if s not in order:
            order.append(s)
    order.sort(key=lambda s: (s != "", 0))  # top-level keys first, then the sections as declared
    lines = [
        "# Config reference",
        "",
        "Every key of a dem_drum YAML config, with its unit, default and meaning (SI units).  A config",
        "file sets any subset; `--set dotted.key=value` overrides one from the command line.  Unknown keys,",
        "wrong types and unphysical values are refused with one line naming the dotted key (exit status 2).",
        "",
        "Generated from the config dataclasses (`dem_drum/config.py`) and the table in",
        "`dem_drum/config_reference.py` by `python -m dem_drum.config_reference --write`; a test checks",
        "that this file is up to date.  Unit `–`: dimensionless.",
        "",
    ]
    for s in order:
        lines.append(f"## {'`' + s + '`' if s else 'Top level'}")
        lines.append("")
        lines.append(SECTIONS.get(s, ""))
        lines.append("")
        lines.append("| key | unit | default | type | meaning |")
        lines.append("|---|---|---|---|---|")
        for k in keys:
            if _section(k.key) != s:
                continue
            unit, text = KEYS[k.key]
            lines.append(f"| `{k.key}` | {_cell(unit)} | `{_cell(format_default(k.default))}` | {_cell(k.type)} | "
                         f"{_cell(text)} |")
        lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    """Print the reference (default), ``--write`` it to docs/config.md, or ``--check`` that
    the file is up to date (exit status 1 if not)."""
    ap = argparse.ArgumentParser(prog="python -m dem_drum.config_reference", description=__doc__.splitlines()[0])
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--write", action="store_true", help=f"write {DOC_PATH.parent.name}/{DOC_PATH.name}")
    g.add_argument("--check", action="store_true", help="exit 1 when docs/config.md differs from the rendering")
    args = ap.parse_args(argv)
    try:
        text = render()
    except KeyError as e:
        print(f"config_reference: error: {e.args[0]}", file=sys.stderr)
        return 1
    if args.write:
        DOC_PATH.write_text(text, encoding="utf-8")
        print(f"wrote {DOC_PATH.parent.name}/{DOC_PATH.name}")
        return 0
    if args.check:
        ok = DOC_PATH.is_file() and DOC_PATH.read_text(encoding="utf-8") == text
        if not ok:
            print("config_reference: docs/config.md is out of date: run python -m dem_drum.config_reference --write",
                  file=sys.stderr)
        return 0 if ok else 1
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
