"""A randomised wall monolayer and seeded axial modes of its density (``initial.arrangement:
helical``, ``initial.modulation``).

Why not the row lattice of ``initial.monolayer``: its rows run around the circumference at
fixed z, 0.25 mm apart, so the 512-bin axial profile of a periodic section shows them as a
barcode (bins holding one row or none), which dominates A_rms and leaks into every Fourier
mode that the bins alias.  Random sequential placement cannot be used instead: it jams at an
area fraction of 0.547 (Feder, J. Theor. Biol. 87, 237 (1980)), below the seed's 0.77
(85 % of close packing).  So the layer here is a lattice of another kind:

**The helical lattice.**  Unroll the wall cylinder of the bead centres, radius R̃ = R − r − δ,
to the rectangle u ∈ [0, C), C = 2πR̃, z ∈ [0, L) (periodic in u; in z too on a periodic
section).  The lattice

    Λ = { (u, z) = (i·C + j·k·C/N_s,  j·h) : i, j integers },   h = L/N_s,

contains (C, 0) and, when k is an integer, (0, L) = N_s·(kC/N_s, h) − k·(C, 0): it tiles the
torus with N_s sites, one at each height z_j = j·h, at u_j = C·frac(j·k/N_s) — a one-start
helix (a "chiral nanotube" lattice).  Every site has its own z, so no set of sites lies on a
circle z = const: the sites' axial projection is a uniform comb of spacing h ≈ 1 µm, far
below a profile bin (82 µm at 512 bins on 42.2 mm), and the profile of the full lattice is
flat to one site per bin.  Among all k the lattice's shortest vector |b₁| (Lagrange–Gauss
reduction of the basis {(C, 0), (kC/N_s, h)}) is largest when Λ is nearly hexagonal; N_s is
set to 99 % of the hexagonal-close-packing count at the required spacing, which leaves many
near-hexagonal k, and one of them is drawn at random (``initial.seed``) after removing those
with a lattice row within ``MIN_ROW_ANGLE`` of the circumference or of the axis: the
orientation of the lattice is random.  The lattice is also shifted by a random (Δu, Δz).

The required spacing: beads of radius r need a centre distance 2r(1 + GAP) in 3-d, and the
3-d distance of two points of the cylinder whose unrolled separation is D is at least
D·√(1 − D²/(12 R̃²)) (chord ≥ arc·(1 − arc²/(24R̃²))); the unrolled spacing is raised by that
factor.

**Occupation.**  N beads on N_s sites: site j is occupied with probability
π_j = p₀·(1 + a·cos(q z_j + φ)), p₀ = N/N_s (independent Bernoulli trials; the count is then
made exactly N by emptying or filling randomly chosen sites, k ~ √(N(1 − p₀)) of them).
Emptying random occupied sites leaves the expected relative amplitude unchanged; filling random
empty sites, which are anti-modulated, lowers it by a·k/(N_s − N) on average: on the 42.2 mm
section a bias of about −0.5 % of a, a fifth of one layer's sampling error (measured over 80
seeds: Â = 0.0992 ± 0.0003 for a = 0.1).  The axial density is then
N/L·(1 + a cos(q z + φ)) and the mean packing is unchanged.  The peak occupation p₀(1 + a)
must not exceed 1 (ConfigError on ``initial.modulation.amplitude`` otherwise): with the seed's
85 % of close packing that allows a ≤ 0.14.

**Sampling error and noise floor.**  With independent trials the complex sum
S = Σ_occupied e^{−iqz} has E[S] = (N a/2) e^{iφ} and Var(Re S) ≈ Var(Im S) ≈ ½Σπ_j(1 − π_j)
≈ ½N(1 − p₀); the relative mode amplitude Â = 2|S|/N therefore scatters by
δA = √(2(1 − p₀)/N) per component, against √(2/N) for N independent (Poisson) beads — the
lattice is sub-Poissonian by √(1 − p₀).  With a = 0 |Â| is Rayleigh distributed with mean
√(π(1 − p₀)/N) (:func:`mode_noise_floor`).

**Jitter.**  Each bead is moved along the wall by up to 0.45·(|b₁|·√(1 − |b₁|²/(12R̃²)) − 2r)
(isotropic in the tangent plane; 90 % of half the clearance, as ``initial.monolayer``), and
sits on the rough wall at R − r − δ.  The construction is overlap-free;
``dem_drum.dem.initial.check_state`` verifies it.
"""

from __future__ import annotations

import math

import numpy as np

from ..config import Config, ConfigError

__all__ = ["helical_lattice", "helical_capacity", "helical_monolayer", "occupation_probability", "check_fits",
           "mode_noise_floor", "MIN_ROW_ANGLE", "SITE_DENSITY"]

#: lattice rows (the three shortest lattice directions) must be at least this far [rad] from
#: the circumference and from the axis
MIN_ROW_ANGLE = math.radians(5.0)
#: sites per hexagonal-close-packed site at the required spacing (leaves room for random k)
SITE_DENSITY = 0.99


def _geometry(cfg: Config):
    from .initial import GAP, _rmax

    R, L, delta = cfg.tube.radius, cfg.tube.length, cfg.tube.roughness
    r = _rmax(cfg)
    Rt = R - r - delta
    C = 2.0 * math.pi * Rt
    s = 2.0 * r * (1.0 + GAP)
    # unrolled spacing D with D·sqrt(1 − D²/(12 R̃²)) ≥ s (fixed point, converges at once)
    D = s
    for _ in range(8):
        D = s / math.sqrt(max(1.0 - D * D / (12.0 * Rt * Rt), 1e-6))
    Lz = L if cfg.tube.periodic else max(L - 2.0 * r, 0.0)
    return r, Rt, C, Lz, D


def _reduce(C: float, h: float, k: np.ndarray):
    """Lagrange–Gauss reduction of the bases {(C, 0), (k C/N, h)} for an array of k; returns
    the reduced (b1, b2) as arrays (n, 2) with |b1| ≤ |b2| and |b1·b2| ≤ |b1|²/2."""
    n = k.size
    v1 = np.zeros((n, 2))
    v1[:, 0] = C
    v2 = np.stack([k, np.full(n, h)], axis=1).astype(np.float64)
    for _ in range(200):
        n1 = np.einsum("ij,ij->i", v1, v1)
        n2 = np.einsum("ij,ij->i", v2, v2)
        sw = n2 < n1
        if np.any(sw):
            t = v1[sw].copy()
            v1[sw] = v2[sw]
            v2[sw] = t
            n1 = np.einsum("ij,ij->i", v1, v1)
        mu = np.rint(np.einsum("ij,ij->i", v1, v2) / n1)
        if not np.any(mu) and not np.any(sw):
            break
        v2 -= mu[:, None] * v1
    return v1, v2


def helical_lattice(cfg: Config, rng: np.random.Generator):
    """The helical lattice of the module docstring for ``cfg``'s tube: returns
    ``dict(u (N_s,), z (N_s,), Rt, C, h, k, n_sites, b1, b2, d_min, jitter)`` (unrolled site
    coordinates [m], before the random shift), ``k`` drawn with ``rng``."""
    r, Rt, C, Lz, D = _geometry(cfg)
    if Lz <= 0 or C <= D:
        raise ConfigError("tube.length", "leaves no room for a monolayer on the wall")
    n_s = int(math.floor(SITE_DENSITY * C * Lz / (0.5 * math.sqrt(3.0) * D * D)))
    for _attempt in range(40):
        if n_s < 3:
            raise ConfigError("tube.length", "too short for a helical monolayer (fewer than 3 sites)")
        h = Lz / n_s
        kk = np.arange(1, n_s, dtype=np.int64)
        b1, b2 = _reduce(C, h, kk * (C / n_s))
        d1 = np.hypot(b1[:, 0], b1[:, 1])
        b3 = b2 - np.sign(np.einsum("ij,ij->i", b1, b2))[:, None] * b1
        ok = d1 >= D
        for b in (b1, b2, b3):
            ang = np.abs(np.arctan2(b[:, 1], b[:, 0]))  # in [0, π]
            ang = np.minimum(ang, math.pi - ang)  # angle to the circumference, [0, π/2]
            ok &= (ang >= MIN_ROW_ANGLE) & (ang <= 0.5 * math.pi - MIN_ROW_ANGLE)
        if np.count_nonzero(ok) >= 1:
            break
        n_s = int(n_s * 0.995)
    else:  # pragma: no cover - a torus always admits near-hexagonal cyclic lattices
        raise ConfigError("initial.arrangement", "no helical lattice found for this tube")
    cand = np.nonzero(ok)[0]
    i = int(rng.choice(cand))
    k = int(kk[i])
    j = np.arange(n_s, dtype=np.int64)
    u = ((j * k) % n_s) * (C / n_s)
    z = j * h
    dmin = float(d1[i])
    chord = math.sqrt(max(1.0 - dmin * dmin / (12.0 * Rt * Rt), 0.0))
    jitter = max(0.0, 0.45 * (dmin * chord - 2.0 * r))
    return dict(u=u, z=z, Rt=Rt, C=C, h=h, k=k, n_sites=n_s, b1=b1[i].copy(), b2=b2[i].copy(), d_min=dmin,
                jitter=jitter)


def helical_capacity(cfg: Config) -> int:
    """Sites of the helical lattice (independent of the drawn orientation)."""
    r, Rt, C, Lz, D = _geometry(cfg)
    return helical_lattice(cfg, np.random.default_rng(0))["n_sites"] if Lz > 0 and C > D else 0


def occupation_probability(cfg: Config, z: np.ndarray, n: int, n_sites: int) -> np.ndarray:
    """π_j = p₀·(1 + a cos(q z_j + φ)), p₀ = N/N_s (module docstring); ConfigError on
    ``initial.modulation.amplitude`` when the peak exceeds 1."""
    mod = cfg.initial.modulation
    p0 = n / n_sites
    if not mod.active:
        return np.full(z.shape, p0)
    if p0 * (1.0 + mod.amplitude) > 1.0:
        amax = 1.0 / p0 - 1.0
        raise ConfigError("initial.modulation.amplitude",
                          f"{mod.amplitude:g} overfills the wall at the crests: {n} beads on {n_sites} sites "
                          f"(occupation {p0:.3f}) allow at most a = {amax:.3f}")
    q = mod.q(cfg.tube.length)
    return p0 * (1.0 + mod.amplitude * np.cos(q * z + mod.phase))


def check_fits(cfg: Config) -> None:
    """Raise the ConfigError that building ``cfg``'s helical (modulated) monolayer would raise
    (too many beads, overfilled crests) without building it — to refuse a scan before it runs."""
    from .initial import bead_count

    if cfg.initial.kind != "monolayer" or cfg.initial.arrangement != "helical":
        return
    n = bead_count(cfg)
    occupation_probability(cfg, np.zeros(1), n, helical_capacity(cfg))


def mode_noise_floor(n: int, n_sites: int) -> dict:
    """Sampling error of the relative mode amplitude of N beads on N_s sites (module
    docstring): ``component`` √(2(1 − p₀)/N) (standard deviation of Re Â, Im Â),
    ``mean_abs`` √(π(1 − p₀)/N) (mean |Â| at a = 0), and the Poisson values for N independent
    beads, ``poisson_component`` √(2/N), ``poisson_mean_abs`` √(π/N)."""
    p0 = n / n_sites
    return dict(component=math.sqrt(2 * (1 - p0) / n), mean_abs=math.sqrt(math.pi * (1 - p0) / n),
                poisson_component=math.sqrt(2.0 / n), poisson_mean_abs=math.sqrt(math.pi / n), p0=p0)


def helical_monolayer(cfg: Config, n: int, rng: np.random.Generator, radius: np.ndarray) -> np.ndarray:
    """Positions (n, 3) of ``n`` beads (radii ``radius``) on the helical lattice with the
    occupation of :func:`occupation_probability` (module docstring)."""
    lat = helical_lattice(cfg, rng)
    n_s = lat["n_sites"]
    if n > n_s:
        key = "initial.n_beads" if cfg.initial.n_beads else "initial.packing_fraction"
        raise ConfigError(key, f"{n} beads exceed the helical wall lattice ({n_s} sites)")
    C, Rt, L = lat["C"], lat["Rt"], cfg.tube.length
    r = float(np.max(radius)) if radius.size else cfg.bead.radius
    periodic = cfg.tube.periodic
    # random translation of the lattice (periodic: the axial shift is free; closed: within a row)
    du = rng.uniform(0.0, C)
    dz = rng.uniform(0.0, lat["h"])
    u = np.mod(lat["u"] + du, C)
    z = lat["z"] + dz
    z = np.mod(z, L) if periodic else z + r  # closed tube: sites in [r, L − r]
    if not periodic:
        z = np.minimum(z, L - r)
    pi = occupation_probability(cfg, z, n, n_s)
    occ = rng.uniform(size=n_s) < pi
    m = int(occ.sum())
    if m > n:
        drop = rng.choice(np.flatnonzero(occ), size=m - n, replace=False)
        occ[drop] = False
    elif m < n:
        add = rng.choice(np.flatnonzero(~occ), size=n - m, replace=False)
        occ[add] = True
    idx = np.flatnonzero(occ)
    u, z = u[idx], z[idx]
    jit = lat["jitter"]
    if jit > 0 and n:
        ph = rng.uniform(0.0, 2.0 * math.pi, n)
        rad = jit * np.sqrt(rng.uniform(0.0, 1.0, n))
        u = u + rad * np.cos(ph)
        z = z + rad * np.sin(ph)
        z = np.mod(z, L) if periodic else np.clip(z, radius, L - radius)
    th = u / Rt
    rc = cfg.tube.radius - radius - cfg.tube.roughness
    return np.stack([rc * np.cos(th), rc * np.sin(th), z], axis=1)
