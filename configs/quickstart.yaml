# Quick start: a 4 mm periodic section of the seed's tube (Breu, Kruelle & Rehberg) with a wall
# monolayer at 85 % of close packing (~3,400 beads), rotating at 4.0 Hz and quenched to 3.0 Hz,
# where gravity beats the centrifugal force near the top (Omega^2 R/g = 0.43) and beads rain off
# the wall.  Seed physics otherwise (Stokes drag with Brenner's wall factor, centrifugal buoyancy,
# rigidly rotating water).  About a minute on 2 CPU cores:
#   dem-drum run configs/quickstart.yaml -o out/quickstart.h5
#   dem-drum export out/quickstart.h5          # VTU/PVD/XDMF for ParaView
tube:
  radius: 0.011865        # inner diameter 23.73 mm
  length: 0.004           # a 4 mm axial period
  periodic: true
  roughness: 1.0e-6       # delta
bead:
  radius: 145.0e-6
  density: 2450.0
fluid:
  density: 998.2
  viscosity: 1.0016e-3
rotation:
  kind: quench
  frequency: 4.0          # the monolayer state of the seed
  final_frequency: 3.0    # below the detachment threshold
  quench_time: 0.01
initial:
  kind: monolayer
  packing_fraction: 0.85  # the seed's 85 % of hexagonal close packing
  arrangement: helical    # a randomly oriented wall lattice: no rows across the axis, no barcode in the profile
  seed: 1
time:
  duration: 0.4
output:
  cadence: 0.005
  snapshot_cadence: 0.04
  checkpoint_cadence: 0.2
  bins: 512
