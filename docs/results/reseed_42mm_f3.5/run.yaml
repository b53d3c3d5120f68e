tube:
  radius: 0.011865
  length: 0.0422
  roughness: 1.0e-06
  periodic: true
bead:
  radius: 0.000145
  density: 2450.0
  radius_min: null
  radius_max: null
  polydisperse: false
fluid:
  density: 998.2
  viscosity: 0.0010016
  model: navier_stokes
  spinup_time: 0.0
  viscosity_range: null
  grid:
    nr: 56
    ntheta: 96
    nz: 64
    plug_cells: 8
    plug_forcing: implicit
    dt: auto
    cfl: 0.2
    velocity_scale: 0.0
    axis_filter: true
    advection_precision: f32
    backend: numpy
    device: cpu
  coupling:
    kernel_width: 0.001
    kernel_width_radial: 0.00015
    substeps: auto
    self_correction: none
    wall_lubrication: wall
    hindered_settling: none
    hindered_exponent: null
    step_rule: target
    step_target: 0.7
  initial_water: null
  initial_water_axial: mean
gravity: 9.81
single_particle:
  f_min: 2.0
  f_max: 5.0
  n_frequencies: 61
  method: auto
  rtol: 1.0e-08
  plot_frequencies:
  - 3.0
  - 3.642
  - 4.5
  max_time: 5.0
contact:
  model: hooke
  stiffness: 3.0
  tangential_ratio: 0.2857142857142857
  tangential_damping_ratio: 0.5
  restitution: 0.1
  friction: 0.5
  wall_friction: 0.5
  youngs_modulus: 63000000000.0
  poisson_ratio: 0.22
  lammps_wall_damping: false
  half_step_damping: false
  wall_tangential_spring: true
forces:
  contacts: true
  gravity: true
  drag: true
  brenner: true
  brenner_table: true
  centrifugal_buoyancy: true
  schiller_naumann: false
  added_mass: false
rotation:
  kind: constant
  frequency: 3.5
  final_frequency: 3.5
  quench_time: 0.0
  steps: []
  max_angular_acceleration: 1047.0
initial:
  kind: monolayer
  n_beads: 0
  volume_fraction: 0.025
  packing_fraction: 0.85
  seed: 1
  file: null
  co_rotating: true
  arrangement: helical
  modulation:
    amplitude: 0.0
    mode: 1
    wavenumber: null
    phase: 0.0
time:
  dt: auto
  safety: 0.05
  duration: 15.0
  impact_velocity: 0.0
neighbor:
  skin: 0.3
  max_neighbors: 16
  sort_every: 20
  list: full
output:
  cadence: 0.02
  snapshot_cadence: 0.5
  checkpoint_cadence: 1.0
  bins: 512
precision: f64
engine: auto
