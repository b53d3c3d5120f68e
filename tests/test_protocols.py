"""Protocols (sweep, quench, Dask orchestration) tested with a fake DEM run function that
writes the documented HDF5 schema (dependency injection: no DEM needed)."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from dem_drum import analysis as an
from dem_drum import protocols as pr
from dem_drum.config import config_from_dict
from dem_drum.dem.schedule import RotationSchedule
from dem_drum.errors import DemDrumError, InputError, UnstableError

ROOT = Path(__file__).resolve().parents[1]

# ------------------------------------------------------------------ a fake DEM

F_ON, F_OFF_HIGH, F_OFF_LOW, F_END = 3.65, 3.85, 2.9, 3.25  # the fake's hysteretic states
FAKE_FC, FAKE_F2, FAKE_K = 3.641, 3.2, 2.0  # fake growth rate σ(F) = −k (F − f_c)(F − f_2)
BAD_F = 3.3  # a quench to this frequency "blows up"


def fake_sigma(F):
    return -FAKE_K * (F - FAKE_FC) * (F - FAKE_F2)


def fake_run(cfg, out_path, *, resume=False, overwrite=False, arch="cpu", progress=False):
    """Writes docs/hdf5_schema.md v1 with synthetic profiles: a hysteretic ring pattern for a
    steps schedule, exponential growth of the q_low mode after a quench."""
    if os.path.exists(out_path) and not (overwrite or resume):
        raise InputError(f"{out_path}: exists (give overwrite)")
    if cfg.rotation.kind == "quench" and abs(cfg.rotation.final_frequency - BAD_F) < 1e-9:
        raise UnstableError("fake: non-finite state at step 123")
    with open(str(out_path) + ".calls", "a") as fh:
        fh.write("run\n")
    sched = RotationSchedule.from_config(cfg.rotation)
    L, bins = cfg.tube.length, cfg.output.bins
    n = int(round(cfg.time.duration / cfg.output.cadence)) + 1
    t = np.arange(n) * cfg.output.cadence
    f = sched.frequency(t)
    # the row at a step's end shows that step's state: use the frequency just before it
    f_state = sched.frequency(np.maximum(t - 1e-6, 0))
    zc = (np.arange(bins) + 0.5) * L / bins
    rng = np.random.default_rng(cfg.initial.seed)
    nbar = 400.0
    q = an.nearest_allowed_q(an.SEED_Q_LOW, L, cfg.tube.periodic)
    prof = np.empty((n, bins), np.int32)
    patterned, end, going_down, last_f = False, False, False, f_state[0]
    for i in range(n):
        if cfg.rotation.kind == "quench":
            tq = cfg.rotation.quench_time
            s = fake_sigma(cfg.rotation.final_frequency)
            amp = 0.01 * math.exp(s * max(t[i] - tq, 0.0)) if s > 0 else 0.01
            dens = 1 + min(amp, 0.5) * np.cos(q * zc)
        else:
            fi = f_state[i]
            if abs(fi - last_f) > 1e-9:
                going_down, last_f = fi < last_f, fi
            if F_OFF_LOW < fi < F_ON:
                patterned = True
            if fi > F_OFF_HIGH or fi < F_OFF_LOW:
                patterned, end = False, False
            if patterned and going_down and fi < F_END:
                end = True
            dens = 1 + (0.6 * np.cos(q * zc) if patterned else 0.0)
            if end:
                dens = dens * np.exp((zc - L) / (0.1 * L)) * 8
        prof[i] = rng.poisson(nbar * dens)
    with h5py.File(out_path, "w") as fh:
        fh.attrs.update({"schema": "dem_drum.output", "schema_version": 1, "dem_drum_version": "fake",
                         "created": "now", "config_yaml": _yaml(cfg), "n_beads": int(prof[0].sum()),
                         "tube_radius": cfg.tube.radius, "tube_length": L, "periodic": cfg.tube.periodic})
        g = fh.create_group("timeseries")
        g["t"] = t
        g["step"] = np.arange(n, dtype=np.int64)
        g["frequency"] = f
        d = g.create_dataset("profile", data=prof)
        d.attrs["bin_edges"] = np.linspace(0, L, bins + 1)
        d.attrs["length"] = L
        sg = fh.create_group("snapshots")
        if cfg.rotation.kind == "steps":  # beads on the wall, z drawn from the row's profile
            every = max(1, int(round(cfg.output.snapshot_cadence / cfg.output.cadence)))
            rows = np.arange(0, n, every)
            nb = 20000
            pos = np.empty((rows.size, nb, 3), np.float32)
            for k, i in enumerate(rows):
                pk = prof[i] / prof[i].sum()
                b = rng.choice(bins, nb, p=pk)
                phi = rng.uniform(0, 2 * np.pi, nb)
                rho = cfg.tube.radius - cfg.bead.radius
                pos[k] = np.column_stack([rho * np.cos(phi), rho * np.sin(phi), (b + rng.uniform(0, 1, nb)) * L / bins])
            sg["t"] = t[rows]
            sg["step"] = rows.astype(np.int64)
            sg["position"] = pos
            sg["velocity"] = np.zeros_like(pos)
            sg["radius"] = np.full(nb, cfg.bead.radius)
    return Path(out_path)


def _yaml(cfg):
    from dem_drum.config import dump_config

    return dump_config(cfg)


def base_cfg(**over):
    d = {"tube": {"length": 0.4, "periodic": False}, "output": {"cadence": 0.1, "bins": 128, "snapshot_cadence": 0.4},
         "time": {"duration": 1.0}}
    cfg = config_from_dict(d)
    return cfg.replace(**over) if over else cfg


def test_package_reexports_every_public_name():
    """dem_drum.protocols is a package; every public function and class of its modules (and
    everything in ``__all__``) is importable from the package itself."""
    import importlib
    import inspect

    for mod in ("sweep", "jobs", "quench", "writers", "plots", "cli_args"):
        m = importlib.import_module(f"dem_drum.protocols.{mod}")
        for name, obj in vars(m).items():
            if not name.startswith("_") and (inspect.isfunction(obj) or inspect.isclass(obj)) \
                    and obj.__module__ == m.__name__:
                assert getattr(pr, name) is obj, f"dem_drum.protocols.{name}"
    for name in pr.__all__:
        assert hasattr(pr, name), name


# ------------------------------------------------------------------ sweep plan


def test_sweep_plan_up_down():
    p = pr.sweep_plan(2.4, 4.0, 0.1, 300.0)
    assert p.n_steps == 17 + 16
    assert p.frequency[0] == 2.4 and p.frequency[16] == 4.0 and p.frequency[-1] == 2.4
    assert p.frequency[3] == 2.7  # no float drift
    assert p.branch[:17] == ("up",) * 17 and p.branch[17:] == ("down",) * 16
    assert p.duration == pytest.approx(33 * 300)
    np.testing.assert_allclose(p.ends - p.starts, 300.0)
    d = pr.sweep_plan(2.4, 4.0, 0.4, 10, order="down-up")
    assert d.frequency == (4.0, 3.6, 3.2, 2.8, 2.4, 2.8, 3.2, 3.6, 4.0)
    assert d.branch[0] == "down" and d.branch[-1] == "up"
    assert pr.sweep_plan(3.0, 3.2, 0.1, 1, order="up").frequency == (3.0, 3.1, 3.2)
    with pytest.raises(InputError, match="not an integer"):
        pr.sweep_plan(2.4, 4.0, 0.3, 10)
    with pytest.raises(InputError, match="--wait"):
        pr.sweep_plan(2.4, 4.0, 0.1, 0)
    with pytest.raises(InputError, match="--order"):
        pr.sweep_plan(2.4, 4.0, 0.1, 1, order="sideways")


def test_sweep_config_is_a_valid_steps_schedule():
    plan = pr.sweep_plan(3.0, 3.4, 0.2, 5.0)
    cfg = pr.sweep_config(base_cfg(), plan)
    assert cfg.rotation.kind == "steps"
    assert [list(s) for s in cfg.rotation.steps] == plan.steps()
    assert cfg.time.duration == pytest.approx(plan.duration)
    sched = RotationSchedule.from_config(cfg.rotation)
    # the DEM's schedule holds each step's frequency up to the step's end
    np.testing.assert_allclose(sched.frequency(plan.ends - 1e-3), plan.frequency)
    back = pr.plan_from_config(cfg)
    assert back.frequency == plan.frequency and back.branch == plan.branch
    assert pr.plan_from_config(base_cfg()) is None


def test_segment_steps_last_average_seconds():
    t = np.round(np.arange(0, 10.001, 0.1), 10)
    segs = pr.segment_steps(t, ends=[5.0, 10.0, 15.0], average=0.8, starts=[0.0, 5.0, 10.0])
    np.testing.assert_allclose(t[segs[0]], np.arange(4.3, 5.0001, 0.1))  # 8 rows = 0.8 s, ending at 5.0
    assert len(segs[1]) == 8 and t[segs[1][-1]] == 10.0
    assert segs[2].size == 0  # not reached
    # the engine's output instants are whole time steps: a hair before the nominal times
    te = np.arange(7) * 0.00999902
    segs = pr.segment_steps(te, ends=[0.02, 0.04, 0.06], average=0.02)
    assert [list(s) for s in segs] == [[1, 2], [3, 4], [5, 6]]
    # averaging longer than the step: the whole step (rows after its start)
    segs = pr.segment_steps(t, ends=[1.0], average=5.0, starts=[0.5])
    assert t[segs[0]].min() == pytest.approx(0.6)
    with pytest.raises(InputError):
        pr.segment_steps(t, [1.0], 0.0)


def test_transition_frequencies_interpolated():
    f = [3.0, 3.2, 3.4, 3.6, 3.8, 3.6, 3.4, 3.2, 3.0]
    br = ["up"] * 5 + ["down"] * 4
    a = [0.0, 0.0, 0.0, 0.5, 0.5, 0.5, 0.5, 0.0, 0.0]
    tr = pr.transition_frequencies(f, a, br, 0.25)
    assert [(x["branch"], x["kind"]) for x in tr] == [("up", "onset"), ("down", "decay")]
    assert tr[0]["f_cross"] == pytest.approx(3.5)
    assert tr[1]["f_cross"] == pytest.approx(3.3)
    E = [0, 0, 0, 0, 0, 0, 0.1, 0.5, 0.6]
    tr = pr.transition_frequencies(f, a, br, 0.25, end_index=E, end_threshold=0.2)
    assert tr[-1]["kind"] == "end_accumulation" and tr[-1]["f_cross"] == pytest.approx(3.4 - 0.2 * 0.25)
    assert len(pr.transition_frequencies(f, a, br, 0.25, end_index=E, periodic=True)) == 2


# ------------------------------------------------------------------ sweep end to end (fake DEM)


def test_run_sweep_with_fake_dem(tmp_path):
    cfg = base_cfg(**{"output.cadence": 0.1})
    s = pr.run_sweep(cfg, 2.6, 4.0, 0.2, 2.0, tmp_path, average=0.8, run_fn=fake_run)
    files = {Path(x).name for x in s["files"]}
    assert {"sweep.h5", "sweep_summary.h5", "sweep_summary.json", "transitions.md", "fig2_patterns.png",
            "fig3_arms.png"} <= files
    for x in s["files"]:
        assert Path(x).stat().st_size > 0
    steps = s["steps"]
    assert all(st["n_rows"] == 8 for st in steps)  # 0.8 s at 0.1 s cadence
    kinds = [(t["branch"], t["kind"], t["quantity"]) for t in s["transitions"]]
    # the fake: up branch patterned from 3.6 (< 3.65) … switches off above 3.85; down branch
    # patterned again below 3.65, end accumulation below 3.25
    assert ("up", "onset", "a_rms_relative") in kinds
    assert ("up", "decay", "a_rms_relative") in kinds
    assert ("down", "onset", "a_rms_relative") in kinds
    assert ("down", "end_accumulation", "end_accumulation") in kinds
    up_on = [t for t in s["transitions"] if t["branch"] == "up" and t["kind"] == "onset"][0]
    assert up_on["f_before"] == pytest.approx(2.8) and up_on["f_after"] == pytest.approx(3.0)
    pat = [st for st in steps if st["patterned"]]
    for st in pat:
        if abs(st["end_accumulation"]) < 0.2:  # rings: the fake's q_low, 9 or 10 of them
            assert abs(st["q_dominant"] - an.SEED_Q_LOW) < 0.2 * 2 * np.pi / 0.4
    ends = [st for st in steps if st["end_accumulation"] > 0.5]
    assert ends and all(st["branch"] == "down" and st["frequency"] < F_END for st in ends)
    # the seed's observable from the snapshots: rings darken the synthetic transmitted light
    for st in steps:
        assert st["intensity_images"] >= 1
        if st["patterned"]:
            assert st["intensity_a_rms"] > 2 * st["intensity_homogeneous_level"]
        else:
            assert st["intensity_a_rms"] < 1.5 * st["intensity_homogeneous_level"]
    js = json.loads((tmp_path / "sweep_summary.json").read_text())
    assert js["steps"][0]["frequency"] == 2.6
    with h5py.File(tmp_path / "sweep_summary.h5") as fh:
        assert fh["profiles"].shape == (len(steps), 128)
    assert "| up | onset |" in (tmp_path / "transitions.md").read_text()
    # a rerun analyses the complete file without calling the DEM again
    pr.run_sweep(cfg, 2.6, 4.0, 0.2, 2.0, tmp_path, average=0.8, run_fn=fake_run, plots=False)
    assert (tmp_path / "sweep.h5.calls").read_text().count("run") == 1
    # another sweep into the same directory is refused, or rerun with overwrite
    with pytest.raises(InputError, match="differs in: rotation"):
        pr.run_sweep(cfg, 3.0, 4.0, 0.2, 2.0, tmp_path, run_fn=fake_run, plots=False)
    s2 = pr.run_sweep(cfg, 3.0, 4.0, 0.5, 1.0, tmp_path, run_fn=fake_run, plots=False, overwrite=True)
    assert [st["frequency"] for st in s2["steps"]] == [3.0, 3.5, 4.0, 3.5, 3.0]


def test_run_sweep_reports_failed_run(tmp_path):
    def broken(cfg, out, **kw):
        raise UnstableError("dt above the stable limit")

    with pytest.raises(DemDrumError, match="sweep run failed: UnstableError: dt above"):
        pr.run_sweep(base_cfg(), 3.0, 3.2, 0.1, 1.0, tmp_path, run_fn=broken)
    with pytest.raises(InputError, match="--average"):
        pr.run_sweep(base_cfg(), 3.0, 3.2, 0.1, 1.0, tmp_path, average=2.0, run_fn=fake_run)


# ------------------------------------------------------------------ quench and Dask


def qcfg():
    return base_cfg(**{"tube.length": 0.08, "tube.periodic": True, "output.cadence": 0.5, "output.bins": 64})


def test_quench_jobs_configs(tmp_path):
    jobs = pr.quench_jobs(qcfg(), 4.0, [3.5, 3.55], tmp_path, duration=60.0, quench_time=2.0)
    assert [j.name for j in jobs] == ["quench_F3.5", "quench_F3.55"]
    c = jobs[1].cfg
    assert (c.rotation.kind, c.rotation.frequency, c.rotation.final_frequency, c.rotation.quench_time) == \
        ("quench", 4.0, 3.55, 2.0)
    assert c.time.duration == pytest.approx(62.0)
    assert jobs[0].out_path == str(tmp_path / "quench_F3.5.h5")
    with pytest.raises(InputError, match="twice"):
        pr.quench_jobs(qcfg(), 4.0, [3.5, 3.5], tmp_path)
    with pytest.raises(InputError):
        pr.quench_jobs(qcfg(), 4.0, [], tmp_path)


def test_parameter_jobs_seed_scan(tmp_path):
    from dem_drum.config import ConfigError

    jobs = pr.parameter_jobs(qcfg(), "initial.seed", [1, 2, 3], tmp_path, prefix="seeds")
    assert [j.name for j in jobs] == ["seeds_seed=1", "seeds_seed=2", "seeds_seed=3"]
    res = pr.run_jobs(jobs, fake_run, serial=True)
    assert all(r.status == "done" for r in res)
    profs = [an.read_output(j.out_path)["timeseries"]["profile"] for j in jobs]
    assert not np.array_equal(profs[0], profs[1])  # the fake's noise follows initial.seed
    with pytest.raises(ConfigError, match="contact.friction"):
        pr.parameter_jobs(qcfg(), "contact.friction", [-1.0], tmp_path)


def test_is_complete(tmp_path):
    p = tmp_path / "x.h5"
    assert not pr.is_complete(p)
    p.write_text("junk")
    assert not pr.is_complete(p)
    fake_run(qcfg(), str(tmp_path / "y.h5"))
    assert not pr.is_complete(tmp_path / "y.h5")  # the fake does not mark it
    pr.mark_complete(tmp_path / "y.h5")
    assert pr.is_complete(tmp_path / "y.h5")


def _statuses(res):
    return {r.name: r.status for r in res}


def test_run_jobs_serial_failure_isolation_and_skip(tmp_path):
    jobs = pr.quench_jobs(qcfg(), 4.0, [3.5, BAD_F, 3.6], tmp_path, duration=5.0, quench_time=1.0)
    res = pr.run_jobs(jobs, fake_run, serial=True)
    assert _statuses(res) == {"quench_F3.5": "done", "quench_F3.3": "failed", "quench_F3.6": "done"}
    bad = res[1]
    assert "UnstableError" in bad.error and "\n" not in bad.error
    assert pr.is_complete(jobs[0].out_path) and not os.path.exists(jobs[1].out_path)
    res2 = pr.run_jobs(jobs, fake_run, serial=True)
    assert _statuses(res2) == {"quench_F3.5": "skipped", "quench_F3.3": "failed", "quench_F3.6": "skipped"}
    assert Path(jobs[0].out_path + ".calls").read_text().count("run") == 1
    # same names, different duration: a complete output of another config is not reused
    other = pr.quench_jobs(qcfg(), 4.0, [3.5], tmp_path, duration=6.0, quench_time=1.0)
    r = pr.run_jobs(other, fake_run, serial=True)[0]
    assert r.status == "failed" and "differs in: time.duration" in r.error
    r = pr.run_jobs(other, fake_run, serial=True, overwrite=True)[0]
    assert r.status == "done" and pr.stored_config_differences(other[0].out_path, other[0].cfg) == []


def test_run_jobs_dask_threads(tmp_path):
    pytest.importorskip("distributed")
    jobs = pr.quench_jobs(qcfg(), 4.0, [3.5, BAD_F, 3.6], tmp_path, duration=5.0, quench_time=1.0)
    # an incomplete earlier output (no 'complete' attribute) is rerun, overwriting it
    fake_run(jobs[2].cfg, jobs[2].out_path)
    seen = []
    res = pr.run_jobs(jobs, fake_run, n_workers=2, processes=False, on_result=seen.append)
    assert _statuses(res) == {"quench_F3.5": "done", "quench_F3.3": "failed", "quench_F3.6": "done"}
    assert len(seen) == 3
    assert Path(jobs[2].out_path + ".calls").read_text().count("run") == 2
    res2 = pr.run_jobs(jobs, fake_run, n_workers=2, processes=False)
    assert _statuses(res2)["quench_F3.5"] == "skipped"


def _die_at_355(cfg, out_path, **kw):
    if abs(cfg.rotation.final_frequency - 3.55) < 1e-9:
        os._exit(3)  # a worker process that dies (segfault, OOM kill)
    return fake_run(cfg, out_path, **kw)


def test_run_jobs_dask_processes_worker_death(tmp_path):
    """Separate worker processes (what real runs use); a dying worker fails only its job."""
    pytest.importorskip("distributed")
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    jobs = pr.quench_jobs(qcfg(), 4.0, [3.5, 3.55, 3.6], tmp_path, duration=3.0, quench_time=1.0)
    res = pr.run_jobs(jobs, _die_at_355, n_workers=2, processes=True)
    assert _statuses(res) == {"quench_F3.5": "done", "quench_F3.55": "failed", "quench_F3.6": "done"}
    assert pr.is_complete(jobs[0].out_path) and pr.is_complete(jobs[2].out_path)
    assert "KilledWorker" in res[1].error or "died" in res[1].error.lower()


def _record_environment(cfg, out_path, **kw):
    import numba

    with open(str(out_path) + ".env", "w") as fh:
        fh.write(f"{numba.config.NUMBA_NUM_THREADS} {os.environ.get('OMP_WAIT_POLICY')}")
    return fake_run(cfg, out_path, **kw)


@pytest.mark.parametrize("given", [None, "1"])
def test_local_worker_processes_share_the_cores(tmp_path, monkeypatch, given):
    """Each of n local worker processes gets cpus // n numba threads and passive OpenMP waiting,
    unless the caller set NUMBA_NUM_THREADS; the caller's environment is restored afterwards."""
    pytest.importorskip("distributed")
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    monkeypatch.delenv("OMP_WAIT_POLICY", raising=False)
    if given is None:
        monkeypatch.delenv("NUMBA_NUM_THREADS", raising=False)
    else:
        monkeypatch.setenv("NUMBA_NUM_THREADS", given)
    assert pr.worker_environment(3, cpus=8) == ({"NUMBA_NUM_THREADS": "2", "OMP_WAIT_POLICY": "PASSIVE"}
                                               if given is None else {"OMP_WAIT_POLICY": "PASSIVE"})
    assert pr.worker_environment(4, cpus=2).get("NUMBA_NUM_THREADS", "1") == "1"
    jobs = pr.quench_jobs(qcfg(), 4.0, [3.5, 3.6], tmp_path, duration=3.0, quench_time=1.0)
    res = pr.run_jobs(jobs, _record_environment, n_workers=2, processes=True)
    assert _statuses(res) == {"quench_F3.5": "done", "quench_F3.6": "done"}
    want = given or str(max(1, (os.cpu_count() or 1) // 2))
    for j in jobs:
        assert Path(j.out_path + ".env").read_text() == f"{want} PASSIVE"
    assert "OMP_WAIT_POLICY" not in os.environ and os.environ.get("NUMBA_NUM_THREADS") == given


def test_require_dask_one_line(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(DemDrumError, match=r"pip install 'dem_drum\[parallel\]'") as e:
        pr.require_dask()
    assert "\n" not in str(e.value)


def test_run_quench_with_fake_dem_recovers_fc(tmp_path):
    Fs = [3.42, 3.46, 3.5, 3.54, 3.58, 3.62, 3.8]
    s = pr.run_quench(qcfg(), 4.0, Fs, tmp_path, duration=60.0, quench_time=2.0, run_fn=fake_run, serial=True,
                      bootstrap=100)
    assert all(j["status"] == "done" for j in s["jobs"])
    rows = {r["f_final"]: r for r in s["sigma"]["runs"]}
    for F in Fs[:-1]:
        r = rows[F]
        assert r["significant"]
        assert abs(r["sigma"] - fake_sigma(F)) < max(4 * r["sigma_err"], 0.03 * fake_sigma(F)), F
    assert not rows[3.8]["significant"]  # above f_c: no growth
    sig = s["sigma"]
    assert abs(sig["f_c"] - FAKE_FC) < max(3 * sig["f_c_err"], 0.01)
    for name in ("quench_summary.json", "quench_summary.h5", "fig4_growth.png", "fig5_sigma.png"):
        assert (tmp_path / name).stat().st_size > 0
    assert s["runs"][0]["q"] == pytest.approx(2 * np.pi * 2 / 0.08)  # nearest allowed mode to 1.49 cm⁻¹


def test_quench_summary_too_few_runs():
    runs = [{"f_final": 3.5, "fit": {"sigma": 0.1, "sigma_err": 0.01, "significant": True}, "path": None}]
    s = pr.quench_summary(runs)
    assert math.isnan(s["f_c"]) and "at least 3" in s["note"]


# ------------------------------------------------------------------ the commands (dem-drum sweep, quench)


def _cli(*args, cwd=None):
    """``python -m dem_drum.cli ARGS`` in a subprocess that can import this module (the fake)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT / "tests") + os.pathsep + str(ROOT) + os.pathsep
               + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "dem_drum.cli", *args], capture_output=True, text=True,
                          env=env, cwd=cwd, timeout=120)


def _small_cfg(tmp_path):
    cfgp = tmp_path / "c.yaml"
    cfgp.write_text("tube: {length: 0.08, periodic: true}\noutput: {cadence: 0.5, bins: 64}\n")
    return cfgp


def test_sweep_and_quench_commands_end_to_end_with_fake_engine(tmp_path):
    cfgp = _small_cfg(tmp_path)
    r = _cli("sweep", str(cfgp), "--from", "3.4", "--to", "3.8", "--step", "0.2", "--wait", "2",
             "--engine", "test_protocols:fake_run", "-o", str(tmp_path / "sw"), "--no-plots")
    assert r.returncode == 0, r.stderr
    assert "wrote" in r.stdout
    js = json.loads((tmp_path / "sw" / "sweep_summary.json").read_text())
    assert [st["frequency"] for st in js["steps"]] == [3.4, 3.6, 3.8, 3.6, 3.4]
    assert not (tmp_path / "sw" / "fig2_patterns.png").exists()  # --no-plots
    r = _cli("quench", str(cfgp), "--to", "3.5", str(BAD_F), "--duration", "10", "--quench-time", "1",
             "--serial", "--engine", "test_protocols:fake_run", "-o", str(tmp_path / "q"), "--no-plots")
    assert r.returncode == 1  # one run failed, the other finished
    assert "quench_F3.3: failed (UnstableError" in r.stdout and "quench_F3.5: done" in r.stdout
    assert "f_c not determined" in r.stdout  # one growing run is not enough for the parabola
    js = json.loads((tmp_path / "q" / "quench_summary.json").read_text())
    assert {j["name"]: j["status"] for j in js["jobs"]} == {"quench_F3.5": "done", "quench_F3.3": "failed"}


def test_quench_command_recovers_fc_in_process(tmp_path, capsys):
    """The command prints the library's f_c (:func:`run_quench` on the same inputs), which
    recovers the fake's σ(F) root 3.641 Hz within its stated uncertainty."""
    from dem_drum.cli import main

    Fs = ["3.42", "3.46", "3.5", "3.54", "3.58", "3.62", "3.8"]
    rc = main(["quench", str(_small_cfg(tmp_path)), "--to", *Fs, "--duration", "60", "--quench-time", "2",
               "--serial", "--engine", "test_protocols:fake_run", "-o", str(tmp_path / "q"), "--no-plots"])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "f_c = " in out, out
    fc, _, err = out.split("f_c = ")[1].split()[:3]
    lib = pr.run_quench(qcfg(), 4.0, [float(F) for F in Fs], tmp_path / "lib", duration=60.0, quench_time=2.0,
                        run_fn=fake_run, serial=True, plots=False)["sigma"]
    assert float(fc) == pytest.approx(lib["f_c"], rel=1e-3) and float(err) == pytest.approx(lib["f_c_err"], rel=1e-1)
    assert abs(float(fc) - FAKE_FC) < max(3 * float(err), 0.01)


@pytest.mark.parametrize("cmd, args, key", [
    ("sweep", ["--set", "tube.length=-1"], "tube.length"),
    ("sweep", ["--step", "0.3"], "--step"),
    ("sweep", ["--wait", "0"], "--wait"),
    ("sweep", ["--average", "5", "--wait", "1"], "--average"),
    ("sweep", ["--set", "output.bins=0"], "output.bins"),
    ("quench", ["--to", "3.5", "--workers", "0"], "--workers"),
    ("quench", ["--to", "3.5", "--serial", "--set", "rotation.quench_time=-1"], "rotation.quench_time"),
    ("quench", ["--to", "3.5", "3.5", "--serial"], "--to"),
    ("quench", ["--to", "3.5", "--serial", "--duration", "-2"], "--duration"),
    ("quench", ["--to", "3.5", "--serial", "--engine", "nonexistent_mod:run"], "--engine"),
    ("quench", ["--to", "3.5", "--serial", "--set", "nonsense.key=1"], "nonsense"),
    ("quench", [], "--to"),
])
def test_protocol_commands_bad_input_one_line_exit_2(tmp_path, capsys, cmd, args, key):
    from dem_drum.cli import main

    cfgp = tmp_path / "c.yaml"
    cfgp.write_text("tube: {length: 0.08}\n")
    argv = [cmd, str(cfgp), "-o", str(tmp_path / "o"), *args]
    if "--engine" not in args:
        argv += ["--engine", "test_protocols:fake_run"]
    try:
        rc = main(argv)
    except SystemExit as e:  # argparse's own errors (a missing required option)
        rc = e.code
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and key in err and err.startswith(f"dem-drum {cmd}: error:"), err
    assert not (tmp_path / "o" / "sweep.h5").exists()


def test_protocol_commands_missing_config_file(tmp_path):
    r = _cli("sweep", str(tmp_path / "missing.yaml"), "--wait", "1")
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "file not found" in r.stderr


# ------------------------------------------------------------------ through the real DEM (small N)


def _small(name):
    from dem_drum.config import load_config

    return load_config(ROOT / "configs" / name)


def test_sweep_through_real_dem(tmp_path):
    """configs/sweep_small.yaml, three 20 ms steps: the machinery end to end on the default
    engine (``engine: auto``: numba on the CPU)."""
    cfg = _small("sweep_small.yaml")
    s = pr.run_sweep(cfg, 3.6, 4.0, 0.4, 0.02, tmp_path, average=0.01, plots=True)
    assert [st["frequency"] for st in s["steps"]] == [3.6, 4.0, 3.6]
    assert all(st["reached"] and st["n_rows"] == 1 for st in s["steps"])  # 10 ms average, 10 ms cadence
    assert pr.is_complete(tmp_path / "sweep.h5")
    data = an.read_output(tmp_path / "sweep.h5", snapshots=False)
    prof = data["timeseries"]["profile"]
    assert np.all(prof.sum(axis=1) == cfg.initial.n_beads)  # beads conserved in the periodic tube
    np.testing.assert_allclose(data["timeseries"]["frequency"][-1], 3.6)
    assert all(math.isfinite(st["a_rms_relative"]) for st in s["steps"])
    assert (tmp_path / "fig2_patterns.png").stat().st_size > 0


@pytest.mark.slow
def test_quench_through_real_dem_dask(tmp_path):
    """configs/quench_small.yaml, two final frequencies in two Dask worker processes: every run
    writes its rows at the output cadence, holds 4 Hz until the quench and F after it, keeps
    its beads (periodic tube), and the analysis tracks the nearest allowed mode to q_low."""
    pytest.importorskip("distributed")
    cfg = _small("quench_small.yaml")
    Fs, tq, dur = [3.4, 3.6], 0.01, 0.05
    s = pr.run_quench(cfg, 4.0, Fs, tmp_path, duration=dur, quench_time=tq, n_workers=2, bootstrap=0)
    assert [j["status"] for j in s["jobs"]] == ["done", "done"]
    q = an.nearest_allowed_q(an.SEED_Q_LOW, cfg.tube.length, cfg.tube.periodic)
    assert sorted(r["f_final"] for r in s["runs"]) == Fs
    cad = cfg.output.cadence
    for r in s["runs"]:
        F = r["f_final"]
        assert r["q"] == pytest.approx(q, rel=1e-12) and r["quench_time"] == pytest.approx(tq)
        assert math.isfinite(r["final_summary"]["a_rms_relative"])
        data = an.read_output(r["path"], snapshots=False)
        ts = data["timeseries"]
        t = np.asarray(ts["t"])
        n_rows = int(round((tq + dur) / cad)) + 1
        # output instants are whole time steps: within one step of the nominal cadence
        assert t.size == n_rows
        np.testing.assert_allclose(t, np.arange(n_rows) * cad, atol=2e-4 * cad + 1e-5)
        f = np.asarray(ts["frequency"])
        np.testing.assert_allclose(f[t < tq - 1e-6], 4.0)
        np.testing.assert_allclose(f[t > tq + 1e-6], F)
        assert np.all(np.asarray(ts["profile"]).sum(axis=1) == cfg.initial.n_beads)
    js = json.loads((tmp_path / "quench_summary.json").read_text())
    assert sorted(x["f_final"] for x in js["sigma"]["runs"]) == Fs
    s2 = pr.run_quench(cfg, 4.0, Fs, tmp_path, duration=dur, quench_time=tq, n_workers=2, bootstrap=0)
    assert [j["status"] for j in s2["jobs"]] == ["skipped", "skipped"]
