r"""Lab frame ↔ tube frame (the one place where the transformation is stated).

The tube turns about +ẑ at Ω(t); its angle φ(t) = ∫Ω dt is counted counter-clockwise from the
lab x axis (gravity along −y).  A point fixed in the tube at x′ (tube-frame Cartesian) is at
x_lab = Q(φ)x′, Q(φ) the rotation by φ about ẑ.  The solver's u is the velocity relative to rigid
rotation with the tube, in tube-frame components, so

.. math::  v_{lab}(x_{lab}) = Ω ẑ×x_{lab} + Q(φ)\,u(Q(φ)^T x_{lab}),

and conversely u = Q(φ)^T(v_lab − Ωẑ×x_lab) at x′ = Q(φ)^T x_lab.  Gravity −gŷ seen from the
tube is −g Q(φ)^T ŷ, which turns at −Ω.  Cylindrical tube-frame coordinates (r, θ′, z) of a point:
θ′ = θ_lab − φ.  All arrays have the Cartesian components on the last axis; SI units.
"""

from __future__ import annotations

import numpy as np

__all__ = ["rotation_matrix", "to_lab", "from_lab", "cyl_to_cart", "cart_to_cyl"]


def rotation_matrix(phi: float) -> np.ndarray:
    """Q(φ): rotation by φ [rad] about ẑ."""
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _omega_cross(omega: float, x: np.ndarray) -> np.ndarray:
    out = np.zeros_like(x, dtype=float)
    out[..., 0] = -omega * x[..., 1]
    out[..., 1] = omega * x[..., 0]
    return out


def to_lab(x_lab, u_tube, phi: float, omega: float) -> np.ndarray:
    """Lab-frame velocity [m/s] at lab points ``x_lab`` (…, 3) from the solver's relative velocity
    ``u_tube`` (…, 3, tube-frame Cartesian components at those points), tube angle φ, rate Ω."""
    x_lab = np.asarray(x_lab, dtype=float)
    u_tube = np.asarray(u_tube, dtype=float)
    return _omega_cross(omega, x_lab) + u_tube @ rotation_matrix(phi).T


def from_lab(x_lab, v_lab, phi: float, omega: float):
    """(x_tube, u_tube): tube-frame Cartesian position and relative velocity of lab points
    ``x_lab`` (…, 3) moving at ``v_lab`` (…, 3)."""
    x_lab = np.asarray(x_lab, dtype=float)
    v_lab = np.asarray(v_lab, dtype=float)
    Q = rotation_matrix(phi)
    return x_lab @ Q, (v_lab - _omega_cross(omega, x_lab)) @ Q


def cyl_to_cart(theta, v_cyl) -> np.ndarray:
    """Cartesian components of vectors given as (v_r, v_θ, v_z) (…, 3) at azimuth θ (…)."""
    theta = np.asarray(theta, dtype=float)
    v = np.asarray(v_cyl, dtype=float)
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1], v[..., 2]], axis=-1)


def cart_to_cyl(x, v) -> np.ndarray:
    """(v_r, v_θ, v_z) (…, 3) of Cartesian vectors v (…, 3) at Cartesian points x (…, 3)."""
    x = np.asarray(x, dtype=float)
    v = np.asarray(v, dtype=float)
    th = np.arctan2(x[..., 1], x[..., 0])
    c, s = np.cos(th), np.sin(th)
    return np.stack([c * v[..., 0] + s * v[..., 1], -s * v[..., 0] + c * v[..., 1], v[..., 2]], axis=-1)
