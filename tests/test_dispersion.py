"""dem-drum dispersion: jobs, the zero crossing of sigma(f), the command end to end."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dem_drum import dispersion as dp
from dem_drum.config import ConfigError, load_config
from dem_drum.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "configs" / "dispersion_tiny.yaml"


def _cli(*args, cwd=None):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "dem_drum.cli", *args], capture_output=True, text=True, env=env,
                          cwd=cwd)


# ---------------------------------------------------------------------------- zero crossing

@pytest.mark.parametrize("fc,slope,curv,nf", [(3.64, -1.0, 0.0, 5), (3.52, -0.4, -2.0, 6), (3.7, 0.8, 0.0, 3)])
def test_zero_crossing_recovers_known_fc(fc, slope, curv, nf):
    """sigma(f) = slope (f - f_c) + curv (f - f_c)^2 plus Gaussian noise of known error bars:
    the crossing is within 3 of its own error bars for every one of 20 noise draws, and within
    one error bar in 68 +- 20 % of 200 draws (the error bar is calibrated)."""
    f = np.linspace(3.3, 3.9, nf)
    e = np.full(nf, 0.02)
    truth = slope * (f - fc) + curv * (f - fc) ** 2
    rng = np.random.default_rng(5)
    inside = 0
    for k in range(200):
        s = truth + rng.normal(0, 1, nf) * e
        z = dp.zero_crossing(f, s, e)
        if z["f_c_hz"] is None:
            continue
        dev = abs(z["f_c_hz"] - fc) / z["f_c_err_hz"]
        if k < 20:
            assert dev < 3, (k, z)
        inside += dev < 1
    assert 0.48 * 200 < inside < 0.88 * 200
    assert dp.zero_crossing(f, truth, e)["degree"] == (2 if nf >= 4 else 1)


def test_zero_crossing_exact_line_and_no_sign_change():
    z = dp.zero_crossing([3.3, 3.9], [0.3, -0.3], [0.01, 0.01])
    assert z["f_c_hz"] == pytest.approx(3.6, abs=1e-12)
    # error of a two-point line root: f_c = f1 + s1 (f2 - f1)/(s1 - s2); propagate by hand
    d = 0.6 / 0.6
    err = math.hypot(0.01 * d * (1 - 0.5), 0.01 * d * 0.5)
    assert z["f_c_err_hz"] == pytest.approx(err, rel=1e-9)
    none = dp.zero_crossing([3.3, 3.9], [-0.01, -0.02], [0.001, 0.001])
    assert none["f_c_hz"] is None and "does not change sign" in none["reason"]
    one = dp.zero_crossing([3.3], [0.1], [0.01])
    assert one["f_c_hz"] is None and "at least 2" in one["reason"]


def test_summary_notes_a_crossing_through_insignificant_rates():
    runs = [{"fluid": "rigid", "f_hz": 3.3, "q_per_m": 148.9, "sigma_per_s": -0.2, "sigma_err_per_s": 0.01,
             "significant": True},
            {"fluid": "rigid", "f_hz": 3.9, "q_per_m": 148.9, "sigma_per_s": 0.001, "sigma_err_per_s": 0.0001,
             "significant": False},
            {"fluid": "rigid", "f_hz": 3.6, "q_per_m": 297.8, "sigma_per_s": 0.5, "sigma_err_per_s": 0.01,
             "significant": True}]
    s = dp.dispersion_summary(runs)["rigid"]
    assert s["q_low_per_m"] == 148.9 and s["degree"] == 1
    assert s["f_c_hz"] == pytest.approx(3.3 + 0.6 * 0.2 / 0.201, rel=1e-9)
    assert "3.9 Hz" in s["note"]
    runs[1]["significant"] = True
    assert dp.dispersion_summary(runs)["rigid"]["note"] is None


@pytest.mark.parametrize("fc,slope,curv", [(3.64, -0.2, 0.0), (3.69, -0.15, -0.6), (3.55, -0.3, 0.4)])
def test_extrapolated_threshold_recovers_the_root_from_growth_rates_only(fc, slope, curv):
    """The seed's procedure: growth rates only where the pattern grows (three realisations at
    each of 4-5 frequencies below f_c, scattered beyond their own error bars), a tail of small
    positive rates above that is left out (f > f_grew_max), the parabola's root extrapolated:
    within 4 of its error bar in each of 20 draws (the χ²-scaled bar has Student's tails: 9-12
    degrees of freedom), and that bar calibrated (within one bar in 68 +- 20 % of 200 draws)."""
    fs = np.repeat(np.linspace(fc - 0.35, fc - 0.05, 4 if curv == 0.0 else 5), 3)
    tail_f = np.array([fc + 0.03, fc + 0.1, fc + 0.25])
    e = np.full(fs.size, 0.0005)                         # the fits' own error bars
    scatter = 0.002                                      # the realisations' scatter, 4x larger
    truth = slope * (fs - fc) + curv * (fs - fc) ** 2
    rng = np.random.default_rng(11)
    inside = 0
    for k in range(200):
        s = truth + rng.normal(0, scatter, fs.size)
        f_all = np.concatenate([fs, tail_f])
        s_all = np.concatenate([s, [0.008, 0.004, 0.0015]])
        e_all = np.concatenate([e, [1e-4, 3e-5, 1e-5]])
        z = dp.extrapolated_threshold(f_all, s_all, e_all, f_grew_max=fs.max())
        assert z["extrapolation"]["n_runs"] == fs.size and z["extrapolation"]["chi2_red"] > 1
        dev = abs(z["f_c_extrapolated_hz"] - fc) / z["f_c_extrapolated_err_hz"]
        if k < 20:
            assert dev < 4, (k, z)
        inside += dev < 1
    assert 0.48 * 200 < inside < 0.88 * 200
    assert z["extrapolation"]["degree"] == (2 if np.unique(fs).size >= 4 else 1)


def test_extrapolated_threshold_reasons_and_summary():
    none = dp.extrapolated_threshold([3.3, 3.5], [0.05, 0.04], [0.001, 0.001], f_grew_max=None)
    assert none["f_c_extrapolated_hz"] is None and "no frequency" in none["extrapolation"]["reason"]
    one = dp.extrapolated_threshold([3.3, 3.5, 3.9], [0.05, 0.04, 0.001], [0.001] * 3, f_grew_max=3.3)
    assert one["f_c_extrapolated_hz"] is None and "at least 2" in one["extrapolation"]["reason"]
    rising = dp.extrapolated_threshold([3.3, 3.4, 3.5], [0.01, 0.02, 0.03], [0.001] * 3, f_grew_max=3.5)
    assert rising["f_c_extrapolated_hz"] is None and "no falling root" in rising["extrapolation"]["reason"]
    # an exact line through three frequencies: the root, and the line's own error propagation
    line = dp.extrapolated_threshold([3.4, 3.5, 3.6], [0.06, 0.04, 0.02], [0.001] * 3, f_grew_max=3.6)
    assert line["f_c_extrapolated_hz"] == pytest.approx(3.7, abs=1e-12)
    assert line["extrapolation"]["degree"] == 1 and line["f_c_extrapolated_err_hz"] > 0
    # in the summary: σ positive everywhere (no crossing), modes grew up to 3.6 Hz and not at 3.9
    runs = [{"fluid": "navier_stokes", "f_hz": f, "q_per_m": 148.9, "sigma_per_s": s, "sigma_err_per_s": 0.001,
             "significant": False, "modes_grew": f <= 3.6, "t_end_s": 6.0}
            for f, s in ((3.4, 0.06), (3.5, 0.04), (3.6, 0.02), (3.9, 0.002))]
    fl = dp.dispersion_summary(runs)["navier_stokes"]
    assert fl["f_c_hz"] is None and fl["growth_bracket_hz"] == [3.6, 3.9]
    assert fl["f_c_extrapolated_hz"] == pytest.approx(3.7, abs=1e-12)
    assert fl["extrapolation"]["frequencies_hz"] == [3.4, 3.5, 3.6]
    table = dp.format_table({"runs": [], "fluids": {"navier_stokes": fl}})
    assert "extrapolated as the seed does" in table and "3.7 +-" in table


# ---------------------------------------------------------------------------- jobs

def _profiles(t, L, nb, n_beads, modes, rng):
    """Profiles (len(t), nb) of n_beads beads whose density is 1 + Σ a_n(t) cos(2πn z/L)."""
    z = (np.arange(nb) + 0.5) * L / nb
    rows = []
    for k in range(t.size):
        dens = np.ones(nb)
        for n, a in modes.items():
            dens += a[k] * np.cos(2 * np.pi * n * z / L + 0.3 * n)
        rows.append(rng.poisson(n_beads / nb * dens))
    return np.array(rows, dtype=float)


def test_mode_spectrum_finds_the_mode_that_rises_out_of_the_noise():
    """A seeded mode n = 1 decaying slowly, an unseeded n = 3 flat at the noise for 2 s and then
    growing at σ = 0.6 1/s, the rest noise: only n = 3 grew, its σ_late within 10 % of 0.6, and it
    is the fastest mode; with n = 3 flat too, no mode grew (rows every 20 ms in 512 bins as a
    42 mm run writes them; Poisson noise of 200,000 beads, the noise level of a run's wall
    lattice, ≈ 0.003, which is sub-Poisson for its 36,000 beads)."""
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 6.0 + 1e-9, 0.02)
    L, nb, N = 0.0422, 512, 200000
    a1 = 0.1 * np.exp(-0.01 * t)
    a3 = 0.004 * np.exp(0.6 * np.maximum(t - 2.0, 0.0))
    spec = dp.mode_spectrum(t, _profiles(t, L, nb, N, {1: a1, 3: a3}, rng), L, transient=0.3)
    assert [m["n"] for m in spec if m["grew"]] == [3]
    m3 = spec[2]
    assert m3["sigma_late_per_s"] == pytest.approx(0.6, rel=0.1) and m3["gain"] > 8
    assert spec[0]["sigma_late_per_s"] == pytest.approx(-0.01, abs=0.01) and not spec[0]["grew"]
    assert dp.fastest_mode(spec)["n"] == 3
    assert 2 * np.pi * 3 / L == pytest.approx(m3["q_per_m"]) and m3["wavelength_m"] == pytest.approx(L / 3)
    flat = dp.mode_spectrum(t, _profiles(t, L, nb, N, {1: a1, 3: np.full(t.size, 0.004)}, rng), L, transient=0.3)
    assert not any(m["grew"] for m in flat) and dp.fastest_mode(flat) is None


def test_branch_modes_rates_before_and_after_a_change_of_frequency():
    """A run whose n = 2 grows at +0.5 1/s to t = 6 s and then decays at −0.8 1/s (the branch),
    n = 4 grows throughout at +0.3 1/s, n = 1 stays flat: the rates before and after are
    recovered within 5 % (2 % after for the decay), n = 2 decays, n = 4 and n = 1 persist; too
    few rows after the branch is an error (same noise as above)."""
    rng = np.random.default_rng(4)
    t = np.arange(0.0, 9.0 + 1e-9, 0.02)
    L, nb, N = 0.0422, 512, 200000
    a2 = 0.01 * np.exp(np.where(t <= 6.0, 0.5 * t, 0.5 * 6.0 - 0.8 * (t - 6.0)))
    a4 = 0.01 * np.exp(0.3 * t)
    prof = _profiles(t, L, nb, N, {1: np.full(t.size, 0.05), 2: a2, 4: a4}, rng)
    rows = dp.branch_modes(t, prof, L, t_branch=6.0, settle=0.2)
    m1, m2, m4 = rows[0], rows[1], rows[3]
    assert m2["sigma_before_per_s"] == pytest.approx(0.5, rel=0.05)
    assert m2["sigma_after_per_s"] == pytest.approx(-0.8, rel=0.02) and m2["decays"]
    assert m2["ratio"] == pytest.approx(math.exp(-0.8 * 3.0), rel=0.1)
    assert m4["sigma_after_per_s"] == pytest.approx(0.3, rel=0.05) and not m4["decays"]
    assert abs(m1["sigma_after_per_s"]) < 0.02 and not m1["decays"]
    assert m2["after_window_s"][0] == pytest.approx(6.2, abs=0.021) and m2["e_folds_after"] < -2
    with pytest.raises(ValueError, match="at least 5 rows"):
        dp.branch_modes(t, prof, L, t_branch=8.95, settle=0.2)


@pytest.mark.parametrize("sigma,rho_noise", [(0.01, 0.9), (-0.02, 0.5), (0.004, 0.97)])
def test_window_rates_of_steady_growth_are_equal_and_their_errors_cover(sigma, rho_noise):
    """ln A = ln A₀ + σt + AR(1) noise (a DEM run's rows are correlated in time): over many
    realisations every window's rate is σ within its error about as often as a normal variable
    is (the correlation-inflated error: within 2 errors ≥ 80 % of the time, 88–96 % measured over
    200 realisations, where the plain error covers 19 % at ρ = 0.97), and the trend dσ/dt is
    more than 3 errors from zero in at most 5 % of them."""
    g = np.random.default_rng(7)
    t = np.arange(0.0, 20.0, 0.02)
    hits = n = far = 0
    for rep in range(40):
        e = np.empty(t.size)
        e[0] = g.normal()
        for k in range(1, t.size):
            e[k] = rho_noise * e[k - 1] + math.sqrt(1 - rho_noise ** 2) * g.normal()
        A = 0.1 * np.exp(sigma * t + 0.01 * e)
        r = dp.window_rates(t, A, [0.3, 5, 10, 15, 20])
        for w in r["windows"]:
            n += 1
            hits += abs(w["sigma_per_s"] - sigma) < 2 * w["sigma_err_per_s"]
        far += abs(r["trend_per_s2"]) > 3 * r["trend_err_per_s2"]
        assert r["tau_rows"] == pytest.approx((1 + rho_noise) / (1 - rho_noise), rel=0.5)
    assert hits / n >= 0.8 and far <= 2


def test_window_rates_tell_a_slow_transient_from_growth():
    """A mode relaxing to a constant, A = 0.1(1 − 0.3e^{−t/4}), rises like slow growth at first:
    its window rates fall (a negative trend many errors from zero); bad windows are refused."""
    t = np.arange(0.0, 20.0, 0.02)
    A = 0.1 * (1 - 0.3 * np.exp(-t / 4.0)) * (1 + 1e-4 * np.sin(37 * t))
    r = dp.window_rates(t, A, [0.3, 5, 10, 15, 20])
    s = [w["sigma_per_s"] for w in r["windows"]]
    assert all(a > b for a, b in zip(s, s[1:])) and s[0] > 0
    assert r["trend_per_s2"] < -5 * r["trend_err_per_s2"]
    short = dp.window_rates(t, A, [0.0, 0.05, 20.0])
    assert short["windows"][0]["sigma_per_s"] is None and short["windows"][1]["sigma_per_s"] > 0
    with pytest.raises(InputError, match="--windows"):
        dp.window_rates(t, A, [5.0, 1.0])


def test_spectrum_reports_the_same_wavelengths_in_a_longer_section():
    """At least eight modes; a section twice as long reports twice as many, down to the same
    shortest wavelength (42.2 mm / 8), and a mode of 8.5 mm growing in an 84.6 mm run (n = 10,
    beyond the first eight) is found by the run's analysis."""
    assert dp.spectrum_modes(0.0422) == 8 and dp.spectrum_modes(0.006) == 8
    assert dp.spectrum_modes(0.0846) == 16 and dp.spectrum_modes(0.400) == 75
    rng = np.random.default_rng(4)
    t = np.arange(0.0, 5.0 + 1e-9, 0.02)
    L, nb, N = 0.0846, 512, 400000
    a10 = 0.003 * np.exp(0.8 * np.maximum(t - 1.5, 0.0))
    prof = _profiles(t, L, nb, N, {2: np.full(t.size, 0.1), 10: a10}, rng)
    ra = dp.run_analysis({"timeseries": {"t": t, "profile": prof}, "attrs": {"tube_length": L}},
                         q=2 * np.pi * 2 / L, transient=0.3)
    spec = ra["spectrum"]
    assert [m["n"] for m in spec] == list(range(1, 17))
    assert [m["n"] for m in spec if m["grew"]] == [10]
    assert spec[9]["wavelength_m"] == pytest.approx(0.00846)


def test_water_axial_spectrum_places_the_energy_at_the_modes_it_holds():
    """Synthetic water snapshots: u_z beside the wall made of axial modes 2 (amplitude 3) and 9
    (amplitude 1) with a θ dependence, and a field only at mode 20 deeper in: the shares are
    9/10 and 1/10 (Parseval, exact to round-off), nothing in the upper half of the modes beside
    the wall, everything there at 2 mm; a run without the water's snapshots is an error."""
    from types import SimpleNamespace

    R, L, nr, nt, nz = 0.011865, 0.0422, 12, 16, 64
    r = np.linspace(0.0, R, nr)
    th = np.arange(nt) * 2 * np.pi / nt
    z = np.arange(nz) * L / nz
    u = np.zeros((2, 3, nr, nt, nz))
    jw = int(np.argmin(np.abs(r - (R - 145e-6))))
    jd = int(np.argmin(np.abs(r - (R - 2e-3))))
    assert jw != jd
    kz = 2 * np.pi / L
    u[:, 2, jw] = (3 * np.cos(2 * kz * z)[None, :] * np.ones(nt)[:, None]
                   + np.cos(9 * kz * z)[None, :] * np.sqrt(2) * np.cos(th)[:, None])
    u[:, 2, jd] = 1e-3 * np.sin(20 * kz * z)[None, :] * np.ones(nt)[:, None]
    data = {"attrs": {"tube_radius": R}, "config": SimpleNamespace(bead=SimpleNamespace(radius=145e-6)),
            "fluid_snapshots": {"velocity": u, "r": r, "z": z, "theta": th, "t": np.array([0.5, 1.0])}}
    out = dp.water_axial_spectrum(data)
    assert out["n_max"] == 21 and out["t"] == [0.5, 1.0]
    w, d = out["0.145 mm"], out["2 mm"]
    sh = np.asarray(w["share"][1])
    assert sh[2] == pytest.approx(0.9, abs=1e-12) and sh[9] == pytest.approx(0.1, abs=1e-12)
    assert w["share_upper_half"][0] == pytest.approx(0.0, abs=1e-12)
    assert w["rms"][0] == pytest.approx(np.sqrt(9 / 2 + 1 / 2), rel=1e-12)
    assert d["share_upper_half"][1] == pytest.approx(1.0, abs=1e-12) and d["share"][1][20] == pytest.approx(1.0)
    with pytest.raises(InputError, match="no snapshots of the water"):
        dp.water_axial_spectrum({"attrs": {"tube_radius": R}, "fluid_snapshots": {}})


def test_water_mode_energy_integrates_a_known_field():
    """u = (0, 0, a(1 − r²/R²)cos θ cos kz) + b(r) in (m, n) = (0, 2) on 400 radii: all of the first
    field's energy, (ρ/2)a²·(π L/2)·∫(1 − r²/R²)² r dr = ρa²πLR²/24, sits in (1, 1) (to the
    trapezoid rule's 1e-5), the second's in (0, 2), the total is their sum, and the shares add up;
    a mode beyond the stored grid and a run without the water's snapshots are errors."""
    from types import SimpleNamespace

    R, L, nr, nt, nz, rho, a = 0.011865, 0.0472, 400, 8, 12, 998.2, 1e-3
    r = np.linspace(R / nr, R, nr)
    th = np.arange(nt) * 2 * np.pi / nt
    z = np.arange(nz) * L / nz
    kz = 2 * np.pi / L
    u = np.zeros((1, 3, nr, nt, nz))
    u[0, 2] = a * (1 - r ** 2 / R ** 2)[:, None, None] * np.cos(th)[None, :, None] * np.cos(kz * z)[None, None, :]
    u[0, 0] = 2e-4 * np.sin(np.pi * r / R)[:, None, None] * np.cos(2 * kz * z)[None, None, :]
    cfg = SimpleNamespace(fluid=SimpleNamespace(density=rho), tube=SimpleNamespace(length=L))
    data = {"attrs": {"tube_radius": R, "tube_length": L}, "config": cfg, "timeseries": {},
            "fluid_snapshots": {"velocity": u, "r": r, "z": z, "theta": th, "t": np.array([2.0])}}
    out = dp.water_mode_energy(data, modes=((1, 1), (0, 2), (1, 0)))
    e11 = out["modes"]["1,1"]["energy_j"][0]
    assert e11 == pytest.approx(rho * a ** 2 * np.pi * L * R ** 2 / 24, rel=1e-5)
    e02 = out["modes"]["0,2"]["energy_j"][0]
    assert out["total_j"][0] == pytest.approx(e11 + e02, rel=1e-12)
    assert out["modes"]["1,0"]["energy_j"][0] == pytest.approx(0.0, abs=1e-12 * e11)
    assert out["modes"]["1,1"]["share"][0] + out["modes"]["0,2"]["share"][0] == pytest.approx(1.0, rel=1e-12)
    with pytest.raises(InputError, match="outside the stored grid"):
        dp.water_mode_energy(data, modes=((5, 1),))
    with pytest.raises(InputError, match="no snapshots of the water"):
        dp.water_mode_energy({"fluid_snapshots": {}})


def test_mean_rotation_of_water_and_beads():
    """A water turning 3 % ahead of the wall in solid body (ū_θ = 0.03 Ωr) and beads of known slip:
    ū_θ/(Ωr) = 0.03 at every node, the angular momentum excess 0.03 (to the trapezoid's 1e-3 on 400
    nodes); the beads on the wall slip at +1 mm/s, the lifted ones at +20 mm/s, the lifted half at
    30° past the top in the direction of rotation (at two frequencies)."""
    for f in (3.5, 2.0):
        cfg = load_config(None, {"rotation.frequency": f})
        R, a, om = cfg.tube.radius, cfg.bead.radius, 2 * math.pi * f
        r = R * np.linspace(0.0025, 1.0, 400)
        mv = np.zeros((1, 3, r.size, 4))
        mv[0, 1] = (0.03 * om * r)[:, None]
        n = 8
        ang = np.radians(np.where(np.arange(n) < 4, -90.0, 120.0))      # the wall beads at the bottom, the lifted ones past the top
        rb = np.where(np.arange(n) < 4, R - 1.5 * a, R - 4 * a)
        x = np.column_stack([rb * np.cos(ang), rb * np.sin(ang), np.zeros(n)])
        vt = om * rb + np.where(np.arange(n) < 4, 1e-3, 20e-3)
        v = np.column_stack([-vt * np.sin(ang), vt * np.cos(ang), np.zeros(n)])
        data = {"config": cfg, "attrs": {"tube_radius": R}, "path": "synthetic",
                "fluid_snapshots": {"t": [1.0], "r": r, "mean_velocity": mv},
                "snapshots": {"t": [1.0], "position": [x], "velocity": [v], "radius": np.full(n, a)}}
        m = dp.mean_rotation(data)
        assert np.allclose(m["water"]["omega_ratio"][0], 0.03, rtol=1e-12)
        assert m["water"]["angular_momentum_excess"][0] == pytest.approx(0.03, rel=1e-3)
        b = m["beads"]
        assert b["wall_slip_m_s"][0] == pytest.approx(1e-3, rel=1e-9) and b["lifted_slip_m_s"][0] == pytest.approx(20e-3, rel=1e-9)
        assert b["lifted_fraction"][0] == 0.5 and b["lifted_angle_quartiles_deg"][0] == pytest.approx([30.0] * 3, abs=1e-9)
    with pytest.raises(InputError, match="no snapshots"):
        dp.mean_rotation({"config": cfg, "attrs": {"tube_radius": R}, "path": "empty"})


@pytest.mark.parametrize("radius, nu", [(0.01186, 1.0034e-6), (0.02, 3.0e-6)])
def test_relaxation_fit_recovers_the_spinup_series_slowest_decay(radius, nu):
    """The exact spin-up series (theory.spinup_profile, 400 Bessel terms) sampled in the core
    (r = R/2) from two to eight slowest decay times: the relaxation fit's τ is R²/(j₁,₁²ν)
    (theory.viscous_spinup_time) within 0.5 % and its final value Δω r within 0.1 %, for two tubes
    (the next term decays (7.016/3.832)² = 3.35 times faster: at 2τ it holds 0.4 % of the first)."""
    from dem_drum.fluid.theory import spinup_profile, viscous_spinup_time

    tau = viscous_spinup_time(radius, nu)
    t = np.linspace(2 * tau, 8 * tau, 60)
    y = np.array([spinup_profile(np.array([0.5 * radius]), tt, radius, nu, 2.0)[0] for tt in t])
    f = dp.relaxation_fit(t, y)
    assert f["reason"] is None and f["settled"]
    assert f["tau_s"] == pytest.approx(tau, rel=5e-3)
    assert f["y_inf"] == pytest.approx(2.0 * 0.5 * radius, rel=1e-3)
    assert viscous_spinup_time(0.01186, 1.0016e-3 / 998.2) == pytest.approx(9.55, abs=0.01)
    with pytest.raises(ValueError, match="radius and nu"):
        viscous_spinup_time(0.0, nu)


def test_relaxation_fit_errors_cover_and_a_series_that_does_not_relax_says_so():
    """A noisy relaxation (τ = 4 s over 40 s, noise 5 % of the step): τ and y_inf within three of
    their own standard errors in each of 20 draws; a straight line is not ``settled`` (its τ, if
    any, exceeds a third of the span), nor is noise about a constant (its τ, if any, undetermined);
    too few points give None and a reason."""
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 40.0, 80)
    for _ in range(20):
        y = 0.02 - 0.03 * np.exp(-t / 4.0) + 0.0015 * rng.standard_normal(t.size)
        f = dp.relaxation_fit(t, y)
        assert abs(f["tau_s"] - 4.0) < 3 * f["tau_err_s"] and abs(f["y_inf"] - 0.02) < 3 * f["y_inf_err"]
        assert f["rms_residual"] == pytest.approx(0.0015, rel=0.3)
        assert f["settled"]
    line = dp.relaxation_fit(t, 1e-3 * t)
    assert not line["settled"]
    flat = dp.relaxation_fit(t, 0.2 + 0.002 * rng.standard_normal(t.size))     # noise about a constant
    assert not flat["settled"]
    few = dp.relaxation_fit(t[:4], t[:4])
    assert few["tau_s"] is None and "at least 5" in few["reason"]


def test_window_state_averages_the_snapshots_and_fits_the_water_spinup():
    """Snapshots every 0.5 s of water whose lead over the wall relaxes as 0.025(1 − e^{−t/6 s}) at
    every radius, and of beads whose lifted fraction relaxes from 1/2 towards 1/4 in the same way:
    the windows' means are those of the snapshots inside them, the fits return τ = 6 s (exact data,
    to 1e-6), and the viscous spin-up time is the config's R²/(j₁,₁²ν)."""
    from dem_drum.fluid.theory import viscous_spinup_time

    cfg = load_config(None, {"rotation.frequency": 3.75})
    R, a, om = cfg.tube.radius, cfg.bead.radius, 2 * math.pi * 3.75
    r = R * np.linspace(0.02, 1.0, 50)
    ts = np.arange(0.0, 30.01, 0.5)
    lead = 0.025 * (1.0 - np.exp(-ts / 6.0))
    mv = np.zeros((ts.size, 3, r.size, 4))
    mv[:, 1] = (lead[:, None] * om * r[None, :])[..., None]
    n = 400
    pos, vel = [], []
    lifted = 0.25 + 0.25 * np.exp(-ts / 6.0)
    for k, t in enumerate(ts):
        up = np.arange(n) < round(lifted[k] * n)
        rb = np.where(up, R - 4 * a, R - 1.5 * a)
        ang = np.radians(np.where(up, 100.0, -90.0))
        x = np.column_stack([rb * np.cos(ang), rb * np.sin(ang), np.zeros(n)])
        vt = om * rb
        pos.append(x)
        vel.append(np.column_stack([-vt * np.sin(ang), vt * np.cos(ang), np.zeros(n)]))
    data = {"config": cfg, "attrs": {"tube_radius": R}, "path": "synthetic",
            "fluid_snapshots": {"t": ts, "r": r, "mean_velocity": mv},
            "snapshots": {"t": ts, "position": pos, "velocity": vel, "radius": np.full(n, a)}}
    st = dp.window_state(data, [0.0, 10.0, 30.0])
    w0 = st["windows"][0]
    sel = ts <= 10.0
    assert w0["snapshots"] == int(sel.sum())
    assert w0["core_lead"] == pytest.approx(lead[sel].mean(), rel=1e-9)
    assert w0["shell_lead"] == pytest.approx(lead[sel].mean(), rel=1e-9)
    assert w0["lifted_fraction"] == pytest.approx(np.round(lifted[sel] * n).mean() / n, rel=1e-12)
    assert abs(w0["wall_slip_m_s"]) < 1e-12
    assert st["relaxation"]["core_lead"]["tau_s"] == pytest.approx(6.0, rel=1e-6)
    assert st["relaxation"]["angular_momentum_excess"]["tau_s"] == pytest.approx(6.0, rel=1e-6)
    assert st["relaxation"]["lifted_fraction"]["tau_s"] == pytest.approx(6.0, rel=0.05)
    nu = cfg.fluid.viscosity / cfg.fluid.density
    assert st["viscous_spinup_time_s"] == pytest.approx(viscous_spinup_time(R, nu), rel=1e-12)
    with pytest.raises(InputError, match="increasing"):
        dp.window_state(data, [5.0, 1.0])


def test_lifting_at_the_crest_and_the_trough_of_the_longest_wave():
    """Wall beads evenly spaced along the section (with a phase offset z₀), lifted beads only
    within L/12 of z₀: the density mode's crest is at z₀, so a third of the wall beads lie in the
    crest region, and the crest's lifted fraction is n_l/(n_l + n_w/3), the trough's 0, the wall
    beads' ratio crest/trough 1; window_state averages them like the other series."""
    cfg = load_config(None, {"tube.length": 0.04, "rotation.frequency": 3.5})
    R, a, L = cfg.tube.radius, cfg.bead.radius, cfg.tube.length
    n_w, n_l, z0 = 600, 90, 0.013
    zw = z0 + (np.arange(n_w) + 0.5) * L / n_w - L / 2
    zl = z0 + np.linspace(-L / 12, L / 12, n_l)
    rb = np.concatenate([np.full(n_w, R - 1.5 * a), np.full(n_l, R - 4 * a)])
    ang = np.radians(np.concatenate([np.full(n_w, -90.0), np.full(n_l, 100.0)]))
    x = np.column_stack([rb * np.cos(ang), rb * np.sin(ang), np.mod(np.concatenate([zw, zl]), L)])
    v = np.zeros_like(x)
    ts = np.array([0.0, 0.5, 1.0])
    data = {"config": cfg, "attrs": {"tube_radius": R}, "path": "synthetic",
            "snapshots": {"t": ts, "position": [x] * 3, "velocity": [v] * 3, "radius": np.full(n_w + n_l, a)}}
    b = dp.mean_rotation(data)["beads"]
    crest_wall = n_w / 3
    for k in range(3):
        assert b["crest_lifted_fraction"][k] == pytest.approx(n_l / (n_l + crest_wall), rel=0.02)
        assert b["trough_lifted_fraction"][k] == 0.0
        assert b["wall_crest_over_trough"][k] == pytest.approx(1.0, abs=0.02)
    st = dp.window_state(data, [0.0, 1.0])
    assert st["windows"][0]["crest_lifted_fraction"] == pytest.approx(b["crest_lifted_fraction"][0], rel=1e-12)
    assert st["windows"][0]["wall_crest_over_trough"] == pytest.approx(b["wall_crest_over_trough"][0], rel=1e-12)


def test_growth_bracket_from_the_mode_spectra():
    """Growth at 3.3 Hz (two runs, one without), none at 3.6 and 3.9 Hz: the threshold lies in
    [3.3, 3.6] Hz, within the shortest non-growing run at or above 3.6 Hz; interleaved growth, growth
    everywhere and runs without a spectrum give no bracket and say why; the summary and the
    printed table carry it."""
    def run(f, grew, end=6.0, fluid="navier_stokes"):
        return {"f_hz": f, "fluid": fluid, "q_per_m": 148.9, "modes_grew": grew, "t_end_s": end,
                "sigma_per_s": 0.01, "sigma_err_per_s": 0.001, "significant": False}

    rr = [run(3.3, True), run(3.3, False, 2.0), run(3.6, False, 5.0), run(3.9, False, 6.0)]
    b = dp.growth_bracket(rr)
    assert b["growth_bracket_hz"] == [3.3, 3.6] and b["no_growth_within_s"] == 5.0 and b["growth_bracket_note"] is None
    assert "interleave" in dp.growth_bracket([run(3.3, False), run(3.6, True)])["growth_bracket_note"]
    assert dp.growth_bracket([run(3.3, True)])["growth_bracket_hz"] is None
    assert dp.growth_bracket([run(3.3, True), run(3.5, True)])["highest_growth_hz"] == 3.5
    assert b["highest_growth_hz"] == 3.3
    assert dp.growth_bracket([{"f_hz": 3.3, "fluid": "rigid"}])["growth_bracket_note"] == "no run with a mode spectrum"
    summ = dp.dispersion_summary(rr + [run(3.3, False, fluid="rigid")])
    assert summ["navier_stokes"]["growth_bracket_hz"] == [3.3, 3.6]
    assert summ["rigid"]["growth_bracket_hz"] is None
    runs = [{**r, "mode": 1, "window_s": [0.3, r["t_end_s"]], "n_beads": 10, "wall_s": 1.0, "status": "done"} for r in rr]
    txt = dp.format_table({"runs": runs, "fluids": dp.dispersion_summary(runs)})
    assert "modes grow at 3.3 Hz and none at 3.6 Hz and above (within 5 s)" in txt
    nolen = [{**r, "t_end_s": None} for r in runs]
    assert "none at 3.6 Hz and above: the threshold" in dp.format_table({"runs": nolen, "fluids": dp.dispersion_summary(nolen)})
    assert dp.spectrum_verdict([{"late_window_s": None, "grew": False}]) == {}


def test_growth_summary_script(tmp_path):
    """scripts/growth_summary.py on four synthetic run files (modes grew at 3.1-3.3 Hz, none at
    3.9 Hz): the bracket [3.3, 3.9], the largest unseeded mode over the noise level, the seed's
    extrapolated f_c from the seeded rates, the figure; a file that is not a run's JSON exits 2
    with one line."""
    def mode(n, a0, a1, grew):
        return {"n": n, "q_per_m": 2 * np.pi * n / 0.0422, "wavelength_m": 0.0422 / n, "A_transient": a0,
                "A_end": a1, "gain": a1 / a0, "sigma_late_per_s": 0.5 if grew else 0.0,
                "sigma_late_err_per_s": 0.01, "late_window_s": [3.0, 6.0], "grew": grew, "noise_level": 0.003}

    files = []
    for f, grew, sig in ((3.1, True, 0.06), (3.2, True, 0.04), (3.3, True, 0.02), (3.9, False, 0.002)):
        spec = [mode(1, 0.1, 0.1, False), mode(2, 0.003, 0.03 if grew else 0.003, grew), mode(3, 0.003, 0.004, False)]
        p = tmp_path / f"run_{f}.json"
        p.write_text(json.dumps({"fluid": "navier_stokes", "f_hz": f, "mode": 1, "sigma_per_s": sig,
                                 "sigma_err_per_s": 0.001, "analysis": {"spectrum": spec}}))
        files.append(str(p))
        # the run's config beside its JSON gives the tube radius (the seed's, 11.865 mm)
        (tmp_path / f"run_{f}.yaml").write_text((ROOT / "configs" / "dispersion_section.yaml").read_text())
    script = Path(__file__).resolve().parents[1] / "scripts" / "growth_summary.py"
    out = tmp_path / "gs"
    r = subprocess.run([sys.executable, str(script), *files, "-o", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    d = json.loads((out / "growth_summary.json").read_text())
    assert d["brackets"]["navier_stokes 42.2 mm"]["growth_bracket_hz"] == [3.3, 3.9]
    assert [round(x["max_unseeded_over_noise"], 6) for x in d["runs"]] == [10.0] * 3 + [pytest.approx(4 / 3)]
    # the seed's f_c: the seeded mode's rates where modes grew (3.1-3.3 Hz; not 3.9), a line to σ = 0
    th = d["thresholds"]["navier_stokes 42.2 mm"]
    assert th["f_c_extrapolated_hz"] == pytest.approx(3.4, abs=1e-9)
    assert th["extrapolation"]["frequencies_hz"] == [3.1, 3.2, 3.3] and th["extrapolation"]["degree"] == 1
    assert (out / "growth_summary.png").stat().st_size > 0
    # the inertial modes resonant with the m = 1 forcing: λ = 3.98 R and 1.91 R (47.2 and 22.7 mm)
    assert [x["tube_radius_m"] for x in d["runs"]] == [0.011865] * 4
    assert d["inertial_mode_q_per_m"] == pytest.approx([2 * np.pi / 0.0472, 2 * np.pi / 0.0227], rel=3e-3)
    bad = subprocess.run([sys.executable, str(script), str(script), "-o", str(out)], capture_output=True, text=True)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1


def test_section_scan_reads_each_sections_rates(tmp_path):
    """Three sections whose seeded modes grow or decay at known rates (one with a transient that
    changes sign at 2 s): dispersion.section_scan recovers each window's σ to 1e-9 and orders the
    rows by wavelength; scripts/section_scan.py writes the table, JSON and figure beside the water's
    response; a run not reaching the last window and a file that is not a run's JSON exit 2 with
    one line."""
    t = np.linspace(0.0, 6.0, 601)
    runs = []
    for lam, sig in ((0.052, lambda t: -0.03 * t), (0.0422, lambda t: 0.06 * t), (0.0472, lambda t: 0.01 * (t - 2.0) ** 2)):
        runs.append({"f_hz": 3.5, "mode": 1, "q_per_m": 2 * np.pi / lam, "fluid": "navier_stokes", "n_beads": 10,
                     "analysis": {"t": t.tolist(), "A": (0.1 * np.exp(sig(t))).tolist()}})
    rows = dp.section_scan(runs, [0.3, 2.0, 6.0], names=["a", "b", "c"])
    assert [round(1e3 * r["wavelength_m"], 1) for r in rows] == [42.2, 47.2, 52.0]
    assert [r["file"] for r in rows] == ["b", "c", "a"]
    s = [[w["sigma_per_s"] for w in r["windows"]] for r in rows]
    assert s[0] == pytest.approx([0.06, 0.06], abs=1e-9) and s[2] == pytest.approx([-0.03, -0.03], abs=1e-9)
    assert s[1] == pytest.approx([0.01 * (0.3 + 2.0 - 4.0), 0.01 * (2.0 + 6.0 - 4.0)], abs=1e-9)   # d/dt of the square
    assert rows[0]["amplitude_ratio"] == pytest.approx(math.exp(0.06 * 5.7), rel=1e-12)
    with pytest.raises(InputError, match="run 2"):
        dp.section_scan([runs[0], {**runs[1], "analysis": {"t": [0.0, 1.0], "A": [0.1, 0.1]}}], [0.3, 6.0])
    short = {**runs[1], "analysis": {"t": (t - 1.8e-6).tolist(), "A": runs[1]["analysis"]["A"]}}   # a DEM step short
    assert dp.section_scan([short], [0.3, 6.0])[0]["t_end_s"] == pytest.approx(6.0 - 1.8e-6, abs=1e-12)
    with pytest.raises(InputError, match="run 1"):
        dp.section_scan([{**runs[1], "analysis": {"t": (t - 0.006).tolist(), "A": runs[1]["analysis"]["A"]}}], [0.3, 6.0])
    files = []
    for i, d in enumerate(runs):
        files.append(tmp_path / f"run{i}.json")
        files[-1].write_text(json.dumps(d))
    resp = tmp_path / "resp.json"
    resp.write_text(json.dumps({"profile": "wall", "viscous_resonance": {"wavelength_m": 0.0466},
                                "seed_wavelengths_m": [0.0422], "points": [{"wavelength_m": x, "gain": g}
                                                                           for x, g in ((0.04, 1.0), (0.0466, 9.0), (0.055, 2.0))]}))
    script = ROOT / "scripts" / "section_scan.py"
    out = tmp_path / "scan"
    r = subprocess.run([sys.executable, str(script), *map(str, files), "--windows", "0.3", "2", "6", "--response",
                        str(resp), "-o", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    d = json.loads((out / "section_scan.json").read_text())
    assert [os.path.basename(x["file"]) for x in d["rows"]] == ["run1.json", "run2.json", "run0.json"]
    assert "+0.060 ± 0.000" in (out / "section_scan.md").read_text() and (out / "section_scan.png").stat().st_size > 0
    for args in ([str(files[0]), "--windows", "0.3", "9"], [str(script), "--windows", "0.3", "6"]):
        bad = subprocess.run([sys.executable, str(script), *args, "-o", str(out)], capture_output=True, text=True)
        assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1, bad.stderr


def test_jobs_configs(tmp_path):
    cfg = load_config(TINY)
    jobs = dp.dispersion_jobs(cfg, [3.4, 3.8], [1, 2], tmp_path, duration=0.3, amplitude=0.15)
    assert len(jobs) == 4
    for j in jobs:
        c = j.cfg
        assert c.rotation.kind == "constant" and c.rotation.frequency == j.meta["f_hz"]
        assert c.initial.modulation.mode * 2 * math.pi / c.tube.length == pytest.approx(j.meta["q_per_m"])
        assert c.initial.modulation.amplitude == 0.15 and c.time.duration == 0.3
        assert c.fluid.model == "rigid"
    # wavenumbers in 1/m must fit the period
    L = cfg.tube.length
    j2 = dp.dispersion_jobs(cfg, [3.5], [2 * math.pi * 3 / L], tmp_path, q_unit="per_m")
    assert j2[0].cfg.initial.modulation.mode == 3
    with pytest.raises(InputError, match="--q"):
        dp.dispersion_jobs(cfg, [3.5], [500.0], tmp_path, q_unit="per_m")
    with pytest.raises(InputError, match="--q"):
        dp.dispersion_jobs(cfg, [3.5], [1.5], tmp_path)
    with pytest.raises(InputError, match="--f"):
        dp.dispersion_jobs(cfg, [-1.0], [1], tmp_path)
    with pytest.raises(InputError, match="--fluid"):
        dp.dispersion_jobs(cfg, [3.5], [1], tmp_path, fluids=["lattice_boltzmann"])


def test_coupled_fluid_jobs_and_a_closed_tube(tmp_path):
    """navier_stokes jobs carry the coupled fluid, on a periodic section and in the closed tube
    (end plugs); a closed tube with too few axial spacings is refused as a ConfigError on
    fluid.grid.nz before any run."""
    cfg = load_config(TINY)
    jobs = dp.dispersion_jobs(cfg, [3.5], [1], tmp_path, fluids=["rigid", "navier_stokes"])
    assert sorted(j.cfg.fluid.model for j in jobs) == ["navier_stokes", "rigid"]
    closed = dp.dispersion_jobs(cfg.replace(**{"tube.periodic": False}), [3.5], [1], tmp_path / "c",
                                fluids=["navier_stokes"])
    assert [j.cfg.tube.periodic for j in closed] == [False]
    with pytest.raises(ConfigError) as e:
        dp.dispersion_jobs(cfg.replace(**{"tube.periodic": False, "fluid.grid.nz": 2}), [3.5], [1], tmp_path,
                           fluids=["navier_stokes"])
    assert e.value.key == "fluid.grid.nz"


# ---------------------------------------------------------------------------- end to end

def test_cli_end_to_end_tiny_scene(tmp_path):
    """Two frequencies x two modes of the tiny scene through the real DEM: the summary JSON has
    every run with a finite sigma and error, the window after the transient, the bead count of
    the config; the per-run JSON and resolved YAML reproduce the run; the figure exists; a
    rerun skips every run and reports the same sigma."""
    out = tmp_path / "o"
    args = [str(TINY), "--f", "3.4", "3.8", "--q", "1", "2", "--duration", "0.06", "--transient", "0.01",
            "--serial", "--json", "-o", str(out)]
    r = _cli("dispersion", *args)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert len(s["runs"]) == 4
    L = 0.006
    for run in s["runs"]:
        assert run["status"] == "done" and run["fluid"] == "rigid"
        assert math.isfinite(run["sigma_per_s"]) and run["sigma_err_per_s"] > 0
        assert run["window_s"][0] >= 0.01 - 1e-9 and run["window_s"][1] <= 0.06 + 1e-9
        assert run["n_beads"] == 400 and run["wall_s"] > 0
        assert run["q_per_m"] == pytest.approx(2 * math.pi * run["mode"] / L)
        per = json.loads(Path(run["files"]["json"]).read_text())
        assert per["sigma_per_s"] == run["sigma_per_s"]
        # the seeded amplitude is there at t = 0 (binning to 32 bins: sinc factor)
        A0 = per["analysis"]["A"][0]
        nb = 32
        expect = 0.2 * math.sin(math.pi * run["mode"] / nb) / (math.pi * run["mode"] / nb)
        assert abs(A0 - expect) < 4 * math.sqrt(2 / 400)
        c = load_config(run["files"]["config"])
        assert c.rotation.frequency == run["f_hz"] and c.initial.modulation.mode == run["mode"]
        spec = per["analysis"]["spectrum"]                   # every mode's growth, in the run's JSON
        assert [m["n"] for m in spec] == list(range(1, dp.SPECTRUM_MODES + 1))
        assert spec[run["mode"] - 1]["A_transient"] > spec[0]["noise_level"] > 0     # 400 beads: noisy
        assert "fastest_mode" in run
    assert "rigid" in s["fluids"] and set(s["fluids"]["rigid"]) >= {"f_c_hz", "f_c_err_hz", "reason"}
    assert (out / "dispersion.png").stat().st_size > 0
    r2 = _cli("dispersion", *args)
    assert r2.returncode == 0, r2.stderr
    s2 = json.loads(r2.stdout)
    assert [x["status"] for x in s2["runs"]] == ["skipped"] * 4
    assert [x["sigma_per_s"] for x in s2["runs"]] == [x["sigma_per_s"] for x in s["runs"]]
    t = _cli("dispersion", str(TINY), "--f", "3.4", "--q", "1", "--duration", "0.06", "--transient", "0.01",
             "--serial", "-o", str(out))
    assert t.returncode == 0 and "sigma [1/s]" in t.stdout and "rigid: f_c = null" in t.stdout


@pytest.mark.slow
def test_cli_through_dask_workers(tmp_path):
    """The same scan in two Dask worker processes."""
    pytest.importorskip("distributed")
    r = _cli("dispersion", str(TINY), "--f", "3.4", "3.8", "--q", "1", "--duration", "0.04", "--transient", "0.01",
             "--workers", "2", "--json", "-o", str(tmp_path / "o"))
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert [x["status"] for x in s["runs"]] == ["done", "done"]


@pytest.mark.parametrize("args,needle", [
    (["--f", "3.5", "--q", "1.5"], "--q"),
    (["--f", "3.5", "--q", "77", "--q-unit", "per_m"], "--q"),
    (["--f", "-3", "--q", "1"], "--f"),
    (["--f", "3.5", "--q", "1", "--fluid", "lbm"], "--fluid"),
    (["--f", "3.5", "--q", "1", "--workers", "0"], "--workers"),
    (["--f", "3.5", "--q", "1", "--transient", "5"], "--transient"),
    (["--f", "3.5", "--q", "1", "--amplitude", "1.5"], "--amplitude"),
    (["--f", "3.5", "--q", "1", "--set", "initial.modulation.phse=1"], "initial.modulation.phse"),
    (["--f", "3.5", "--q", "1", "--amplitude", "0.5", "--set", "initial.n_beads=5000"],
     "initial.modulation.amplitude"),
    (["--f", "3.5", "--q", "1", "--fluid", "navier_stokes", "--set", "tube.periodic=false", "--set", "fluid.grid.nz=2"],
     "fluid.grid.nz"),
    (["--q", "1"], "--f"),
])
def test_cli_bad_input_exit_2_one_line(tmp_path, args, needle):
    r = _cli("dispersion", str(TINY), *args, "--serial", "-o", str(tmp_path / "o"))
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert needle in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_shipped_configs_bead_counts():
    """The shipped sections hold the bead counts their comments state (the package's own count:
    85 % of hexagonal close packing on the wall), and their seeded layers fit the wall."""
    from dem_drum.dem.initial import bead_count
    from dem_drum.dem.seeding import check_fits

    for name, n, length in (("dispersion_section.yaml", 36264, 0.0422), ("ring_section.yaml", 72700, 0.0846)):
        cfg = load_config(ROOT / "configs" / name)
        assert cfg.tube.periodic and cfg.tube.length == length
        assert bead_count(cfg) == n
        check_fits(cfg)
    cfg = load_config(ROOT / "configs" / "dispersion_section.yaml")
    assert cfg.initial.modulation.q(cfg.tube.length) == pytest.approx(148.9, abs=0.1)  # the seed's q_low
