r"""The per-mode Stokes solve of the tube flow's implicit substep, factored.

Each Fourier mode (m, k) of :class:`dem_drum.fluid.solver.TubeFlow`'s substep solves, with the real
unknowns a = u_r, b = −iu_θ, c = −i sgn(k) u_z, d = (α+β)Δt p, q = |k| and the implicit coefficient
C = βΔtν (SI; radial operators collocated at the interior nodes, no-slip at the wall node, the
divergence at every node):

.. math::

    (1 − C𝓛_v)a − C\frac{2m}{r^2}b + ∂_r d = f_a,\quad (1 − C𝓛_v)b − C\frac{2m}{r^2}a + \frac{m}{r}d = f_b,
    \quad (1 − C𝓛_m)c + q d = f_c,\quad (∂_r + \tfrac1r)a − \tfrac{m}{r}b − q c = 0,

𝓛_v = 𝓛_m − 1/r², 𝓛_m = ∂_r² + (1/r)∂_r − m²/r² − q² (:meth:`TubeFlow._mode_matrices` writes it
as one dense matrix; the tests solve that and compare).  Three exact steps make it cheap:

1. **u_±.** s = a + b and t = a − b (u_r ∓ iu_θ) decouple the velocity's viscous part into
   scalar Helmholtz operators of order m − 1 and m + 1 (Orszag & Patera, J. Fluid Mech. 128 (1983)
   347, §2): (1 − C𝓛_{m−1})s + (∂_r + m/r)d = f_a + f_b, (1 − C𝓛_{m+1})t + (∂_r − m/r)d = f_a − f_b.
2. **Diagonalisation** (Haidvogel & Zang, J. Comput. Phys. 30 (1979) 167): with the wall value
   zero, each operator is, on the interior nodes, 1 + Cq² − C L_j with L_j = ∂_r² + (1/r)∂_r − j²/r²
   (Dirichlet, parity-reduced, independent of q and of the step).  L_j = V diag(μ) V⁻¹ once per
   (m, component); then (1 + Cq² − CL_j)⁻¹ = V diag(1/(1 + Cq² − Cμ)) V⁻¹ for every q and every
   substep, applied to all q of an m by two matrix–matrix products.  The eigenvalues of these
   Chebyshev operators are real and negative (Gottlieb & Lustman, SIAM J. Numer. Anal. 20 (1983)
   909, for the second derivative; checked here on every grid built, with cond(V) ≤ 11 up to
   nr = 80), so the factorisation is as accurate as the dense solve.
3. **The pressure's Schur complement.** With w = H⁻¹f the velocity without pressure, the
   divergence rows give S d = Div w with S = Div H⁻¹ Grad (n × n per (m, q), stored inverted per
   substep: 1/9 of the dense velocity inverse), and u = w − H⁻¹ Grad d.  The block elimination is
   exact, so the velocity is divergence-free at every node (wall included) and zero at the wall
   to round-off, as with the dense solve.

The mean mode (m, k) = (0, 0) has u_r ≡ 0 and no pressure: b and c obey the scalar diffusion
equations alone.

Layout: the right-hand side and the solution are compact spectral arrays (3, n, M+1, 2K+1); the
solve works on real columns (M+1, 3, n−1, K+1, 4) — per (m, q) the interior rows of (s, t, c) and
the columns Re(+q), Im(+q), Re(−q), Im(−q) — gathered and scattered in one pass each.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from ..errors import InputError

__all__ = ["ModeSolver", "ModeOperators"]

_JIT = dict(cache=True, fastmath=False, error_model="numpy", boundscheck=False)


#: the unit factors that make each mode's system real: (a, b, c) = (u_r, −iu_θ, −i sgn(k) u_z),
#: per component (rows) for the columns +q and −q (q = |k|)
MODE_FACTORS = np.array([[1.0, 1.0], [-1j, -1j], [-1j, 1j]])


@nb.njit(**_JIT)
def _columns(spec, X, factors, forward):
    """Between the compact spectral layout spec (3, n, M+1, 2K+1) (columns k = 0 … K, then
    −K … −1) and the real columns X (M+1, 3, n−1, K+1, 4) of the solve: per (m, q = |k|) the
    columns Re(+q), Im(+q), Re(−q), Im(−q) (zero for q = 0) of s = a + b, t = a − b and c on the
    interior nodes, (a, b, c) the components times :data:`MODE_FACTORS` (±1, ±i: exchanges and
    sign flips, exact).  ``forward``: the right-hand sides spec → X (the wall rows are not used,
    the wall value being zero; the mean mode's a is dropped, u_r ≡ 0 there); otherwise the
    solutions X → spec, a = (s + t)/2, b = (s − t)/2, times the conjugate factors, wall rows zero."""
    n = spec.shape[1]
    nk = spec.shape[3]
    for m in range(X.shape[0]):
        for q in range(X.shape[3]):
            for side in range(2):
                if side == 1 and q == 0:
                    if forward:
                        X[m, :, :, 0, 2:] = 0.0
                    continue
                k = q if side == 0 else nk - q
                ca, cb = 2 * side, 2 * side + 1
                if forward:
                    mean = m == 0 and q == 0
                    for i in range(n - 1):
                        a = 0.0j if mean else spec[0, i, m, k] * factors[0, side]
                        b = spec[1, i, m, k] * factors[1, side]
                        c = spec[2, i, m, k] * factors[2, side]
                        X[m, 0, i, q, ca] = a.real + b.real
                        X[m, 0, i, q, cb] = a.imag + b.imag
                        X[m, 1, i, q, ca] = a.real - b.real
                        X[m, 1, i, q, cb] = a.imag - b.imag
                        X[m, 2, i, q, ca] = c.real
                        X[m, 2, i, q, cb] = c.imag
                else:
                    for i in range(n - 1):
                        sr, si = X[m, 0, i, q, ca], X[m, 0, i, q, cb]
                        tr, ti = X[m, 1, i, q, ca], X[m, 1, i, q, cb]
                        spec[0, i, m, k] = complex(0.5 * (sr + tr), 0.5 * (si + ti)) * np.conj(factors[0, side])
                        spec[1, i, m, k] = complex(0.5 * (sr - tr), 0.5 * (si - ti)) * np.conj(factors[1, side])
                        spec[2, i, m, k] = complex(X[m, 2, i, q, ca], X[m, 2, i, q, cb]) * np.conj(factors[2, side])
                    for j in range(3):
                        spec[j, n - 1, m, k] = 0.0


@nb.njit(**_JIT)
def _schur_apply(Sinv, rp, d):
    """d[m, :, q, :] = S⁻¹(m, q) rp[m, :, q, :] for the (M+1, n, K+1, 4) layout of both (the four
    columns of a mode at once; one pass over the stored inverses, which is what it costs)."""
    n = Sinv.shape[2]
    for m in range(Sinv.shape[0]):
        for q in range(Sinv.shape[1]):
            for i in range(n):
                a0 = a1 = a2 = a3 = 0.0
                for j in range(n):
                    s = Sinv[m, q, i, j]
                    a0 += s * rp[m, j, q, 0]
                    a1 += s * rp[m, j, q, 1]
                    a2 += s * rp[m, j, q, 2]
                    a3 += s * rp[m, j, q, 3]
                d[m, i, q, 0] = a0
                d[m, i, q, 1] = a1
                d[m, i, q, 2] = a2
                d[m, i, q, 3] = a3


@dataclass(frozen=True)
class ModeOperators:
    """What one implicit coefficient C = βΔtν needs: the Helmholtz factors 1/(1 + Cq² − Cμ)
    ``factors`` (M+1, 3, n−1, K+1, 4) (the same for the four columns of a mode), ``factors_q`` the
    same with the u_z rows times q (the −q of the divergence and the q of the gradient), and the
    inverse Schur complements ``schur_inv`` S⁻¹ (M+1, K+1, n, n) (zero for the mean mode, which
    has no pressure)."""

    c: float
    factors: np.ndarray
    factors_q: np.ndarray
    schur_inv: np.ndarray

    @property
    def nbytes(self) -> int:
        return self.factors.nbytes + self.factors_q.nbytes + self.schur_inv.nbytes


class ModeSolver:
    """The factored per-mode solve on the radial nodes ``r`` (n,) (the last one the wall) with the
    parity-reduced derivative matrices ``D1``, ``D2`` ({±1: (n, n)}) of :mod:`.radial` (scaled to
    the radius), for the modes m = 0 … M and q = 2πj/L, j = 0 … K.

    Built once per grid (the eigen-decompositions do not depend on the step); :meth:`operators`
    gives what one substep coefficient needs, :meth:`solve` applies it."""

    def __init__(self, r: np.ndarray, D1: dict, D2: dict, M: int, K: int, length: float):
        n = r.size
        self.n, self.M, self.K = n, int(M), int(K)
        self.q = 2.0 * np.pi * np.arange(self.K + 1) / float(length)
        ri = r[:-1]
        E = np.eye(n)[:, :-1]                         # interior velocity nodes → all nodes
        self.mu = np.empty((M + 1, 3, n - 1))
        self.V = np.empty((M + 1, 3, n - 1, n - 1))
        self.Vinv = np.empty_like(self.V)
        self.P = np.empty((M + 1, n, 3 * (n - 1)))    # Div_j V_j, side by side (s, t, c; c without −q)
        self.Q = np.empty((M + 1, 3 * (n - 1), n))    # V_j⁻¹ Grad_j, stacked (c without q)
        for m in range(M + 1):
            sv = -1 if m % 2 == 0 else 1              # parity of u_r, u_θ; u_z and p have −sv
            sp = -sv
            ops = ((sv, m - 1), (sv, m + 1), (sp, m))
            div = (0.5 * (D1[sv] + np.diag((1.0 - m) / r)),          # coefficient of s
                   0.5 * (D1[sv] + np.diag((1.0 + m) / r)),          # of t
                   -np.eye(n))                                         # of c (times q)
            grad = ((D1[sp] + np.diag(m / r))[:-1],                     # in the s equation
                    (D1[sp] - np.diag(m / r))[:-1],                     # in the t equation
                    E.T)                                                # in the c equation (times q)
            for j, (par, order) in enumerate(ops):
                L = (D2[par] + D1[par] / r[:, None])[:-1, :-1] - np.diag(order * order / ri ** 2)
                mu, V = np.linalg.eig(L)
                if np.iscomplexobj(mu) or np.max(mu) >= 0.0:
                    raise InputError(f"fluid.grid.nr: the radial operator of order {order} on {n} nodes "
                                     "has eigenvalues that are not real and negative; choose another nr")
                Vinv = np.linalg.inv(V)
                self.mu[m, j], self.V[m, j], self.Vinv[m, j] = mu, V, Vinv
                sl = slice(j * (n - 1), (j + 1) * (n - 1))
                self.P[m, :, sl] = div[j][:, :-1] @ V
                self.Q[m, sl, :] = Vinv @ grad[j]

    def operators(self, c: float) -> ModeOperators:
        """The factors and the inverse Schur complements for the implicit coefficient ``c`` [m²]
        (c = 0: the projection)."""
        n, M, K = self.n, self.M, self.K
        F = 1.0 / (1.0 + c * self.q[None, None, None, :] ** 2 - c * self.mu[..., None])   # (M+1, 3, n−1, K+1)
        S = np.empty((M + 1, K + 1, n, n))
        for m in range(M + 1):
            G = F[m].copy()
            G[2] *= self.q[None, :] ** 2             # −q (Div) × q (Grad) on c: P, Q hold −1 and 1
            Gs = G.transpose(2, 0, 1).reshape(K + 1, 3 * (n - 1))
            S[m] = np.matmul(self.P[m][None] * Gs[:, None, :], self.Q[m][None])
        S[0, 0] = np.eye(n)                          # the mean mode: no pressure (set to zero below)
        Sinv = np.linalg.inv(S)
        Sinv[0, 0] = 0.0
        Fx = np.repeat(F[..., None], 4, axis=-1)
        Fq = Fx.copy()
        Fq[:, 2] *= self.q[None, None, :, None]
        return ModeOperators(float(c), Fx, Fq, Sinv)

    def solve(self, ops: ModeOperators, rhs: np.ndarray) -> np.ndarray:
        """The velocity (compact spectral layout (3, n, M+1, 2K+1), zero at the wall) that solves
        the mode systems with the momentum right-hand side ``rhs`` (same layout; its wall rows
        are not used)."""
        n, M, K = self.n, self.M, self.K
        ni = n - 1
        C = 4 * (K + 1)
        X = np.empty((M + 1, 3, ni, K + 1, 4))
        _columns(np.ascontiguousarray(rhs), X, MODE_FACTORS, True)
        Y0 = np.matmul(self.Vinv, X.reshape(M + 1, 3, ni, C)).reshape(X.shape)      # V⁻¹f
        Z = Y0 * ops.factors_q                                                      # Λ⁻¹V⁻¹f, u_z rows × q
        rp = np.matmul(self.P, Z.reshape(M + 1, 3 * ni, C))                         # Div w (M+1, n, C)
        d = np.empty((M + 1, n, K + 1, 4))
        _schur_apply(ops.schur_inv, rp.reshape(M + 1, n, K + 1, 4), d)              # the pressure
        g = np.matmul(self.Q, d.reshape(M + 1, n, C)).reshape(X.shape)              # V⁻¹ Grad d (u_z: /q)
        Y = Y0 * ops.factors
        Y -= g * ops.factors_q                                                      # Λ⁻¹V⁻¹(f − Grad d)
        U = np.matmul(self.V, Y.reshape(M + 1, 3, ni, C)).reshape(X.shape)
        out = np.empty((3, n, M + 1, 2 * K + 1), dtype=complex)
        _columns(out, U, MODE_FACTORS, False)
        return out
