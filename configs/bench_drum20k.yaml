# Peer benchmark scene: 20,000 beads settling in a rotating, axially periodic tube
# section, the scene of ../shared/bench/in.drum_bench (LAMMPS GRANULAR) from drum20k.npz.
# Mapping to LAMMPS and the remaining differences: docs/performance.md, "The peer scene".
tube:
  radius: 0.011865            # R [m]
  length: 0.00295697913756591 # axial period [m] (7 fcc lattice constants)
  periodic: true
  roughness: 1.0e-9           # ~0: LAMMPS' region wall has no roughness (must be > 0 here)
bead:
  radius: 0.000145            # d = 0.29 mm
  density: 2450.0
fluid:
  viscosity: 1.0e-3           # Stokes drag 3*pi*eta*d, as LAMMPS' fix viscous
  density: 1.0e-3             # ~0: LAMMPS' fix gravity has no buoyancy (must be > 0 here)
gravity: 9.81
contact:
  model: hooke                # LAMMPS gran/hooke/history
  stiffness: 3.0              # k_n [N/m]
  tangential_ratio: 0.2857142857142857   # k_t = 2/7 k_n
  restitution: 0.9            # gamma_n = 2 zeta sqrt(k_n/m_eff), m_eff = m/2 (pairs)
  tangential_damping_ratio: 0.5          # gamma_t = gamma_n/2
  friction: 0.5
  wall_friction: 0.5
  lammps_wall_damping: true   # wall uses the pair gamma_n with m_eff = m, as LAMMPS' wall/gran (wall e = 0.861)
  half_step_damping: true     # dashpots on the half-step velocity, as LAMMPS (no predicted velocity)
  wall_tangential_spring: false  # wall friction = Coulomb-capped dashpot, as LAMMPS 2025's granular walls act
forces:
  contacts: true
  gravity: true
  drag: true
  brenner: false              # no wall factor, as LAMMPS
  centrifugal_buoyancy: false
  schiller_naumann: false
  added_mass: false
rotation:
  kind: constant
  frequency: 0.5              # wall omega = pi rad/s
  max_angular_acceleration: 1.0e+9  # the wall turns at omega from step 0, as LAMMPS' rotating region
initial:
  kind: file
  file: ../shared/bench/drum20k.npz
  co_rotating: false          # beads start at rest, as in LAMMPS
time:
  dt: 1.0e-5
  duration: 0.04              # 2 x 2000 steps (falling, settled)
neighbor:
  skin: 0.3                   # 8.7e-5 m: the list is exact for any skin (no physics changes); 0.3 d is
                              # this engine's best here (LAMMPS' input has 2.9e-5 m; bench_vs_lammps.py
                              # --lammps-skin 2.9e-5 8.7e-5 runs LAMMPS with both)
precision: f64
