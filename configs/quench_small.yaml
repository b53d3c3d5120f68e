# Small scene for the seed's quench experiment (dem-drum quench): a 6 mm periodic section of
# the seed's tube with 300 beads on the wall, rotating at 4.0 Hz (homogeneous in the seed) and
# quenched at quench_time to each final frequency.  Seed physics otherwise.  Checks the
# machinery (Dask runs, growth fits, f_c) in about a minute of CPU per run; no rings can form
# in a tube 7x shorter than the seed's ring spacing.
#   dem-drum quench configs/quench_small.yaml --from 4.0 --to 3.4 3.5 3.6 \
#       --duration 0.5 --workers 2 -o out/quench_small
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
  kind: quench
  frequency: 4.0
  final_frequency: 3.5     # replaced per run by dem-drum quench --to
  quench_time: 0.05
initial:
  kind: monolayer
  n_beads: 300
  seed: 1
time:
  duration: 0.5            # quench_time + --duration when given
output:
  cadence: 0.01
  snapshot_cadence: 0.1
  checkpoint_cadence: 10.0
  bins: 24
