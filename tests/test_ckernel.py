"""The C contact rows (dem_drum/dem/csrc/contact_rows.c) against the numba rows they replace:
the same forces, torques and springs to the last bit, for every combination of contact law,
dashpot velocity, wall spring, periodic axis and end plugs (Hooke, clamped Hooke, Hertz); the numba rows take over when the
C rows are disabled, cannot be built, or a row is longer than the C block."""

import ctypes
import math
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from dem_drum.config import load_config
from dem_drum.dem import nb_kernels as K
from dem_drum.dem.ckernel import build, load_rows
from dem_drum.dem.initial import initial_state
from dem_drum.dem.numba_engine import NumbaEngine

needs_c = pytest.mark.skipif(load_rows() != "c", reason="no C compiler: the C rows are not built")

SCENES = {
    # the peer benchmark's laws: Hooke, half-step dashpots, no wall spring, periodic section
    "hooke_periodic": {"tube.periodic": True, "tube.length": 0.003, "contact.half_step_damping": True,
                       "contact.wall_tangential_spring": False, "contact.restitution": 0.9},
    # clamped Hooke (never attractive), predicted-velocity dashpots, wall spring, end plugs, e = 0.1
    "hooke_clamped_plugs": {"tube.length": 0.003, "contact.model": "hooke_clamped"},
    # Hertz-Mindlin, predicted-velocity dashpots, wall spring, a closed tube with end plugs
    "hertz_plugs": {"tube.length": 0.003, "contact.model": "hertz", "contact.restitution": 0.5,
                    "contact.youngs_modulus": 1.0e5},
}


def _bed(n, over):
    cfg = load_config(None, {"initial.kind": "bed", "initial.n_beads": n, "rotation.frequency": 2.0, **over})
    st = initial_state(cfg)
    eng = NumbaEngine(cfg, len(st["radius"]))
    eng.set_state(st)
    return eng


def _forces(eng, crows):
    eng._FL[K.F_CROWS] = crows
    saved = [a.copy() for a in (eng.hist, eng.hwall, eng.hplug)]
    eng._forces(2.0 * math.pi, True)
    out = [a.copy() for a in (eng.force, eng.torque, eng.hist, eng.hwall, eng.hplug)]
    for a, b in zip((eng.hist, eng.hwall, eng.hplug), saved):
        a[:] = b
    return out


@needs_c
@pytest.mark.parametrize("scene", sorted(SCENES))
def test_c_rows_give_the_bits_of_the_numba_rows(scene):
    eng = _bed(700, SCENES[scene])
    w = np.full(600, 4.0 * math.pi)
    eng.advance(w, w)                        # a bed with sliding and sticking contacts
    obs = eng.observables(w[-1])
    assert obs["contact_count"] > 300
    assert eng.vlist.nchunk > 2
    a, b = _forces(eng, 1), _forces(eng, 0)
    for name, x, y in zip(("force", "torque", "hist", "hwall", "hplug"), a, b):
        assert np.array_equal(x, y), name
    assert np.any(a[2] != 0) and np.abs(a[0]).max() > 0
    if not eng.periodic:
        assert np.any(a[4] != 0)             # the plugs are touched


@needs_c
@pytest.mark.parametrize("scene", sorted(SCENES))
def test_c_wall_of_a_wall_layer_gives_the_bits_of_the_numba_rows(scene):
    """A wall monolayer (most beads touch the wall: the C rows' SIMD wall loop, where a bed takes
    the branch per bead) on every law, periodic and closed: the same bits as the numba rows."""
    over = {k: v for k, v in SCENES[scene].items() if k != "tube.length"}
    cfg = load_config(None, {"initial.kind": "monolayer", "initial.packing_fraction": 0.8, "tube.length": 0.004,
                             "rotation.frequency": 3.5, **over})
    st = initial_state(cfg)
    eng = NumbaEngine(cfg, len(st["radius"]))
    eng.set_state(st)
    w = np.full(300, 7.0 * math.pi)
    eng.advance(w, w)
    rho = np.hypot(eng.x[:, 0], eng.x[:, 1])
    assert np.mean(rho + eng.rad > cfg.tube.radius - cfg.tube.roughness) > 0.4       # the SIMD branch
    a, b = _forces(eng, 1), _forces(eng, 0)
    for name, x, y in zip(("force", "torque", "hist", "hwall", "hplug"), a, b):
        assert np.array_equal(x, y), name
    assert np.any(a[3] != 0) or not eng.model.wall_tangential_spring


@needs_c
def test_c_and_numba_rows_give_the_same_trajectory():
    """1500 steps with rebuilds and re-sorts: every array of the state agrees bit for bit."""
    over = dict(SCENES["hooke_periodic"], **{"neighbor.sort_every": 1})
    states = []
    for crows in (1, 0):
        eng = _bed(600, over)
        eng._FL[K.F_CROWS] = crows
        w = np.full(1500, 4.0 * math.pi)
        eng.advance(w, w)
        assert eng.vlist.rebuilds > 2
        states.append(eng.get_state())
    for k, v in states[0].items():
        assert np.array_equal(np.asarray(v), np.asarray(states[1][k])), k


@needs_c
def test_rows_longer_than_the_c_block_use_the_numba_rows():
    """A list with more than 128 slots per row: the C function declines (returns −1) and the
    numba rows compute the same forces."""
    eng = _bed(300, dict(SCENES["hooke_periodic"], **{"neighbor.max_neighbors": 200}))
    assert eng.nbr.shape[1] > 128
    eng.advance(np.full(50, 2.0), np.full(50, 2.0))
    lib = ctypes.CDLL(str(build()))
    ptr = [ctypes.c_void_p(a.ctypes.data) for a in (eng.x, eng.v, eng.w, eng.vp, eng.wp, eng.rad, eng.force,
                                                     eng.torque, eng.hwall, eng.hplug, eng.nbr, eng.ncnt, eng.hist)]
    lib.dem_drum_rows.restype = ctypes.c_int64
    st = lib.dem_drum_rows(ctypes.c_int64(0), ctypes.c_int64(eng.n), *ptr, ctypes.c_int64(eng.nbr.shape[1]),
                           ctypes.c_double(2.0), ctypes.c_double(eng.dt), ctypes.c_int64(1),
                           ctypes.c_void_p(eng._P.ctypes.data), ctypes.c_void_p(eng._FL.ctypes.data))
    assert st == -1
    a, b = _forces(eng, 1), _forces(eng, 0)
    for x, y in zip(a, b):
        assert np.array_equal(x, y)


def _run_child(env_extra, tmp_path):
    code = textwrap.dedent("""
        import logging, math, numpy as np
        logging.basicConfig(level=logging.WARNING)
        from dem_drum.config import load_config
        from dem_drum.dem.numba_engine import NumbaEngine
        cfg = load_config(None, {"tube.periodic": True, "tube.length": 0.003})
        r = cfg.bead.radius
        x = np.array([[0.0, -0.0105, 0.001], [2.0 * r - 1e-6, -0.0105, 0.001]])
        e = NumbaEngine(cfg, 2)
        e.set_state(dict(position=x, velocity=np.zeros((2, 3)), angular_velocity=np.zeros((2, 3)),
                         radius=np.full(2, r)))
        e.advance(np.zeros(20), np.zeros(20))
        print("ROWS", e.rows_kind, e.positions()[1, 0] > x[1, 0])
    """)
    env = dict(os.environ, DEM_DRUM_CACHE=str(tmp_path / "cache"), **env_extra)
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)


def test_without_a_compiler_the_numba_rows_run(tmp_path):
    p = _run_child({"CC": str(tmp_path / "no-such-cc")}, tmp_path)
    assert p.returncode == 0, p.stderr
    assert "ROWS numba True" in p.stdout
    assert "C loops unavailable" in p.stderr


def test_the_c_rows_can_be_switched_off(tmp_path):
    p = _run_child({"DEM_DRUM_CKERNEL": "0"}, tmp_path)
    assert p.returncode == 0, p.stderr
    assert "ROWS numba True" in p.stdout
    assert not (tmp_path / "cache" / "ckernel").exists() or not list((tmp_path / "cache" / "ckernel").glob("*.so"))


def test_the_c_file_indexes_P_and_FL_as_the_kernels_do():
    """The C file repeats the P_* and F_* indices of nb_kernels as enums: same names, same order."""
    import re

    from dem_drum.dem.ckernel import source_path

    src = source_path().read_text()
    enums = [re.findall(r"\w+", body) for body in re.findall(r"enum\s*\{([^}]*)\}", src)]
    by_prefix = {e[0].split("_")[0]: e for e in enums}
    for prefix, count in (("P", K.N_P), ("F", K.N_FL)):
        names = by_prefix[prefix]
        assert len(names) == count
        for i, name in enumerate(names):
            assert getattr(K, name) == i, name
