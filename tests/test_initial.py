"""Initial states: counts, no overlaps, inside the tube, reproducible, co-rotation, bad N."""

import math

import numpy as np
import pytest

from dem_drum.config import ConfigError, config_from_dict
from dem_drum.dem.initial import bead_count, check_state, hcp_capacity, initial_state, monolayer_sites

SHORT = {"length": 0.004}  # a 4 mm section of the seed's tube


def make(initial, tube=None, bead=None, rotation=None):
    d = {"initial": initial, "tube": {**SHORT, **(tube or {})}}
    if bead:
        d["bead"] = bead
    if rotation:
        d["rotation"] = rotation
    return config_from_dict(d)


def assert_valid(cfg, st):
    n = len(st["radius"])
    for k in ("position", "velocity", "angular_velocity"):
        assert st[k].shape == (n, 3) and st[k].dtype == np.float64
        assert np.all(np.isfinite(st[k]))
    chk = check_state(cfg, st["position"], st["radius"])
    assert chk["n_pair_overlaps"] == 0 and chk["max_pair_overlap"] == 0
    assert chk["max_wall_overlap"] == 0 and chk["max_plug_overlap"] == 0
    rho = np.hypot(st["position"][:, 0], st["position"][:, 1])
    assert np.all(rho + st["radius"] <= cfg.tube.radius)
    z = st["position"][:, 2]
    if cfg.tube.periodic:
        assert np.all((z >= 0) & (z < cfg.tube.length))
    else:
        assert np.all((z >= st["radius"]) & (z <= cfg.tube.length - st["radius"]))


@pytest.mark.parametrize("periodic", [False, True])
def test_monolayer_on_the_wall_at_packing_fraction(periodic):
    cfg = make({"kind": "monolayer", "packing_fraction": 0.85}, {"periodic": periodic})
    st = initial_state(cfg)
    assert_valid(cfg, st)
    n = len(st["radius"])
    assert n == round(0.85 * hcp_capacity(cfg))
    # hcp capacity: 2πR̃L'/(2√3 r²)
    r, R, d = 145e-6, cfg.tube.radius, cfg.tube.roughness
    Lp = 0.004 if periodic else 0.004 - 2 * r
    assert hcp_capacity(cfg) == pytest.approx(2 * math.pi * (R - r - d) * Lp / (2 * math.sqrt(3) * r * r))
    # every bead rests on the rough wall: |x_⊥| = R − r − δ
    rho = np.hypot(st["position"][:, 0], st["position"][:, 1])
    assert np.allclose(rho, R - r - d, rtol=0, atol=1e-15)
    # the lattice is nearly close-packed (1 % clearance -> ~98 % of ideal)
    m = len(monolayer_sites(cfg)[0])
    assert 0.93 * hcp_capacity(cfg) < m <= hcp_capacity(cfg) * 1.02
    # beads spread around the whole circumference
    th = np.arctan2(st["position"][:, 1], st["position"][:, 0])
    assert np.histogram(th, bins=8, range=(-math.pi, math.pi))[0].min() > 0.08 * n


def test_seed_tube_monolayer_is_about_2p5_volume_percent():
    cfg = config_from_dict({})  # the seed's full tube, 85 % of close packing
    n = bead_count(cfg)
    phi = n * 4 / 3 * math.pi * cfg.bead.radius ** 3 / (math.pi * cfg.tube.radius ** 2 * cfg.tube.length)
    assert 3.3e5 < n < 3.6e5
    assert phi == pytest.approx(0.025, abs=0.001)


@pytest.mark.parametrize("kind", ["suspension", "bed"])
def test_bulk_counts_from_volume_fraction(kind):
    cfg = make({"kind": kind, "volume_fraction": 0.1})
    st = initial_state(cfg)
    assert_valid(cfg, st)
    V = math.pi * cfg.tube.radius ** 2 * cfg.tube.length
    assert len(st["radius"]) == round(0.1 * V / (4 / 3 * math.pi * cfg.bead.radius ** 3))


def test_bed_is_at_the_bottom_and_dense():
    cfg = make({"kind": "bed", "n_beads": 3000})
    st = initial_state(cfg)
    assert_valid(cfg, st)
    y = st["position"][:, 1]
    assert y.mean() < -0.6 * cfg.tube.radius
    # dense: nearest-neighbour distances close to a diameter
    from scipy.spatial import cKDTree
    d, _ = cKDTree(st["position"]).query(st["position"], k=2)
    assert np.median(d[:, 1]) < 2 * 145e-6 * 1.05


def test_suspension_fills_the_bulk_randomly():
    cfg = make({"kind": "suspension", "n_beads": 2000}, {"periodic": True})
    st = initial_state(cfg)
    assert_valid(cfg, st)
    y = st["position"][:, 1]
    assert abs(y.mean()) < 0.1 * cfg.tube.radius


def test_dense_suspension_falls_back_to_fcc():
    cfg = make({"kind": "suspension", "volume_fraction": 0.5}, {"periodic": True})
    st = initial_state(cfg)
    assert_valid(cfg, st)


def test_polydisperse_radii():
    cfg = make({"kind": "monolayer", "n_beads": 1500},
               bead={"polydisperse": True, "radius": 145e-6, "radius_min": 140e-6, "radius_max": 150e-6})
    st = initial_state(cfg)
    assert_valid(cfg, st)
    r = st["radius"]
    assert r.min() >= 140e-6 and r.max() <= 150e-6 and r.std() > 2e-6
    cfg2 = make({"kind": "bed", "n_beads": 1500},
                bead={"polydisperse": True, "radius": 145e-6, "radius_min": 140e-6, "radius_max": 150e-6})
    assert_valid(cfg2, initial_state(cfg2))


@pytest.mark.parametrize("kind", ["monolayer", "suspension", "bed"])
def test_reproducible_with_seed(kind):
    a = initial_state(make({"kind": kind, "n_beads": 500, "seed": 7}))
    b = initial_state(make({"kind": kind, "n_beads": 500, "seed": 7}))
    c = initial_state(make({"kind": kind, "n_beads": 500, "seed": 8}))
    for k in a:
        assert np.array_equal(a[k], b[k])
    assert not np.array_equal(a["position"], c["position"])


def test_co_rotating_velocities():
    cfg = make({"kind": "monolayer", "n_beads": 100}, rotation={"kind": "quench", "frequency": 4.0,
                                                               "final_frequency": 3.0, "quench_time": 1.0})
    st = initial_state(cfg)
    w = 2 * math.pi * 4.0
    x, y = st["position"][:, 0], st["position"][:, 1]
    assert np.allclose(st["velocity"][:, 0], -w * y) and np.allclose(st["velocity"][:, 1], w * x)
    assert np.all(st["velocity"][:, 2] == 0)
    assert np.allclose(st["angular_velocity"], [0, 0, w])
    still = initial_state(make({"kind": "monolayer", "n_beads": 100, "co_rotating": False}))
    assert np.all(still["velocity"] == 0) and np.all(still["angular_velocity"] == 0)


def test_single_bead():
    cfg = make({"kind": "monolayer", "n_beads": 1})
    st = initial_state(cfg)
    assert st["position"].shape == (1, 3)
    assert_valid(cfg, st)


def test_file_like_the_bench_scene(tmp_path):
    rng = np.random.default_rng(0)
    n = 300
    # beads in a small box well inside a periodic section
    pos = np.stack([rng.uniform(-3e-3, 3e-3, n), rng.uniform(-3e-3, 3e-3, n), rng.uniform(0, 4e-3, n)], 1)
    # drop overlapping ones
    from scipy.spatial import cKDTree
    bad = set(i for i, j in cKDTree(pos).query_pairs(2.1 * 145e-6))
    keep = np.array([i for i in range(n) if i not in bad])
    pos = pos[keep]
    f = tmp_path / "beads.npz"
    np.savez(f, positions=pos, diameter=290e-6)
    cfg = make({"kind": "file", "file": str(f)}, {"periodic": True})
    st = initial_state(cfg)
    assert np.array_equal(st["position"], pos) and np.all(st["radius"] == 145e-6)
    assert_valid(cfg, st)


def test_file_errors(tmp_path):
    with pytest.raises(ConfigError, match=r"initial\.file.*not found"):
        initial_state(make({"kind": "file", "file": str(tmp_path / "nope.npz")}))
    f = tmp_path / "out.npz"
    np.savez(f, positions=np.array([[0.0, 0.0, 1e-3], [0.0, 0.0118, 2e-3]]), radius=145e-6)
    with pytest.raises(ConfigError, match=r"outside the tube") as e:
        initial_state(make({"kind": "file", "file": str(f)}))
    assert str(f) in str(e.value) and "\n" not in str(e.value)
    f2 = tmp_path / "overlap.npz"
    np.savez(f2, positions=np.array([[0.0, 0.0, 1e-3], [0.0, 1e-4, 1e-3]]), radius=145e-6)
    with pytest.raises(ConfigError, match=r"overlapping start refused"):
        initial_state(make({"kind": "file", "file": str(f2)}))
    f3 = tmp_path / "nopos.npz"
    np.savez(f3, x=np.zeros(3))
    with pytest.raises(ConfigError, match=r"positions"):
        initial_state(make({"kind": "file", "file": str(f3)}))


def test_n_that_does_not_fit():
    with pytest.raises(ConfigError, match=r"'initial\.n_beads'.*monolayer"):
        bead_count(make({"kind": "monolayer", "n_beads": 10 ** 6}))
    with pytest.raises(ConfigError, match=r"'initial\.n_beads'.*random close packing"):
        bead_count(make({"kind": "bed", "n_beads": 100000}))
    with pytest.raises(ConfigError, match=r"'initial\.n_beads'.*times the tube volume"):
        bead_count(make({"kind": "suspension", "n_beads": 10 ** 6}))
    with pytest.raises(ConfigError, match=r"'initial\.volume_fraction'"):
        make({"kind": "suspension", "volume_fraction": 0.7})
    # 0.6: below random close packing, but more than an fcc lattice with clearance holds in a thin tube
    with pytest.raises(ConfigError, match=r"initial\.volume_fraction.*do not fit"):
        initial_state(make({"kind": "bed", "volume_fraction": 0.6}, {"radius": 5e-4, "length": 2e-3}))


def test_large_monolayer_is_fast():
    # the seed's full tube: 3.4e5 beads; just counts and no overlap (vectorised k-d tree check)
    cfg = config_from_dict({})
    st = initial_state(cfg)
    assert len(st["radius"]) == bead_count(cfg)
    assert check_state(cfg, st["position"], st["radius"])["n_pair_overlaps"] == 0
