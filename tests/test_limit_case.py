"""N = 1 limit: one DEM bead released at the detachment point reproduces the seed's
single-particle model (dem_drum.limit_case; its command line scripts/limit_case.py)."""

import json
import os
import subprocess
import sys

import pytest

from dem_drum.errors import DemDrumError
from dem_drum.limit_case import limit_case

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(ROOT, "scripts", "limit_case.py")


def test_limit_case_script_json_below_one_percent():
    out = subprocess.run([sys.executable, SCRIPT, "--f", "3.5", "--json"], capture_output=True, text=True,
                         timeout=1200, cwd=ROOT)   # a first run compiles; a loaded machine is slow
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert set(res) >= {"f_hz", "dmax_dem_m", "dmax_model_m", "rel_error"}
    assert res["f_hz"] == 3.5
    # the seed's parameters at 3.5 Hz: the bead flies about 1.4 diameters off the wall
    assert 2.0 * 145e-6 < res["dmax_model_m"] < 4.0 * 145e-6
    assert res["rel_error"] == pytest.approx(abs(res["dmax_dem_m"] - res["dmax_model_m"]) / res["dmax_model_m"])
    assert res["rel_error"] < 0.01
    # and it lands when the model does (within a few steps)
    assert abs(res["t_flight_s"] - res["t_flight_model_s"]) < 5 * res["dt_s"]


def test_limit_case_is_the_same_on_both_engines():
    """The Taichi and the numba engine give the same flight: the same laws in the same order of
    operations, but Brenner's factor differs in its last bits between its Taichi and numba forms
    and the two compilers round a few operations differently; measured 4e-9 relative in d_max."""
    from dem_drum.config import Config

    pytest.importorskip("taichi")
    a = limit_case(3.5, cfg=Config().replace(engine="taichi"))
    b = limit_case(3.5, cfg=Config().replace(engine="numba"))
    assert (a["engine"], b["engine"]) == ("taichi", "numba")
    assert b["rel_error"] < 0.01
    assert b["dmax_dem_m"] == pytest.approx(a["dmax_dem_m"], rel=1e-7)
    assert b["t_flight_s"] == a["t_flight_s"]


@pytest.mark.slow
def test_limit_case_converges_at_second_order():
    e1 = limit_case(3.5)["rel_error"]
    e2 = limit_case(3.5, safety=0.025)["rel_error"]
    assert e2 < e1 / 3.0


@pytest.mark.slow
@pytest.mark.parametrize("f", [3.0, 3.64])
def test_limit_case_other_frequencies(f):
    assert limit_case(f)["rel_error"] < 0.01


def test_no_detachment_is_an_error_not_a_result():
    """Above f = √(g/R̃)/2π (4.60 Hz at the seed's R̃ = 11.72 mm: sin φ_d = ω²R̃/g > 1) the bead
    rides the wall all the way round and there is no flight to compare: a one-line
    DemDrumError, exit status 1."""
    with pytest.raises(DemDrumError, match="does not detach at f = 5.0 Hz"):
        limit_case(5.0)
    out = subprocess.run([sys.executable, SCRIPT, "--f", "5.0"], capture_output=True, text=True, timeout=120,
                         cwd=ROOT)
    assert out.returncode == 1 and out.stderr.count("\n") == 1 and "does not detach" in out.stderr


def test_limit_case_with_the_coupled_water():
    """One bead barely moves the water: its flight through the Navier–Stokes fluid (default
    coupling: no self-interaction correction) reaches the same largest distance from the wall as
    through the rigidly rotating one, within 0.1 % (measured 0.003 %).  The steady-Stokes
    correction, wrong beside the wall and over a 0.12 s flight, is off by more (measured −2.4 %)."""
    from dem_drum.config import Config
    from dem_drum.limit_case import limit_case

    rigid = limit_case(3.5)
    cfg = Config().replace(**{"tube.periodic": True, "fluid.model": "navier_stokes", "fluid.grid.nr": 24,
                              "fluid.grid.ntheta": 32, "fluid.grid.nz": 8})
    coupled = limit_case(3.5, cfg=cfg)
    assert coupled["fluid"] == "navier_stokes" and rigid["fluid"] == "rigid"
    assert coupled["dmax_dem_m"] == pytest.approx(rigid["dmax_dem_m"], rel=0.001)
    assert coupled["dmax_dem_m"] != rigid["dmax_dem_m"]        # the water did answer
    over = limit_case(3.5, cfg=cfg.replace(**{"fluid.coupling.self_correction": "stokes"}))
    assert abs(over["dmax_dem_m"] / rigid["dmax_dem_m"] - 1) > 0.01
