# Small scene for the seed's quasi-static sweep (dem-drum sweep): a 6 mm periodic section of
# the seed's tube with 300 beads on the wall (a sparse monolayer: ~5 % of the 85 %-packing count),
# seed physics otherwise (Stokes drag with Brenner's factor against the rigidly rotating water,
# centrifugal buoyancy, wet contacts).  It checks the machinery in seconds-to-a-minute of CPU;
# it is far too small and too short for rings (the seed's ring spacing is 4.2 cm, 7x this tube).
#   dem-drum sweep configs/sweep_small.yaml --from 2.4 --to 4.0 --step 0.4 --wait 0.3 \
#       --average 0.1 -o out/sweep_small
tube:
  radius: 0.011865
  length: 0.006
  periodic: true
  roughness: 1.0e-6
bead:
  radius: 145.0e-6
  density: 2450.0
fluid:
  density: 998.2
  viscosity: 1.0016e-3
rotation:
  kind: steps              # replaced by dem-drum sweep with the sweep's [f, wait] list
  steps: [[4.0, 0.3]]
initial:
  kind: monolayer
  n_beads: 300
  seed: 1
time:
  duration: 0.3            # replaced by the sweep's total duration
output:
  cadence: 0.01            # 10 rows in the seed's 0.8 s (here: per 0.1 s average)
  snapshot_cadence: 0.05
  checkpoint_cadence: 10.0
  bins: 24                 # 0.25 mm bins (bead diameter 0.29 mm)
