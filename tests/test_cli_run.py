"""`dem-drum run / export / bench` through the CLI: bad configs give one line and exit 2,
outputs are never overwritten, and a short run, export and bench work (the default engine, numba on
the CPU; bench also with the Taichi engine)."""

import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from dem_drum.cli import main

ROOT = pathlib.Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


def write(tmp_path, text, name="c.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


SMALL = """
tube: {length: 0.002, periodic: true}
initial: {kind: monolayer, n_beads: 50}
rotation: {kind: constant, frequency: 4.0}
time: {duration: 0.0005}
output: {cadence: 0.0001, snapshot_cadence: 0.0002, checkpoint_cadence: 0.0005, bins: 32}
"""


def one_line_error(capsys, argv, expect_code=2, match=None):
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == expect_code, err
    assert err.count("\n") == 0 and err.startswith("dem-drum"), err
    if match:
        assert match in err, err
    return err


@pytest.mark.parametrize("yaml_text, key", [
    ("initial: {kind: monolayer, n_beads: 1000000}\ntube: {length: 0.004}\n", "initial.n_beads"),
    ("initial: {kind: bed, n_beads: 100000}\ntube: {length: 0.004}\n", "initial.n_beads"),
    ("initial: {kind: suspension, volume_fraction: 0.7}\n", "initial.volume_fraction"),
    ("initial: {kind: monolayer, packing_fraction: 1.5}\n", "initial.packing_fraction"),
    ("initial: {kind: file, file: /nonexistent/beads.npz}\n", "initial.file"),
    ("initial: {kind: file}\n", "initial.file"),
    ("initial: {kind: lattice}\n", "initial.kind"),
    ("initial: {n_bead: 3}\n", "initial.n_bead"),
    ("rotation: {kind: steps, steps: [[0.0, 1.0], [50.0, 0.01]]}\n", "rotation.steps[1]"),
    ("output: {cadence: -1}\n", "output.cadence"),
])
def test_bad_configs_one_line_exit_2(tmp_path, capsys, yaml_text, key):
    cfg = write(tmp_path, yaml_text)
    out = tmp_path / "o.h5"
    err = one_line_error(capsys, ["run", cfg, "-o", str(out), "--no-progress"], 2, f"'{key}'")
    assert cfg in err or key.startswith("rotation") or key.startswith("initial")
    assert not out.exists()


def test_bad_set_override(tmp_path, capsys):
    one_line_error(capsys, ["run", write(tmp_path, SMALL), "--set", "initial.n_beads=-3"], 2, "initial.n_beads")
    one_line_error(capsys, ["run", write(tmp_path, SMALL), "--set", "nokey"], 2, "--set")


def test_resume_and_overwrite_exclusive(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["run", write(tmp_path, SMALL), "--resume", "--overwrite"])
    assert e.value.code == 2
    assert "not allowed with" in capsys.readouterr().err


def test_missing_config_and_missing_resume(tmp_path, capsys):
    one_line_error(capsys, ["run", str(tmp_path / "none.yaml")], 2, "file not found")
    one_line_error(capsys, ["run", write(tmp_path, SMALL), "-o", str(tmp_path / "x.h5"), "--resume"], 2, "not found")
    one_line_error(capsys, ["export", str(tmp_path / "x.h5")], 2, "not found")
    one_line_error(capsys, ["run", write(tmp_path, SMALL), "-o", str(tmp_path / "y.h5"), "--branch-from",
                            str(tmp_path / "none.ckpt.h5")], 2, "not found")
    one_line_error(capsys, ["run", write(tmp_path, SMALL), "-o", str(tmp_path / "y.h5"), "--resume", "--branch-from",
                            str(tmp_path / "none.ckpt.h5")], 2, "--branch-from")
    assert not (tmp_path / "y.h5").exists()


def test_existing_output_is_not_overwritten(tmp_path, capsys):
    out = tmp_path / "o.h5"
    out.write_bytes(b"precious")
    one_line_error(capsys, ["run", write(tmp_path, SMALL), "-o", str(out), "--no-progress"], 2, "--overwrite")
    assert out.read_bytes() == b"precious"


def test_help_texts():
    for cmd in ("run", "export", "bench"):
        r = subprocess.run([sys.executable, "-m", "dem_drum.cli", cmd, "--help"], capture_output=True, text=True)
        assert r.returncode == 0 and "usage" in r.stdout
    r = subprocess.run([sys.executable, "-m", "dem_drum.cli", "run", "--help"], capture_output=True, text=True)
    for word in ("--resume", "--overwrite", "--arch", "checkpoint", "--set"):
        assert word in r.stdout


def test_bad_config_subprocess_no_traceback(tmp_path):
    cfg = write(tmp_path, "initial: {kind: suspension, n_beads: 100000000}\n")
    r = subprocess.run([sys.executable, "-m", "dem_drum.cli", "run", cfg, "-o", str(tmp_path / "o.h5")],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "Traceback" not in r.stderr
    assert "initial.n_beads" in r.stderr and cfg in r.stderr


def test_shipped_configs_load_and_fit():
    from dem_drum.config import load_config
    from dem_drum.dem.initial import bead_count
    from dem_drum.dem.schedule import RotationSchedule

    counts = {}
    for name in ("quickstart", "breu2003_full", "periodic_section", "limit_single_bead"):
        cfg = load_config(CONFIGS / f"{name}.yaml")
        RotationSchedule.from_config(cfg.rotation)
        counts[name] = bead_count(cfg)
    assert counts["limit_single_bead"] == 1
    assert 1000 <= counts["quickstart"] <= 10000
    assert 3.3e5 < counts["breu2003_full"] < 3.6e5  # 2.5 vol%, 85 % of close packing
    full = load_config(CONFIGS / "breu2003_full.yaml")
    assert full.tube.length == 0.4 and full.tube.radius == pytest.approx(0.023730 / 2)
    assert full.time.duration == pytest.approx(sum(d for _, d in full.rotation.steps))


# ---------------------------------------------------------------------------------------------
# with the Taichi engine
# ---------------------------------------------------------------------------------------------

engine = pytest.importorskip("dem_drum.dem.engine", reason="the Taichi engine (dem_drum.dem.engine) is not built yet")


def test_run_resume_exact_and_export_through_cli(tmp_path, capsys):
    """With the Taichi engine: 2T uninterrupted vs T + `--resume` to 2T give identical final
    states (full engine state incl. contact history) and identical time series; export works."""
    from dem_drum.dem.io import checkpoint_path, read_checkpoint, read_output

    cfg = write(tmp_path, SMALL)
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    assert main(["run", cfg, "-o", str(a), "--no-progress", "--set", "time.duration=0.001"]) == 0
    assert main(["run", cfg, "-o", str(b), "--no-progress"]) == 0
    db1 = read_output(b)
    assert db1["attrs"]["complete"] is True and db1["attrs"]["n_beads"] == 50
    ts = db1["timeseries"]
    assert len(ts["t"]) >= 5 and np.all(ts["profile"].sum(axis=1) == 50)
    assert np.all(np.isfinite(ts["kinetic_energy"])) and np.all(ts["mean_wall_gap"] > -1e-6)
    assert (tmp_path / "b.yaml").exists()
    assert main(["run", cfg, "-o", str(b), "--no-progress", "--resume", "--set", "time.duration=0.001"]) == 0
    ca, cb = read_checkpoint(checkpoint_path(a)), read_checkpoint(checkpoint_path(b))
    assert ca["step"] == cb["step"] > 0
    assert set(ca["state"]) == set(cb["state"])
    for k in ca["state"]:
        assert np.array_equal(ca["state"][k], cb["state"][k]), k
    da, db = read_output(a), read_output(b)
    assert db["attrs"]["complete"] is True
    assert abs(db["timeseries"]["t"][-1] - 0.001) <= 0.5 * db["attrs"]["dt"] * (1 + 1e-9)
    for k in da["timeseries"]:
        assert np.array_equal(da["timeseries"][k], db["timeseries"][k]), k
    for k in da["snapshots"]:
        assert np.array_equal(da["snapshots"][k], db["snapshots"][k]), k
    # the first run of b ended off-cadence: its extra last row was replaced, the others kept
    assert np.array_equal(db["timeseries"]["t"][:len(ts["t"]) - 1], ts["t"][:-1])
    capsys.readouterr()
    assert main(["export", str(b), "-o", str(tmp_path / "vtk")]) == 0
    import meshio
    m = meshio.read(sorted((tmp_path / "vtk").glob("*.vtu"))[-1])
    assert m.points.shape == (50, 3)
    assert np.allclose(m.points, db["snapshots"]["position"][-1])


def test_bench_json(capsys):
    rc = main(["bench", str(CONFIGS / "quickstart.yaml"), "--steps", "20", "--warmup", "5", "--json"])
    assert rc == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for k in ("n", "steps", "seconds", "particle_steps_per_s", "arch", "threads", "precision"):
        assert k in res
    assert res["steps"] == 20 and res["n"] > 1000
    assert res["particle_steps_per_s"] == pytest.approx(res["n"] * res["steps"] / res["seconds"])
    assert res["cpu_seconds"] > 0
    assert res["cpu_ns_per_particle_step"] == pytest.approx(1e9 * res["cpu_seconds"] / (res["n"] * res["steps"]))
    assert res["engine"] == "numba" and res["threads"] >= 1      # engine: auto on the CPU in f64
    assert res["loops"] in ("c", "numba")                        # C loops where a compiler is
    rc = main(["bench", str(CONFIGS / "quickstart.yaml"), "--steps", "5", "--warmup", "1", "--json",
               "--set", "engine=taichi"])
    assert rc == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["engine"] == "taichi"


@pytest.mark.slow
def test_sigint_subprocess_checkpoints_and_exits_cleanly(tmp_path):
    """A real Ctrl-C: SIGINT to a running `dem-drum run`, then --resume finishes it."""
    import signal
    import time

    from dem_drum.dem.io import checkpoint_path, read_checkpoint, read_output

    cfg = write(tmp_path, SMALL.replace("duration: 0.0005", "duration: 10.0"))
    out = tmp_path / "s.h5"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen([sys.executable, "-m", "dem_drum.cli", "-v", "run", cfg, "-o", str(out), "--no-progress"],
                         stderr=subprocess.PIPE, text=True, env=env)
    lines = []
    try:
        for line in p.stderr:  # wait until the step loop runs (the SIGINT handler is installed)
            lines.append(line)
            if "stepping from step" in line:
                break
        time.sleep(2.0)
        p.send_signal(signal.SIGINT)
        rest = p.stderr.read()
        p.wait(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    err = "".join(lines) + rest
    assert p.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    ck = read_checkpoint(checkpoint_path(out))
    d = read_output(out)
    assert d["attrs"]["complete"] is False and ck["step"] >= d["timeseries"]["step"][-1] > 0
    # the interrupted run resumes (here: to a shorter end, so the test stays short)
    r = subprocess.run([sys.executable, "-m", "dem_drum.cli", "run", cfg, "-o", str(out), "--no-progress",
                        "--resume", "--set", f"time.duration={ck['t'] + 0.0003}"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    d2 = read_output(out)
    assert d2["attrs"]["complete"] is True
    n_keep = np.searchsorted(d["timeseries"]["step"], ck["step"], side="right")
    assert np.array_equal(d2["timeseries"]["step"][:n_keep], d["timeseries"]["step"][:n_keep])
    assert d2["timeseries"]["step"][-1] > ck["step"]


@pytest.mark.slow
def test_quickstart_scene_end_to_end(tmp_path):
    """The README's first command: the quick-start scene runs and shows beads leaving the wall
    after the quench (mean wall gap grows from δ, bead–bead contacts appear)."""
    from dem_drum.dem.io import read_output

    out = tmp_path / "quickstart.h5"
    r = subprocess.run([sys.executable, "-m", "dem_drum.cli", "run", str(CONFIGS / "quickstart.yaml"), "-o", str(out),
                        "--no-progress"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    d = read_output(out)
    ts = d["timeseries"]
    assert d["attrs"]["complete"] is True
    assert ts["mean_wall_gap"][0] == pytest.approx(1e-6, rel=1e-3)  # resting on the rough wall
    assert ts["contact_count"][0] == 0
    assert ts["mean_wall_gap"][-1] > 20 * ts["mean_wall_gap"][0]
    assert ts["contact_count"][-1] > 100
    assert np.all(ts["max_overlap"] < 0.05 * 2 * 145e-6)
    # the run ends with its summary and pictures
    assert "summary of" in r.stdout and "mean wall gap" in r.stdout and "mode q" in r.stdout
    assert (tmp_path / "quickstart_plots" / "spacetime.png").exists()



@pytest.mark.slow
def test_coupled_quickstart_scene_end_to_end(tmp_path):
    """The README's first command: the small coupled scene runs to the end, the beads leave the
    wall after the quench, the water moves, and the run prints its summary and writes its pictures."""
    from dem_drum.dem.io import read_output

    out = tmp_path / "coupled_small.h5"
    r = subprocess.run([sys.executable, "-m", "dem_drum.cli", "run", str(CONFIGS / "coupled_small.yaml"), "-o",
                        str(out), "--no-progress"], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr
    d = read_output(out)
    ts, fs = d["timeseries"], d["fluid_series"]
    assert d["attrs"]["complete"] is True
    assert ts["mean_wall_gap"][-1] > 50 * ts["mean_wall_gap"][0]
    assert fs["kinetic_energy"][0] == 0.0 and fs["kinetic_energy"][-1] > 0.0
    assert "water: kinetic energy" in r.stdout
    assert (tmp_path / "coupled_small_plots" / "spacetime.png").exists()
