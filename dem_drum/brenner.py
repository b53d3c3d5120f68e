r"""Brenner's wall-correction factor λ for a sphere moving normal to a plane wall.

Seed eq. 6–7 (Brenner, Chem. Eng. Sci. 16, 242 (1961)): a sphere of radius r whose surface is
a distance d (the *gap*) from a plane wall feels the Stokes drag 6πηr v multiplied by

.. math::

    λ = \tfrac43 \sinh α \sum_{n=1}^{∞} \frac{n(n+1)}{(2n-1)(2n+3)}
        \left[\frac{2\sinh(2n+1)α + (2n+1)\sinh 2α}{4\sinh^2(n+\tfrac12)α - (2n+1)^2\sinh^2 α} - 1\right],
    \qquad \cosh α = \frac{d + r}{r} = 1 + ε,\quad ε = d/r .

Three forms live here, all in SI units (gap and radius in metres, λ dimensionless):

``brenner_series(gap, radius)``
    The exact series, summed until the terms drop below 1e-17 of the partial sum, written so
    that it neither overflows nor cancels.  With k = 2n+1, q = e^{-α}, A = 1 − q^k and
    B = k sinh α q^{k/2}, multiplying numerator and denominator of the bracket by q^k gives

    .. math::

        [\dots] - 1 = \frac{q^k\,(2A + 2k\sinh α\cosh α + k^2\sinh^2 α)}{(A - B)(A + B)},

    every factor of which is bounded for any α (no sinh of large arguments: far from the wall
    α = acosh(1 + ε) ≈ ln 2ε is large and sinh((2n+1)α) would overflow).  Near the wall the
    naive bracket is the ratio of two nearly equal large numbers; here the only difference
    left is A − B = q^{k/2}(2 sinh(kα/2) − k sinh α) = q^{k/2}(2 S(kα/2) − k S(α)) with
    S(x) = sinh x − x evaluated by its Taylor series for small x, so the leading kα terms
    cancel exactly instead of numerically.  Checked against the literal formula in 50-digit
    decimal arithmetic (tests): relative difference < 1e-13 for 1e-4 ≤ ε ≤ 1e4.  The number of
    terms grows like ≈ 12/α ≈ 8.5/√ε near the wall (8500 terms at ε = 1e-6): this is the
    reference, not the working form.

``brenner_factor(gap, radius)``  (numpy, vectorised, broadcasting)
    Closed form, two branches:

    * ε < 1 — the Cox–Brenner lubrication expansion (Cox & Brenner, Chem. Eng. Sci. 22,
      1753 (1967)) λ = 1/ε − (1/5) ln ε + 0.97128 − (1/21) ε ln ε + O(ε) continued to order
      ε⁷:  λ = 1/ε − (1/5) ln ε + c₀ + Σ_{k=1..7} ε^k (a_k ln ε + b_k).  c₀, a_k, b_k are a
      relative-error-weighted least-squares fit to the exact series on 700 log-spaced points
      in 1e-7 ≤ ε ≤ 1 (``fit_closed_form`` regenerates them); the fitted c₀ = 0.9712799 and
      a₁ = −0.0476191 ≈ −1/21 reproduce the analytic Cox–Brenner coefficients.
    * ε ≥ 1 — the method-of-reflections far field in u = r/h = 1/(1 + ε) ≤ 1/2 (h: distance
      of the centre from the wall): 1/λ = 1 − (9/8) u + Σ_{k=3..14} c_k u^k with c₃ ≈ 1/2 as
      in Lorentz/Faxén's expansion, the c_k fitted to the series on 0 < u ≤ 1/2.

    Maximum relative error against ``brenner_series`` for 1e-7 ≤ ε ≤ 1e4: 1.2e-13 (measured
    on 4000 points, see tests/test_brenner.py); 1e6 gaps take ≈ 0.1 s.  gap = 0 gives +inf,
    gap = inf gives 1; negative or NaN gaps raise ``ValueError``.

``brenner_factor_ti(gap, radius)``  (``@ti.func``, scalar)
    The same closed form in Taichi, for the DEM kernels.  The caller floors the gap (at the
    wall roughness δ) before calling.  In f64 it agrees with ``brenner_factor`` to ≈ 1e-13;
    in f32 to the f32 rounding of its inputs (≈ 1e-6 relative).  Obtained lazily (importing
    taichi prints a banner, so this module only imports it when the function is asked for)::

        from dem_drum.brenner import brenner_factor_ti

        @ti.kernel
        def k(d: ti.f64, r: ti.f64) -> ti.f64:
            return brenner_factor_ti(d, r)
"""

from __future__ import annotations

import functools
import math

import numba
import numpy as np

__all__ = [
    "brenner_series",
    "brenner_factor",
    "brenner_factor_nb",
    "fit_closed_form",
    "EPS_SWITCH",
    "NEAR_C0",
    "NEAR_COEFFS",
    "FAR_COEFFS",
]

#: ε = d/r at which the closed form switches from the near-wall to the far-field branch
EPS_SWITCH = 1.0

#: constant of the near-wall expansion (Cox & Brenner 1967: 0.9713)
NEAR_C0 = 0.9712799309271165
#: (a_k, b_k), k = 1..7: λ ⊃ ε^k (a_k ln ε + b_k)   (a_1 ≈ −1/21)
NEAR_COEFFS = (
    (-0.047619143192107125, 0.16701638247029382),
    (0.0070921331814745355, -0.014955861230537893),
    (-0.0023166573195638174, 0.0009093353034905458),
    (-0.00453977684582017, -0.007982482196202005),
    (-0.011463270532008624, -0.0014125745455813865),
    (-0.006158869294531152, 0.00868910848886266),
    (-0.0005189506785603395, 0.0019917275426120356),
)
#: c_k, k = 3..14: 1/λ = 1 − (9/8)u + Σ c_k u^k, u = r/(r + d)   (c_3 ≈ 1/2)
FAR_COEFFS = (
    0.500000010752976,
    -0.5273444593306429,
    -0.12498022020724413,
    0.7828906430071529,
    -0.6560329142139973,
    -0.2992743430306486,
    1.2060051362084767,
    -1.256119678044955,
    0.5112692594776536,
    0.20998857671906823,
    -0.3334078430495501,
    0.11374604536031763,
)


# --------------------------------------------------------------------------------------------
# exact series (reference)
# --------------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _sinh_minus_x(x):
    """S(x) = sinh x − x without cancellation (Taylor series x³/3! + x⁵/5! + … for x < 0.5)."""
    if x < 0.5:
        x2 = x * x
        t = x * x2 / 6.0
        s = t
        k = 3
        while t > 1e-18 * s:
            t *= x2 / ((k + 1) * (k + 2))
            s += t
            k += 2
        return s
    return math.sinh(x) - x


@numba.njit(cache=True)
def _series_scalar(eps, max_terms):
    """Brenner's series (seed eq. 6) at ε = d/r > 0; returns (λ, number of terms used)."""
    if eps > 1e-3:
        a = math.acosh(1.0 + eps)
    else:  # acosh(1 + ε) = 2 asinh(sqrt(ε/2)), exact and free of the 1 + ε rounding
        a = 2.0 * math.asinh(math.sqrt(0.5 * eps))
    s = math.sinh(a)
    c = 1.0 + eps  # cosh α
    s_m = _sinh_minus_x(a)
    total = 0.0
    n = 1
    while n <= max_terms:
        k = 2.0 * n + 1.0
        half = 0.5 * k * a
        qk = math.exp(-k * a)
        qh = math.exp(-half)
        A = -math.expm1(-k * a)
        B = k * s * qh
        if half < 1.0:
            amb = qh * (2.0 * _sinh_minus_x(half) - k * s_m)
        else:
            amb = A - B
        term = n * (n + 1.0) / ((2.0 * n - 1.0) * (2.0 * n + 3.0)) * qk * (2.0 * A + 2.0 * k * s * c + k * k * s * s) / (amb * (A + B))
        total += term
        if n > 2 and term < 1e-17 * total:
            break
        n += 1
    return 4.0 / 3.0 * s * total, n


@numba.njit(cache=True)
def _series_array(eps, max_terms, out, nterms):
    for i in range(eps.size):
        e = eps[i]
        if e == 0.0:
            out[i] = np.inf
            nterms[i] = 0
        elif np.isinf(e):
            out[i] = 1.0
            nterms[i] = 0
        elif e > 1e6:  # sinh² α would overflow for ε ≳ 1e150; the reflection series is exact here
            out[i] = brenner_factor_nb(e, 1.0)
            nterms[i] = 0
        else:
            out[i], nterms[i] = _series_scalar(e, max_terms)


def _eps(gap, radius):
    gap = np.asarray(gap, dtype=np.float64)
    radius = np.asarray(radius, dtype=np.float64)
    if np.any(~(radius > 0)) or np.any(~np.isfinite(radius)):
        raise ValueError("brenner: radius must be positive and finite")
    if np.any(~(gap >= 0)):  # catches NaN and negatives
        raise ValueError("brenner: gap must be >= 0 (the caller floors it at the wall roughness)")
    return gap / radius


def brenner_series(gap, radius, max_terms: int = 10_000_000, return_terms: bool = False):
    """Exact Brenner series (seed eq. 6–7), overflow- and cancellation-free (module docstring).

    ``gap`` d and ``radius`` r in metres (arrays broadcast); returns λ (and the number of terms
    summed per point when ``return_terms``).  Slow near the wall (≈ 8.5/√(d/r) terms): use
    :func:`brenner_factor` for work, this for reference."""
    eps = _eps(gap, radius)
    shape = eps.shape
    flat = np.ascontiguousarray(eps, dtype=np.float64).ravel()
    out = np.empty_like(flat)
    nterms = np.empty(flat.shape, dtype=np.int64)
    _series_array(flat, int(max_terms), out, nterms)
    if return_terms:
        return out.reshape(shape), nterms.reshape(shape)
    return out.reshape(shape)[()] if shape == () else out.reshape(shape)


# --------------------------------------------------------------------------------------------
# closed form (working form)
# --------------------------------------------------------------------------------------------


def _near_np(eps):
    L = np.log(eps)
    acc = np.zeros_like(eps)
    for a, b in reversed(NEAR_COEFFS):  # Horner in ε over the (a ln ε + b) coefficients
        acc = (acc + a * L + b) * eps
    return 1.0 / eps - 0.2 * L + NEAR_C0 + acc


def _far_np(eps):
    u = 1.0 / (1.0 + eps)
    acc = np.zeros_like(eps)
    for c in reversed(FAR_COEFFS):
        acc = (acc + c) * u
    return 1.0 / (1.0 - 9.0 / 8.0 * u + u * u * acc)


def brenner_factor(gap, radius):
    """Brenner's factor λ(d, r) of seed eq. 6–7, closed form (module docstring), vectorised.

    ``gap`` d ≥ 0 and ``radius`` r > 0 in metres, numpy arrays or scalars that broadcast.
    Relative error against the exact series ≤ 1.2e-13 for 1e-7 ≤ d/r ≤ 1e4 (and the
    asymptotes λ ≈ r/d near the wall, λ → 1 + (9/8) r/h far from it hold beyond).
    Returns a float for scalar input, otherwise an array; d = 0 → inf, d = inf → 1."""
    eps = _eps(gap, radius)
    scalar = eps.ndim == 0
    e = np.atleast_1d(eps).astype(np.float64, copy=False)
    out = np.empty_like(e)
    near = e < EPS_SWITCH
    zero = e == 0.0
    nz = near & ~zero
    if np.any(nz):
        with np.errstate(over="ignore"):  # d/r below ~1e-308: λ = inf, as for d = 0
            out[nz] = _near_np(e[nz])
    out[zero] = np.inf
    far = ~near
    if np.any(far):
        ef = e[far]
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            val = _far_np(np.where(np.isinf(ef), 1.0, ef))
        out[far] = np.where(np.isinf(ef), 1.0, val)
    return float(out[0]) if scalar else out


#: the coefficient tables in the order of the Horner loops (numba reads module arrays as constants)
_NEAR_HORNER = np.array(NEAR_COEFFS[::-1])
_FAR_HORNER = np.array(FAR_COEFFS[::-1])


@numba.njit(cache=True)
def brenner_factor_nb(gap, radius):
    """Scalar numba version of :func:`brenner_factor`: the same closed form from the same
    coefficient tables (:data:`NEAR_COEFFS`, :data:`FAR_COEFFS`), for jitted integrators and
    the CPU engine; gap > 0 must be floored by the caller."""
    eps = gap / radius
    if eps < EPS_SWITCH:
        L = math.log(eps)
        acc = 0.0
        for i in range(_NEAR_HORNER.shape[0]):
            acc = (acc + _NEAR_HORNER[i, 0] * L + _NEAR_HORNER[i, 1]) * eps
        return 1.0 / eps - 0.2 * L + NEAR_C0 + acc
    u = 1.0 / (1.0 + eps)
    acc = 0.0
    for i in range(_FAR_HORNER.shape[0]):
        acc = (acc + _FAR_HORNER[i]) * u
    return 1.0 / (1.0 - 1.125 * u + u * u * acc)


def fit_closed_form(n_near: int = 700, n_far: int = 800):
    """Re-derive the closed-form coefficients from the exact series (how the module's
    constants were obtained).  Returns ``(c0, near_coeffs, far_coeffs, max_rel_err)`` where
    max_rel_err is the largest relative misfit on the fitting points."""
    eps = np.logspace(-7, 0, n_near)
    lam = brenner_series(eps, 1.0)
    L = np.log(eps)
    y = lam - 1.0 / eps + 0.2 * L
    cols = [np.ones_like(eps)]
    for k in range(1, len(NEAR_COEFFS) + 1):
        cols += [eps**k * L, eps**k]
    M = np.array(cols).T
    c, *_ = np.linalg.lstsq(M * eps[:, None], y * eps, rcond=None)
    err_near = np.max(np.abs((M @ c - y) / lam))
    u = np.linspace(0.0, 0.5, n_far + 1)[1:]
    lam2 = brenner_series(1.0 / u - 1.0, 1.0)
    V = np.array([u**k for k in range(3, 3 + len(FAR_COEFFS))]).T
    y2 = 1.0 / lam2 - 1.0 + 9.0 / 8.0 * u
    c2, *_ = np.linalg.lstsq(V, y2, rcond=None)
    err_far = np.max(np.abs((V @ c2 - y2) * lam2))
    near = tuple((float(c[2 * k - 1]), float(c[2 * k])) for k in range(1, len(NEAR_COEFFS) + 1))
    return float(c[0]), near, tuple(float(x) for x in c2), float(max(err_near, err_far))


# --------------------------------------------------------------------------------------------
# Taichi form (created lazily: importing taichi prints a banner and costs time)
# --------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=None)
def _make_ti_func():
    import taichi as ti

    near = NEAR_COEFFS[::-1]
    far = FAR_COEFFS[::-1]

    @ti.func
    def brenner_factor_ti(gap, radius):
        """λ(gap, radius), seed eq. 6–7 in the closed form of :func:`brenner_factor`
        (near-wall Cox–Brenner expansion for d/r < 1, reflection series in r/h beyond).
        Scalar, f32/f64 (follows the arguments' type); gap > 0 floored by the caller."""
        eps = gap / radius
        lam = eps * 0.0
        if eps < 1.0:
            L = ti.log(eps)
            acc = eps * 0.0
            for i in ti.static(range(len(near))):
                acc = (acc + near[i][0] * L + near[i][1]) * eps
            lam = 1.0 / eps - 0.2 * L + NEAR_C0 + acc
        else:
            u = 1.0 / (1.0 + eps)
            acc = u * 0.0
            for i in ti.static(range(len(far))):
                acc = (acc + far[i]) * u
            lam = 1.0 / (1.0 - 1.125 * u + u * u * acc)
        return lam

    return brenner_factor_ti


def __getattr__(name):
    if name == "brenner_factor_ti":
        return _make_ti_func()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# --------------------------------------------------------------------------------------------
# table (the numba engine's drag set-up)
# --------------------------------------------------------------------------------------------

#: the table's segments in t = r/d (``brenner_table``): (start of the segment, node spacing);
#: the last spacing holds up to t_max
TABLE_SEGMENTS = ((0.0, 0.005), (2.0, 0.05), (50.0, 1.0))
#: the largest t = r/δ a table is made for (≈ 1.1e4 rows, 0.7 MB); a smaller roughness δ uses
#: the closed form
TABLE_T_MAX = 1.0e4
#: the largest relative error of λ and of 1 − e^{−kλ} on a table, measured on dense points
#: for r/δ up to TABLE_T_MAX (tests/test_brenner.py), against the closed form
TABLE_REL_ERROR = 2.0e-9


def _dnear_np(eps):
    """dλ/dε of the near-wall branch (:func:`_near_np` differentiated term by term)."""
    L = np.log(eps)
    acc = np.zeros_like(eps)
    for k in range(len(NEAR_COEFFS), 0, -1):   # Σ ε^{k−1} (k (a_k ln ε + b_k) + a_k), Horner
        a, b = NEAR_COEFFS[k - 1]
        acc = acc * eps + (k * (a * L + b) + a)
    return -1.0 / (eps * eps) - 0.2 / eps + acc


def _dfar_np(eps):
    """dλ/dε of the far-field branch: λ = 1/D(u), D = 1 − (9/8)u + Σ c_k u^k, du/dε = −u²."""
    u = 1.0 / (1.0 + eps)
    acc = np.zeros_like(eps)
    dacc = np.zeros_like(eps)
    for k, c in zip(range(3 + len(FAR_COEFFS) - 1, 2, -1), reversed(FAR_COEFFS)):
        acc = (acc + c) * u                     # Σ c_k u^{k−2}, as _far_np
        dacc = dacc * u + k * c                 # Σ k c_k u^{k−3}
    D = 1.0 - 9.0 / 8.0 * u + u * u * acc
    dD = -9.0 / 8.0 + u * u * dacc
    return dD / (D * D) * u * u


def brenner_lambda_t(t):
    """λ and dλ/dt as functions of t = r/d (d the gap), from the closed form: t = 0 (far from
    every wall) gives λ = 1, dλ/dt = 9/8 (λ → 1 + (9/8) r/h)."""
    t = np.asarray(t, dtype=np.float64)
    lam = np.ones_like(t)
    dlam = np.full_like(t, 9.0 / 8.0)
    pos = t > 0
    eps = 1.0 / t[pos]
    lam[pos] = brenner_factor(eps, 1.0)
    near = eps < EPS_SWITCH
    de = np.where(near, _dnear_np(np.where(near, eps, 0.5)), _dfar_np(np.where(near, 1.0, eps)))
    dlam[pos] = -eps * eps * de                 # dε/dt = −1/t²
    return lam, dlam


def _table_nodes(t_max):
    """The node positions in t over the segments of TABLE_SEGMENTS, up to ≥ t_max, and the
    row of metadata (t₁, t₂, 1/h₀, 1/h₁, 1/h₂, k₁, k₂, intervals)."""
    (s0, h0), (s1, h1), (s2, h2) = TABLE_SEGMENTS
    parts, offs = [], []
    k = 0
    for lo, hi, h in ((s0, s1, h0), (s1, s2, h1), (s2, max(t_max, s2) + h2, h2)):
        m = int(round((hi - lo) / h)) if hi < max(t_max, s2) + h2 else int(math.ceil((t_max - lo) / h)) + 1
        m = max(m, 1)
        offs.append(k)
        parts.append(lo + h * np.arange(m))
        k += m
    nodes = np.concatenate(parts + [[parts[-1][-1] + h2]])
    meta = np.array([s1, s2, 1.0 / h0, 1.0 / h1, 1.0 / h2, offs[1], offs[2], k], dtype=np.float64)
    return nodes, meta


def _hermite_rows(f, df, h):
    """Per interval the cubic a + b s + c s² + d s³ (s ∈ [0, 1)) of the cubic Hermite
    interpolant through the node values f and slopes df (per unit t), spacings h."""
    b0, b1 = df[:-1] * h, df[1:] * h
    a = f[:-1]
    c = 3.0 * (f[1:] - f[:-1]) - 2.0 * b0 - b1
    d = 2.0 * (f[:-1] - f[1:]) + b0 + b1
    return np.stack([a, b0, c, d], axis=1)


def brenner_table(t_max, kick=None):
    """Brenner's factor on a table in t = r/d, for the drag set-up of the numba kernels.

    Rows: ``T[0]`` the metadata (t₁, t₂, 1/h₀, 1/h₁, 1/h₂, k₁, k₂, number of intervals);
    ``T[1 + i, 0:4]`` the cubic Hermite interpolant of λ(t) on interval i (values and exact
    slopes of the closed form at the nodes, :func:`brenner_lambda_t`), and, when ``kick`` k is
    given, ``T[1 + i, 4:8]`` that of ome(t) = 1 − e^{−kλ(t)} (k = h/2 · 6πηr/m*, the exact
    drag kick's factor over a half step for beads of one radius; zeros otherwise).

    The variable t = r/d makes λ smooth: λ = t + (1/5) ln t + 0.971 + O(ln t / t) near the
    wall, λ = 1 + (9/8) t + O(t²) far from it.  Segments (TABLE_SEGMENTS): spacing 0.005 for
    t < 2, 0.05 for 2 ≤ t < 50, 1 beyond; the cubic Hermite error h⁴ max|f⁗|/384 then stays
    below TABLE_REL_ERROR relative (measured; tests).  t_max = r_max/δ (the gap is floored at
    the roughness δ) must not exceed TABLE_T_MAX.  Look-up: :func:`table_eval_nb`."""
    if not (0.0 < t_max <= TABLE_T_MAX):
        raise ValueError(f"brenner_table: t_max = r/δ = {t_max:g} outside (0, {TABLE_T_MAX:g}]")
    nodes, meta = _table_nodes(float(t_max))
    h = np.diff(nodes)
    lam, dlam = brenner_lambda_t(nodes)
    T = np.zeros((nodes.size, 8))
    T[0] = meta
    T[1:, 0:4] = _hermite_rows(lam, dlam, h)
    if kick is not None:
        ome = -np.expm1(-kick * lam)
        dome = kick * dlam * np.exp(-kick * lam)
        T[1:, 4:8] = _hermite_rows(ome, dome, h)
    return T


@numba.njit(inline="always", cache=True)
def _table_slot(T, t):
    """(row, s ∈ [0, 1)) of t in ``brenner_table`` T: the segment chosen with selects."""
    sa = t * T[0, 2]
    sb = T[0, 5] + (t - T[0, 0]) * T[0, 3]
    sc = T[0, 6] + (t - T[0, 1]) * T[0, 4]
    s = sa if t < T[0, 0] else (sb if t < T[0, 1] else sc)
    k = min(int(s), int(T[0, 7]) - 1)
    return 1 + k, s - k


@numba.njit(inline="always", cache=True)
def table_eval_nb(T, t, col):
    """The cubic of ``brenner_table`` T at t (0 ≤ t ≤ the table's t_max): col 0 λ, col 4 ome.
    Written with selects and 2-D indexing (no row views, whose reference counting costs more
    than the look-up)."""
    q, s = _table_slot(T, t)
    return ((T[q, col + 3] * s + T[q, col + 2]) * s + T[q, col + 1]) * s + T[q, col]


@numba.njit(inline="always", cache=True)
def table_eval2_nb(T, t):
    """(λ, ome) of ``brenner_table`` T at t: :func:`table_eval_nb` for both, one look-up."""
    q, s = _table_slot(T, t)
    lam = ((T[q, 3] * s + T[q, 2]) * s + T[q, 1]) * s + T[q, 0]
    ome = ((T[q, 7] * s + T[q, 6]) * s + T[q, 5]) * s + T[q, 4]
    return lam, ome
