# The seed's experiment in full (Breu, Kruelle & Rehberg): a 400 mm tube of 23.73 mm bore,
# closed by plugs, completely filled with water; 2.5 vol% glass beads (rho = 2450 kg/m^3,
# d = 280-300 um) which form a wall monolayer at ~85 % of close packing at 4 Hz
# (N = 0.85 x hexagonal capacity = 3.43e5 beads, 2.47 vol%).  The quasi-static protocol:
# from 4.0 Hz down to 2.4 Hz and back up in 0.1 Hz steps, each held for 5 minutes
# (ramps at the motor's 1047 s^-2), 33 steps = 9900 s.
# This is the target scene, not a laptop run: ~7e4 steps per simulated second (dt ~ 14 us)
# x 3.4e5 beads = 2.4e10 particle-steps per simulated second.  Use --arch gpu, or shorten it:
#   dem-drum run configs/breu2003_full.yaml --arch gpu -o out/full.h5
#   dem-drum run configs/breu2003_full.yaml --set rotation.kind=constant --set rotation.frequency=3.5 \
#       --set time.duration=10 -o out/full_3p5.h5
tube:
  radius: 0.011865
  length: 0.400
  periodic: false         # closed by plexiglass plugs
  roughness: 1.0e-6
bead:
  radius: 145.0e-6
  radius_min: 140.0e-6
  radius_max: 150.0e-6
  polydisperse: true      # 280-300 um, uniform
  density: 2450.0
fluid:
  density: 998.2
  viscosity: 1.0016e-3
  spinup_time: 0.0        # rigid rotation at every instant (the seed's assumption); ~9.6 s for a real spin-up
rotation:
  kind: steps
  max_angular_acceleration: 1047.0
  steps:                  # [frequency Hz, duration s]
    - [4.0, 300.0]
    - [3.9, 300.0]
    - [3.8, 300.0]
    - [3.7, 300.0]
    - [3.6, 300.0]
    - [3.5, 300.0]
    - [3.4, 300.0]
    - [3.3, 300.0]
    - [3.2, 300.0]
    - [3.1, 300.0]
    - [3.0, 300.0]
    - [2.9, 300.0]
    - [2.8, 300.0]
    - [2.7, 300.0]
    - [2.6, 300.0]
    - [2.5, 300.0]
    - [2.4, 300.0]
    - [2.5, 300.0]
    - [2.6, 300.0]
    - [2.7, 300.0]
    - [2.8, 300.0]
    - [2.9, 300.0]
    - [3.0, 300.0]
    - [3.1, 300.0]
    - [3.2, 300.0]
    - [3.3, 300.0]
    - [3.4, 300.0]
    - [3.5, 300.0]
    - [3.6, 300.0]
    - [3.7, 300.0]
    - [3.8, 300.0]
    - [3.9, 300.0]
    - [4.0, 300.0]
initial:
  kind: monolayer
  packing_fraction: 0.85
  seed: 1
time:
  duration: 9900.0        # the sum of the steps
output:
  cadence: 0.04           # the seed's camera averages 20 images in 0.8 s
  snapshot_cadence: 10.0
  checkpoint_cadence: 60.0
  bins: 512               # the camera's 512 pixels along the tube
