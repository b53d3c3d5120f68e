"""The cloud-settling check of the two-way coupling (dem_drum.fluid.validation.cloud) and its
reference, the Gaussian-regularised Stokeslet."""

import math

import numpy as np
import pytest

from dem_drum.fluid.validation import cloud_positions, regularized_stokeslet


@pytest.mark.parametrize("s", [2e-4, 1e-3])
def test_regularized_stokeslet_is_the_stokeslet_convolved_with_the_gaussian(s):
    """At three separations (inside, at and beyond the width) the closed form equals the
    Monte-Carlo mean of the Stokeslet over Gaussian source points within 4 standard errors; far
    away it is the Stokeslet (1e-9), at r = 0 it is F/(6πμ s√(π/2)), and it is divergence-free."""
    rng = np.random.default_rng(7)
    mu, F = 0.7, np.array([0.3, -1.0, 0.2])
    for x in (np.array([0.3, 0.2, -0.1]) * s, np.array([1.0, -0.5, 0.4]) * s, np.array([2.5, 1.0, -1.5]) * s):
        y = rng.normal(0.0, s, (400_000, 3))
        d = x - y
        r = np.linalg.norm(d, axis=1)
        G = (F / r[:, None] + d * (d @ F)[:, None] / r[:, None] ** 3) / (8 * math.pi * mu)
        err = G.std(axis=0) / math.sqrt(len(r))
        assert np.all(np.abs(regularized_stokeslet(x, F, mu, s) - G.mean(axis=0)) < 4 * err + 1e-12)
    x = np.array([40.0, -30.0, 20.0]) * s
    r = np.linalg.norm(x)
    st = (F / r + x * (x @ F) / r ** 3 + s * s * (F - 3 * x * (x @ F) / r ** 2) / r ** 3) / (8 * math.pi * mu)
    assert np.allclose(regularized_stokeslet(x, F, mu, s), st, rtol=1e-9, atol=0)
    assert np.allclose(regularized_stokeslet(np.zeros(3), F, mu, s), F / (6 * math.pi * mu * s * math.sqrt(0.5 * math.pi)),
                       rtol=1e-14)
    h, x, div = 1e-4 * s, np.array([0.7, 0.4, -0.2]) * s, 0.0
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        div += (regularized_stokeslet(x + e, F, mu, s)[i] - regularized_stokeslet(x - e, F, mu, s)[i]) / (2 * h)
    assert abs(div) < 1e-6 * np.abs(regularized_stokeslet(x, F, mu, s)).max() / s


def test_the_reference_tends_to_nitsche_and_batchelor():
    """Unregularised and without an excluded distance, the mean interaction of N random points
    in a ball is the continuum (6/5)(N − 1)F/(6πηR_c) within the sampling error (3 %)."""
    a, mu, Rc, N = 1e-4, 1.0, 3e-3, 1500
    u = cloud_positions(N, 0.0, 2)
    dx = (u[:, None, :] - u[None, :, :])[~np.eye(N, dtype=bool)] * Rc
    v = regularized_stokeslet(dx, np.array([0.0, -1.0, 0.0]), mu, 1e-9)
    inter = -v[:, 1].sum() / N * 6 * math.pi * mu * a
    assert inter == pytest.approx(1.2 * (N - 1) * a / Rc, rel=0.03)


def test_cloud_positions_keep_their_distance():
    p = cloud_positions(300, 0.15, 3)
    assert p.shape == (300, 3) and np.all(np.sum(p * p, axis=1) <= 1.0)
    d = np.linalg.norm(p[:, None] - p[None], axis=-1) + 10 * np.eye(300)
    assert d.min() >= 0.15
    with pytest.raises(ValueError, match="cannot place"):
        cloud_positions(2000, 0.5, 3)


@pytest.mark.slow
def test_a_settling_cloud_against_the_regularised_stokes_reference():
    """Two clouds of the same 100 beads (radii 3 and 4.5 mm) settling on the axis of a still
    tube of R = 15 mm in a liquid of ν = 1e-2 m²/s (Re ≈ 1e-5), nr = 32: the difference of
    their velocities — self-interaction, the wall's first-order reflection and the unsteady lag
    cancel in it — is the configuration's unbounded regularised-Stokes value within 10 % (measured
    −6.1 %).  The rest is the wall's (R_c/R_t)³ reflection, which differs between the radii, and
    the kernel's departure from an isotropic Gaussian near the axis, which grows with σ/R_c
    (docs/fluid.md §9, the cloud: −5.7 % at R_t = 15 mm, −4.0 % at 22.5 mm, grid-converged)."""
    from dem_drum.config import load_config
    from dem_drum.fluid.validation import cloud

    root = __import__("pathlib").Path(__file__).resolve().parents[1]
    cfg = load_config(root / "configs" / "fluid_cloud.yaml", {"fluid.grid.nr": 32, "time.duration": 0.12})
    out = cloud(cfg, n_beads=100, radii=(3e-3, 4.5e-3), seed=2)
    assert out["reynolds_cloud"] < 1e-4
    assert abs(out["rel_error_vs_ref"]) < 0.10
    for r in out["runs"]:                          # steady over the averaging window
        assert r["v_y_last_m_s"] == pytest.approx(r["v_y_first_m_s"], rel=1e-3)
