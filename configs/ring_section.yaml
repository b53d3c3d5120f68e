# The seed's experiment on two ring wavelengths: a periodic section 84.6 mm long (2 x 42.2 mm,
# the seed's q_low = 1.49 cm^-1 is mode 2) of the 23.73 mm tube, glass beads d = 290 um on the
# wall at 85 % of close packing (72,700 beads, as counted by dem_drum.dem.initial), the water in
# rigid rotation at 3.55 Hz — below the seed's f_c = 3.641 Hz, where its rings grow within
# minutes.  The wall layer is the randomly oriented helical lattice: no lattice rows in the
# 512-bin profile, noise at the level of the random vacancies (docs/dispersion.md).
# About 2 x the cost of configs/periodic_section.yaml (~4.4 min per simulated second on 2 cores):
#   dem-drum run configs/ring_section.yaml -o out/ring_section.h5
tube:
  radius: 0.011865
  length: 0.0846
  periodic: true
  roughness: 1.0e-6
bead:
  radius: 145.0e-6
  density: 2450.0
fluid:
  density: 998.2
  viscosity: 1.0016e-3
rotation:
  kind: constant
  frequency: 3.55
initial:
  kind: monolayer
  packing_fraction: 0.85
  arrangement: helical
  seed: 1
time:
  duration: 300.0          # the seed's 5 min per frequency step
output:
  cadence: 0.04
  snapshot_cadence: 1.0
  checkpoint_cadence: 10.0
  bins: 512
