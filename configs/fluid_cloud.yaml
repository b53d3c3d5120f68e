# A spherical cloud of beads settling on the axis of a wide, still tube in a very viscous
# liquid (Re of the cloud ~ 1e-5): the two-way coupling against Nitsche & Batchelor's cloud
# velocity; two cloud radii, the difference of their velocities (see dem_drum.fluid.validation).
# python scripts/fluid_validation.py cloud configs/fluid_cloud.yaml --json
tube:
  radius: 0.015
  length: 0.06            # 4 tube radii: the wall screens the periodic images
  periodic: true
bead:
  radius: 145.0e-6
  density: 2450.0
fluid:
  density: 998.2
  viscosity: 9.982        # nu = 1e-2 m2/s: R_t^2/nu = 0.02 s
  model: navier_stokes
  grid:
    nr: 40
    ntheta: 48
    nz: 128
    dt: 0.002
  coupling:
    kernel_width: 5.0e-4
    kernel_width_radial: 5.0e-4
    substeps: auto
forces:
  brenner: false
rotation:
  kind: constant
  frequency: 0.0
time:
  duration: 0.3
