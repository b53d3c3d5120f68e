"""The shortcut study's wall statistics (dem_drum.shortcuts): the tracker's flights, heights and
departure angles on prescribed trajectories, and a short run on a small scene."""

import math

import numpy as np
import pytest

from dem_drum.config import load_config
from dem_drum.shortcuts import WallTracker, gap_bins, relative_errors, wall_statistics

R, r = 0.011865, 145e-6


def _at(gaps, phis):
    rho = R - r - np.asarray(gaps)
    phi = np.radians(phis)
    return np.stack([rho * np.cos(phi), rho * np.sin(phi), np.zeros_like(rho)], axis=1)


def test_tracker_counts_flights_heights_and_departure_angles():
    """Bead 0 rests; bead 1 flies a parabola of height 400 µm (departing at 80°), lands, rattles
    below r (not a flight) and leaves again at 95° without landing; bead 2 is in flight at the
    first sample (not counted)."""
    cfg = load_config(None, {})
    tr = WallTracker(np.full(3, r), R, gap_bins(cfg))
    ts = np.linspace(0.0, 1.0, 201)
    for t in ts:
        g1 = 4e-4 * math.sin(math.pi * t / 0.5) if t < 0.5 else (0.9 * r if t < 0.8 else 2.0 * r * (t - 0.8) / 0.2)
        g1 = max(g1, 1e-6)
        phi1 = 80.0 if t < 0.5 else 95.0
        g2 = 3e-4 if t < 0.3 else 1e-6
        tr.sample(float(t), _at([1e-6, g1, g2], [0.0, phi1, 10.0]))
    res = tr.result()
    assert res["flights"] == 1                           # bead 1's first flight (bead 2's started before)
    assert res["dmax_mean_m"] == pytest.approx(4e-4, rel=1e-3)
    assert res["detach_angle_deg"] == pytest.approx((80.0 + 95.0) / 2)     # two departures
    assert res["flights_per_bead_s"] == pytest.approx(2 / 3)
    assert res["samples"] == 201 and res["window_s"] == [0.0, 1.0]
    assert res["gap_q10_m"] == pytest.approx(1e-6, abs=1e-7)
    assert 0.5 < res["on_wall_fraction"] < 1.0


def test_relative_errors():
    ref = {"gap_mean_m": 2.0, "detach_angle_deg": 100.0, "dmax_mean_m": float("nan")}
    e = relative_errors([{"gap_mean_m": 2.2, "detach_angle_deg": 97.5, "dmax_mean_m": 1.0}], ref,
                        keys=("gap_mean_m", "detach_angle_deg", "dmax_mean_m"))[0]
    assert e["gap_mean_m"] == pytest.approx(0.1)
    assert e["detach_angle_deg"] == pytest.approx(-2.5)
    assert math.isnan(e["dmax_mean_m"])


def test_wall_statistics_of_a_small_section_converge_with_the_step():
    """A 2.65 mm section of the ring scene (3.55 Hz, ≈ 2,300 beads), 40 ms: the mean gap and the
    90 % quantile at the default step within 3 % of the half step's, at twice the step further off
    (the error grows with dt)."""
    out = {}
    for s in (0.025, 0.05, 0.1):
        cfg = load_config("configs/ring_section.yaml", {"tube.length": 0.00265, "time.safety": s})
        out[s] = wall_statistics(cfg, transient=0.01, duration=0.04, cadence=5e-4)
    ref = out[0.025]
    e05, e1 = relative_errors([out[0.05], out[0.1]], ref)
    assert abs(e05["gap_mean_m"]) < 0.03 and abs(e05["gap_q90_m"]) < 0.03
    assert abs(e1["gap_mean_m"]) > abs(e05["gap_mean_m"])
    assert out[0.05]["n_beads"] > 2000 and out[0.05]["samples"] >= 59
    with pytest.raises(ValueError, match="transient"):
        wall_statistics(cfg, transient=0.05, duration=0.04, cadence=5e-4)
