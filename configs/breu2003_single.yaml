# The seed's single-particle model (Breu, Kruelle & Rehberg, "Pattern formation in a rotating
# aqueous suspension", section "Discussion and conclusion").  SI units.
#   dem-drum single-particle configs/breu2003_single.yaml [--json] [--plot DIR]
tube:
  radius: 0.011865        # inner diameter 23.73 mm
  length: 0.4
  roughness: 1.0e-6       # delta: "a typical value for cast processes"
bead:
  radius: 145.0e-6        # diameters 280-300 um
  radius_min: 140.0e-6
  radius_max: 150.0e-6
  density: 2450.0         # ballotini impact beads, 2.45 g/cm^3
fluid:
  density: 998.2          # water at 20 C
  viscosity: 1.0016e-3    # water at 20 C
  # water temperature is not given in the seed: 25-18 C (tables: 0.890 / 1.052-1.053 mPa s)
  viscosity_range: [0.8900e-3, 1.0526e-3]
gravity: 9.81
single_particle:
  f_min: 2.0
  f_max: 5.0
  n_frequencies: 61
  method: auto            # dopri5 here (etd4 only for overdamped beads), see docs/single_particle.md
  rtol: 1.0e-8
  plot_frequencies: [3.0, 3.6, 4.2]
  max_time: 5.0
