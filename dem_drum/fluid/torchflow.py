r"""The tube flow's step on PyTorch tensors: the same scheme as :class:`~dem_drum.fluid.solver.
TubeFlow` (Spalart–Moser–Rogers RK3/Crank–Nicolson, Fourier in θ and z with the 2/3 rule,
Chebyshev in r, the factored per-mode Stokes solve of :mod:`.modesolve`), written on tensors so
that it runs on a CUDA GPU (``fluid.grid.backend: torch``, ``fluid.grid.device: cuda``) as on the
CPU (``device: cpu``), in float64 / complex128.

Why PyTorch: the step is FFTs in θ and z plus batched dense products of small radial matrices
(n_r ≤ 80) over all modes at once — what cuFFT and batched GEMM do well — and Taichi, which runs
the DEM on the GPU, has no FFT.  PyTorch gives both on the CPU and on CUDA from one code, so the
GPU path is tested on the CPU against the reference solver (tests/test_fluid_torch.py: the same
step to round-off, the spin-up and Kelvin-mode validations through it).

What is on the device and what is not
-------------------------------------
* Built once on the host, by the reference solver's own construction (:class:`TubeFlow`,
  :class:`~.modesolve.ModeSolver`: radial matrices, eigen-decompositions, inverse Schur
  complements), then copied to the device; rebuilt and copied again when Δt changes.
* On the device: the spectral state û, the explicit terms (curl, transforms, u×ω, the stability
  bound λ_adv, Coriolis, Euler force, body force), the three implicit solves, the wall impulse.
* Across the seam (per fluid step, as the DEM's kicks need them): the body force is handed in as
  a host array (3, n_r, n_θ, n_z) and copied to the device from its first non-zero radial row;
  :meth:`TorchTubeFlow.velocity` copies the physical velocity back (cached per state).  The state
  û that :attr:`uh` shows is a host copy (read-only; setting :attr:`uh` copies it to the device),
  so the diagnostics (energy, momentum), checkpoints and the closed tube's end walls
  (:class:`~.plugs.FaceConstraint`, applied on the host after each substep's solve) are the
  reference solver's own code.  The closed tube therefore moves û to the host three times a step:
  correct, but the end walls are not accelerated.

The arithmetic is the reference solver's, operation by operation, with the same association of
sums except inside the library's FFTs and matrix products, so the two agree to round-off
(≈1e-15 relative per step), not bit for bit.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from ..errors import InputError
from .modesolve import MODE_FACTORS
from .solver import TubeFlow, _first_nonzero_row

__all__ = ["TorchTubeFlow", "torch_device"]


def _torch():
    try:
        import torch
    except ImportError:                                            # pragma: no cover - depends on the install
        raise InputError("fluid.grid.backend: 'torch' needs PyTorch (pip install 'dem-drum[gpu]' or pip install torch)")
    return torch


def torch_device(name: str):
    """The torch device ``name`` ('cpu', 'cuda', 'cuda:N'), checked to exist."""
    torch = _torch()
    try:
        dev = torch.device(name)
    except (RuntimeError, TypeError) as exc:
        raise InputError(f"fluid.grid.device: {name!r} is not a device ({exc})")
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise InputError(f"fluid.grid.device: {name!r} asked for, but PyTorch sees no CUDA device")
    if dev.type not in ("cpu", "cuda"):
        raise InputError(f"fluid.grid.device: must be 'cpu' or 'cuda[:N]', got {name!r}")
    return dev


class TorchTubeFlow(TubeFlow):
    """:class:`TubeFlow` with its step on PyTorch tensors on ``device`` (module docstring); the
    other parameters and the interface are :class:`TubeFlow`'s."""

    def __init__(self, radius: float, length: float, nu: float, rho: float, nr: int, ntheta: int,
                 nz: int, dt: float, omega_max: float = 0.0, workers: Optional[int] = None,
                 axis_filter: bool = True, advection_precision: str = "f64", device: str = "cpu"):
        self._tt = _torch()
        self.device = torch_device(device)
        self._uh_t = None
        self._uh_host = None
        self._ops_t = None
        super().__init__(radius, length, nu, rho, nr, ntheta, nz, dt, omega_max=omega_max, workers=workers,
                         axis_filter=axis_filter, advection_precision=advection_precision)
        self._upload_grid()
        self._upload_ops()
        self._phys_t = (None, None)          # (the device state, its physical velocity on the device)

    @staticmethod
    def _backend_options(grid) -> dict:
        return {"device": grid.device}

    # ------------------------------------------------------------------ host ↔ device
    def _dev(self, a):
        return self._tt.as_tensor(np.ascontiguousarray(a), device=self.device)

    @property
    def uh(self) -> np.ndarray:
        """The compact spectral state (3, nr, M+1, 2K+1), a read-only host copy of the device's."""
        if self._uh_host is None:
            h = self._uh_t.cpu().numpy().copy()
            h.flags.writeable = False
            self._uh_host = h
        return self._uh_host

    @uh.setter
    def uh(self, value) -> None:
        self._uh_t = self._dev(np.asarray(value, dtype=complex))
        self._uh_host = None

    def _upload_grid(self) -> None:
        """The grid's fixed arrays on the device: the radial operators per (component, m) in the
        parities of :meth:`TubeFlow._apply_r3`, the mode solve's matrices."""
        M, n = self.M, self.nr
        D1 = np.empty((3, M + 1, n, n))
        Lr = np.empty((3, M + 1, n, n))
        for m in range(M + 1):
            sv, sp = self._parities(m)
            for c, s in ((0, sv), (1, sv), (2, sp)):
                D1[c, m] = self._D1[s]
                Lr[c, m] = self._Lr[s]
        self._D1_t, self._Lr_t = self._dev(D1), self._dev(Lr)
        self._r_t = self._dev(self.r)
        self._m_t = self._dev(self.m.astype(float))
        self._k_t = self._dev(self.kwave)
        self._wint, self._wint_r = self._dev(self._wint), self._dev(self._wint_r)
        self._hr_t = self._dev(self._hr)
        self._mask_t = None if self._axis_mask is None else self._dev(self._axis_mask)
        ms = self._modes
        self._V_t, self._Vinv_t = self._dev(ms.V), self._dev(ms.Vinv)
        self._P_t, self._Q_t = self._dev(ms.P), self._dev(ms.Q)
        self._fac_t = self._dev(MODE_FACTORS)
        K = self.K
        self._kneg_t = self._dev(np.array([0] + [2 * K + 1 - q for q in range(1, K + 1)], dtype=np.int64))

    def _upload_ops(self) -> None:
        """The substeps' operators (they depend on Δt) and the advective bound's wavenumbers."""
        self._ops_t = [(self._dev(o.factors), self._dev(o.factors_q), self._dev(o.schur_inv)) for o in self._ops]
        mr, kz = self._wavenumbers
        self._mr_t, self._kz = self._dev(mr), float(kz)

    def _step_operators(self) -> None:
        super()._step_operators()
        if self._ops_t is not None:
            self._upload_ops()

    # ------------------------------------------------------------------ the scheme on tensors
    def _to_spec_t(self, f):
        """As :meth:`TubeFlow._to_spec`: physical (…, nθ, nz) → compact spectral (…, M+1, 2K+1)."""
        fft = self._tt.fft
        F = fft.rfft(f, dim=-2, norm="forward")[..., : self.M + 1, :]
        F = fft.fft(F, dim=-1, norm="forward")
        return self._tt.cat([F[..., : self.K + 1], F[..., self.nz - self.K:]], dim=-1)

    def _to_phys_t(self, fh):
        """As :meth:`TubeFlow._to_phys`: compact spectral → physical, modes m > M and the
        discarded k zero."""
        torch, K, M = self._tt, self.K, self.M
        G = torch.zeros(fh.shape[:-2] + (self.ntheta // 2 + 1, self.nz), dtype=fh.dtype, device=self.device)
        G[..., : M + 1, : K + 1] = fh[..., : K + 1]
        if K > 0:
            G[..., : M + 1, self.nz - K:] = fh[..., K + 1:]
        G[..., : M + 1, :] = torch.fft.ifft(G[..., : M + 1, :], dim=-1, norm="forward")
        return torch.fft.irfft(G, n=self.ntheta, dim=-2, norm="forward")

    def _apply_r3_t(self, mats, uh):
        """The parity-reduced radial matrices ``mats`` (3, M+1, n, n) applied to the profiles of
        all three components (3, n, M+1, nk) in one batched product (real matrices on the real
        and imaginary parts side by side)."""
        torch = self._tt
        X = torch.view_as_real(uh.permute(0, 2, 1, 3).contiguous())          # (3, M+1, n, nk, 2)
        s = X.shape
        Y = torch.matmul(mats, X.reshape(s[0], s[1], s[2], -1)).reshape(s)
        return torch.view_as_complex(Y).permute(0, 2, 1, 3)

    def _laplacian(self, uh):
        r = self._r_t[:, None, None]
        m = self._m_t[None, :, None]
        k2 = (self._k_t ** 2)[None, None, :]
        out = self._apply_r3_t(self._Lr_t, uh) - (m * m / r ** 2 + k2) * uh
        ur, ut = uh[0], uh[1]
        out[0] += -ur / r ** 2 - 2j * m * ut / r ** 2
        out[1] += -ut / r ** 2 + 2j * m * ur / r ** 2
        return out

    def _explicit(self, uh, omega: float, alpha: float, fh, check: bool):
        """As :meth:`TubeFlow._explicit`: N = u×ω − 2Ωẑ×u − αẑ×x + f, and with ``check`` the
        stability bound λ_adv on the field (UnstableError above √3)."""
        torch = self._tt
        r = self._r_t[:, None, None]
        im = 1j * self._m_t[None, :, None]
        ik = 1j * self._k_t[None, None, :]
        dr = self._apply_r3_t(self._D1_t, uh)
        single = self.advection_precision == "f32"
        U = self._phys_t[1] if (self._phys_t[0] is uh and not single) else None   # as TubeFlow._explicit
        parts = [im * uh[2] / r - ik * uh[1],                     # ω_r = (1/r)∂_θu_z − ∂_zu_θ
                 ik * uh[0] - dr[2],                              # ω_θ = ∂_zu_r − ∂_ru_z
                 dr[1] + uh[1] / r - im * uh[0] / r]              # ω_z = ∂_ru_θ + u_θ/r − (1/r)∂_θu_r
        S = torch.stack(parts if U is not None else parts + [uh[0], uh[1], uh[2]])
        P = self._to_phys_t(S.to(torch.complex64) if single else S)
        if U is None:
            U = P[3:6]
        W = P[0:3]
        nl = torch.stack([U[1] * W[2] - U[2] * W[1], U[2] * W[0] - U[0] * W[2], U[0] * W[1] - U[1] * W[0]])
        if check:
            v = U[0].abs() / self._hr_t[:, None, None] + U[1].abs() * self._mr_t[:, None, None] + U[2].abs() * self._kz
            self._check_bound(float(v.max()), omega)
        N = self._to_spec_t(nl)
        if single:
            N = N.to(torch.complex128)
        if self._mask_t is not None:
            N = N * self._mask_t
        return self._add_linear(N, uh, omega, alpha, fh, self._r_t)

    def _solve_t(self, ops, rhs):
        """As :meth:`ModeSolver.solve` (the gather of :func:`.modesolve._columns`, the factored
        solve, the scatter), on the device."""
        torch = self._tt
        n, M, K = self.nr, self.M, self.K
        ni, C = n - 1, 4 * (K + 1)
        factors, factors_q, schur_inv = ops
        f = self._fac_t
        S = rhs[:, :ni]                                               # (3, ni, M+1, nk)
        cols = []
        for side, Sx in ((0, S[..., : K + 1]), (1, S.index_select(-1, self._kneg_t))):
            a = Sx[0] * f[0, side]
            if side == 0:
                a = a.clone()
                a[:, 0, 0] = 0.0                                      # the mean mode: u_r ≡ 0
            b = Sx[1] * f[1, side]
            st = torch.stack([a + b, a - b, Sx[2] * f[2, side]])       # (3, ni, M+1, K+1): s, t, c
            if side == 1:
                st[..., 0] = 0.0                                      # q = 0 has no −q column
            cols += [st.real, st.imag]
        X = torch.stack(cols, dim=-1).permute(2, 0, 1, 3, 4).contiguous()     # (M+1, 3, ni, K+1, 4)
        Y0 = torch.matmul(self._Vinv_t, X.reshape(M + 1, 3, ni, C)).reshape(X.shape)
        Z = Y0 * factors_q
        rp = torch.matmul(self._P_t, Z.reshape(M + 1, 3 * ni, C)).reshape(M + 1, n, K + 1, 4)
        d = torch.matmul(schur_inv, rp.permute(0, 2, 1, 3)).permute(0, 2, 1, 3).contiguous()   # the pressure
        g = torch.matmul(self._Q_t, d.reshape(M + 1, n, C)).reshape(X.shape)
        Y = Y0 * factors - g * factors_q
        Uc = torch.matmul(self._V_t, Y.reshape(M + 1, 3, ni, C)).reshape(X.shape).permute(1, 2, 0, 3, 4)
        out = torch.zeros((3, n, M + 1, 2 * K + 1), dtype=rhs.dtype, device=self.device)
        for side in (0, 1):
            s = torch.complex(Uc[0, ..., 2 * side], Uc[0, ..., 2 * side + 1])
            t = torch.complex(Uc[1, ..., 2 * side], Uc[1, ..., 2 * side + 1])
            c = torch.complex(Uc[2, ..., 2 * side], Uc[2, ..., 2 * side + 1])
            abc = torch.stack([0.5 * (s + t) * f[0, side].conj(), 0.5 * (s - t) * f[1, side].conj(),
                               c * f[2, side].conj()])                # (3, ni, M+1, K+1)
            if side == 0:
                out[:, :ni, :, : K + 1] = abc
            elif K > 0:
                out[:, :ni, :, K + 1:] = abc[..., 1:].flip(-1)        # k = −q sits at 2K+1−q
        return out

    # ------------------------------------------------------------------ the step's hooks
    def _state(self):
        return self._uh_t

    def _set_stepped(self, u) -> None:
        self._uh_t = u
        self._uh_host = None

    def _force_spec(self, force: np.ndarray):
        """The body force's spectrum on the device, transformed from its first non-zero radial row."""
        j0 = _first_nonzero_row(force)
        fh = self._tt.zeros((3, self.nr, self.M + 1, 2 * self.K + 1), dtype=self._tt.complex128, device=self.device)
        if j0 < self.nr:
            fh[:, j0:] = self._to_spec_t(self._dev(force[:, j0:]))
        return fh

    def _substep_solve(self, j: int, rhs):
        unew = self._solve_t(self._ops_t[j], rhs)
        if self.substep_constraint is not None:              # the closed tube's faces: on the host
            unew = self._dev(self.substep_constraint(j, unew.cpu().numpy()))
        return unew

    def velocity(self) -> np.ndarray:
        """(u_r, u_θ, u_z) [m/s] on the physical grid (3, nr, ntheta, nz), a read-only host copy
        (computed on the device once per state; the next step's explicit terms reuse it there)."""
        if self._phys_t[0] is not self._uh_t:
            P = self._to_phys_t(self._uh_t)
            h = P.cpu().numpy()
            h.flags.writeable = False
            self._phys_t = (self._uh_t, P)
            self._phys_cache = (self._uh_t, h)
        return self._phys_cache[1]
