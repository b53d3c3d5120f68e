# Inviscid retrograde Kelvin mode m = 1, k = 2 pi / tube.length in a periodic section, left to
# oscillate and decay; frequency and decay compared with theory.
# scripts/fluid_validation.py kelvin configs/fluid_kelvin.yaml --json
tube:
  radius: 0.011865
  length: 0.0422
  periodic: true
fluid:
  density: 998.2
  viscosity: 1.0016e-3
  model: navier_stokes
  grid:
    nr: 32          # first spacing 14.7 um; 4 nodes (wall included) within sqrt(nu/Omega) = 0.21 mm
    ntheta: 8       # the mode m = 1, k = 2 pi/L (and its small nonlinear products)
    nz: 4
    dt: auto
    cfl: 0.1        # RK3's own damping omega^4 dt^3/24 stays < 1 % of the viscous decay
rotation:
  kind: constant
  frequency: 3.5
time:
  duration: 1.0     # [s], about 4 periods
