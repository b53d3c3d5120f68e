"""Typed, validated configuration loaded from YAML.

Every section is a frozen dataclass; the loader is generic:

* unknown keys are errors (``ConfigError`` naming the dotted key and the file),
* values are checked against the annotated type (``int`` is accepted for ``float``,
  lists for tuples, nothing else is coerced: ``"1e-3"`` as a string for a float is an error),
* each section's ``validate()`` rejects unphysical values,
* ``--set dotted.key=value`` overrides (value parsed as YAML) are applied before validation.

All quantities are SI (m, kg, s, Hz, Pa s).  The resolved configuration (``to_dict``) is
written next to every output so that a result can always be traced back to its inputs.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import types
import typing
from dataclasses import dataclass, field
from typing import Any, Optional, Union

import yaml

from .errors import DemDrumError


class _Loader(yaml.SafeLoader):
    """PyYAML's SafeLoader follows YAML 1.1, which reads ``1e-9`` (no dot) as a string.
    Physicists write exponents that way, so floats follow the YAML 1.2 core schema here."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
        |\.[0-9_]+(?:[eE][-+][0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def yaml_load(text_or_stream):
    """Load YAML with the float rule above (use this for every config text)."""
    return yaml.load(text_or_stream, Loader=_Loader)

__all__ = [
    "ConfigError",
    "Tube",
    "Bead",
    "Fluid",
    "FluidGrid",
    "SingleParticle",
    "Contact",
    "Forces",
    "Rotation",
    "Initial",
    "Modulation",
    "TimeStepping",
    "Neighbor",
    "Output",
    "Config",
    "load_config",
    "config_from_dict",
    "parse_overrides",
    "dump_config",
]


class ConfigError(DemDrumError, ValueError):
    """A bad configuration value.  ``str(err)`` is a one-line message naming the key
    (dotted path) and, when known, the file."""

    exit_code = 2

    def __init__(self, key: str, message: str, source: Optional[str] = None):
        self.key = key
        self.message = message
        self.source = source
        super().__init__(self._format())

    def _format(self) -> str:
        where = f"{self.source}: " if self.source else ""
        k = f"'{self.key}'" if self.key else "config"
        return f"{where}{k}: {self.message}"

    def with_source(self, source: str) -> "ConfigError":
        return ConfigError(self.key, self.message, source)


def _require(cond: bool, key: str, message: str) -> None:
    if not cond:
        raise ConfigError(key, message)


def _positive(value: float, key: str) -> None:
    _require(math.isfinite(value) and value > 0, key, f"must be a positive finite number, got {value!r}")


def _nonneg(value: float, key: str) -> None:
    _require(math.isfinite(value) and value >= 0, key, f"must be a non-negative finite number, got {value!r}")


# --------------------------------------------------------------------------------------------
# Sections
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Tube:
    """The tube: inner radius R, length L (between the end plugs, or the axial period when
    ``periodic``), wall roughness δ (seed: the bead sits at R̃ = R − r − δ; δ floors the gap
    that enters Brenner's factor)."""

    radius: float = 0.011865
    length: float = 0.400
    roughness: float = 1.0e-6
    periodic: bool = False

    def validate(self, p: str) -> None:
        _positive(self.radius, f"{p}.radius")
        _positive(self.length, f"{p}.length")
        _positive(self.roughness, f"{p}.roughness")


@dataclass(frozen=True)
class Bead:
    """Glass beads: mean radius r, density ρ_p, and the radius range of the batch
    (seed: diameters 280–300 µm) used for uncertainty estimates and polydisperse packs."""

    radius: float = 145e-6
    density: float = 2450.0
    radius_min: Optional[float] = None
    radius_max: Optional[float] = None
    polydisperse: bool = False

    def validate(self, p: str) -> None:
        _positive(self.radius, f"{p}.radius")
        _positive(self.density, f"{p}.density")
        if self.radius_min is not None:
            _positive(self.radius_min, f"{p}.radius_min")
            _require(self.radius_min <= self.radius, f"{p}.radius_min", "must not exceed bead.radius")
        if self.radius_max is not None:
            _positive(self.radius_max, f"{p}.radius_max")
            _require(self.radius_max >= self.radius, f"{p}.radius_max", "must not be below bead.radius")


#: how the closed tube's end walls are held (``fluid.grid.plug_forcing``; dem_drum.fluid.plugs)
PLUG_FORCINGS = ("implicit", "direct")
#: the coupled water's sub-cycling step rules (dem_drum.fluid.coupled)
STEP_RULES = ("target", "doubling")
#: the target rule's q* by default and at most (fluid.coupling.step_target); at the largest its
#: band [2q*/3, 4q*/3] reaches the stability limit q = 1
DEFAULT_STEP_TARGET = 0.7
MAX_STEP_TARGET = 0.75

#: the fluid solver's array backends (dem_drum.fluid.solver, dem_drum.fluid.torchflow)
FLUID_BACKENDS = ("numpy", "torch")
#: the precisions of the water's advective term (fluid.grid.advection_precision)
ADVECTION_PRECISIONS = ("f64", "f32")


@dataclass(frozen=True)
class FluidGrid:
    """Grid and time step of the Navier–Stokes fluid (``fluid.model: navier_stokes``;
    dem_drum.fluid.solver): ``nr`` Chebyshev nodes in (0, R] (the last on the wall), ``ntheta``
    and ``nz`` Fourier points (2/3 of the modes kept), ``dt`` [s] or ``auto`` (cfl × the stable
    limit of the explicit Coriolis + advection terms at the schedule's largest rotation rate and
    the relative speed ``velocity_scale`` [m/s]; 0 = estimated from the schedule).  The default
    cfl = 0.2 keeps the third-order Runge–Kutta's own damping of an inertial wave of frequency ω,
    ω⁴Δt³/24, below 2 % of its viscous decay at the seed's parameters.  In the closed tube
    (``tube.periodic: false``; dem_drum.fluid.plugs) ``nz`` is the number of axial spacings over
    the water between the end plugs and ``plug_cells`` the spacings of the solid slab that closes
    the solver's periodic domain (the two end walls are its faces); ``plug_forcing`` how the faces
    are held at rest: ``implicit`` (exactly, inside every substep) or ``direct`` (masked after each
    step, a first-order splitting).  ``advection_precision``: ``f32`` (default) or ``f64``, the
    precision of the advective term u × ω alone (its transforms to and from the grid and the
    product; the state, the linear terms, the force and the mode solve stay in double): f32 makes
    the water's step about 1.25× cheaper and changes the field by ~10⁻⁷ of itself per step, far
    below the step's own error (docs/fluid.md §2, docs/performance.md §0.17)."""

    nr: int = 40
    ntheta: int = 96
    nz: int = 64
    plug_cells: int = 8
    plug_forcing: str = "implicit"
    dt: Union[float, str] = "auto"
    cfl: float = 0.2
    velocity_scale: float = 0.0
    axis_filter: bool = True
    advection_precision: str = "f32"
    backend: str = "numpy"
    device: str = "cpu"

    def validate(self, p: str) -> None:
        _require(self.nr >= 4, f"{p}.nr", f"must be at least 4, got {self.nr!r}")
        _require(self.ntheta >= 4, f"{p}.ntheta", f"must be at least 4, got {self.ntheta!r}")
        _require(self.nz >= 1, f"{p}.nz", f"must be at least 1, got {self.nz!r}")
        _require(self.plug_cells >= 2, f"{p}.plug_cells", f"must be at least 2, got {self.plug_cells!r}")
        _require(self.plug_forcing in PLUG_FORCINGS, f"{p}.plug_forcing",
                 f"must be one of {', '.join(PLUG_FORCINGS)}, got {self.plug_forcing!r}")
        _require(self.plug_forcing != "implicit" or self.plug_cells >= 4, f"{p}.plug_cells",
                 f"must be at least 4 with plug_forcing: implicit, got {self.plug_cells!r}")
        if isinstance(self.dt, str):
            _require(self.dt == "auto", f"{p}.dt", f"must be a positive number or 'auto', got {self.dt!r}")
        else:
            _positive(self.dt, f"{p}.dt")
        _require(math.isfinite(self.cfl) and 0 < self.cfl <= 1, f"{p}.cfl", f"must be in (0, 1], got {self.cfl!r}")
        _nonneg(self.velocity_scale, f"{p}.velocity_scale")
        _require(isinstance(self.axis_filter, bool), f"{p}.axis_filter", f"must be true or false, got {self.axis_filter!r}")
        _require(self.advection_precision in ADVECTION_PRECISIONS, f"{p}.advection_precision",
                 f"must be one of {', '.join(ADVECTION_PRECISIONS)}, got {self.advection_precision!r}")
        _require(self.backend in FLUID_BACKENDS, f"{p}.backend",
                 f"must be one of {', '.join(FLUID_BACKENDS)}, got {self.backend!r}")
        _require(re.fullmatch(r"cpu|cuda(:[0-9]+)?", self.device) is not None, f"{p}.device",
                 f"must be 'cpu', 'cuda' or 'cuda:N', got {self.device!r}")
        _require(self.backend == "torch" or self.device == "cpu", f"{p}.device",
                 f"the numpy backend runs on the cpu only, got {self.device!r} (use backend: torch)")


@dataclass(frozen=True)
class FluidCoupling:
    """The two-way coupling of the beads to the Navier–Stokes fluid (dem_drum.fluid.coupled,
    dem_drum.fluid.kernel): the transfer kernel's width along the wall (θ arc and z)
    ``kernel_width`` [m] and across it ``kernel_width_radial`` [m] (null: the same), and the DEM
    steps per fluid step ``substeps`` (``auto``: as many as fit in the fluid's own step,
    ``fluid.grid.dt``; an integer: the fluid step is that many DEM steps, which must not exceed
    the fluid's stable step).  ``self_correction``: ``stokes`` subtracts from the velocity a bead
    sees the part its own smeared force induces in steady Stokes flow, F/(6πη σ_e √π) with
    σ_e = (σ_r σ²)^{1/3} (exact for an isotropic Gaussian: Maxey & Patel, Int. J. Multiphase Flow
    27, 1603 (2001)); ``none`` (default) leaves it (a bead settling steadily in the bulk then
    goes faster by ≈ r/(σ_e √π); near the wall, where the beads are, and over the short flights
    of the ring runs the steady estimate over-corrects: docs/fluid.md §9).
    ``wall_lubrication``: what the part of the drag that Brenner's factor adds resists and where
    it goes — ``wall`` (the film between bead and wall: it resists motion relative to the wall
    and passes its impulse to the wall, the water gets the Stokes drag against its own velocity;
    dem_drum.fluid.coupled) or ``fluid`` (the seed's law against the water's velocity, all of it
    to the water: a monolayer sliding on the wall then drags the near-wall water with the film's
    resistance).
    ``hindered_settling``: ``richardson_zaki`` multiplies the Stokes part of each bead's drag by
    χ = (1 − φ)^{−n}, φ the beads' local volume fraction smoothed by the transfer kernel (capped
    at 0.6), so that a homogeneous suspension settles at Richardson & Zaki's U_t(1 − φ)^n
    (dem_drum.fluid.hindered); ``none`` (default) leaves the single-bead drag.  ``hindered_exponent``:
    n (null: Garside & Al-Dibouni's n(Re_t) at the single bead's terminal Reynolds number with
    the run's drag law, ≈ 3.7 for the seed's beads in Stokes drag).
    ``step_rule``: how the sub-cycling's fluid step follows the water (dem_drum.fluid.coupled):
    ``target`` (default) retunes it, on a ladder of factors 2^(1/4), to ``step_target`` of the
    explicit terms' stability limit whenever it leaves 2/3–4/3 of that; ``doubling`` halves it above 0.6
    and doubles it below 0.2.  ``step_target``: the target rule's q* (default 0.7, at most 0.75):
    the fraction of the stability limit it retunes to, its band [2q*/3, 4q*/3].  A fluid step
    whose field fails the stability check is taken in shorter pieces with the same force.  Both
    may change when a run resumes (the resumed run is then not bit-identical to one
    uninterrupted)."""

    kernel_width: float = 1.0e-3
    kernel_width_radial: Optional[float] = None
    substeps: Union[int, str] = "auto"
    self_correction: str = "none"
    wall_lubrication: str = "wall"
    hindered_settling: str = "none"
    hindered_exponent: Optional[float] = None
    step_rule: str = "target"
    step_target: float = DEFAULT_STEP_TARGET

    def validate(self, p: str) -> None:
        _positive(self.kernel_width, f"{p}.kernel_width")
        _require(isinstance(self.step_target, (int, float)) and math.isfinite(self.step_target)
                 and 0.0 < self.step_target <= MAX_STEP_TARGET, f"{p}.step_target",
                 f"must be in (0, {MAX_STEP_TARGET}], got {self.step_target!r}")
        _require(self.step_rule in STEP_RULES, f"{p}.step_rule",
                 f"must be one of {', '.join(STEP_RULES)}, got {self.step_rule!r}")
        if self.kernel_width_radial is not None:
            _positive(self.kernel_width_radial, f"{p}.kernel_width_radial")
        if isinstance(self.substeps, str):
            _require(self.substeps == "auto", f"{p}.substeps", f"must be a positive integer or 'auto', got "
                                                                f"{self.substeps!r}")
        else:
            _require(self.substeps >= 1, f"{p}.substeps", f"must be at least 1, got {self.substeps!r}")
        _require(self.self_correction in ("stokes", "none"), f"{p}.self_correction",
                 f"must be 'stokes' or 'none', got {self.self_correction!r}")
        _require(self.wall_lubrication in ("wall", "fluid"), f"{p}.wall_lubrication",
                 f"must be 'wall' or 'fluid', got {self.wall_lubrication!r}")
        _require(self.hindered_settling in ("none", "richardson_zaki"), f"{p}.hindered_settling",
                 f"must be 'none' or 'richardson_zaki', got {self.hindered_settling!r}")
        if self.hindered_exponent is not None:
            _require(isinstance(self.hindered_exponent, (int, float)) and math.isfinite(self.hindered_exponent)
                     and 0 < self.hindered_exponent <= 10, f"{p}.hindered_exponent",
                     f"must be a number in (0, 10] or null, got {self.hindered_exponent!r}")


@dataclass(frozen=True)
class Fluid:
    """The fluid (water): density ρ_f, dynamic viscosity η, and the model of its motion.

    ``model: rigid`` — the fluid is in rigid-body rotation with the tube at every instant
    (the seed's assumption).  When the frequency changes, a real tube spins up in
    R²/(j₁² ν) ≈ 9.6 s (infinitely long tube); ``spinup_time`` > 0 lets the fluid's angular
    velocity relax towards the wall's with that time constant instead of following it at once.
    ``viscosity_range`` (optional) is used for uncertainty estimates (temperature).
    ``model: navier_stokes`` — incompressible Navier–Stokes in the tube's frame
    (dem_drum.fluid) on the grid ``grid``, two-way coupled to the beads as ``coupling`` says
    (a periodic section, or the closed tube with no-slip end plugs: dem_drum.fluid.plugs; the
    fluid's own spin-up replaces ``spinup_time``).
    ``initial_water``: a checkpoint of a coupled run on a periodic section of the same tube and
    grid whose water a fresh run starts in (null: at rest relative to the wall), turned so that it
    keeps its place relative to gravity; ``initial_water_axial``: ``mean`` (default) keeps only its
    axially uniform part (then the checkpoint's section may have another length and n_z), ``all``
    all of it (dem_drum.fluid.initial_water).  A resumed or branched run
    takes its water from its own checkpoint; rigid water has no state and ignores it (so that a
    family of runs may put the same seed in rigid and in spun-up coupled water side by side).
    """

    density: float = 998.2
    viscosity: float = 1.0016e-3
    model: str = "rigid"
    spinup_time: float = 0.0
    viscosity_range: Optional[tuple[float, float]] = None
    grid: FluidGrid = field(default_factory=FluidGrid)
    coupling: FluidCoupling = field(default_factory=FluidCoupling)
    initial_water: Optional[str] = None
    initial_water_axial: str = "mean"

    def validate(self, p: str) -> None:
        _positive(self.density, f"{p}.density")
        _require(self.initial_water_axial in ("mean", "all"), f"{p}.initial_water_axial",
                 f"must be 'mean' or 'all', got {self.initial_water_axial!r}")
        if self.initial_water is not None:
            _require(isinstance(self.initial_water, str) and self.initial_water.strip() != "", f"{p}.initial_water",
                     f"must be a checkpoint's path or null, got {self.initial_water!r}")
        _positive(self.viscosity, f"{p}.viscosity")
        _require(self.model in ("rigid", "navier_stokes"), f"{p}.model",
                 f"unknown fluid model {self.model!r} (known: rigid, navier_stokes)")
        _nonneg(self.spinup_time, f"{p}.spinup_time")
        _require(not (self.model == "navier_stokes" and self.spinup_time > 0), f"{p}.spinup_time",
                 "must be 0 with fluid.model: navier_stokes (the fluid spins up by itself)")
        if self.viscosity_range is not None:
            _require(len(self.viscosity_range) == 2, f"{p}.viscosity_range", "must be [min, max]")
            lo, hi = self.viscosity_range
            _positive(lo, f"{p}.viscosity_range")
            _positive(hi, f"{p}.viscosity_range")
            _require(lo <= self.viscosity <= hi, f"{p}.viscosity_range", "must bracket fluid.viscosity")


@dataclass(frozen=True)
class SingleParticle:
    """The seed's single-particle model (section 'Discussion and conclusion'):
    frequency scan for d_max(f), the root solve for f_c and the integrator settings.

    ``f_min``/``f_max``/``n_frequencies``: the d_max(f) scan [Hz] that brackets f_c;
    ``method``: ``auto`` (default: ``dopri5``, the numba Dormand–Prince chosen by
    scripts/work_precision.py, or ``etd4``, the numba exponential ETDRK4, when the bead is
    overdamped even far from the wall), ``dopri5``, ``etd4`` or scipy's ``radau``, ``bdf``,
    ``lsoda``, ``dop853``, ``rk45``;
    ``rtol``: local error relative to the gap (position, clipped to [δ, r]) and Stokes velocity (slip);
    ``plot_frequencies``: the trajectories of Fig. 6a; ``max_time``: longest flight [s]."""

    f_min: float = 2.0
    f_max: float = 5.0
    n_frequencies: int = 61
    method: str = "auto"
    rtol: float = 1e-8
    plot_frequencies: tuple[float, ...] = (3.0, 3.642, 4.5)
    max_time: float = 5.0

    def validate(self, p: str) -> None:
        _nonneg(self.f_min, f"{p}.f_min")
        _positive(self.f_max, f"{p}.f_max")
        _require(self.f_max > self.f_min, f"{p}.f_max", "must exceed single_particle.f_min")
        _require(3 <= self.n_frequencies <= 100000, f"{p}.n_frequencies", "must be between 3 and 100000")
        _require(self.method in ("auto", "dopri5", "etd4", "radau", "bdf", "lsoda", "dop853", "rk45"), f"{p}.method",
                 f"unknown method {self.method!r} (known: auto, dopri5, etd4, radau, bdf, lsoda, dop853, rk45)")
        _positive(self.rtol, f"{p}.rtol")
        _require(self.rtol < 1e-2, f"{p}.rtol", "must be below 1e-2")
        _positive(self.max_time, f"{p}.max_time")
        for f in self.plot_frequencies:
            _nonneg(f, f"{p}.plot_frequencies")


#: the values of ``contact.model``
CONTACT_MODELS = ("hooke", "hooke_clamped", "hertz")


@dataclass(frozen=True)
class Contact:
    """Contact law for bead–bead and bead–wall contacts.

    ``model: hooke`` — linear spring–dashpot with tangential history spring and Coulomb limit
    (LAMMPS ``gran/hooke/history``): k_n = ``stiffness`` [N/m], k_t = ``tangential_ratio``·k_n,
    γ_n from the ``restitution`` e, γ_t = ``tangential_damping_ratio``·γ_n.
    ``model: hooke_clamped`` — the same with the normal force clamped at zero,
    F_n = max(0, k_n δ − m* γ_n δ̇) (never attractive; Schwager & Pöschel, Granular Matter 9, 465
    (2007)), γ_n recalibrated so that impacts still rebound with e (dem_drum.dem.timestep).
    ``model: hertz`` — Hertz–Mindlin with ``youngs_modulus`` E and ``poisson_ratio`` ν.
    The default restitution 0.1 models wet impacts at St ≈ 3 (< St_c ≈ 10, Joseph et al. 2001,
    Gondret et al. 2002: nearly no rebound).
    """

    model: str = "hooke"
    stiffness: float = 3.0
    tangential_ratio: float = 2.0 / 7.0
    tangential_damping_ratio: float = 0.5
    restitution: float = 0.1
    friction: float = 0.5
    wall_friction: float = 0.5
    youngs_modulus: float = 6.3e10
    poisson_ratio: float = 0.22
    #: bead–wall damping as LAMMPS' ``fix wall/gran`` with the pair's γ_n per unit mass
    #: (wall damping ratio √2·ζ); false: the wall γ_n is chosen so wall impacts rebound with e too
    lammps_wall_damping: bool = False
    #: dashpots use the half-step velocity, as LAMMPS' velocity Verlet does (first-order in the
    #: damping: e = 0.1 comes out 0.088 at dt = t_c/20); false: the velocity predicted at the
    #: end of the step, 2v_{n+1/2} − v_n (second order, e within 1 %)
    half_step_damping: bool = False
    #: false: bead–wall/plug friction is the tangential dashpot capped by Coulomb, without the
    #: history spring — how LAMMPS 2025's granular walls behave (docs/performance.md); for the
    #: benchmark comparison only
    wall_tangential_spring: bool = True

    def validate(self, p: str) -> None:
        _require(self.model in CONTACT_MODELS, f"{p}.model",
                 f"unknown contact model {self.model!r} (known: {', '.join(CONTACT_MODELS)})")
        _positive(self.stiffness, f"{p}.stiffness")
        _nonneg(self.tangential_ratio, f"{p}.tangential_ratio")
        _nonneg(self.tangential_damping_ratio, f"{p}.tangential_damping_ratio")
        _require(0 < self.restitution <= 1, f"{p}.restitution", f"must be in (0, 1], got {self.restitution!r}")
        _nonneg(self.friction, f"{p}.friction")
        _nonneg(self.wall_friction, f"{p}.wall_friction")
        _positive(self.youngs_modulus, f"{p}.youngs_modulus")
        _require(-1 < self.poisson_ratio < 0.5, f"{p}.poisson_ratio", "must be in (-1, 0.5)")


@dataclass(frozen=True)
class Forces:
    """Which terms a run is composed of (each a separate, testable term; disabled terms are
    not compiled).  Defaults reproduce the seed's model: gravity less buoyancy (eq. 4),
    Stokes drag (eq. 5) with Brenner's factor (eqs. 6–7) against the rigidly rotating fluid,
    centrifugal buoyancy (eq. 8)."""

    contacts: bool = True
    gravity: bool = True
    drag: bool = True
    brenner: bool = True
    #: Brenner's factor (and, for beads of one radius, the drag kick's factor) from a table
    #: of relative error ≤ 2e-9 in the numba engine (dem_drum.brenner.brenner_table)
    brenner_table: bool = True
    centrifugal_buoyancy: bool = True
    schiller_naumann: bool = False
    added_mass: bool = False

    def validate(self, p: str) -> None:
        pass


@dataclass(frozen=True)
class Rotation:
    """Rotation schedule f(t) of the tube.

    ``kind``:
      * ``constant`` — f = ``frequency``;
      * ``steps`` — ``steps`` is a list of [frequency_hz, duration_s]; the seed's quasi-static
        sweep is such a list;
      * ``quench`` — ``frequency`` until ``quench_time``, then ``final_frequency``.
    Changes of f are ramps limited to ``max_angular_acceleration`` (the seed's motor: 1047 s⁻²).
    """

    kind: str = "constant"
    frequency: float = 3.5
    final_frequency: float = 3.5
    quench_time: float = 0.0
    steps: tuple[tuple[float, float], ...] = ()
    max_angular_acceleration: float = 1047.0

    def validate(self, p: str) -> None:
        _require(self.kind in ("constant", "steps", "quench"), f"{p}.kind",
                 f"unknown rotation kind {self.kind!r} (known: constant, steps, quench)")
        _nonneg(self.frequency, f"{p}.frequency")
        _nonneg(self.final_frequency, f"{p}.final_frequency")
        _nonneg(self.quench_time, f"{p}.quench_time")
        _positive(self.max_angular_acceleration, f"{p}.max_angular_acceleration")
        if self.kind == "steps":
            _require(len(self.steps) > 0, f"{p}.steps", "must list at least one [frequency, duration] pair")
        for i, st in enumerate(self.steps):
            _require(len(st) == 2, f"{p}.steps[{i}]", "must be [frequency_hz, duration_s]")
            _nonneg(st[0], f"{p}.steps[{i}]")
            _positive(st[1], f"{p}.steps[{i}]")


@dataclass(frozen=True)
class Modulation:
    """A seeded axial mode of the initial bead density (``initial.modulation``): the number of
    beads per unit length is proportional to 1 + a·cos(q z + φ), the bead count and mean packing
    unchanged (``dem_drum.dem.seeding``).  ``amplitude`` a ∈ [0, 1) (0: off); q is given either
    as the integer ``mode`` n ≥ 1 (q = 2πn/L) or as the ``wavenumber`` q [1/m], which on a
    periodic section must be one of the allowed 2πn/L (to 1e-6); ``phase`` φ [rad]."""

    amplitude: float = 0.0
    mode: Optional[int] = None
    wavenumber: Optional[float] = None
    phase: float = 0.0

    @property
    def active(self) -> bool:
        return self.amplitude > 0

    def validate(self, p: str) -> None:
        _require(math.isfinite(self.amplitude) and 0 <= self.amplitude < 1, f"{p}.amplitude",
                 f"must be in [0, 1), got {self.amplitude!r}")
        _require(math.isfinite(self.phase), f"{p}.phase", "must be finite")
        if self.mode is not None:
            _require(self.mode >= 1, f"{p}.mode", f"must be an integer >= 1, got {self.mode!r}")
            _require(self.wavenumber is None, f"{p}.wavenumber", "give either mode or wavenumber, not both")
        if self.wavenumber is not None:
            _positive(self.wavenumber, f"{p}.wavenumber")
        if self.active:
            _require(self.mode is not None or self.wavenumber is not None, f"{p}.mode",
                     "a modulation with amplitude > 0 needs mode (an integer >= 1) or wavenumber [1/m]")

    def q(self, length: float) -> float:
        """The wavenumber [1/m] on an axial length ``length`` [m]."""
        if self.mode is not None:
            return 2.0 * math.pi * self.mode / length
        return float(self.wavenumber) if self.wavenumber is not None else 0.0


@dataclass(frozen=True)
class Initial:
    """Initial state of the DEM.

    ``kind``: ``monolayer`` (beads on the wall at ``packing_fraction`` of hexagonal close
    packing, the seed's state at 4 Hz), ``suspension`` (random, non-overlapping, in the bulk),
    ``bed`` (a settled-looking dense pack at the bottom), ``file`` (positions from an .npz with
    ``positions`` [and optionally ``radius``/``diameter``]).  The bead count is ``n_beads`` or,
    when that is 0, follows from ``volume_fraction`` of the tube volume.  ``seed`` makes it
    reproducible.  ``arrangement`` (monolayer only): ``lattice`` (rows around the circumference,
    the default) or ``helical`` (a randomly oriented lattice on the wall whose sites all lie at
    different z, random vacancies and jitter: no rows perpendicular to the axis, no barcode in the
    axial profile; ``dem_drum.dem.seeding``).  ``modulation``: a seeded axial density mode
    (:class:`Modulation`, needs ``arrangement: helical``).
    """

    kind: str = "monolayer"
    n_beads: int = 0
    volume_fraction: float = 0.025
    packing_fraction: float = 0.85
    seed: int = 1
    file: Optional[str] = None
    co_rotating: bool = True
    arrangement: str = "lattice"
    modulation: Modulation = field(default_factory=Modulation)

    def validate(self, p: str) -> None:
        _require(self.kind in ("monolayer", "suspension", "bed", "file"), f"{p}.kind",
                 f"unknown initial kind {self.kind!r} (known: monolayer, suspension, bed, file)")
        _require(self.n_beads >= 0, f"{p}.n_beads", "must be >= 0")
        _require(0 < self.volume_fraction < 0.64, f"{p}.volume_fraction",
                 f"must be in (0, 0.64) (random close packing), got {self.volume_fraction!r}")
        _require(0 < self.packing_fraction <= 1, f"{p}.packing_fraction",
                 f"must be in (0, 1] of hexagonal close packing, got {self.packing_fraction!r}")
        if self.kind == "file":
            _require(self.file is not None, f"{p}.file", "is required when initial.kind is 'file'")
        _require(self.arrangement in ("lattice", "helical"), f"{p}.arrangement",
                 f"unknown arrangement {self.arrangement!r} (known: lattice, helical)")
        _require(self.arrangement == "lattice" or self.kind == "monolayer", f"{p}.arrangement",
                 "'helical' is a wall monolayer: needs initial.kind: monolayer")
        if self.modulation.active:
            _require(self.kind == "monolayer", f"{p}.modulation",
                     f"a seeded modulation is built for initial.kind: monolayer, not {self.kind!r}")
            _require(self.arrangement == "helical", f"{p}.arrangement",
                     "a seeded modulation needs arrangement: helical (the lattice's rows show in the axial profile)")


@dataclass(frozen=True)
class TimeStepping:
    """Time stepping: ``dt`` = ``auto`` picks dt = ``safety``·t_c with t_c the contact
    duration of the stiffest contact (documented in dem_drum.dem.timestep); a number is used
    as given but refused when above the stable limit.  ``duration`` is the simulated time."""

    dt: Union[float, str] = "auto"
    safety: float = 0.05
    duration: float = 1.0
    #: largest expected impact speed [m/s] for the Hertz time-step rule; 0 = estimated
    #: (Stokes settling speed, wall speed at the schedule's largest f, 0.1 m/s)
    impact_velocity: float = 0.0

    def validate(self, p: str) -> None:
        if isinstance(self.dt, str):
            _require(self.dt == "auto", f"{p}.dt", f"must be a positive number or 'auto', got {self.dt!r}")
        else:
            _positive(self.dt, f"{p}.dt")
        _require(0 < self.safety <= 0.2, f"{p}.safety", f"must be in (0, 0.2], got {self.safety!r}")
        _positive(self.duration, f"{p}.duration")
        _nonneg(self.impact_velocity, f"{p}.impact_velocity")


@dataclass(frozen=True)
class Neighbor:
    """Neighbour search: Verlet list with ``skin`` (in bead diameters) rebuilt when a bead has
    moved more than half the skin; ``max_neighbors`` initial slots per bead (grown automatically
    when a bead has more neighbours, never silently truncated); ``sort_every`` rebuilds
    between spatial re-sorts of the bead arrays.  ``list``: ``full`` (default; every pair in
    both beads' rows, bit-reproducible) or ``half`` (each pair once, forces on the partner by
    atomic adds: faster, best with ``precision: f32``, NOT bit-reproducible run to run)."""

    skin: float = 0.3
    max_neighbors: int = 16
    sort_every: int = 20
    list: str = "full"

    def validate(self, p: str) -> None:
        _require(self.list in ("full", "half"), f"{p}.list", f"must be 'full' or 'half', got {self.list!r}")
        _positive(self.skin, f"{p}.skin")
        _require(self.max_neighbors >= 4, f"{p}.max_neighbors", "must be at least 4")
        _require(self.sort_every >= 1, f"{p}.sort_every", "must be at least 1")


@dataclass(frozen=True)
class Output:
    """Output cadences (simulated seconds, Dedalus' ``sim_dt``): time series every
    ``cadence``, bead snapshots every ``snapshot_cadence``, checkpoints every
    ``checkpoint_cadence``; the axial profile has ``bins`` bins (the seed's camera: 512)."""

    cadence: float = 0.01
    snapshot_cadence: float = 0.1
    checkpoint_cadence: float = 10.0
    bins: int = 512

    def validate(self, p: str) -> None:
        _positive(self.cadence, f"{p}.cadence")
        _positive(self.snapshot_cadence, f"{p}.snapshot_cadence")
        _positive(self.checkpoint_cadence, f"{p}.checkpoint_cadence")
        _require(self.bins >= 2, f"{p}.bins", "must be at least 2")


@dataclass(frozen=True)
class Config:
    """A whole scene.  ``gravity`` is |g| in m/s² (gravity points along −y; the tube axis is z)."""

    tube: Tube = field(default_factory=Tube)
    bead: Bead = field(default_factory=Bead)
    fluid: Fluid = field(default_factory=Fluid)
    gravity: float = 9.81
    single_particle: SingleParticle = field(default_factory=SingleParticle)
    contact: Contact = field(default_factory=Contact)
    forces: Forces = field(default_factory=Forces)
    rotation: Rotation = field(default_factory=Rotation)
    initial: Initial = field(default_factory=Initial)
    time: TimeStepping = field(default_factory=TimeStepping)
    neighbor: Neighbor = field(default_factory=Neighbor)
    output: Output = field(default_factory=Output)
    precision: str = "f64"
    #: DEM backend: ``numba`` (CPU, float64: half list, two-colour chunks, the fast path),
    #: ``taichi`` (CPU or CUDA, f32/f64), or ``auto``: numba for ``--arch cpu`` with f64, else taichi
    engine: str = "auto"

    def validate(self, p: str = "") -> None:
        _nonneg(self.gravity, "gravity")
        _require(self.precision in ("f32", "f64"), "precision", f"must be 'f32' or 'f64', got {self.precision!r}")
        _require(self.engine in ("auto", "taichi", "numba"), "engine",
                 f"must be 'auto', 'taichi' or 'numba', got {self.engine!r}")
        _require(not (self.engine == "numba" and self.precision != "f64"), "engine",
                 "the numba engine computes in float64 only: use precision: f64 or engine: taichi")
        # cross-section physical consistency
        R, r, d = self.tube.radius, self.bead.radius, self.tube.roughness
        _require(r < R, "bead.radius", f"must be smaller than tube.radius ({r!r} >= {R!r})")
        _require(d < R - r, "tube.roughness", f"must be smaller than tube.radius - bead.radius ({d!r} >= {R - r!r})")
        if self.bead.radius_max is not None:
            _require(self.bead.radius_max < R - d, "bead.radius_max", "must be smaller than tube.radius - tube.roughness")
        if not self.tube.periodic:
            _require(2 * r < self.tube.length, "tube.length", "must exceed the bead diameter")
            _require(self.fluid.model == "rigid" or self.fluid.grid.nz >= 3, "fluid.grid.nz",
                     f"the closed tube needs at least 3 axial spacings over the water, got {self.fluid.grid.nz!r}")
        mod = self.initial.modulation
        if mod.active and mod.wavenumber is not None and self.tube.periodic:
            L = self.tube.length
            n = mod.wavenumber * L / (2 * math.pi)
            k = max(1, int(round(n)))
            _require(abs(n - round(n)) <= 1e-6 * max(1.0, n) and round(n) >= 1, "initial.modulation.wavenumber",
                     f"{mod.wavenumber:g} 1/m does not fit the periodic length {L:g} m (q L / 2 pi = {n:.6g}; "
                     f"nearest allowed: mode {k}, q = {2 * math.pi * k / L:.6g} 1/m)")

    # convenience -------------------------------------------------------------------------
    def to_dict(self) -> dict:
        return _to_plain(self)

    def replace(self, **overrides: Any) -> "Config":
        """Return a copy with dotted-key overrides applied (and validated)."""
        return config_from_dict(_apply_overrides(self.to_dict(), overrides))


# --------------------------------------------------------------------------------------------
# Generic loader
# --------------------------------------------------------------------------------------------


def _to_plain(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj):
        return {f.name: _to_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple):
        return [_to_plain(x) for x in obj]
    return obj


def _type_name(tp: Any) -> str:
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is bool:
        return "true/false"
    if tp is str:
        return "a string"
    return getattr(tp, "__name__", str(tp))


def _convert(tp: Any, value: Any, key: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        # try non-None alternatives in order; str last so numbers win
        alts = [a for a in args if a is not type(None)]
        alts.sort(key=lambda a: a is str)
        for a in alts:
            try:
                return _convert(a, value, key)
            except ConfigError as e:
                errors.append(e.message)
        raise ConfigError(key, f"expected {' or '.join(_type_name(a) for a in alts)}, got {value!r}")
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(key, f"expected a mapping (section), got {value!r}")
        return _build(tp, value, key)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(key, f"expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{key}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            raise ConfigError(key, f"expected a list of {len(args)} items, got {value!r}")
        return tuple(_convert(a, v, f"{key}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(key, f"expected a number, got {value!r}")
        v = float(value)
        if not math.isfinite(v):
            raise ConfigError(key, f"must be finite, got {value!r}")
        return v
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ConfigError(key, f"expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(key, f"expected true/false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(key, f"expected a string, got {value!r}")
        return value
    raise ConfigError(key, f"unsupported type {tp!r}")  # pragma: no cover


def _build(cls: type, data: dict, prefix: str) -> Any:
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    kwargs = {}
    for k, v in data.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if k not in names:
            known = ", ".join(sorted(names))
            raise ConfigError(key, f"unknown key (known here: {known})")
        kwargs[k] = _convert(hints[k], v, key)
    obj = cls(**kwargs)
    if prefix:  # sections validate themselves; Config validates cross-section rules last
        obj.validate(prefix)
    return obj


def config_from_dict(data: Optional[dict], source: Optional[str] = None) -> Config:
    """Build and validate a Config from a plain mapping (as read from YAML)."""
    try:
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise ConfigError("", "the top level must be a mapping of sections")
        cfg = _build(Config, data, "")
        cfg.validate()
        return cfg
    except ConfigError as e:
        raise e.with_source(source) if source else e


def _apply_overrides(data: dict, overrides: dict) -> dict:
    import copy

    data = copy.deepcopy(data) if data else {}
    for dotted, value in overrides.items():
        parts = dotted.split(".")
        node = data
        for part in parts[:-1]:
            nxt = node.get(part)
            if nxt is None:
                nxt = node[part] = {}
            if not isinstance(nxt, dict):
                raise ConfigError(dotted, f"'{part}' is not a section")
            node = nxt
        node[parts[-1]] = value
    return data


def parse_overrides(items: Optional[list[str]]) -> dict:
    """Parse ``["a.b=1", "c=[1, 2]"]`` into ``{"a.b": 1, "c": [1, 2]}`` (values as YAML)."""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise ConfigError(item, "--set expects dotted.key=value", "--set")
        k, v = item.split("=", 1)
        k = k.strip()
        if not k:
            raise ConfigError(item, "--set expects dotted.key=value", "--set")
        try:
            out[k] = yaml_load(v) if v.strip() else None
        except yaml.YAMLError:
            raise ConfigError(k, f"value {v!r} is not valid YAML", "--set") from None
    return out


def load_config(path: Union[str, os.PathLike, None], overrides: Optional[dict] = None) -> Config:
    """Load a YAML file (or the defaults when ``path`` is None), apply dotted overrides,
    validate.  Raises ConfigError with a one-line message naming the key and the file."""
    source = str(path) if path is not None else "<defaults>"
    data: dict = {}
    if path is not None:
        if not os.path.exists(path):
            raise ConfigError("", "file not found", source)
        if os.path.isdir(path):
            raise ConfigError("", "is a directory, not a YAML file", source)
        try:
            with open(path, "r", encoding="utf-8") as fh:
                data = yaml_load(fh)
        except yaml.YAMLError as e:
            mark = getattr(e, "problem_mark", None)
            line = f" at line {mark.line + 1}" if mark is not None else ""
            raise ConfigError("", f"invalid YAML{line}", source) from None
        except (OSError, UnicodeDecodeError) as e:
            raise ConfigError("", f"cannot read: {e}", source) from None
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise ConfigError("", "the top level must be a mapping of sections", source)
    if overrides:
        try:
            data = _apply_overrides(data, overrides)
        except ConfigError as e:
            raise e.with_source(source) from None
    return config_from_dict(data, source)


def dump_config(cfg: Config) -> str:
    """The resolved configuration as YAML text."""
    return yaml.safe_dump(cfg.to_dict(), sort_keys=False)
