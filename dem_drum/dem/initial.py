"""Initial states of the DEM: seeded, reproducible, overlap-free, inside the tube.

``initial_state(cfg)`` returns ``dict(position (N,3), velocity (N,3), angular_velocity (N,3),
radius (N,))`` (float64, SI).  Geometry: tube axis z ∈ [0, L], cross-section x–y, gravity −y;
a bead of radius r touches the wall when |x_⊥| = R − r; resting on the rough wall it sits at
R̃ = R − r − δ (the seed's convention, δ = ``tube.roughness``).  In a closed tube the end plugs
are the planes z = 0 and z = L; with ``tube.periodic`` z is periodic with period L.

Kinds (``initial.kind``):

* ``monolayer`` — beads on the wall at R̃ on a hexagonal lattice wrapped around the cylinder
  (rows of n_θ beads around the circumference, consecutive rows offset by half a site), with a
  clearance of ``GAP`` (1 %) of a diameter between lattice neighbours.  N of the lattice's sites
  are occupied, chosen at random (random vacancies), and each bead is jittered along the wall by
  up to half the remaining clearance.  The lattice is the densest the wall takes, so
  N_sites ≈ 0.98 N_hcp, where N_hcp = 2πR̃L / (2√3 r²) is an ideal hexagonally close-packed
  monolayer (area fraction π/(2√3) ≈ 0.907; the 2 % is the 1 % clearance).  N =
  ``initial.n_beads`` or, when that is 0, round(``packing_fraction`` · N_hcp) — the seed's 85 %
  of close packing is ≈ 2.5 vol% in its tube (3.44e5 beads).  More beads than lattice sites is
  refused (``initial.n_beads`` / ``initial.packing_fraction``: monolayer beyond hexagonal close
  packing).
  ``initial.arrangement: helical`` replaces the row lattice by a randomly oriented helical
  lattice whose sites all lie at different z (no barcode in the axial profile), and
  ``initial.modulation`` seeds an axial density mode 1 + a cos(qz + φ) on it
  (``dem_drum.dem.seeding``).
* ``suspension`` — random positions in the bulk: N sites drawn at random from a simple-cubic
  lattice (spacing chosen so that about twice as many sites as beads fit), each jittered
  isotropically by up to half the clearance between neighbours — random, never overlapping,
  at any volume fraction the lattice admits (≤ π/6·(1/1.01)³ ≈ 0.51); denser → fcc lattice.
* ``bed`` — a dense pack at the bottom: the N lowest sites (smallest y) of an fcc lattice
  (nearest-neighbour distance 1.01·2r_max) filling the tube, with a small jitter; it looks
  like a settled bed and settles within a few contact times.
* ``file`` — positions from an ``.npz`` with ``positions`` (N,3) and ``radius`` or
  ``diameter`` (scalar or (N,)), like the peer benchmark's ``drum20k.npz``; beads outside the
  tube are refused with a message naming the file.

N for ``suspension`` and ``bed``: ``initial.n_beads`` or, when 0, round(``volume_fraction``·πR²L
/ (4/3 π r³)).  N·(bead volume) beyond random close packing (0.64) of the tube volume is refused
(ConfigError naming the key); so is an N the lattice cannot hold.

Radii: all ``bead.radius``, or uniform in [``bead.radius_min``, ``bead.radius_max``] when
``bead.polydisperse`` (lattices are then built for the largest radius).

Velocities: rigid co-rotation with the tube's initial angular velocity ω₀ = 2π f(0) when
``initial.co_rotating`` — v = ω₀ ẑ × x = ω₀(−y, x, 0), angular velocity ω₀ ẑ — else at rest.

Overlaps: every state is checked with a k-d tree (all pairs closer than r_i + r_j, bead–wall,
bead–plug); a start with an overlap is *refused* (never silently relaxed): ConfigError for the
generated kinds (cannot happen by construction, the check guards the construction), and for
``file`` a ConfigError on ``initial.file`` naming the file and the worst overlap.

All of it is vectorised numpy (3.5e5 beads in about a second).
"""

from __future__ import annotations

import logging
import math
import os

import numpy as np

from ..config import Config, ConfigError

__all__ = ["initial_state", "bead_count", "hcp_capacity", "monolayer_sites", "check_state", "close_pairs", "GAP", "RANDOM_CLOSE_PACKING"]

log = logging.getLogger(__name__)

#: clearance between lattice neighbours, as a fraction of the (largest) diameter
GAP = 0.01
#: random close packing: the largest volume fraction accepted for bulk states
RANDOM_CLOSE_PACKING = 0.64
#: hexagonal close packing area fraction of a plane monolayer, π/(2√3)
HCP_AREA_FRACTION = math.pi / (2.0 * math.sqrt(3.0))


# ------------------------------------------------------------------------------------------
# radii and bead volumes
# ------------------------------------------------------------------------------------------


def _rmax(cfg: Config) -> float:
    b = cfg.bead
    if b.polydisperse:
        return b.radius_max if b.radius_max is not None else b.radius
    return b.radius


def _radii(cfg: Config, n: int, rng: np.random.Generator) -> np.ndarray:
    b = cfg.bead
    if b.polydisperse:
        lo = b.radius_min if b.radius_min is not None else b.radius
        hi = b.radius_max if b.radius_max is not None else b.radius
        return rng.uniform(lo, hi, size=n)
    return np.full(n, b.radius, dtype=np.float64)


def _mean_bead_volume(cfg: Config) -> float:
    b = cfg.bead
    if b.polydisperse:
        lo = b.radius_min if b.radius_min is not None else b.radius
        hi = b.radius_max if b.radius_max is not None else b.radius
        # mean of r³ for r uniform in [lo, hi]
        r3 = (hi ** 4 - lo ** 4) / (4 * (hi - lo)) if hi > lo else lo ** 3
    else:
        r3 = b.radius ** 3
    return 4.0 / 3.0 * math.pi * r3


def _tube_volume(cfg: Config) -> float:
    return math.pi * cfg.tube.radius ** 2 * cfg.tube.length


def _z_range(cfg: Config, r: float, clearance: float = 0.0):
    """Axial interval for lattice rows: [r, L − r] between plugs, [0, L) periodic."""
    L = cfg.tube.length
    if cfg.tube.periodic:
        return 0.0, L
    return r + clearance, L - r - clearance


# ------------------------------------------------------------------------------------------
# monolayer
# ------------------------------------------------------------------------------------------


def monolayer_sites(cfg: Config) -> tuple[np.ndarray, float]:
    """Sites of the hexagonal monolayer on the wall (see the module docstring): returns
    ``(sites (M,3), jitter)`` where ``jitter`` [m] is how far a bead may move along the wall
    without touching a neighbour."""
    R, L, delta = cfg.tube.radius, cfg.tube.length, cfg.tube.roughness
    r = _rmax(cfg)
    Rt = R - r - delta  # centre radius of the largest beads (the smallest circle)
    s = 2.0 * r * (1.0 + GAP)  # required centre distance (chord)
    if s >= 2.0 * Rt:
        return np.zeros((0, 3)), 0.0
    # in-row angular spacing: chord 2 R̃ sin(Δθ/2) ≥ s
    n_theta = int(math.floor(math.pi / math.asin(min(1.0, s / (2.0 * Rt)))))
    if n_theta < 1:
        return np.zeros((0, 3)), 0.0
    dth = 2.0 * math.pi / n_theta

    def row_spacing(o: float) -> float:
        """Smallest row spacing h for rows offset by the fraction o of a site: the next row's
        nearest bead is min(o, 1−o)·Δθ away, h² + (2R̃ sin(min(o,1−o)Δθ/2))² ≥ s², and rows two
        apart (offset 2o) must clear too."""
        if n_theta == 1:
            return s
        def need(frac, k):
            c = 2.0 * Rt * math.sin(min(frac % 1.0, 1.0 - frac % 1.0) * dth / 2.0)
            return math.sqrt(max(s * s - c * c, 0.0)) / k
        return max(need(o, 1), need(2 * o, 2))

    z0, z1 = _z_range(cfg, r)
    if cfg.tube.periodic:
        # a hexagonal lattice on the torus: after n_z rows the cumulative offset n_z·o must be a
        # whole number of sites; o = 1/2 for even n_z, o = ((n_z − 1)/2)/n_z for odd n_z
        n_z = int(math.floor(L / row_spacing(0.5)))
        while n_z > 0:
            o = 0.5 if n_z % 2 == 0 else ((n_z - 1) // 2) / n_z
            if n_z == 1 or L / n_z >= row_spacing(o) * (1 - 1e-12):
                break
            n_z -= 1
        if n_z == 0:
            return np.zeros((0, 3)), 0.0
        if n_z == 1:
            o = 0.0
        h = L / n_z
        zs = (np.arange(n_z) + 0.5) * h
    else:
        o = 0.5
        h = row_spacing(o)
        if z1 < z0:
            return np.zeros((0, 3)), 0.0
        n_z = int(math.floor((z1 - z0) / h)) + 1
        extra = (z1 - z0) - (n_z - 1) * h
        zs = z0 + 0.5 * extra + np.arange(n_z) * h
    rows = np.arange(n_z)
    th = (np.arange(n_theta)[None, :] + np.mod(rows[:, None] * o, 1.0)) * dth  # (n_z, n_theta)
    th = th.ravel()
    z = np.repeat(zs, n_theta)
    sites = np.stack([Rt * np.cos(th), Rt * np.sin(th), z], axis=1)
    # the smallest lattice-neighbour distance, measured (3 rows suffice by translation symmetry)
    d_min = 2.0 * Rt * math.sin(dth / 2.0) if n_theta > 1 else math.inf
    for k in (1, 2):
        if n_z > k:
            frac = (k * o) % 1.0
            c = 2.0 * Rt * math.sin(min(frac, 1.0 - frac) * dth / 2.0)
            d_min = min(d_min, math.hypot(k * h, c))
    jitter = max(0.0, 0.5 * (d_min - 2.0 * r)) * 0.9
    return sites, jitter


def _monolayer(cfg: Config, n: int, rng: np.random.Generator, radius: np.ndarray) -> np.ndarray:
    sites, jitter = monolayer_sites(cfg)
    R, delta, L = cfg.tube.radius, cfg.tube.roughness, cfg.tube.length
    idx = np.sort(rng.choice(len(sites), size=n, replace=False))
    p = sites[idx]
    th = np.arctan2(p[:, 1], p[:, 0])
    z = p[:, 2]
    Rt = R - _rmax(cfg) - delta
    if jitter > 0:
        # isotropic jitter in the tangent plane, |Δ| ≤ jitter (chord ≤ arc keeps neighbours clear)
        phi = rng.uniform(0, 2 * math.pi, n)
        rad = jitter * np.sqrt(rng.uniform(0, 1, n))
        th = th + rad * np.cos(phi) / Rt
        z = z + rad * np.sin(phi)
        if cfg.tube.periodic:
            z = np.mod(z, L)
        else:
            z = np.clip(z, radius, L - radius)
    rc = R - radius - delta  # each bead resting on the rough wall
    return np.stack([rc * np.cos(th), rc * np.sin(th), z], axis=1)


# ------------------------------------------------------------------------------------------
# bulk lattices
# ------------------------------------------------------------------------------------------


def _segment_height(R: float, area: float) -> float:
    """Height h of the circular segment of a disc of radius R (measured from the bottom) with
    the given area (bisection)."""
    if area >= math.pi * R * R:
        return 2 * R
    lo, hi = 0.0, 2.0 * R
    for _ in range(60):
        h = 0.5 * (lo + hi)
        c = (R - h) / R
        a = R * R * math.acos(c) - (R - h) * math.sqrt(max(2 * R * h - h * h, 0.0))
        lo, hi = (h, hi) if a < area else (lo, h)
    return hi


def _require_sites(cfg, n: int, n_sites: int, what: str, sites: str) -> None:
    """ConfigError naming the key that set N when the lattice has fewer than N sites."""
    if n_sites < n:
        raise ConfigError("initial.n_beads" if cfg.initial.n_beads else "initial.volume_fraction",
                          f"{n} beads do not fit into the tube as {what} (at most {n_sites} {sites})")


def _bulk_sites(cfg: Config, spacing: float, lattice: str, r: float, y_max: float = math.inf) -> np.ndarray:
    """Lattice sites (centres with y ≤ ``y_max``) whose beads of radius r lie inside the tube."""
    R, L, delta = cfg.tube.radius, cfg.tube.length, cfg.tube.roughness
    if lattice == "sc":
        a = spacing
        basis = np.zeros((1, 3))
    else:  # fcc with nearest-neighbour distance `spacing`
        a = spacing * math.sqrt(2.0)
        basis = 0.5 * np.array([[0, 0, 0], [1, 1, 0], [1, 0, 1], [0, 1, 1]], dtype=np.float64)
    rmax_c = R - r - delta  # the largest centre radius
    z0, z1 = _z_range(cfg, r)
    nxy = int(math.ceil(rmax_c / a)) + 1
    if cfg.tube.periodic:
        nz = int(math.floor(L / a))
        if nz == 0:
            return np.zeros((0, 3))
        az = L / nz  # stretch the cell axially so that the lattice is periodic
        zc = np.arange(nz) * az
    else:
        az = a
        nz = int(math.floor((z1 - z0) / a)) + 1
        zc = z0 + np.arange(nz) * a
    ij = np.arange(-nxy, nxy + 1) * a
    jy = ij[ij <= y_max + a]
    X, Y, Z = np.meshgrid(ij, jy, zc, indexing="ij")
    cells = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
    pts = (cells[:, None, :] + basis[None, :, :] * np.array([a, a, az])).reshape(-1, 3)
    keep = (np.hypot(pts[:, 0], pts[:, 1]) <= rmax_c) & (pts[:, 1] <= y_max)
    if cfg.tube.periodic:
        keep &= pts[:, 2] < L
    else:
        keep &= (pts[:, 2] >= z0 - 1e-15) & (pts[:, 2] <= z1 + 1e-15)
    return pts[keep]


def _bulk(cfg: Config, n: int, rng: np.random.Generator, radius: np.ndarray, kind: str) -> np.ndarray:
    r = _rmax(cfg)
    R, delta, L = cfg.tube.radius, cfg.tube.roughness, cfg.tube.length
    dmin = 2.0 * r * (1.0 + GAP)
    if kind == "suspension":
        # simple-cubic lattice with about two sites per bead: vacancies make it random
        avail = math.pi * (R - r - delta) ** 2 * (L if cfg.tube.periodic else max(L - 2 * r, 0.0))
        a = max(dmin, (avail / (2.0 * n)) ** (1.0 / 3.0)) if n > 0 else dmin
        sites = _bulk_sites(cfg, a, "sc", r)
        spacing = a
        if len(sites) < n:
            sites = _bulk_sites(cfg, dmin, "fcc", r)
            spacing = dmin
        _require_sites(cfg, n, len(sites), "a suspension", "non-overlapping lattice sites")
        idx = rng.choice(len(sites), size=n, replace=False)
    else:  # bed: lowest sites of an fcc pack
        # only build the lattice up to the height that holds ~1.3 N sites (fcc: √2/s³ per volume)
        Lz = L if cfg.tube.periodic else max(L - 2 * r, 1e-300)
        area = 1.3 * n * dmin ** 3 / math.sqrt(2.0) / Lz
        Rc = R - r - delta
        y_max = -Rc + _segment_height(Rc, area) + 2 * dmin
        sites = _bulk_sites(cfg, dmin, "fcc", r, y_max)
        if len(sites) < n:
            sites = _bulk_sites(cfg, dmin, "fcc", r)
        spacing = dmin
        _require_sites(cfg, n, len(sites), "a bed", "fcc sites")
        # lowest first; random tie-break within a layer so the top layer has random vacancies
        order = np.lexsort((rng.uniform(size=len(sites)), np.round(sites[:, 1] / (1e-3 * spacing))))
        idx = order[:n]
    p = sites[idx].copy()
    # isotropic jitter within a ball of radius (spacing − 2r)/2 · 0.9
    jit = 0.45 * (spacing - 2.0 * r)
    if jit > 0 and n > 0:
        v = rng.normal(size=(n, 3))
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        v *= jit * rng.uniform(0, 1, (n, 1)) ** (1.0 / 3.0)
        p += v
    # keep each bead inside (the jitter reserve was not subtracted from the lattice bounds)
    rho = np.hypot(p[:, 0], p[:, 1])
    lim = R - radius - delta
    over = rho > lim
    if np.any(over):
        p[over, :2] *= (lim[over] / rho[over])[:, None]
    if cfg.tube.periodic:
        p[:, 2] = np.mod(p[:, 2], L)
    else:
        p[:, 2] = np.clip(p[:, 2], radius, L - radius)
    return p


# ------------------------------------------------------------------------------------------
# file
# ------------------------------------------------------------------------------------------


def _from_file(cfg: Config):
    path = cfg.initial.file
    if not os.path.exists(path):
        raise ConfigError("initial.file", f"file not found: {path}")
    try:
        with np.load(path, allow_pickle=False) as d:
            data = {k: np.asarray(d[k]) for k in d.files}
    except Exception as e:  # noqa: BLE001 - any unreadable file is bad input
        raise ConfigError("initial.file", f"{path}: not a readable .npz file ({type(e).__name__}: {e})") from None
    if "positions" not in data:
        raise ConfigError("initial.file", f"{path}: has no 'positions' array (has: {', '.join(sorted(data))})")
    pos = np.asarray(data["positions"], dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ConfigError("initial.file", f"{path}: 'positions' must have shape (N, 3), got {pos.shape}")
    n = len(pos)
    if "radius" in data:
        rad = np.asarray(data["radius"], dtype=np.float64)
    elif "diameter" in data:
        rad = 0.5 * np.asarray(data["diameter"], dtype=np.float64)
    else:
        rad = np.asarray(cfg.bead.radius)
    rad = np.broadcast_to(rad, (n,)).astype(np.float64) if rad.ndim == 0 or rad.shape == (n,) else None
    if rad is None:
        raise ConfigError("initial.file", f"{path}: radius/diameter must be a scalar or have shape (N,)")
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(rad)) and np.all(rad > 0)):
        raise ConfigError("initial.file", f"{path}: non-finite positions or non-positive radii")
    if cfg.initial.n_beads and cfg.initial.n_beads != n:
        raise ConfigError("initial.n_beads", f"is {cfg.initial.n_beads} but {path} holds {n} beads (set 0 to take the file's)")
    for key, cfg_val, name in (("tube_radius", cfg.tube.radius, "tube.radius"),
                               ("axial_period", cfg.tube.length, "tube.length")):
        if key in data and data[key].ndim == 0 and not math.isclose(float(data[key]), cfg_val, rel_tol=1e-6):
            log.warning("%s: %s = %g differs from %s = %g", path, key, float(data[key]), name, cfg_val)
    R, L = cfg.tube.radius, cfg.tube.length
    rho = np.hypot(pos[:, 0], pos[:, 1])
    tol = 1e-12
    out = rho + rad > R + tol
    if cfg.tube.periodic:
        out |= (pos[:, 2] < -tol) | (pos[:, 2] > L + tol)
    else:
        out |= (pos[:, 2] - rad < -tol) | (pos[:, 2] + rad > L + tol)
    if np.any(out):
        i = int(np.flatnonzero(out)[0])
        raise ConfigError("initial.file",
                          f"{path}: {int(out.sum())} of {n} beads lie (partly) outside the tube "
                          f"(R = {R:g} m, L = {L:g} m), first: bead {i} at {pos[i].tolist()} with r = {rad[i]:g}")
    if cfg.tube.periodic:
        pos[:, 2] = np.mod(pos[:, 2], L)
    return pos, rad


# ------------------------------------------------------------------------------------------
# counts, checks, the entry point
# ------------------------------------------------------------------------------------------


def hcp_capacity(cfg: Config) -> float:
    """Beads in an ideal hexagonally close-packed monolayer on the wall cylinder R̃ = R − r − δ:
    2πR̃ L' / (2√3 r²) with L' = L (periodic) or L − 2r (between the plugs).  ``packing_fraction``
    counts against this figure."""
    b = cfg.bead
    r = b.radius
    r2 = r * r
    if b.polydisperse:
        lo = b.radius_min if b.radius_min is not None else r
        hi = b.radius_max if b.radius_max is not None else r
        r = 0.5 * (lo + hi)
        r2 = (hi ** 3 - lo ** 3) / (3 * (hi - lo)) if hi > lo else lo * lo  # <r²>, r uniform
    Rt = cfg.tube.radius - r - cfg.tube.roughness
    Lp = cfg.tube.length if cfg.tube.periodic else max(cfg.tube.length - 2 * r, 0.0)
    return 2 * math.pi * Rt * Lp / (2 * math.sqrt(3.0) * r2)


def bead_count(cfg: Config) -> int:
    """The number of beads the config asks for (see the module docstring); raises ConfigError
    when it does not fit the tube."""
    ini = cfg.initial
    if ini.kind == "file":
        return len(_from_file(cfg)[0])
    vb = _mean_bead_volume(cfg)
    V = _tube_volume(cfg)
    if ini.kind == "monolayer":
        if ini.arrangement == "helical":
            from .seeding import helical_capacity

            m = helical_capacity(cfg)
        else:
            m = len(monolayer_sites(cfg)[0])
        if ini.n_beads:
            n = ini.n_beads
            if n > m:
                raise ConfigError("initial.n_beads",
                                  f"{n} beads exceed a hexagonally close-packed monolayer on the wall "
                                  f"({m} sites for R = {cfg.tube.radius:g} m, L = {cfg.tube.length:g} m)")
        else:
            n = int(round(ini.packing_fraction * hcp_capacity(cfg)))
            if n < 1:
                raise ConfigError("initial.packing_fraction", f"gives no bead on the wall ({m} sites)")
            if n > m:
                raise ConfigError("initial.packing_fraction",
                                  f"{ini.packing_fraction!r} of close packing ({n} beads) exceeds the wall lattice "
                                  f"({m} sites, {m / hcp_capacity(cfg):.3f} of close packing)")
        return n
    if ini.n_beads:
        n = ini.n_beads
        key = "initial.n_beads"
    else:
        n = int(round(ini.volume_fraction * V / vb))
        key = "initial.volume_fraction"
        if n < 1:
            raise ConfigError(key, f"gives no bead in the tube (volume {V:g} m³)")
    phi = n * vb / V
    if phi > 1.0:
        raise ConfigError(key, f"{n} beads occupy {phi:.3g} times the tube volume")
    if phi > RANDOM_CLOSE_PACKING:
        raise ConfigError(key, f"{n} beads fill {phi:.3f} of the tube volume, beyond random close packing "
                               f"({RANDOM_CLOSE_PACKING})")
    return n


def close_pairs(position: np.ndarray, radius: np.ndarray, R: float, L: float, periodic: bool,
                reach_tol: float = 0.0):
    """The bead pairs of a tube of radius R and length L closer than 2·max(radius) − reach_tol
    (scipy's k-d tree, periodic in z with period L when ``periodic``): ``(i, j, d, dist)`` with
    d = x_j − x_i (the periodic axis folded to the nearest image) and its length [m]."""
    from scipy.spatial import cKDTree

    pts = np.array(position, dtype=np.float64)
    pts[:, 0] += R
    pts[:, 1] += R
    if periodic:
        big = 10.0 * R
        pts[:, 2] = np.mod(pts[:, 2], L)
        box = [big, big, L]
        pts = np.clip(pts, 0.0, np.nextafter(np.array(box), 0))
        tree = cKDTree(pts, boxsize=box)
    else:
        tree = cKDTree(pts)
    pairs = tree.query_pairs(2.0 * float(np.max(radius)) - reach_tol, output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    d = pts[j] - pts[i]
    if periodic:
        d[:, 2] -= L * np.round(d[:, 2] / L)
    return i, j, d, np.linalg.norm(d, axis=1)


def check_state(cfg: Config, position: np.ndarray, radius: np.ndarray, tol: float = 1e-12) -> dict:
    """Overlap and containment check (:func:`close_pairs`).  Returns
    ``dict(max_pair_overlap, max_wall_overlap, max_plug_overlap, n_pair_overlaps)`` [m]
    (0 when none)."""
    R, L = cfg.tube.radius, cfg.tube.length
    n = len(position)
    rho = np.hypot(position[:, 0], position[:, 1])
    wall = float(np.max(rho + radius - R, initial=0.0))
    if cfg.tube.periodic:
        plug = 0.0
    else:
        plug = float(max(np.max(radius - position[:, 2], initial=0.0),
                         np.max(position[:, 2] + radius - L, initial=0.0)))
    pair, npairs = 0.0, 0
    if n > 1:
        i, j, _d, dist = close_pairs(position, radius, R, L, cfg.tube.periodic, reach_tol=tol)
        if len(i):
            ov = radius[i] + radius[j] - dist
            bad = ov > tol
            npairs = int(bad.sum())
            pair = float(ov.max()) if npairs else 0.0
    return dict(max_pair_overlap=max(pair, 0.0), max_wall_overlap=max(wall, 0.0),
                max_plug_overlap=max(plug, 0.0), n_pair_overlaps=npairs)


def initial_state(cfg: Config, schedule=None) -> dict:
    """The initial state for ``cfg`` (see the module docstring): dict of float64 numpy
    arrays ``position (N,3)``, ``velocity (N,3)``, ``angular_velocity (N,3)``, ``radius (N,)``.
    Reproducible: the same config (incl. ``initial.seed``) gives bit-identical arrays.
    ``schedule`` (a RotationSchedule) gives the co-rotation frequency f(0); by default it is
    built from ``cfg.rotation``."""
    ini = cfg.initial
    rng = np.random.default_rng(ini.seed)
    if ini.kind == "file":
        pos, rad = _from_file(cfg)
        n = len(pos)
        where = ("initial.file", f"{ini.file}: ")
    else:
        n = bead_count(cfg)
        rad = _radii(cfg, n, rng)
        if ini.kind == "monolayer" and ini.arrangement == "helical":
            from .seeding import helical_monolayer

            pos = helical_monolayer(cfg, n, rng, rad)
        elif ini.kind == "monolayer":
            pos = _monolayer(cfg, n, rng, rad)
        else:
            pos = _bulk(cfg, n, rng, rad, ini.kind)
        where = ("initial.kind", f"{ini.kind} construction: ")
    chk = check_state(cfg, pos, rad, tol=1e-12 if ini.kind != "file" else 1e-9 * float(rad.min()))
    worst = max(chk["max_pair_overlap"], chk["max_wall_overlap"], chk["max_plug_overlap"])
    if worst > 0:
        raise ConfigError(where[0], f"{where[1]}overlapping start refused ({chk['n_pair_overlaps']} overlapping pairs, "
                                    f"largest overlap {worst:.3g} m; wall {chk['max_wall_overlap']:.3g} m, "
                                    f"plugs {chk['max_plug_overlap']:.3g} m)")
    if schedule is None:
        from .schedule import RotationSchedule

        schedule = RotationSchedule.from_config(cfg.rotation)
    w0 = 2.0 * math.pi * schedule.initial_frequency if ini.co_rotating else 0.0
    vel = np.zeros((n, 3))
    omg = np.zeros((n, 3))
    if w0:
        vel[:, 0] = -w0 * pos[:, 1]
        vel[:, 1] = w0 * pos[:, 0]
        omg[:, 2] = w0
    log.info("initial state %s: %d beads, co-rotating at %.4g rad/s", ini.kind, n, w0)
    return dict(position=np.ascontiguousarray(pos, dtype=np.float64), velocity=vel, angular_velocity=omg,
                radius=np.ascontiguousarray(rad, dtype=np.float64))
