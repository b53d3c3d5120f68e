# A tiny scene for the dispersion machinery (tests, a first try): a 6 mm periodic section with
# 400 beads on the wall (a sparse monolayer), seeded with 1 + 0.2 cos(2 pi z / L).  Seconds per
# run; far too small for rings.
#   dem-drum dispersion configs/dispersion_tiny.yaml --f 3.4 3.8 --q 1 2 --duration 0.1 -o out/disp_tiny
tube:
  radius: 0.011865
  length: 0.006
  periodic: true
  roughness: 1.0e-6
bead:
  radius: 145.0e-6
  density: 2450.0
rotation:
  kind: constant
  frequency: 3.6
initial:
  kind: monolayer
  n_beads: 400
  arrangement: helical
  modulation:
    amplitude: 0.2
    mode: 1
  seed: 1
time:
  duration: 0.1
output:
  cadence: 0.005
  snapshot_cadence: 0.1
  checkpoint_cadence: 10.0
  bins: 32
