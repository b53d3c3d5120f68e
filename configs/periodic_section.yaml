# A periodic section of the seed's tube one pattern wavelength long: 2 pi / q_low with the seed's
# q_low = 1.49 cm^-1 gives 42.2 mm (~3.4e4 beads at 85 % of close packing on the wall).  Quenched
# from the 4.0 Hz monolayer to 3.5 Hz, below the seed's f_c = 3.641 Hz, where the q_low mode grows.
# A GPU-sized run (~5e9 particle-steps per simulated second):
#   dem-drum run configs/periodic_section.yaml --arch gpu -o out/section.h5
tube:
  radius: 0.011865
  length: 0.0422
  periodic: true
  roughness: 1.0e-6
bead:
  radius: 145.0e-6
  density: 2450.0
fluid:
  density: 998.2
  viscosity: 1.0016e-3
rotation:
  kind: quench
  frequency: 4.0
  final_frequency: 3.5
  quench_time: 1.0
initial:
  kind: monolayer
  packing_fraction: 0.85
  seed: 1
time:
  duration: 60.0
output:
  cadence: 0.04
  snapshot_cadence: 1.0
  checkpoint_cadence: 10.0
  bins: 512
