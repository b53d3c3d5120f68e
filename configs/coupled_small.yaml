# The quick-start section with water that answers the beads: a 4 mm periodic section of the seed's
# tube, wall monolayer at 85 % of close packing (~3,400 beads), quenched 4.0 -> 3.0 Hz, with the
# water solved by Navier-Stokes in the tube's frame and two-way coupled to the beads.
#   dem-drum run configs/coupled_small.yaml -o out/coupled_small.h5
tube:
  radius: 0.011865
  length: 0.004
  periodic: true
  roughness: 1.0e-6
bead:
  radius: 145.0e-6
  density: 2450.0
fluid:
  density: 998.2
  viscosity: 1.0016e-3
  model: navier_stokes
  grid:
    nr: 32              # Chebyshev: first spacing 15 um, 6 nodes within 0.21 mm of the wall
    ntheta: 64          # 1.2 mm at the wall
    nz: 8               # 0.5 mm
    dt: auto
  coupling:
    kernel_width: 1.0e-3
    substeps: auto
rotation:
  kind: quench
  frequency: 4.0
  final_frequency: 3.0
  quench_time: 0.01
initial:
  kind: monolayer
  packing_fraction: 0.85
  arrangement: helical
  seed: 1
time:
  duration: 0.4
output:
  cadence: 0.005
  snapshot_cadence: 0.04
  checkpoint_cadence: 0.2
  bins: 512
