# The closed tube's end plugs (dem_drum.fluid.plugs): an exact Stokes mode between the no-slip plugs
# and the linear Ekman spin-up against Greenspan & Howard (1963).
# python scripts/fluid_validation.py closed configs/fluid_closed.yaml --json
tube:
  radius: 0.01
  length: 0.01        # H, the distance between the end walls
  periodic: false
fluid:
  density: 1000.0
  viscosity: 1.0e-3
  model: navier_stokes
  grid:
    nr: 16
    ntheta: 4         # axisymmetric: the mean mode carries it
    nz: 64            # spacings over the water: dz = 0.16 mm against the Ekman layer's 0.2 mm
    plug_cells: 8
    dt: 0.002
rotation:
  kind: quench
  frequency: 4.0
  final_frequency: 4.04
time:
  duration: 2.0       # tau_E = H/(2 sqrt(nu Omega)) = 1.0 s
