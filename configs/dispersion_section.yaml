# Seeded growth-rate runs (dem-drum dispersion) on one ring wavelength of the seed's tube: a
# periodic section 42.2 mm long (2 pi / q_low with the seed's q_low = 1.49 cm^-1), so that
# q_low is mode 1 (q = 148.9 1/m), 36,264 beads on the wall at 85 % of close packing.  The wall
# layer is the randomly oriented helical lattice (no barcode of lattice rows in the 512-bin
# profile) with its axial density modulated by 1 + 0.1 cos(q z); dem-drum dispersion sets the
# mode, the constant rotation frequency and the fluid model of each run.
#   dem-drum dispersion configs/dispersion_section.yaml --f 3.3 3.9 --q 1 --duration 4 -o out/disp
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
  model: rigid             # replaced per run by --fluid
rotation:
  kind: constant
  frequency: 3.5           # replaced per run by --f
initial:
  kind: monolayer
  packing_fraction: 0.85
  arrangement: helical
  modulation:
    amplitude: 0.1
    mode: 1                # replaced per run by --q
    phase: 0.0
  seed: 1
  co_rotating: true
time:
  duration: 4.0            # replaced by --duration
output:
  cadence: 0.02            # one mode amplitude every 20 ms
  snapshot_cadence: 1.0
  checkpoint_cadence: 0.5
  bins: 512
