"""The helical wall monolayer and the seeded axial modes (initial.arrangement: helical,
initial.modulation; dem_drum.dem.seeding)."""

import math
import subprocess
import sys

import numpy as np
import pytest

from dem_drum import analysis as an
from dem_drum.config import ConfigError, config_from_dict
from dem_drum.dem import seeding
from dem_drum.dem.initial import bead_count, check_state, hcp_capacity, initial_state


def cfg_of(length=0.012, periodic=True, amplitude=0.0, mode=None, wavenumber=None, phase=0.0, seed=1,
           packing=0.85, n_beads=0, arrangement="helical"):
    mod = {"amplitude": amplitude, "phase": phase}
    if mode is not None:
        mod["mode"] = mode
    if wavenumber is not None:
        mod["wavenumber"] = wavenumber
    return config_from_dict({
        "tube": {"radius": 0.011865, "length": length, "periodic": periodic},
        "rotation": {"kind": "constant", "frequency": 3.5},
        "initial": {"kind": "monolayer", "packing_fraction": packing, "n_beads": n_beads, "seed": seed,
                    "arrangement": arrangement, "modulation": mod},
    })


def z_of(cfg):
    return initial_state(cfg)["position"][:, 2]


@pytest.mark.parametrize("length,periodic", [(0.012, True), (0.0211, True), (0.010, False)])
def test_count_coverage_and_no_overlap(length, periodic):
    """Bead count and mean packing as without modulation; no pair, wall or plug overlap at all
    (bound: 1e-12 m, round-off); every bead rests on the rough wall at R - r - delta."""
    c0 = cfg_of(length, periodic, arrangement="lattice")
    c = cfg_of(length, periodic, amplitude=0.1, mode=2)
    n = bead_count(c)
    assert n == bead_count(c0) == int(round(0.85 * hcp_capacity(c)))
    st = initial_state(c)
    assert len(st["radius"]) == n
    chk = check_state(c, st["position"], st["radius"])
    assert chk["n_pair_overlaps"] == 0 and chk["max_wall_overlap"] == 0 and chk["max_plug_overlap"] == 0
    rho = np.hypot(st["position"][:, 0], st["position"][:, 1])
    np.testing.assert_allclose(rho, c.tube.radius - c.bead.radius - c.tube.roughness, rtol=1e-12)
    # coverage: N beads of area pi r^2 on the wall cylinder of the centres, 0.85 of pi/(2 sqrt 3)
    Lp = length if periodic else length - 2 * c.bead.radius
    cov = n * math.pi * c.bead.radius ** 2 / (2 * math.pi * rho[0] * Lp)
    assert cov == pytest.approx(0.85 * math.pi / (2 * math.sqrt(3)), rel=2e-3)


def test_helical_lattice_geometry():
    """Every site at its own height (a uniform comb of spacing L/N_s), shortest lattice vector
    at least the required unrolled spacing, no lattice row within 5 degrees of the
    circumference or the axis, and nearly hexagonal (|b1| within 1 % of the hexagonal spacing
    at this site density)."""
    c = cfg_of(0.0211)
    for seed in (1, 2, 3):
        lat = seeding.helical_lattice(c, np.random.default_rng(seed))
        z = np.sort(lat["z"])
        np.testing.assert_allclose(np.diff(z), c.tube.length / lat["n_sites"], rtol=1e-9)
        assert lat["d_min"] >= seeding._geometry(c)[4]
        b_hex = math.sqrt(2 * lat["C"] * c.tube.length / (math.sqrt(3) * lat["n_sites"]))
        assert lat["d_min"] == pytest.approx(b_hex, rel=0.01)
        b1, b2 = lat["b1"], lat["b2"]
        for b in (b1, b2, b2 - np.sign(b1 @ b2) * b1):
            ang = abs(math.atan2(b[1], b[0]))
            ang = min(ang, math.pi - ang)
            assert math.radians(5) - 1e-12 <= ang <= math.radians(85) + 1e-12
    # the orientation is drawn: different seeds give different lattices
    ks = {seeding.helical_lattice(c, np.random.default_rng(s))["k"] for s in range(6)}
    assert len(ks) > 1


def test_no_barcode_in_the_profile():
    """The row lattice's rows show in a fine profile (bins with many more beads than others);
    the helical layer's profile scatters at the level of its random vacancies,
    A_rms/mean ~ sqrt((1 - p0)/nbar), well below Poisson, within a factor 1.5."""
    c = cfg_of(0.0211)
    bins = 256
    prof = an.axial_profile(z_of(c), c.tube.length, bins, periodic=True)
    n = prof.sum()
    p0 = n / seeding.helical_capacity(c)
    expect = math.sqrt((1 - p0) / (n / bins))
    got = an.a_rms(prof, relative=True)
    assert expect / 1.5 < got < 1.5 * expect
    assert got < 0.6 * an.poisson_a_rms(n, bins, relative=True)
    lat = an.axial_profile(z_of(cfg_of(0.0211, arrangement="lattice")), c.tube.length, bins, periodic=True)
    assert an.a_rms(lat, relative=True) > 3 * got


@pytest.mark.parametrize("a,mode,phase,length", [(0.1, 1, 0.0, 0.0211), (0.05, 3, 1.0, 0.0211),
                                                  (0.12, 2, -2.0, 0.03)])
def test_mode_amplitude_equals_a_within_sampling_error(a, mode, phase, length):
    """The measured relative amplitude of the seeded mode (512-bin profile) equals a and its
    phase equals -phi, within 4 sampling errors sqrt(2 (1 - p0)/N) (seeding's docstring) for
    each of several seeds; other modes stay at the noise floor."""
    for seed in (1, 2, 3):
        c = cfg_of(length, amplitude=a, mode=mode, phase=phase, seed=seed)
        z = z_of(c)
        n = len(z)
        err = seeding.mode_noise_floor(n, seeding.helical_capacity(c))["component"]
        q = 2 * math.pi * mode / length
        prof = an.axial_profile(z, length, 512, periodic=True)
        A = an.mode_amplitude(prof, length, q, relative=True)
        assert abs(A - a) < 4 * err, (seed, A, a, err)
        cplx = 2 * np.mean(np.exp(-1j * q * z))  # unbinned: a e^{i phi} ... conjugated
        assert abs(cplx - a * np.exp(1j * phase)) < 4 * math.sqrt(2) * err
        other = 2 * math.pi * (mode + 4) / length
        assert an.mode_amplitude(prof, length, other, relative=True) < 5 * err


def test_noise_floor_of_the_unmodulated_layer():
    """With a = 0 the mean |A| of a mode over seeds is the sub-Poisson floor
    sqrt(pi (1 - p0)/N), not the Poisson sqrt(pi/N) (within 30 % over 24 seeds x 3 modes)."""
    c = cfg_of(0.0211)
    vals = []
    for seed in range(24):
        z = z_of(cfg_of(0.0211, seed=seed))
        for m in (1, 2, 3):
            vals.append(abs(2 * np.mean(np.exp(-2j * math.pi * m * z / c.tube.length))))
    fl = seeding.mode_noise_floor(len(z), seeding.helical_capacity(c))
    assert np.mean(vals) == pytest.approx(fl["mean_abs"], rel=0.3)
    assert np.mean(vals) < 0.6 * fl["poisson_mean_abs"]


def test_wavenumber_key_and_reproducibility():
    """A wavenumber that fits the period equals the mode; the same seed gives the same state."""
    L = 0.0211
    a = initial_state(cfg_of(L, amplitude=0.1, mode=2))["position"]
    b = initial_state(cfg_of(L, amplitude=0.1, wavenumber=2 * 2 * math.pi / L))["position"]
    np.testing.assert_array_equal(a, b)
    # closed tube: any wavenumber; the expected complex amplitude is that of the continuous
    # density 1 + a cos(qz) on [r, L - r] (a finite window: not a itself)
    c = cfg_of(0.02, periodic=False, amplitude=0.1, wavenumber=400.0)
    z = z_of(c)
    got = 2 * np.mean(np.exp(-1j * 400.0 * z))
    zz = np.linspace(c.bead.radius, 0.02 - c.bead.radius, 200001)
    w = 1 + 0.1 * np.cos(400.0 * zz)
    expect = 2 * np.sum(w * np.exp(-1j * 400.0 * zz)) / np.sum(w)
    err = seeding.mode_noise_floor(len(z), seeding.helical_capacity(c))["component"]
    assert abs(got - expect) < 4 * math.sqrt(2) * err


@pytest.mark.parametrize("over,key", [
    ({"initial.modulation.amplitude": 1.0, "initial.modulation.mode": 1}, "initial.modulation.amplitude"),
    ({"initial.modulation.amplitude": -0.1, "initial.modulation.mode": 1}, "initial.modulation.amplitude"),
    ({"initial.modulation.amplitude": 0.1}, "initial.modulation.mode"),
    ({"initial.modulation.amplitude": 0.1, "initial.modulation.mode": 0}, "initial.modulation.mode"),
    ({"initial.modulation.amplitude": 0.1, "initial.modulation.mode": 1.5}, "initial.modulation.mode"),
    ({"initial.modulation.amplitude": 0.1, "initial.modulation.wavenumber": 100.0}, "initial.modulation.wavenumber"),
    ({"initial.modulation.amplitude": 0.1, "initial.modulation.wavenumber": -5.0}, "initial.modulation.wavenumber"),
    ({"initial.modulation.amplitude": 0.1, "initial.modulation.mode": 1, "initial.modulation.wavenumber": 297.8},
     "initial.modulation.wavenumber"),
    ({"initial.modulation.amplitude": 0.1, "initial.modulation.mode": 1, "initial.arrangement": "lattice"},
     "initial.arrangement"),
    ({"initial.modulation.amplitude": 0.1, "initial.modulation.mode": 1, "initial.kind": "suspension",
      "initial.arrangement": "lattice"}, "initial.modulation"),
    ({"initial.arrangement": "spiral"}, "initial.arrangement"),
    ({"initial.modulation.wave": 3}, "initial.modulation.wave"),
])
def test_bad_keys_name_the_key(over, key):
    c = cfg_of(0.0211)
    with pytest.raises(ConfigError) as ei:
        c.replace(**over)
    assert ei.value.key == key


def test_overfilled_crests_refused():
    """p0 (1 + a) > 1 cannot be placed: ConfigError on the amplitude, with the largest a allowed."""
    c = cfg_of(0.0211, amplitude=0.2, mode=1)
    with pytest.raises(ConfigError) as ei:
        initial_state(c)
    assert ei.value.key == "initial.modulation.amplitude" and "at most a = 0.1" in str(ei.value)


def test_cli_bad_modulation_exit_2(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("tube: {length: 0.0211, periodic: true}\ninitial: {arrangement: helical, "
                 "modulation: {amplitude: 0.1, wavenumber: 100.0}}\n")
    r = subprocess.run([sys.executable, "-m", "dem_drum.cli", "dispersion", str(p), "--f", "3.5", "--q", "1",
                        "--serial", "-o", str(tmp_path / "o")], capture_output=True, text=True)
    assert r.returncode == 2
    assert "initial.modulation.wavenumber" in r.stderr and len(r.stderr.strip().splitlines()) == 1
