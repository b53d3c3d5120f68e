"""The numba CPU engine against the Taichi engine, and the invariants of its design: the half
list by slot is complete, the two-colour chunks never let two concurrent chunks write one bead,
the springs follow their pairs through rebuilds and re-sorts, and the results do not depend on
the number of threads.  (The physics tests of tests/test_dem_physics.py run on both engines.)"""

import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from dem_drum.config import load_config
from dem_drum.dem.factory import make_engine, resolve_engine
from dem_drum.dem.initial import initial_state
from dem_drum.dem import nb_kernels as K
from dem_drum.dem.numba_engine import NumbaEngine
from dem_drum.config import ConfigError

ti = pytest.importorskip("taichi")

from dem_drum.dem.engine import Engine  # noqa: E402

R0 = 145e-6


def _fcc_cluster(radius_cells=2.6):
    a = 2.02 * R0 * math.sqrt(2.0)
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]]) * a
    g = np.arange(-3, 4) * a
    pts = (np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 1, 3) + basis).reshape(-1, 3)
    pts = pts[np.linalg.norm(pts, axis=1) < radius_cells * 2 * R0]
    return pts + np.array([0.0, -0.006, 0.0015])


def _start(cls, over, pos, vel):
    cfg = load_config(None, over)
    n = len(pos)
    eng = cls(cfg, n)
    eng.set_state(dict(position=pos, velocity=vel, angular_velocity=np.zeros((n, 3)), radius=np.full(n, R0)))
    return eng


def _bed(n=600, **over):
    """A settling bed in a periodic section: gravity, drag, a turning wall, many contacts."""
    cfg = load_config(None, {"tube.periodic": True, "tube.length": 0.003, "initial.kind": "bed",
                             "initial.n_beads": n, "rotation.frequency": 1.0, **over})
    st = initial_state(cfg)
    return cfg, st


def test_auto_selects_numba_on_cpu_f64_and_taichi_otherwise():
    cfg = load_config(None, {})
    assert cfg.engine == "auto"
    assert resolve_engine(cfg, "cpu") == "numba"
    assert resolve_engine(cfg, "gpu") == "taichi"
    assert resolve_engine(cfg.replace(precision="f32"), "cpu") == "taichi"
    assert resolve_engine(cfg.replace(engine="taichi"), "cpu") == "taichi"
    assert isinstance(make_engine(cfg, 2), NumbaEngine)
    with pytest.raises(ConfigError, match="'engine'"):
        load_config(None, {"engine": "numba", "precision": "f32"})
    with pytest.raises(ConfigError, match="'engine'"):
        load_config(None, {"engine": "cuda"})
    with pytest.raises(ConfigError, match="'engine'.*CPU only"):
        NumbaEngine(cfg, 2, arch="gpu")


def test_colliding_cluster_matches_the_taichi_engine():
    """Packed cluster flying apart (rebuilds, re-sorts every rebuild, springs carried): the
    numba engine follows the Taichi engine's trajectories to round-off."""
    pos = _fcc_cluster()
    v = np.random.default_rng(2).normal(size=pos.shape) * 0.02
    over = {"tube.periodic": True, "tube.length": 0.003, "neighbor.sort_every": 1}
    a = _start(Engine, over, pos, v)
    b = _start(NumbaEngine, over, pos, v)
    for _ in range(3):
        a.advance(np.zeros(100), np.zeros(100))
        b.advance(np.zeros(100), np.zeros(100))
    assert b.vlist.rebuilds > 2 and b.vlist.sorts > 2
    oa, ob = a.observables(), b.observables()
    assert ob["contact_count"] == oa["contact_count"] > 0
    assert ob["max_overlap"] == pytest.approx(oa["max_overlap"], rel=1e-6)
    assert np.abs(b.positions() - a.positions()).max() < 1e-9 * R0
    assert np.abs(b.get_state()["velocity"] - a.get_state()["velocity"]).max() < 1e-7 * np.abs(v).max()


def test_settling_bed_with_wall_drag_and_gravity_matches_the_taichi_engine():
    cfg, st = _bed(300)
    a = Engine(cfg, len(st["radius"]))
    b = NumbaEngine(cfg, len(st["radius"]))
    a.set_state(st)
    b.set_state(st)
    w = np.full(400, 2 * math.pi * 1.0)
    a.advance(w, w)
    b.advance(w, w)
    oa, ob = a.observables(w[-1]), b.observables(w[-1])
    assert oa["contact_count"] > 100 and ob["contact_count"] == oa["contact_count"]
    assert ob["kinetic_energy"] == pytest.approx(oa["kinetic_energy"], rel=1e-6)
    assert np.abs(b.positions() - a.positions()).max() < 1e-8 * R0


def test_half_list_is_complete_and_chunks_are_safe():
    """Every pair closer than r_i + r_j + skin at the last build is in the row of its lower
    slot, each pair once; and every listed partner lies less than one chunk above its row, so
    the rows of chunk c write only to chunks c and c + 1."""
    cfg, st = _bed(2000)
    eng = NumbaEngine(cfg, len(st["radius"]))
    eng.set_state(st)
    w = np.full(300, 2 * math.pi)
    eng.advance(w, w)
    nchunk = eng.vlist.nchunk
    assert nchunk >= 4                      # sorted by cell, x slowest: short spans
    x = eng.xref.astype(np.float64)         # the positions of the last build
    n, L = eng.n, cfg.tube.length
    d = x[:, None, :] - x[None, :, :]
    d[..., 2] -= L * np.round(d[..., 2] / L)
    dist = np.sqrt((d ** 2).sum(-1))
    cut = eng.rad[:, None] + eng.rad[None, :] + eng.skin
    expect = {(i, j) for i, j in np.argwhere(dist < cut * (1 - 1e-6)) if j > i}
    listed = {(i, int(j)) for i in range(n) for j in eng.nbr[i, : eng.ncnt[i]]}
    assert all(j > i for i, j in listed)
    assert expect <= listed
    bounds = eng._bounds[: nchunk + 1]
    assert bounds[0] == 0 and bounds[-1] == n
    chunk_of = np.searchsorted(bounds, np.arange(n), side="right") - 1
    for i, j in listed:
        assert chunk_of[j] - chunk_of[i] in (0, 1)


def test_springs_follow_their_pairs_through_a_resort():
    cfg, st = _bed(800, **{"neighbor.sort_every": 1})
    eng = NumbaEngine(cfg, len(st["radius"]))
    eng.set_state(st)
    w = np.full(200, 2 * math.pi)
    eng.advance(w, w)

    def springs():
        s = eng.get_state()
        o = s["slot_bead"]
        out = {}
        for i in range(eng.n):
            for k in range(s["nbr_count"][i]):
                xi = s["nbr_history"][i, k]
                if np.any(xi != 0):
                    a, b = int(o[i]), int(o[s["nbr_index"][i, k]])
                    out[(a, b) if a < b else (b, a)] = xi if a < b else -xi
        return out

    before = springs()
    assert len(before) > 100
    # scramble the slots (rows move and are renumbered with their beads), then rebuild + sort
    perm = np.random.default_rng(3).permutation(eng.n)
    inv = np.empty_like(perm)
    inv[perm] = np.arange(eng.n)
    for a in (eng.x, eng.v, eng.w, eng.force, eng.torque, eng.hwall, eng.hplug, eng.vp, eng.wp, eng.rad,
              eng.orig, eng.xref, eng.ncnt, eng.hist):
        a[:] = a[perm]
    eng.nbr[:] = inv[eng.nbr[perm]]
    assert springs() == {} or springs().keys() == before.keys()
    sorts = eng.vlist.sorts
    eng._rebuild(sort=True)
    assert eng.vlist.sorts == sorts + 1
    after = springs()
    assert after.keys() == before.keys()
    for k in before:
        assert np.array_equal(before[k], after[k])
    eng.advance(w, w)                       # and the run goes on
    assert eng.observables()["contact_count"] > 100


def test_results_do_not_depend_on_the_number_of_threads(tmp_path):
    """Two-colour chunks instead of atomics: 1 and 2 threads give the same bits."""
    code = textwrap.dedent("""
        import math, sys, numpy as np, numba
        numba.set_num_threads(int(sys.argv[1]))
        from dem_drum.config import load_config
        from dem_drum.dem.initial import initial_state
        from dem_drum.dem.numba_engine import NumbaEngine
        cfg = load_config(None, {"tube.periodic": True, "tube.length": 0.003, "initial.kind": "bed",
                                 "initial.n_beads": 1500, "rotation.frequency": 1.0})
        st = initial_state(cfg)
        e = NumbaEngine(cfg, len(st["radius"])); e.set_state(st)
        w = np.full(300, 2 * math.pi)
        e.advance(w, w)
        assert e.vlist.nchunk > 2
        s = e.get_state()
        np.savez(sys.argv[2], **{k: np.asarray(v) for k, v in s.items()})
    """)
    outs = []
    for t in (1, 2):
        f = tmp_path / f"t{t}.npz"
        subprocess.run([sys.executable, "-c", code, str(t), str(f)], check=True, timeout=600)
        outs.append(np.load(f))
    for k in outs[0].files:
        assert np.array_equal(outs[0][k], outs[1][k]), k


def test_taichi_state_continues_in_the_numba_engine():
    """A checkpoint of the Taichi engine (full list) loads into the numba engine: its springs
    are carried pair by pair into the half list, and the forces then agree."""
    cfg, st = _bed(300)
    a = Engine(cfg, len(st["radius"]))
    a.set_state(st)
    w = np.full(300, 2 * math.pi)
    a.advance(w, w)
    sa = a.get_state()
    b = NumbaEngine(cfg, len(st["radius"]))
    b.set_state(sa)
    def n_springs(s):
        used = np.arange(s["nbr_index"].shape[1])[None, :] < s["nbr_count"][:, None]
        return int(np.count_nonzero(np.any(s["nbr_history"] != 0, axis=-1) & used))

    n_springs_a, n_springs_b = n_springs(sa), n_springs(b.get_state())
    assert n_springs_b * 2 == n_springs_a > 0      # full list: each spring twice
    a.advance(w[:50], w[:50])
    b.advance(w[:50], w[:50])
    assert np.abs(b.positions() - a.positions()).max() < 1e-8 * R0


def test_single_bead_needs_no_list():
    cfg = load_config(None, {"tube.periodic": True, "tube.length": 0.004})
    e = NumbaEngine(cfg, 1)
    assert e.vlist is None and e.nbr.shape[1] == 0
    e.set_state(dict(position=[[0.0, -0.011, 0.001]], velocity=np.zeros((1, 3)),
                     angular_velocity=np.zeros((1, 3)), radius=[R0]))
    w = np.full(200, 2 * math.pi * 3.0)
    e.advance(w, w)
    assert np.all(np.isfinite(e.positions()))


def test_profiled_advance_is_the_same_computation():
    """``advance_profiled`` (the step loop from Python, timed per phase) gives the bits of
    ``advance`` (the compiled loop), rebuilds and re-sorts included."""
    pos = _fcc_cluster()
    v = np.random.default_rng(4).normal(size=pos.shape) * 0.02
    over = {"tube.periodic": True, "tube.length": 0.003, "neighbor.sort_every": 2}
    a = _start(NumbaEngine, over, pos, v)
    b = _start(NumbaEngine, over, pos, v)
    w = np.full(250, 2 * math.pi)
    a.advance(w, w)
    prof = b.advance_profiled(w, w)
    assert prof["steps"] == 250 and prof["rebuilds"] >= 2 and b.vlist.sorts >= 2
    assert all(prof[k] > 0 for k in ("kick_drift", "neighbour_rebuild", "contacts", "final_kick"))
    sa, sb = a.get_state(), b.get_state()
    for k in sa:
        assert np.array_equal(np.asarray(sa[k]), np.asarray(sb[k])), k


def test_brenner_table_follows_the_closed_form():
    """forces.brenner_table (Brenner's factor and the drag kick's factor from a cubic table,
    relative error ≤ 2e-9): a wall monolayer of a periodic section, 300 steps at 3.5 Hz, with the
    table against the closed form — positions within 1e-12 m and velocities within 1e-8 relative
    (the drag is the only term that differs, so the difference is the table's error carried
    through the steps); which table each scene gets (both factors for beads of one radius, λ only
    for a polydisperse batch, none for a roughness below r/TABLE_T_MAX or with the option off)."""
    over = {"tube.periodic": True, "tube.length": 0.004, "initial.kind": "monolayer",
            "initial.packing_fraction": 0.8, "rotation.frequency": 3.5}
    out, flags = [], []
    for extra in ({}, {"forces.brenner_table": False}):
        cfg = load_config(None, {**over, **extra})
        st = initial_state(cfg)
        eng = NumbaEngine(cfg, len(st["radius"]))
        eng.set_state(st)
        w = np.full(300, 2 * math.pi * 3.5)
        eng.advance(w, w)
        out.append(eng.get_state())
        flags.append(int(eng._FL[K.F_BTAB]))
    a, b = out
    assert flags == [2, 0]
    assert np.abs(a["position"] - b["position"]).max() < 1e-12
    assert np.abs(a["velocity"] - b["velocity"]).max() < 1e-8 * np.abs(b["velocity"]).max()
    assert not np.array_equal(a["velocity"], b["velocity"])      # the table is in use
    # a polydisperse batch: λ from the table, the kick factor exact
    poly = {**over, "bead.polydisperse": True, "bead.radius_min": 140e-6, "bead.radius_max": 150e-6}
    st = initial_state(load_config(None, poly))
    assert np.unique(st["radius"]).size > 1
    got = []
    for tab in (True, False):
        eng = NumbaEngine(load_config(None, {**poly, "forces.brenner_table": tab}), len(st["radius"]))
        eng.set_state(st)
        eng.advance(np.full(100, 22.0), np.full(100, 22.0))
        got.append((int(eng._FL[K.F_BTAB]), eng.get_state()["velocity"]))
    assert got[0][0] == 1 and got[1][0] == 0
    assert np.abs(got[0][1] - got[1][1]).max() < 1e-8 * np.abs(got[1][1]).max()
    # a roughness too small for the table: the closed form
    cfg = load_config(None, {**over, "tube.roughness": 1e-9})
    st = initial_state(cfg)
    eng = NumbaEngine(cfg, len(st["radius"]))
    eng.set_state(st)
    eng.advance(np.full(2, 22.0), np.full(2, 22.0))
    assert int(eng._FL[K.F_BTAB]) == 0
