"""The water's forced response to the m = 1 weight turning at −Ω (dem_drum.fluid.response):
linear in the force, peaked at the viscous inertial-mode resonance, and the script's outputs."""

import json
import math

import numpy as np
import pytest

from dem_drum.fluid.response import forced_response, viscous_resonance
from dem_drum.fluid.theory import resonant_wavelengths


def test_gain_does_not_depend_on_the_force():
    """Linear response: G = <|u|²>/(F0/Ω)² the same for F0 and 4 F0 to 1e-4 (at F0 = 1e-4 m/s²
    the response is ~1e-4 of the wall speed, its own advection negligible)."""
    kw = dict(nr=12, ntheta=8, nz=4, duration=1.0)
    a = forced_response(0.01, 0.04, 1e-6, 1000.0, 3.0, amplitude=1e-4, **kw)
    b = forced_response(0.01, 0.04, 1e-6, 1000.0, 3.0, amplitude=4e-4, **kw)
    assert a["gain"] > 0
    assert b["gain"] == pytest.approx(a["gain"], rel=1e-4)


def test_response_peaks_at_the_viscous_resonance():
    """R = 8 mm, 4 Hz, ν = 3e-6 m²/s (E = 1.9e-3, so the resonance's width is resolved by a few
    sections): the gain at the viscous resonance λ_v (Re ω_v = −Ω of theory.kelvin_viscous) beats
    the gains 3 % either side, and a parabola through ln G at λ_v(1 ± 1.5 %, 1) puts the peak within
    1 % of λ_v; λ_v lies within 5 % below the inviscid 3.98 R."""
    R, f, nu = 0.008, 4.0, 3e-6
    v = viscous_resonance(R, nu, f)
    lv = v["wavelength_m"]
    assert 0.95 < lv / (resonant_wavelengths(1)[0] * R) < 1.0
    dur = 8.0 / v["sigma_per_s"]
    lams = lv * np.array([0.97, 0.985, 1.0, 1.015, 1.03])
    g = np.array([forced_response(R, lam, nu, 1000.0, f, nr=16, ntheta=8, nz=4, duration=dur)["gain"]
                  for lam in lams])
    assert g[2] > 1.2 * g[0] and g[2] > 1.2 * g[4]
    c = np.polyfit(np.log(lams[1:4] / lv), np.log(g[1:4]), 2)
    assert c[0] < 0
    assert abs(math.exp(-c[1] / (2.0 * c[0])) - 1.0) < 0.01


def test_bad_profile_is_refused():
    with pytest.raises(ValueError, match="profile"):
        forced_response(0.01, 0.04, 1e-6, 1000.0, 3.0, profile="ring", duration=0.01, nr=8, nz=4)


def test_script_writes_table_json_and_figure(tmp_path, capsys):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "scripts" / "water_response.py"
    spec = importlib.util.spec_from_file_location("water_response", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    cfg = Path(__file__).resolve().parents[1] / "configs" / "fluid_kelvin.yaml"
    rc = mod.main([str(cfg), "--set", "fluid.grid.nr=12", "--wavelengths", "0.04", "0.047",
                   "--duration", "0.5", "--profile", "wall", "-o", str(tmp_path)])
    assert rc == 0
    d = json.loads((tmp_path / "water_response.json").read_text())
    assert len(d["points"]) == 2 and d["profile"] == "wall"
    assert d["peak_gain"] == max(p["gain"] for p in d["points"])
    assert (tmp_path / "water_response.png").stat().st_size > 0
    assert "| 47.00 |" in (tmp_path / "water_response.md").read_text()
    assert mod.main([str(cfg), "--wavelengths", "-1", "-o", str(tmp_path / "x")]) == 2
    assert mod.main([str(cfg), "--wavelengths", "0.04", "--profile", "ring", "-o", str(tmp_path / "x")]) == 2
    assert not (tmp_path / "x").exists()


def test_lorentzian_fit_recovers_centre_and_width():
    """The fit on points of an exact Lorentzian in k (plus points outside its 5 % window,
    which it must ignore) returns the centre and half-width to 1e-6."""
    from dem_drum.fluid.response import lorentzian_fit

    k0, w, A = 135.0, 2.3, 550.0
    lams = list(np.linspace(0.0445, 0.0485, 15)) + [0.03, 0.06]
    pts = [{"wavelength_m": lam, "gain": A / (1.0 + ((2 * math.pi / lam - k0) / w) ** 2) * (1.0 if 0.04 < lam < 0.05
                                                                                          else 3.0)}
           for lam in lams]
    fit = lorentzian_fit(pts, 2 * math.pi / k0)
    assert fit["points"] == 15
    assert fit["k0_per_m"] == pytest.approx(k0, rel=1e-6)
    assert fit["half_width_k_per_m"] == pytest.approx(w, rel=1e-6)
    assert fit["gain"] == pytest.approx(A, rel=1e-6)
    assert lorentzian_fit(pts[:3], 2 * math.pi / k0) is None


def test_a_mean_flow_is_held_steady_and_zero_flow_changes_nothing():
    """The body force −ν𝓛U holds an azimuthal mean flow as an exact steady state of the scheme (200
    steps of the rotating solver: 1e-11 relative), and forcing on U ≡ 0 gives the plain gain."""
    from dem_drum.fluid.response import _hold_mean_flow
    from dem_drum.fluid.solver import TubeFlow

    R, om = 0.011865, 2 * math.pi * 3.5
    fl = TubeFlow(R, 0.0466, 1e-6, 998.2, 32, 8, 8, 0.005, omega_max=om)
    r = np.linspace(0.0, R, 300)
    U = 0.07 * om * r * np.tanh((R - r) / 3e-4)           # a super-rotation with its wall layer
    hold = _hold_mean_flow(fl, r, U)
    u0 = fl.uh.copy()
    assert np.abs(u0[1, :, 0, 0].real - np.interp(fl.r, r, U)).max() < 1e-15 and u0[1, -1, 0, 0] == 0
    f = np.zeros((3, fl.nr, fl.ntheta, fl.nz))
    f[1] += hold[:, None, None]
    for _ in range(200):
        fl.step(om, 0.0, f)
    assert np.abs(fl.uh - u0).max() < 1e-11 * np.abs(u0).max()
    kw = dict(nr=16, ntheta=8, nz=4, duration=1.0, profile="wall")
    a = forced_response(R, 0.0466, 1e-6, 998.2, 3.5, **kw)
    b = forced_response(R, 0.0466, 1e-6, 998.2, 3.5, mean_flow=(r, 0.0 * r), **kw)
    c = forced_response(R, 0.0466, 1e-6, 998.2, 3.5, mean_flow=(r, U), **kw)
    assert b["mean_flow"] and b["gain"] == pytest.approx(a["gain"], rel=1e-9)
    assert abs(c["gain"] / a["gain"] - 1.0) > 1e-3                 # the flow does change the response
    with pytest.raises(ValueError, match="mean_flow"):
        forced_response(R, 0.0466, 1e-6, 998.2, 3.5, mean_flow=(r[::-1], U), **kw)


def test_script_forces_on_a_runs_mean_flow(tmp_path):
    import importlib.util
    from pathlib import Path

    import h5py

    path = Path(__file__).resolve().parents[1] / "scripts" / "water_response.py"
    spec = importlib.util.spec_from_file_location("water_response", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    run = tmp_path / "run.h5"
    R, om = 0.011865, 2 * math.pi * 3.5
    r = R * np.sin(0.5 * np.pi * np.linspace(0.05, 1.0, 20))
    with h5py.File(run, "w") as h:
        s = h.create_group("fluid_snapshots")
        s["t"] = [1.0, 2.0]
        s["r"] = r
        mv = np.zeros((2, 3, 20, 6))
        mv[1, 1] = (0.05 * om * r * (1 - (r / R) ** 8))[:, None]
        s["mean_velocity"] = mv
        h["timeseries/frequency"] = [3.5, 3.5]
    cfg = Path(__file__).resolve().parents[1] / "configs" / "fluid_kelvin.yaml"
    rc = mod.main([str(cfg), "--set", "fluid.grid.nr=12", "--wavelengths", "0.047", "--duration", "0.3",
                   "--mean-flow", str(run), "--mean-flow-time", "1.9", "--mean-flow-scale", "2", "-o", str(tmp_path / "o")])
    assert rc == 0
    m = json.loads((tmp_path / "o" / "water_response.json").read_text())["mean_flow"]
    assert m["t_s"] == 2.0 and m["scale"] == 2.0
    assert m["max_u_theta_over_omega_r"] == pytest.approx(0.1 * max(1 - (r / R) ** 8), rel=1e-12)
    assert mod.main([str(cfg), "--wavelengths", "0.047", "--mean-flow", str(cfg), "-o", str(tmp_path / "x")]) == 2
