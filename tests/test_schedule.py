"""Rotation schedules: plateaus, ramps at the largest angular acceleration, durations,
continuity, the fluid's spin-up relaxation, per-step arrays."""

import math

import numpy as np
import pytest

from dem_drum.config import ConfigError, config_from_dict
from dem_drum.dem.schedule import (RotationSchedule, ekman_spinup_time, ramp_time,
                                   viscous_spinup_time)

TWO_PI = 2 * math.pi


def sched(rotation):
    return RotationSchedule.from_config(config_from_dict({"rotation": rotation}).rotation)


def rigid(rotation, spinup=0.0):
    """The rigid-rotation fluid (dem_drum.fluid.rigid) on that schedule, spin-up time τ."""
    from dem_drum.fluid.rigid import RigidRotation

    return RigidRotation.from_config(config_from_dict({"rotation": rotation, "fluid": {"spinup_time": spinup}}))


def test_constant():
    s = sched({"kind": "constant", "frequency": 3.5})
    t = np.linspace(0, 100, 11)
    assert np.all(s.frequency(t) == 3.5)
    assert s.omega(0.0) == pytest.approx(TWO_PI * 3.5, rel=1e-15)
    assert s.duration is None
    assert s.initial_frequency == 3.5
    assert np.all(s.angular_acceleration(t) == 0)


def test_steps_sweep_durations_and_ramps():
    # the seed's protocol, shortened: 2.4 -> 4.0 -> 2.4 Hz in 0.4 Hz steps, 2 s per step
    up = [2.4, 2.8, 3.2, 3.6, 4.0]
    freqs = up + up[-2::-1]
    s = sched({"kind": "steps", "steps": [[f, 2.0] for f in freqs]})
    assert s.duration == pytest.approx(2.0 * len(freqs))
    alpha = 1047.0
    tr = ramp_time(2.4, 2.8, alpha)
    assert tr == pytest.approx(TWO_PI * 0.4 / alpha)
    for i, f in enumerate(freqs):
        t0 = 2.0 * i
        # plateau after the ramp, until the next step
        tt = np.linspace(t0 + tr + 1e-9, t0 + 2.0 - 1e-9, 50)
        assert np.allclose(s.frequency(tt), f, rtol=0, atol=1e-12)
    # mid-ramp of step 1: halfway between 2.4 and 2.8 Hz, slope = alpha
    assert s.frequency(2.0 + tr / 2) == pytest.approx(2.6, abs=1e-12)
    assert s.angular_acceleration(2.0 + tr / 2) == pytest.approx(alpha)
    # decreasing step: negative slope
    assert s.angular_acceleration(2.0 * 5 + tr / 2) == pytest.approx(-alpha)
    # after the end: last frequency held
    assert s.frequency(1e4) == pytest.approx(freqs[-1])


def test_rate_never_exceeds_max_and_continuity():
    s = sched({"kind": "steps", "steps": [[0.0, 0.1], [50.0, 0.5], [3.0, 0.3], [3.0, 0.1], [10.0, 0.3]],
               "max_angular_acceleration": 1047.0})
    t = np.linspace(0, 1.4, 200001)
    w = s.omega(t)
    dwdt = np.diff(w) / np.diff(t)
    assert np.max(np.abs(dwdt)) <= 1047.0 * (1 + 1e-9)
    # continuity: no jump larger than alpha*dt anywhere (in particular at the breakpoints)
    assert np.max(np.abs(np.diff(w))) <= 1047.0 * (t[1] - t[0]) * (1 + 1e-9)
    for tb in s.breakpoints()[1:]:
        assert s.omega(tb - 1e-12) == pytest.approx(s.omega(tb), abs=1047.0 * 2e-12 + 1e-12)
    # 0 -> 50 Hz at 1047 s^-2 takes 2π·50/1047 ≈ 0.300 s
    tr = ramp_time(0.0, 50.0, 1047.0)
    assert tr == pytest.approx(0.30005, abs=1e-5)
    assert s.frequency(0.1 + tr) == pytest.approx(50.0, abs=1e-9)
    assert s.frequency(0.1 + tr / 2) == pytest.approx(25.0, abs=1e-9)


def test_step_shorter_than_ramp_refused():
    with pytest.raises(ConfigError, match=r"rotation\.steps\[1\]"):
        sched({"kind": "steps", "steps": [[0.0, 1.0], [50.0, 0.1]]})


def test_quench():
    s = sched({"kind": "quench", "frequency": 4.0, "final_frequency": 3.5, "quench_time": 1.0})
    tr = ramp_time(4.0, 3.5, 1047.0)
    assert s.duration == pytest.approx(1.0 + tr)
    assert s.frequency(0.999) == 4.0
    assert s.frequency(1.0 + tr / 2) == pytest.approx(3.75, abs=1e-12)
    assert s.frequency(1.0 + tr) == pytest.approx(3.5, abs=1e-12)
    assert s.frequency(60.0) == pytest.approx(3.5, abs=1e-12)
    # immediate quench
    s0 = sched({"kind": "quench", "frequency": 4.0, "final_frequency": 3.0, "quench_time": 0.0})
    assert s0.initial_frequency == 4.0
    assert s0.frequency(1.0) == pytest.approx(3.0)


def test_vectorised_shapes():
    s = sched({"kind": "quench", "frequency": 4.0, "final_frequency": 3.5, "quench_time": 1.0})
    t = np.linspace(0, 2, 12).reshape(3, 4)
    assert s.frequency(t).shape == (3, 4)
    assert isinstance(s.frequency(0.5), float)


def test_rigid_fluid_follows_wall():
    fl = rigid({"kind": "quench", "frequency": 4.0, "final_frequency": 3.5, "quench_time": 0.5})
    s = fl.schedule
    t = np.linspace(0, 1, 1001)
    assert np.array_equal(fl.omega(t), s.omega(t))


def test_spinup_relaxation_exact_against_ode():
    tau = 0.2
    fl = rigid({"kind": "steps", "steps": [[4.0, 0.3], [3.0, 0.5], [3.6, 0.4]],
                "max_angular_acceleration": 50.0}, spinup=tau)
    s = fl.schedule
    # reference: RK4 of dω_f/dt = (ω_w − ω_f)/τ with a fine step
    h = 5e-5
    t = 0.0
    wf = s.omega(0.0)
    ts, ref = [0.0], [wf]
    while t < 1.5 - 1e-12:
        f = lambda tt, y: (s.omega(tt) - y) / tau  # noqa: E731
        k1 = f(t, wf); k2 = f(t + h / 2, wf + h / 2 * k1); k3 = f(t + h / 2, wf + h / 2 * k2); k4 = f(t + h, wf + h * k3)
        wf += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += h
        ts.append(t); ref.append(wf)
    got = fl.omega(np.array(ts))
    assert np.max(np.abs(got - np.array(ref))) < 1e-6 * TWO_PI * 4.0
    # lags the wall after a down-step (fluid faster than wall), relaxes over several tau
    assert fl.omega(0.35) > s.omega(0.35)
    assert fl.omega(0.79) - s.omega(0.79) == pytest.approx(
        (fl.omega(0.3 + TWO_PI / 50.0) - s.omega(0.3 + TWO_PI / 50.0)) *
        math.exp(-(0.79 - 0.3 - TWO_PI / 50.0) / tau), rel=1e-9)


def test_step_arrays_midpoint_and_chunk_independent():
    fl = rigid({"kind": "quench", "frequency": 4.0, "final_frequency": 3.5, "quench_time": 0.001}, spinup=0.05)
    s = fl.schedule
    dt = 1e-5
    ww, wf = fl.step_arrays(0, 1000, dt)
    assert ww.dtype == np.float64 and ww.shape == (1000,) and wf.shape == (1000,)
    assert ww[7] == s.omega(7.5 * dt)
    a1, b1 = fl.step_arrays(0, 400, dt)
    a2, b2 = fl.step_arrays(400, 600, dt)
    assert np.array_equal(ww, s.step_omegas(0, 1000, dt))
    assert wf[7] == fl.omega(7.5 * dt) and wf[-1] != ww[-1]
    assert np.array_equal(np.concatenate([a1, a2]), ww)
    assert np.array_equal(np.concatenate([b1, b2]), wf)


def test_spinup_time_figures():
    nu = 1.0016e-3 / 998.2
    assert viscous_spinup_time(0.011865, nu) == pytest.approx(9.56, abs=0.01)
    assert ekman_spinup_time(0.4, nu, TWO_PI * 3.6) == pytest.approx(42.0, abs=0.1)


def test_wall_angle_is_the_integral_of_omega():
    s = sched({"kind": "steps", "steps": [[4.0, 0.3], [3.0, 0.5], [3.6, 0.4]], "max_angular_acceleration": 50.0})
    t = np.linspace(0.0, 1.6, 16001)
    w = s.omega(t)
    trap = np.concatenate(([0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(t))))
    assert np.max(np.abs(s.angle(t) - trap)) < 1e-6      # trapezoid: exact but at the 4 kinks (h² Δα/8 each)
    assert s.angle(0.0) == 0.0 and s.angle(0.2) == pytest.approx(TWO_PI * 4.0 * 0.2, rel=1e-14)
