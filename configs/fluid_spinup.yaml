# Spin-up of a periodic tube section (no beads): the wall's frequency steps at t = 0 from
# rotation.frequency to rotation.final_frequency; compared with the exact Bessel series.
# scripts/fluid_validation.py spinup configs/fluid_spinup.yaml --json
tube:
  radius: 0.011865
  length: 0.0422
  periodic: true
fluid:
  density: 998.2
  viscosity: 1.0016e-3
  model: navier_stokes
  grid:
    nr: 32          # first spacing 14.7 um at R = 11.865 mm
    ntheta: 8       # the flow is axisymmetric: the mean mode carries it
    nz: 4
    dt: auto
rotation:
  kind: quench
  frequency: 3.5
  final_frequency: 4.0
time:
  duration: 2.0     # [s]; the spin-up time R^2/(j1^2 nu) is 9.6 s
