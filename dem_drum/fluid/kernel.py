r"""The bead–fluid transfer kernel of the two-way coupling: interpolation of the fluid's velocity to
the beads and spreading of the beads' reaction forces to the grid — one kernel, used both ways.

The grid is a tensor grid in the tube's frame: radii r_j (any spacing, inside (0, R)), azimuths
θ_l = l Δθ (periodic), axial positions z_n = z₀ + n Δz (periodic with period L, or not), each
node carrying the volume V_jln = w_j Δθ Δz (w_j the radial quadrature weight, Σ_j w_j f(r_j) ≈
∫ f r dr).  A bead at (r_p, θ_p, z_p) sees the nodes within three kernel widths σ with the
separable Gaussian weights

    K_jln = exp(−(r_j − r_p)²/2σ_r²) · exp(−(r_p Δθ_lp)²/2σ²) · exp(−(z_n − z_p)²/2σ²)

(Δθ_lp the wrapped angle, r_p Δθ the arc at the bead's radius; the radial width σ_r may be
smaller than the tangential σ, so that a bead in the wall's boundary layer samples the layer and
not the bulk), each factor cut at three widths, normalised over the nodes that exist:
S_p = Σ K V.  Then

* interpolation:  u_p = Σ_jln K V u_jln / S_p                      (a weighted mean: a constant
  field is returned exactly),
* spreading:      f_jln += F_p K_jln / S_p   [force per volume]     (Σ_jln f V = F_p exactly:
  momentum is transferred to round-off),

which are adjoint to each other (Σ_p u_p·F_p = Σ_jln u_jln·f_jln V_jln), so the exchange does no
spurious work.  Near the wall the kernel is cut by the domain and renormalised over the nodes
inside: no momentum leaves through the wall (Deen, van Sint Annaland & Kuipers, Chem. Eng. Sci.
62, 28 (2007) on smoothed-kernel CFD-DEM; the width against the bead size is discussed in
``docs/fluid.md``).  Vectors are transferred in Cartesian components of the tube's frame and
converted to the cylindrical components (r, θ, z) at each node, so the Cartesian sum is exact.

Kernels are numba functions over arrays; SI units.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = ["TransferGrid", "interpolate", "interpolate_scalar", "spread", "spread_scalar"]

_JIT = dict(cache=True, fastmath=False, error_model="numpy", boundscheck=False)
CUT = 3.0        # the kernel is cut at CUT·σ


class TransferGrid:
    """The nodes and volumes the kernel works on: ``r`` (nr,) ascending, ``ntheta`` (θ_l = l·2π/
    ntheta), ``z`` (nz,) uniform, ``length`` (the period when ``periodic``), ``w_r`` (nr,) radial
    quadrature weights, ``sigma`` the kernel width along the wall (θ arc and z) and ``sigma_r``
    across it [m] (default: ``sigma``)."""

    def __init__(self, r, ntheta, z, length, periodic, w_r, sigma, sigma_r=None):
        self.r = np.ascontiguousarray(r, dtype=np.float64)
        self.ntheta = int(ntheta)
        self.z = np.ascontiguousarray(z, dtype=np.float64)
        self.length = float(length)
        self.periodic = bool(periodic)
        self.w_r = np.ascontiguousarray(w_r, dtype=np.float64)
        self.sigma = float(sigma)
        self.sigma_r = float(sigma if sigma_r is None else sigma_r)
        if self.r.ndim != 1 or np.any(np.diff(self.r) <= 0):
            raise ValueError("TransferGrid: r must be ascending")
        dz = np.diff(self.z)
        if self.z.size > 1 and not np.allclose(dz, dz[0], rtol=1e-12, atol=0):
            raise ValueError("TransferGrid: z must be uniform")
        self.dz = float(dz[0]) if self.z.size > 1 else self.length
        self.dtheta = 2.0 * math.pi / self.ntheta
        if not (self.sigma > 0 and math.isfinite(self.sigma) and self.sigma_r > 0 and math.isfinite(self.sigma_r)):
            raise ValueError("TransferGrid: sigma and sigma_r must be positive")
        self._geo = np.array([self.dtheta, self.z[0], self.dz, self.length, float(self.periodic), self.sigma,
                              self.sigma_r])

    @property
    def shape(self):
        return (self.r.size, self.ntheta, self.z.size)

    def volumes(self) -> np.ndarray:
        """(nr, ntheta, nz) node volumes V [m³] (Σ V = the discrete tube volume)."""
        v = self.w_r[:, None, None] * self.dtheta * self.dz
        return np.broadcast_to(v, self.shape).copy()


def _cyl(x):
    x = np.ascontiguousarray(x, dtype=np.float64)
    return np.hypot(x[:, 0], x[:, 1]), np.arctan2(x[:, 1], x[:, 0]), x[:, 2]


def interpolate(grid: TransferGrid, x, u_cyl) -> np.ndarray:
    """The velocity (N, 3) [Cartesian, tube frame] at points x (N, 3) [tube frame] from the grid
    field u_cyl (3, nr, ntheta, nz) in cylindrical components (u_r, u_θ, u_z)."""
    rp, tp, zp = _cyl(x)
    u = np.ascontiguousarray(u_cyl, dtype=np.float64)
    out = np.empty((rp.size, 3))
    _interp(rp, tp, zp, grid.r, grid.w_r, grid.ntheta, grid.z.size, grid._geo, u, out)
    return out


def interpolate_scalar(grid: TransferGrid, x, q) -> np.ndarray:
    """The scalar field q (nr, ntheta, nz) at points x (N, 3) [tube frame], with the kernel of
    :func:`interpolate` (a weighted mean: a constant field is returned exactly)."""
    rp, tp, zp = _cyl(x)
    out = np.empty((rp.size, 1))
    _interp(rp, tp, zp, grid.r, grid.w_r, grid.ntheta, grid.z.size, grid._geo,
            np.ascontiguousarray(q, dtype=np.float64)[None], out)
    return out[:, 0]


def spread(grid: TransferGrid, x, force, out=None) -> np.ndarray:
    """Force density f (3, nr, ntheta, nz) [N/m³, cylindrical components] of point forces
    ``force`` (N, 3) [N, Cartesian, tube frame] at x (N, 3); added to ``out`` when given."""
    rp, tp, zp = _cyl(x)
    F = np.ascontiguousarray(force, dtype=np.float64)
    nr, nt, nz = grid.shape
    cart = np.zeros((3, nr, nt, nz))
    _spread(rp, tp, zp, F, grid.r, grid.w_r, nt, nz, grid._geo, cart)
    th = np.arange(nt) * grid.dtheta
    c, s = np.cos(th)[None, :, None], np.sin(th)[None, :, None]
    f = np.empty_like(cart)
    f[0] = cart[0] * c + cart[1] * s
    f[1] = -cart[0] * s + cart[1] * c
    f[2] = cart[2]
    if out is not None:
        out += f
        return out
    return f


def spread_scalar(grid: TransferGrid, x, q) -> np.ndarray:
    """Density (nr, ntheta, nz) [q per m³] of point amounts q (N,) at x (N, 3), with the kernel
    of :func:`spread` (Σ density·V = Σ q exactly); e.g. the beads' volume fraction."""
    rp, tp, zp = _cyl(x)
    out = np.zeros((1,) + grid.shape)
    _spread(rp, tp, zp, np.ascontiguousarray(q, dtype=np.float64).reshape(-1, 1), grid.r, grid.w_r, grid.ntheta,
            grid.z.size, grid._geo, out)
    return out[0]


@nb.njit(**_JIT)
def _window(rp, tp, zp, r, nt, nz, geo, wr, jr, wt, lt, wz, nzi):
    """The 1-D weights of one point: radial (wr at indices jr), azimuthal (wt at lt), axial (wz at
    nzi); returns their counts."""
    dth, z0, dz, L, periodic, sig, sig_r = geo[0], geo[1], geo[2], geo[3], geo[4] > 0.5, geo[5], geo[6]
    cut = CUT * sig
    i2s2 = 0.5 / (sig * sig)
    cut_r = CUT * sig_r
    i2s2_r = 0.5 / (sig_r * sig_r)
    nrr = 0
    for j in range(r.size):
        d = r[j] - rp
        if abs(d) <= cut_r:
            wr[nrr] = math.exp(-d * d * i2s2_r)
            jr[nrr] = j
            nrr += 1
    # azimuth: the arc r_p Δθ, the nodes within the cut (all of them near the axis)
    ntt = 0
    half = int(math.floor(cut / max(rp * dth, 1e-300))) + 1 if rp * math.pi > cut else nt
    if 2 * half + 1 >= nt:            # the window covers the circle: every node once
        for l in range(nt):
            a = l * dth - tp
            a -= 2.0 * math.pi * math.floor(a / (2.0 * math.pi) + 0.5)
            s = rp * a
            wt[ntt] = math.exp(-s * s * i2s2)
            lt[ntt] = l
            ntt += 1
    else:
        l0 = int(math.floor(tp / dth + 0.5))
        for k in range(-half, half + 1):
            l = l0 + k
            a = l * dth - tp
            s = rp * a
            if abs(s) <= cut:
                wt[ntt] = math.exp(-s * s * i2s2)
                lt[ntt] = l % nt
                ntt += 1
    nzz = 0
    half = int(math.floor(cut / dz)) + 1
    if periodic and 2 * half + 1 >= nz:     # the window covers the period: every node once
        for n in range(nz):
            d = z0 + n * dz - zp
            d -= L * math.floor(d / L + 0.5)
            if abs(d) <= cut:
                wz[nzz] = math.exp(-d * d * i2s2)
                nzi[nzz] = n
                nzz += 1
        return nrr, ntt, nzz
    n0 = int(math.floor((zp - z0) / dz + 0.5))
    for k in range(-half, half + 1):
        n = n0 + k
        d = z0 + n * dz - zp
        if abs(d) > cut:
            continue
        if periodic:
            n = n % nz
        elif n < 0 or n >= nz:
            continue
        wz[nzz] = math.exp(-d * d * i2s2)
        nzi[nzz] = n
        nzz += 1
    return nrr, ntt, nzz


@nb.njit(**_JIT)
def _scratch(cap):
    """The 1-D weight and index arrays of :func:`_window` for one point (cap entries each)."""
    return (np.empty(cap), np.empty(cap, np.int64), np.empty(cap), np.empty(cap, np.int64), np.empty(cap),
            np.empty(cap, np.int64))


@nb.njit(inline="always", **_JIT)
def _norm(a, b, c, wr, jr, w_r, wt, wz):
    """S_p / (Δθ Δz) = (Σ_j K_r w_j)(Σ_l K_θ)(Σ_n K_z): the kernel is separable."""
    sr = 0.0
    for ia in range(a):
        sr += wr[ia] * w_r[jr[ia]]
    st = 0.0
    for ib in range(b):
        st += wt[ib]
    sz = 0.0
    for ic in range(c):
        sz += wz[ic]
    return sr * st * sz


@nb.njit(parallel=True, **_JIT)
def _interp(rp, tp, zp, r, w_r, nt, nz, geo, u, out):
    """u_p = Σ K V u / S_p; the axial sums first (per radial and azimuthal node).  u (3, nr, nt,
    nz) in cylindrical components: then the turn of (u_r, u_θ) into Cartesian components at that
    azimuth, out (N, 3); u (1, nr, nt, nz), a scalar: out (N, 1)."""
    th = np.arange(nt) * geo[0]
    ct, st = np.cos(th), np.sin(th)
    cap = max(r.size, nt, nz) + 3
    vec = u.shape[0] == 3
    for p in nb.prange(rp.size):
        wr, jr, wt, lt, wz, nzi = _scratch(cap)
        a, b, c = _window(rp[p], tp[p], zp[p], r, nt, nz, geo, wr, jr, wt, lt, wz, nzi)
        s = _norm(a, b, c, wr, jr, w_r, wt, wz)
        ux = 0.0
        uy = 0.0
        uz = 0.0
        for ia in range(a):
            j = jr[ia]
            wj = wr[ia] * w_r[j]
            for ib in range(b):
                l = lt[ib]
                wjl = wj * wt[ib]
                if vec:
                    sr = 0.0
                    sq = 0.0
                    sz = 0.0
                    for ic in range(c):
                        n = nzi[ic]
                        k = wz[ic]
                        sr += k * u[0, j, l, n]
                        sq += k * u[1, j, l, n]
                        sz += k * u[2, j, l, n]
                    ux += wjl * (sr * ct[l] - sq * st[l])
                    uy += wjl * (sr * st[l] + sq * ct[l])
                    uz += wjl * sz
                else:
                    sz = 0.0
                    for ic in range(c):
                        sz += wz[ic] * u[0, j, l, nzi[ic]]
                    ux += wjl * sz
        if vec:
            if s > 0.0:
                out[p, 0] = ux / s
                out[p, 1] = uy / s
                out[p, 2] = uz / s
            else:
                out[p, 0] = 0.0
                out[p, 1] = 0.0
                out[p, 2] = 0.0
        else:
            out[p, 0] = ux / s if s > 0.0 else 0.0


#: the points are spread in this many fixed chunks, each onto a grid of its own, summed in
#: chunk order: the result does not depend on the number of threads
SPREAD_CHUNKS = 4


@nb.njit(parallel=True, **_JIT)
def _spread(rp, tp, zp, F, r, w_r, nt, nz, geo, cart):
    """cart[:, j, l, n] += F_p K/S_p for amounts F (npt, C) (C = 3: Cartesian force components;
    C = 1: a scalar): SPREAD_CHUNKS contiguous ranges of points in parallel (points may share
    nodes), each onto its own grid, then the grids summed in a fixed order."""
    npt = rp.size
    ncomp = F.shape[1]
    nch = SPREAD_CHUNKS if npt >= 4 * SPREAD_CHUNKS else 1
    part = np.zeros((nch,) + cart.shape)
    cap = max(r.size, nt, nz) + 3
    vol = geo[0] * geo[2]
    for ch in nb.prange(nch):
        wr, jr, wt, lt, wz, nzi = _scratch(cap)
        g = part[ch]
        p0 = (npt * ch) // nch
        p1 = (npt * (ch + 1)) // nch
        for p in range(p0, p1):
            a, b, c = _window(rp[p], tp[p], zp[p], r, nt, nz, geo, wr, jr, wt, lt, wz, nzi)
            s = _norm(a, b, c, wr, jr, w_r, wt, wz)
            if s <= 0.0:
                continue
            # f V summed over the nodes is F_p: f = F_p K / (S_p) with S_p = Σ K V (V = w_r Δθ Δz)
            q = 1.0 / (s * vol)
            for ia in range(a):
                j = jr[ia]
                kj = wr[ia] * q
                for ib in range(b):
                    l = lt[ib]
                    kjl = kj * wt[ib]
                    if ncomp == 3:
                        f0, f1, f2 = F[p, 0], F[p, 1], F[p, 2]
                        for ic in range(c):
                            n = nzi[ic]
                            k = kjl * wz[ic]
                            g[0, j, l, n] += f0 * k
                            g[1, j, l, n] += f1 * k
                            g[2, j, l, n] += f2 * k
                    else:
                        f0 = F[p, 0]
                        for ic in range(c):
                            g[0, j, l, nzi[ic]] += f0 * (kjl * wz[ic])
    for ch in range(nch):
        cart += part[ch]
