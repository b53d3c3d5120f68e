# The N = 1 limit: one bead on the wall of the seed's tube (a short periodic section, so no end
# plugs), rotating at 3.5 Hz.  No bead-bead contacts, so no neighbour grid is built; the bead
# still touches the rotating wall.  scripts/limit_case.py compares this with the single-particle
# model (dem-drum single-particle).
#   dem-drum run configs/limit_single_bead.yaml -o out/limit.h5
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
forces:
  contacts: false         # no bead-bead contacts: no neighbour list/grid is built (the wall stays)
rotation:
  kind: constant
  frequency: 3.5
initial:
  kind: monolayer
  n_beads: 1
  seed: 1
time:
  duration: 1.0
output:
  cadence: 0.001
  snapshot_cadence: 0.01
  checkpoint_cadence: 1.0
  bins: 512
