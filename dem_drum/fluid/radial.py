r"""Radial discretisation: Chebyshev collocation on [−R, R] restricted to r ∈ (0, R] by parity.

Trefethen, *Spectral Methods in MATLAB* (SIAM 2000), ch. 11: a smooth field on the disc has,
in azimuthal mode m, radial profiles f(−r) = s·f(r) with s = ±1 fixed by m and the component
(scalars and u_z: s = (−1)^m; u_r and u_θ: s = (−1)^{m+1}, because the point (−r, θ) is
(r, θ + π) and the unit vectors r̂, θ̂ change sign there).  Collocating on the Chebyshev–Gauss–
Lobatto points x_j = −cos(πj/N) of [−1, 1] with N odd puts no node at r = 0 (no pole problem)
and 2·nr = N + 1 nodes, nr of them in (0, 1].  A derivative of f on the positive half is
D f = (D_full[P, P] + s·D_full[P, P̄]) f_P, where P are the positive nodes and P̄ their mirrors.

The first spacing at the wall is R(1 − cos(π/N)) ≈ π²R/(2N²) (N = 2nr − 1): nr = 40 gives
9.4 µm at R = 11.865 mm.  Node j from the wall sits at R − r ≈ R(πj/N)²/2, so a layer of
thickness δ holds the nodes j ≤ (N/π)√(2δ/R); five of them (wall included) need
nr ≥ 2π√(R/(2δ)) + 1/2: nr ≥ 34 for √(ν/Ω) = 0.21 mm at 3.5 Hz (nr = 40: 5 nodes, 48: 6).

Quadrature (:func:`radial_weights`): weights w_i with Σ w_i g(r_i) = ∫_0^R g(r) r dr exact for
every even polynomial g of degree ≤ 2nr − 2 (the span of the even Chebyshev polynomials
T_0 … T_{2nr−2} interpolated on the nodes); |û|² of every mode and the m = 0 scalars are even.
"""

from __future__ import annotations

import numpy as np

__all__ = ["cheb", "half_grid", "radial_weights"]


def cheb(n: int):
    """Chebyshev differentiation matrix on x_j = cos(πj/n), j = 0..n (Trefethen, program cheb.m)."""
    if n == 0:
        return np.zeros((1, 1)), np.ones(1)
    x = np.cos(np.pi * np.arange(n + 1) / n)
    c = np.ones(n + 1)
    c[0] = c[-1] = 2.0
    c *= (-1.0) ** np.arange(n + 1)
    X = np.tile(x, (n + 1, 1)).T
    dX = X - X.T
    D = np.outer(c, 1.0 / c) / (dX + np.eye(n + 1))
    D -= np.diag(D.sum(axis=1))
    return D, x


def half_grid(nr: int):
    """Nodes x ∈ (0, 1] ascending (the last is the wall x = 1) and the parity-reduced first and
    second derivative matrices: ``(x, {+1: D1, -1: D1}, {+1: D2, -1: D2})`` on [0, 1]."""
    if nr < 2:
        raise ValueError("nr must be at least 2")
    n = 2 * nr - 1                      # odd: no node at x = 0
    D, x = cheb(n)
    # cheb() orders nodes from x = 1 down to −1; the positive ones are j = 0 .. nr−1
    pos = np.arange(nr)[::-1]           # ascending in x
    mir = n - pos                       # x_{n−j} = −x_j
    D2 = D @ D
    d1 = {s: D[np.ix_(pos, pos)] + s * D[np.ix_(pos, mir)] for s in (1, -1)}
    d2 = {s: D2[np.ix_(pos, pos)] + s * D2[np.ix_(pos, mir)] for s in (1, -1)}
    return x[pos].copy(), d1, d2


def radial_weights(x: np.ndarray) -> np.ndarray:
    """Weights w with Σ w_i g(x_i) = ∫_0^1 g(x) x dx for even polynomials g of degree ≤ 2nr − 2."""
    nr = x.size
    j = np.arange(nr)
    B = np.cos(2 * j[:, None] * np.arccos(np.clip(x[None, :], -1.0, 1.0)))   # T_{2j}(x_i)
    # moments ∫_0^1 T_{2j}(x) x dx by Gauss–Legendre (exact: polynomial of degree 2nr − 1)
    gx, gw = np.polynomial.legendre.leggauss(nr + 2)
    gx = 0.5 * (gx + 1.0)
    gw = 0.5 * gw
    mu = (np.cos(2 * j[:, None] * np.arccos(gx[None, :])) * (gx * gw)[None, :]).sum(axis=1)
    return np.linalg.solve(B, mu)
