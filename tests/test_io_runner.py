"""HDF5 output, checkpoints, the run loop (resume exactness, Ctrl-C, never overwrite) and the
VTU/XDMF export.  The loop is exercised with a small deterministic numpy stand-in for the
Taichi engine (same API), so these tests are fast and exact; tests against the real engine are
in test_cli_run.py."""

import pathlib
import signal
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest
import yaml

from dem_drum.config import config_from_dict
from dem_drum.errors import InputError, UnstableError
from dem_drum.dem import io as dio
from dem_drum.dem.runner import config_differences, run


class FakeEngine:
    """Pure-numpy stand-in: beads relax towards the rigidly rotating fluid under drag and fall
    under gravity; the wall is a hard constraint (projection).  Deterministic, with a step
    counter and a 'history' array so that get_state/set_state round trips are non-trivial."""

    def __init__(self, cfg, n, arch="cpu", debug=False):
        self.cfg, self.n, self.arch = cfg, n, arch
        self.dt = 1e-4
        self.R = cfg.tube.radius
        self.L = cfg.tube.length
        self.s = None
        self.poison_at = None  # step at which the state turns non-finite

    def set_state(self, st):
        s = {k: np.array(v, copy=True) for k, v in st.items()}
        s.setdefault("step", np.array(0, dtype=np.int64))
        s.setdefault("history", np.zeros((self.n, 2)))
        self.s = s

    def get_state(self):
        return {k: np.array(v, copy=True) for k, v in self.s.items()}

    def advance(self, ww, wf, fluid_velocity=None, drag_impulse=None):
        assert ww.dtype == np.float64 and wf.shape == ww.shape
        assert fluid_velocity is None and drag_impulse is None     # the rigid fluid hands no arrays
        x, v, r = self.s["position"], self.s["velocity"], self.s["radius"]
        for w in wf:
            vf = w * np.stack([-x[:, 1], x[:, 0], np.zeros(self.n)], 1)
            v += (vf - v) * (self.dt / 0.01) + np.array([0, -9.81 * 0.6, 0]) * self.dt
            x += v * self.dt
            rho = np.hypot(x[:, 0], x[:, 1])
            lim = self.R - r
            out = rho > lim
            x[out, :2] *= (lim[out] / rho[out])[:, None]
            x[:, 2] = np.mod(x[:, 2], self.L)
            self.s["history"][:, 0] += 1.0
            self.s["step"] = self.s["step"] + 1
            if self.poison_at is not None and int(self.s["step"]) >= self.poison_at:
                x[0, 0] = np.nan

    @property
    def step(self):
        return 0 if self.s is None else int(self.s["step"])

    def bytes_per_bead(self):
        return 8.0 * sum(np.asarray(v).size for v in self.s.values()) / self.n

    def close(self):
        pass

    def positions(self):
        return self.s["position"].copy()

    def observables(self, omega_wall=None):
        v = self.s["velocity"]
        rho = np.hypot(self.s["position"][:, 0], self.s["position"][:, 1])
        return dict(kinetic_energy=float(0.5 * np.sum(v * v)), max_overlap=0.0, contact_count=0,
                    mean_wall_gap=float(np.mean(self.R - rho - self.s["radius"])))

    def check_finite(self):
        if not np.all(np.isfinite(self.s["position"])):
            raise UnstableError("non-finite state")


def test_the_fake_engine_has_the_engine_interface():
    from dem_drum.dem.api import DemEngine

    assert isinstance(FakeEngine(scene(), 3), DemEngine)


def fake(cfg, n, arch, debug):
    return FakeEngine(cfg, n, arch, debug)


def scene(duration=0.02, **over):
    d = {"tube": {"length": 0.002, "periodic": True},
         "initial": {"kind": "monolayer", "n_beads": 200},
         "rotation": {"kind": "quench", "frequency": 4.0, "final_frequency": 3.0, "quench_time": 0.005},
         "time": {"duration": duration},
         "output": {"cadence": 0.001, "snapshot_cadence": 0.005, "checkpoint_cadence": 0.01, "bins": 64}}
    cfg = config_from_dict(d)
    return cfg.replace(**over) if over else cfg


def test_hdf5_round_trip_and_schema(tmp_path):
    cfg = scene()
    out = run(cfg, tmp_path / "r.h5", engine_factory=fake)
    d = dio.read_output(out)
    a = d["attrs"]
    assert a["schema"] == "dem_drum.output" and a["schema_version"] == 1 and a["complete"] is True
    assert a["n_beads"] == 200 and a["periodic"] is True
    assert a["tube_radius"] == cfg.tube.radius and a["tube_length"] == cfg.tube.length
    assert d["config"] == cfg
    assert config_from_dict(yaml.safe_load((tmp_path / "r.yaml").read_text())) == cfg
    ts = d["timeseries"]
    n_rows = 20 + 1  # t = 0, 1 ms, ..., 20 ms
    for k in ("t", "step", "frequency", "fluid_frequency", "kinetic_energy", "max_overlap",
              "contact_count", "wall_contact_count", "mean_wall_gap"):
        assert ts[k].shape == (n_rows,), k
    assert ts["profile"].shape == (n_rows, 64) and ts["profile"].dtype == np.int32
    assert np.all(ts["profile"].sum(axis=1) == 200)
    assert np.array_equal(ts["step"], np.arange(0, 201, 10))
    assert np.array_equal(ts["t"], ts["step"] * 1e-4)
    assert ts["frequency"][0] == 4.0 and ts["frequency"][-1] == pytest.approx(3.0)
    assert ts["bin_edges"].shape == (65,) and ts["bin_edges"][-1] == cfg.tube.length
    sn = d["snapshots"]
    assert sn["position"].shape == (5, 200, 3) and sn["position"].dtype == np.float32
    assert np.array_equal(sn["step"], [0, 50, 100, 150, 200])
    assert sn["radius"].shape == (200,)
    # the final snapshot equals the checkpoint's state (float32 rounding)
    ck = dio.read_checkpoint(dio.checkpoint_path(out))
    assert ck["step"] == 200 and ck["t"] == pytest.approx(0.02)
    assert np.array_equal(sn["position"][-1], ck["state"]["position"].astype(np.float32))
    # t and step are dimension scales of the time series, all datasets resizable
    with h5py.File(out) as f:
        ke = f["timeseries/kinetic_energy"]
        assert ke.maxshape == (None,) and ke.chunks is not None
        assert [s.name for s in ke.dims[0].values()] == ["/timeseries/t", "/timeseries/step"]
        assert f["snapshots/position"].maxshape == (None, 200, 3)


def test_never_overwrite(tmp_path):
    cfg = scene(duration=0.002)
    out = tmp_path / "r.h5"
    run(cfg, out, engine_factory=fake)
    before = out.read_bytes()
    with pytest.raises(InputError, match="exists"):
        run(cfg, out, engine_factory=fake)
    assert out.read_bytes() == before
    run(cfg.replace(**{"initial.seed": 5}), out, overwrite=True, engine_factory=fake)
    assert dio.read_output(out)["config"].initial.seed == 5
    # a stray checkpoint alone also blocks a fresh run
    out2 = tmp_path / "s.h5"
    dio.checkpoint_path(out2).write_bytes(b"x")
    with pytest.raises(InputError, match="ckpt"):
        run(cfg, out2, engine_factory=fake)


def _final(out):
    d = dio.read_output(out)
    ck = dio.read_checkpoint(dio.checkpoint_path(out))
    return d, ck


def _assert_same(d1, ck1, d2, ck2):
    assert ck1["step"] == ck2["step"]
    assert set(ck1["state"]) == set(ck2["state"])
    for k in ck1["state"]:
        assert np.array_equal(ck1["state"][k], ck2["state"][k]), k
        assert ck1["state"][k].dtype == ck2["state"][k].dtype
    for k in d1["timeseries"]:
        assert np.array_equal(d1["timeseries"][k], d2["timeseries"][k]), k
    for k in d1["snapshots"]:
        assert np.array_equal(d1["snapshots"][k], d2["snapshots"][k]), k


def test_resume_extends_exactly(tmp_path):
    full = run(scene(duration=0.02), tmp_path / "full.h5", engine_factory=fake)
    part = run(scene(duration=0.01), tmp_path / "part.h5", engine_factory=fake)
    assert dio.read_output(part)["attrs"]["complete"] is True
    run(scene(duration=0.02), part, resume=True, engine_factory=fake)
    d2, ck2 = _final(part)
    assert d2["attrs"]["complete"] is True
    _assert_same(*_final(full), d2, ck2)


def test_resume_after_off_cadence_end(tmp_path):
    # the first run ends between output instants: its extra final rows must not survive a resume
    full = run(scene(duration=0.02), tmp_path / "full.h5", engine_factory=fake)
    part = run(scene(duration=0.0123), tmp_path / "part.h5", engine_factory=fake)
    assert dio.read_output(part)["timeseries"]["step"][-1] == 123
    run(scene(duration=0.02), part, resume=True, engine_factory=fake)
    _assert_same(*_final(full), *_final(part))


@pytest.mark.parametrize("how", ["hook", "sigint"])
def test_ctrl_c_writes_checkpoint_and_resumes_exactly(tmp_path, how):
    full = run(scene(), tmp_path / "full.h5", engine_factory=fake)
    out = tmp_path / "int.h5"

    def cb(step, t):
        if step == 70:
            if how == "hook":
                raise KeyboardInterrupt
            signal.raise_signal(signal.SIGINT)  # handled by the runner: checkpoint at this boundary

    before = signal.getsignal(signal.SIGINT)
    with pytest.raises(KeyboardInterrupt):
        run(scene(), out, engine_factory=fake, callback=cb)
    ck = dio.read_checkpoint(dio.checkpoint_path(out))
    assert ck["step"] == 70
    d = dio.read_output(out)
    assert d["attrs"]["complete"] is False
    assert d["timeseries"]["step"][-1] == 70
    # the SIGINT handler of before the run is back (Python's default one, or SIG_IGN when the
    # tests run as a background job of a non-interactive shell)
    assert signal.getsignal(signal.SIGINT) is before
    run(scene(), out, resume=True, engine_factory=fake)
    _assert_same(*_final(full), *_final(out))


def test_resume_after_crash_drops_rows_beyond_checkpoint(tmp_path):
    full = run(scene(), tmp_path / "full.h5", engine_factory=fake)
    out = tmp_path / "crash.h5"

    def boom(step, t):
        if step == 150:
            raise RuntimeError("simulated crash")

    with pytest.raises(RuntimeError):
        run(scene(), out, engine_factory=fake, callback=boom)
    assert dio.read_checkpoint(dio.checkpoint_path(out))["step"] == 100  # checkpoint_cadence 10 ms
    assert dio.read_output(out)["timeseries"]["step"][-1] == 150
    run(scene(), out, resume=True, engine_factory=fake)
    _assert_same(*_final(full), *_final(out))


def test_resume_refuses_a_different_config(tmp_path):
    out = run(scene(duration=0.005), tmp_path / "r.h5", engine_factory=fake)
    with pytest.raises(InputError, match=r"differs in: rotation\.final_frequency"):
        run(scene(duration=0.01, **{"rotation.final_frequency": 3.2}), out, resume=True, engine_factory=fake)
    with pytest.raises(InputError, match="not found"):
        run(scene(), tmp_path / "none.h5", resume=True, engine_factory=fake)
    with pytest.raises(InputError, match="beyond time.duration"):
        run(scene(duration=0.002), out, resume=True, engine_factory=fake)
    # resuming a finished run with the same duration changes nothing
    before = dio.read_output(out)["timeseries"]
    run(scene(duration=0.005), out, resume=True, engine_factory=fake)
    after = dio.read_output(out)
    assert after["attrs"]["complete"] is True
    assert all(np.array_equal(before[k], after["timeseries"][k]) for k in before)
    # output cadences and the duration may change
    assert config_differences(scene(), scene(duration=9.0, **{"output.cadence": 0.002})) == []
    assert config_differences(scene(), scene(**{"output.bins": 32})) == ["output.bins"]


def test_unstable_state_stops_with_error_and_incomplete_file(tmp_path):
    def poisoned(cfg, n, arch, debug):
        e = FakeEngine(cfg, n)
        e.poison_at = 35
        return e

    out = tmp_path / "bad.h5"
    with pytest.raises(UnstableError):
        run(scene(), out, engine_factory=poisoned)
    d = dio.read_output(out)
    assert d["attrs"]["complete"] is False
    assert np.all(np.isfinite(d["timeseries"]["kinetic_energy"]))  # no NaN row was written
    assert d["timeseries"]["step"][-1] == 30


def test_spinup_fluid_frequency_recorded(tmp_path):
    out = run(scene(**{"fluid.spinup_time": 0.01}), tmp_path / "s.h5", engine_factory=fake)
    ts = dio.read_output(out)["timeseries"]
    i = np.searchsorted(ts["t"], 0.015)  # after the 6 ms ramp 4 -> 3 Hz
    assert ts["frequency"][i] == pytest.approx(3.0)
    assert 3.0 < ts["fluid_frequency"][i] < 4.0  # the fluid lags the wall after the quench


def test_checkpoint_atomic_round_trip(tmp_path):
    p = tmp_path / "c.ckpt.h5"
    st = {"position": np.random.default_rng(1).normal(size=(5, 3)), "step": np.int64(7),
          "big": np.random.default_rng(2).normal(size=(100_000, 3)),  # > 1 MiB: stored compressed
          "flags": np.arange(4, dtype=np.int32), "nested": {"a": np.float32(1.5)}, "name": "x"}
    dio.write_checkpoint(p, st, step=7, t=7e-4, dt=1e-4, cfg=scene())
    dio.write_checkpoint(p, st, step=7, t=7e-4, dt=1e-4, cfg=scene())  # replaces atomically
    assert sorted(x.name for x in tmp_path.iterdir()) == ["c.ckpt.h5"]  # no temp file left
    ck = dio.read_checkpoint(p)
    assert ck["step"] == 7 and ck["dt"] == 1e-4
    assert np.array_equal(ck["state"]["position"], st["position"])
    assert ck["state"]["flags"].dtype == np.int32 and ck["state"]["nested"]["a"].dtype == np.float32
    assert ck["state"]["name"] == "x"
    assert np.array_equal(ck["state"]["big"], st["big"])  # lossless
    with h5py.File(p) as f:
        assert f["state/big"].compression == "lzf" and f["state/position"].compression is None


def test_read_errors(tmp_path):
    with pytest.raises(InputError, match="not found"):
        dio.read_output(tmp_path / "missing.h5")
    junk = tmp_path / "junk.h5"
    junk.write_text("hello")
    with pytest.raises(InputError, match="not an HDF5 file"):
        dio.read_output(junk)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["x"] = 1
    with pytest.raises(InputError, match="not a dem_drum.output file"):
        dio.read_output(other)
    out = run(scene(duration=0.002), tmp_path / "v.h5", engine_factory=fake)
    with h5py.File(out, "r+") as f:
        f.attrs["schema_version"] = 99
    with pytest.raises(InputError, match="schema version 99"):
        dio.read_output(out)
    with pytest.raises(InputError, match="not a dem_drum.checkpoint"):
        dio.read_checkpoint(other)


def test_export_vtu_pvd_xdmf(tmp_path):
    import meshio

    out = run(scene(duration=0.01), tmp_path / "e.h5", engine_factory=fake)
    res = dio.export_vtk(out, tmp_path / "vtk")
    assert len(res["vtu"]) == 3
    sn = dio.read_output(out)["snapshots"]
    m = meshio.read(res["vtu"][-1])
    assert np.allclose(m.points, sn["position"][-1], rtol=0, atol=1e-9)
    assert np.allclose(m.point_data["radius"], sn["radius"])
    assert m.point_data["velocity"].shape == (200, 3)
    pvd = ET.parse(res["pvd"]).getroot()
    files = [e.get("file") for e in pvd.iter("DataSet")]
    assert files == [p.name for p in res["vtu"]]
    assert [float(e.get("timestep")) for e in pvd.iter("DataSet")] == pytest.approx(list(sn["t"]))
    x = ET.parse(res["xdmf"]).getroot()
    grids = [g for g in x.iter("Grid") if g.get("GridType") == "Uniform"]
    assert len(grids) == 3
    ref = [d.text for d in x.iter("DataItem") if d.get("Format") == "HDF"][0]
    h5rel, ds = ref.split(":")
    assert (pathlib.Path(res["xdmf"]).parent / h5rel).resolve() == out.resolve() and ds == "/snapshots/position"
    with pytest.raises(InputError, match="exists"):
        dio.export_vtk(out, tmp_path / "vtk")
    dio.export_vtk(out, tmp_path / "vtk", overwrite=True)


def test_axial_profile():
    z = np.array([0.0, 0.1, 0.25, 0.999, 1.0, 1.5])
    p = dio.axial_profile(z, 1.0, 4, periodic=True)
    assert list(p) == [3, 1, 1, 1]  # 1.0 -> 0.0, 1.5 -> 0.5
    p = dio.axial_profile(z, 1.0, 4, periodic=False)
    assert list(p) == [2, 1, 0, 3]


def test_run_jobs_extends_a_finished_run_exactly(tmp_path):
    """A complete output asked for a longer time.duration is continued from its final
    checkpoint (protocols.run_jobs, as `dem-drum dispersion --duration` uses it), and the
    result equals one uninterrupted run; a shorter one is refused, not overwritten."""
    import functools

    from dem_drum import protocols as pr

    run_fn = functools.partial(run, engine_factory=fake)
    full = run(scene(duration=0.02), tmp_path / "full.h5", engine_factory=fake)
    path = str(tmp_path / "job.h5")
    short = pr.Job("job", scene(duration=0.01), path)
    assert pr.run_jobs([short], run_fn, serial=True)[0].status == "done"
    long = pr.Job("job", scene(duration=0.02), path)
    assert pr.extendable(long) and not pr.extendable(short)
    r = pr.run_jobs([long], run_fn, serial=True)[0]
    assert r.status == "done"
    d2, ck2 = _final(path)
    assert d2["attrs"]["complete"] is True
    _assert_same(*_final(full), d2, ck2)
    assert pr.run_jobs([long], run_fn, serial=True)[0].status == "skipped"
    before = pathlib.Path(path).read_bytes()
    r = pr.run_jobs([short], run_fn, serial=True)[0]
    assert r.status == "failed" and "no more simulated time" in r.error and "time.duration" in r.error
    assert pathlib.Path(path).read_bytes() == before


def _steps_scene(steps, duration, **over):
    return scene(duration=duration, **{"rotation.kind": "steps", "rotation.steps": steps, **over})


def test_branch_from_a_checkpoint_is_the_run_of_the_new_schedule(tmp_path):
    """A run under one schedule to t₀, branched at its checkpoint into a schedule that agrees
    with it up to t₀ and then changes frequency, ends bit-identical to the new schedule's run
    from t = 0: states, checkpoint and the time-series rows from t₀ on; the output records where
    it branched from, and the branch itself resumes like any run."""
    child_steps = ((4.0, 0.005), (3.8, 0.005), (3.95, 0.01))
    full = run(_steps_scene(child_steps, 0.02), tmp_path / "full.h5", engine_factory=fake)
    parent = run(_steps_scene(((4.0, 0.005), (3.8, 0.005)), 0.01), tmp_path / "parent.h5", engine_factory=fake)
    ck = dio.checkpoint_path(parent)
    br = run(_steps_scene(child_steps, 0.02), tmp_path / "br.h5", engine_factory=fake, branch_from=ck)
    d1, ck1 = _final(full)
    d2, ck2 = _final(br)
    assert ck1["step"] == ck2["step"] == 200
    for k in ck1["state"]:
        assert np.array_equal(ck1["state"][k], ck2["state"][k]), k
    ts1, ts2 = d1["timeseries"], d2["timeseries"]
    assert ts2["step"][0] == 100 and ts2["t"][0] == pytest.approx(0.01)
    sel = ts1["step"] >= 100
    for k in ts2:
        if k == "bin_edges":
            continue
        assert np.array_equal(ts1[k][sel], ts2[k]), k
    assert d2["snapshots"]["step"][0] == 100
    assert d2["attrs"]["branched_from"] == str(ck) and d2["attrs"]["branched_at_step"] == 100
    assert d2["attrs"]["branched_at_t"] == pytest.approx(0.01)
    assert d1["timeseries"]["frequency"][-1] == pytest.approx(3.95)
    # the branch resumes like any run
    part = run(_steps_scene(child_steps, 0.015), tmp_path / "br2.h5", engine_factory=fake, branch_from=ck)
    run(_steps_scene(child_steps, 0.02), part, resume=True, engine_factory=fake)
    ck3 = dio.read_checkpoint(dio.checkpoint_path(part))
    for k in ck1["state"]:
        assert np.array_equal(ck1["state"][k], ck3["state"][k]), k
    # the modes before and after the branch, beside the fresh run (scripts/branch_modes.py)
    import json
    import subprocess
    import sys

    r = subprocess.run([sys.executable, str(pathlib.Path(__file__).resolve().parents[1] / "scripts" / "branch_modes.py"),
                        str(parent), str(br), "--ref", str(full), "--settle", "0.001", "-o", str(tmp_path / "bm")],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    bm = json.loads((tmp_path / "bm" / "branch_modes.json").read_text())
    assert bm["t_branch_s"] == pytest.approx(0.01) and bm["f_after_hz"] == pytest.approx(3.95)
    assert len(bm["modes"]) == 8 and all(m["sigma_after_per_s"] is not None for m in bm["modes"])
    # the beads' axial wandering after the branch, and the time it would take to erase each mode
    from dem_drum import analysis as an

    assert "axial_spreading" not in bm                   # two snapshots after the settling time: too few
    r = subprocess.run([sys.executable, str(pathlib.Path(__file__).resolve().parents[1] / "scripts" / "branch_modes.py"),
                        str(parent), str(br), "--settle", "0", "-o", str(tmp_path / "bm0")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    bm = json.loads((tmp_path / "bm0" / "branch_modes.json").read_text())
    sn = an.read_output(br)["snapshots"]
    assert np.asarray(sn["t"]).size == 3
    sp = an.axial_spreading(np.asarray(sn["t"]), np.asarray(sn["position"])[:, :, 2], 0.002, periodic=True)
    assert bm["axial_spreading"]["diffusivity_m2_s"] == pytest.approx(sp["diffusivity_m2_s"], rel=1e-12)
    D = sp["diffusivity_m2_s"]
    if D > 0:
        assert bm["modes"][0]["diffusion_time_s"] == pytest.approx(1.0 / (D * bm["modes"][0]["q_per_m"] ** 2))
    assert (tmp_path / "bm" / "branch_modes.png").stat().st_size > 0


def test_branch_refuses_what_would_not_continue_the_same_run(tmp_path):
    parent = run(_steps_scene(((4.0, 0.005), (3.8, 0.005)), 0.01), tmp_path / "parent.h5", engine_factory=fake)
    ck = dio.checkpoint_path(parent)
    before = parent.read_bytes()
    cases = [
        (_steps_scene(((4.0, 0.004), (3.8, 0.006), (3.95, 0.01)), 0.02), "differs from the checkpoint's before"),
        (_steps_scene(((4.0, 0.005), (3.8, 0.005), (3.95, 0.01)), 0.02, **{"bead.radius": 2.0e-4}), "bead.radius"),
        (_steps_scene(((4.0, 0.005), (3.8, 0.005)), 0.01), "nothing to run"),
    ]
    for i, (cfg, msg) in enumerate(cases):
        with pytest.raises(InputError, match=msg):
            run(cfg, tmp_path / f"b{i}.h5", engine_factory=fake, branch_from=ck)
        assert not (tmp_path / f"b{i}.h5").exists()
    with pytest.raises(InputError, match="own checkpoint"):
        run(_steps_scene(((4.0, 0.005), (3.8, 0.005), (3.95, 0.01)), 0.02), parent, engine_factory=fake,
            branch_from=ck, overwrite=True)
    with pytest.raises(InputError, match="not found"):
        run(_steps_scene(((4.0, 0.005), (3.8, 0.005), (3.95, 0.01)), 0.02), tmp_path / "c.h5", engine_factory=fake,
            branch_from=tmp_path / "nope.ckpt.h5")
    assert parent.read_bytes() == before


def test_compare_spectra_script_reads_runs_to_the_same_time(tmp_path):
    """scripts/compare_spectra.py: two runs of one scene, one twice as long, read to the shorter
    one's end by default — the longer run's rows equal its spectrum computed on its first half
    alone; a --t-max reads both to that time; a file that is not a run's output and a --t-max
    before the transient exit 2 with one line."""
    import json
    import subprocess
    import sys

    from dem_drum import analysis as an
    from dem_drum.dispersion import mode_spectrum, spectrum_modes

    short = run(scene(duration=0.02), tmp_path / "a.h5", engine_factory=fake)
    long = run(scene(duration=0.04, **{"initial.seed": 2}), tmp_path / "b.h5", engine_factory=fake)
    script = pathlib.Path(__file__).resolve().parents[1] / "scripts" / "compare_spectra.py"

    def cmp(*extra):
        return subprocess.run([sys.executable, str(script), str(short), str(long), "--label", "A", "--label", "B",
                               "--transient", "0.002", *extra], capture_output=True, text=True)

    r = cmp("-o", str(tmp_path / "c"))
    assert r.returncode == 0, r.stderr
    res = json.loads((tmp_path / "c" / "spectra.json").read_text())
    assert res["t_max_s"] == pytest.approx(0.02)
    assert [x["t_end_s"] for x in res["runs"]] == [pytest.approx(0.02)] * 2
    d = an.read_output(long, snapshots=False)
    t, p = np.asarray(d["timeseries"]["t"]), np.asarray(d["timeseries"]["profile"])
    sel = t <= 0.02 + 1e-9
    ref = mode_spectrum(t[sel], p[sel], 0.002, transient=0.002, n_max=spectrum_modes(0.002))
    got = res["runs"][1]["modes"]
    assert len(got) == len(ref) == spectrum_modes(0.002)
    for g, e in zip(got, ref):
        assert g["A_end"] == e["A_end"] and g["gain"] == pytest.approx(e["gain"], rel=1e-15)
    assert (tmp_path / "c" / "spectra.png").stat().st_size > 0
    assert "| λ [mm] | A: A_end/noise, gain | B: A_end/noise, gain |" in (tmp_path / "c" / "spectra.md").read_text()
    r = cmp("--t-max", "0.015", "-o", str(tmp_path / "d"))
    assert r.returncode == 0, r.stderr
    assert [x["t_end_s"] for x in json.loads((tmp_path / "d" / "spectra.json").read_text())["runs"]] == \
        [pytest.approx(0.015)] * 2
    for bad in (["--t-max", "0.001"], ["--label", "C"]):
        r = cmp(*bad, "-o", str(tmp_path / "e"))
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    # a chain: the first half of the long run, then a branch from its checkpoint, reads as the long run
    half = run(scene(duration=0.02, **{"initial.seed": 2, "output.checkpoint_cadence": 0.02}), tmp_path / "h.h5",
               engine_factory=fake)
    rest = run(scene(duration=0.04, **{"initial.seed": 2}), tmp_path / "r.h5", engine_factory=fake,
               branch_from=tmp_path / "h.ckpt.h5")
    r = subprocess.run([sys.executable, str(script), f"{half}+{rest}", str(long), "--transient", "0.002",
                        "-o", str(tmp_path / "g")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    a, b = json.loads((tmp_path / "g" / "spectra.json").read_text())["runs"]
    assert a["t_end_s"] == pytest.approx(0.04) and a["file"] == "h.h5+r.h5"
    for g, e in zip(a["modes"], b["modes"]):
        assert g["A_end"] == e["A_end"] and g["gain"] == pytest.approx(e["gain"], rel=1e-12)
    r = subprocess.run([sys.executable, str(script), f"{rest}+{half}", "-o", str(tmp_path / "g2")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "not within" in r.stderr
    r = subprocess.run([sys.executable, str(script), str(script), "-o", str(tmp_path / "f")], capture_output=True,
                       text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_window_rates_script_reads_a_run_and_a_chain(tmp_path):
    """scripts/window_rates.py: each mode's windowed rates of a run equal the library's on the
    stored profiles; the same run as a chain (half + branch from its checkpoint) gives the same
    rates; windows outside the run and a file that is not a run's output exit 2 with one line."""
    import json
    import math
    import subprocess
    import sys

    from dem_drum import analysis as an
    from dem_drum.dispersion import window_rates, window_state

    long = run(scene(duration=0.04, **{"initial.seed": 2}), tmp_path / "b.h5", engine_factory=fake)
    script = pathlib.Path(__file__).resolve().parents[1] / "scripts" / "window_rates.py"

    def go(spec, *extra):
        return subprocess.run([sys.executable, str(script), spec, "--windows", "0.002", "0.02", "0.04", *extra],
                              capture_output=True, text=True)

    r = go(str(long), "--modes", "1", "2", "-o", str(tmp_path / "w"))
    assert r.returncode == 0, r.stderr
    res = json.loads((tmp_path / "w" / "window_rates.json").read_text())
    assert [m["n"] for m in res["modes"]] == [1, 2] and res["file"] == "b.h5"
    d = an.read_output(long, snapshots=False)
    t, p = np.asarray(d["timeseries"]["t"]), np.asarray(d["timeseries"]["profile"])
    A = np.asarray(an.mode_amplitude(p, 0.002, 2 * math.pi / 0.002, relative=True)).reshape(-1)
    ref = window_rates(t, A, [0.002, 0.02, 0.04])
    for g, e in zip(res["modes"][0]["windows"], ref["windows"]):
        assert g["sigma_per_s"] == pytest.approx(e["sigma_per_s"], rel=1e-12)
    assert (tmp_path / "w" / "window_rates.png").stat().st_size > 0
    assert "σ 0.002–0.02 s" in (tmp_path / "w" / "window_rates.md").read_text()
    half = run(scene(duration=0.02, **{"initial.seed": 2, "output.checkpoint_cadence": 0.02}), tmp_path / "h.h5",
               engine_factory=fake)
    rest = run(scene(duration=0.04, **{"initial.seed": 2}), tmp_path / "r.h5", engine_factory=fake,
               branch_from=tmp_path / "h.ckpt.h5")
    r = go(f"{half}+{rest}", "--modes", "1", "-o", str(tmp_path / "c"))
    assert r.returncode == 0, r.stderr
    chain = json.loads((tmp_path / "c" / "window_rates.json").read_text())["modes"][0]["windows"]
    for g, e in zip(chain, res["modes"][0]["windows"]):
        assert g["sigma_per_s"] == pytest.approx(e["sigma_per_s"], rel=1e-9)
    r = go(str(long), "--modes", "1", "--state", "-o", str(tmp_path / "s"))
    assert r.returncode == 0, r.stderr
    st = json.loads((tmp_path / "s" / "window_rates.json").read_text())["state"]
    ref = window_state(an.read_output(long), [0.002, 0.02, 0.04])
    assert [w["lifted_fraction"] for w in st["windows"]] == [w["lifted_fraction"] for w in ref["windows"]]
    assert [w["snapshots"] for w in st["windows"]] == [4, 5]
    assert st["windows"][0]["core_lead"] is None                      # rigid water: no water snapshots
    assert "lifted fraction" in (tmp_path / "s" / "window_rates.md").read_text()
    r = go(f"{half}+{rest}", "--state", "-o", str(tmp_path / "cs"))
    assert r.returncode == 2 and "one run, not a chain" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    for bad in ([str(long), "--windows", "0.01", "0.08"], [str(script), "--windows", "0", "1"]):
        r = subprocess.run([sys.executable, str(script), *bad, "-o", str(tmp_path / "e")], capture_output=True,
                           text=True)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
