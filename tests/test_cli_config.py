"""Config errors and overrides through the CLI (``dem-drum single-particle``)."""

import json
import os
import re
import subprocess
import sys

import pytest

from dem_drum.cli import main

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SEED_CFG = os.path.join(ROOT, "configs", "breu2003_single.yaml")

FAST = """\
tube: {radius: 0.011865, roughness: 1.0e-6}
bead: {radius: 145.0e-6, density: 2450.0}
fluid: {density: 998.2, viscosity: 1.0016e-3}
single_particle: {f_min: 3.0, f_max: 4.6, n_frequencies: 9, plot_frequencies: [3.3, 3.6]}
"""


def _write(tmp_path, text, name="c.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def _fail(capsys, argv):
    rc = main(argv)
    cap = capsys.readouterr()
    err = cap.err.strip()
    assert rc == 2
    assert "\n" not in err and err, err  # exactly one line on stderr
    assert "Traceback" not in cap.err
    assert cap.out == ""
    return err


@pytest.mark.parametrize(
    "text, key",
    [
        ("bead: {radius: 1.45e-4, colour: red}\n", "bead.colour"),  # unknown key
        ("nonsense: 1\n", "nonsense"),  # unknown section
        ("bead: {radius: abc}\n", "bead.radius"),  # wrong type
        ("single_particle: {n_frequencies: 2.5}\n", "single_particle.n_frequencies"),  # wrong type
        ("tube: {radius: 1.0e-3}\nbead: {radius: 2.0e-3}\n", "bead.radius"),  # r >= R
        ("tube: {radius: 1.0e-3, roughness: 5.0e-4}\nbead: {radius: 5.0e-4}\n", "tube.roughness"),  # δ >= R − r
        ("fluid: {viscosity: -1.0e-3}\n", "fluid.viscosity"),  # negative viscosity
        ("bead: {radius: 0.0}\n", "bead.radius"),  # non-positive size
        ("single_particle: {method: euler}\n", "single_particle.method"),
        ("single_particle: {f_min: 4.0, f_max: 3.0}\n", "single_particle.f_max"),
        ("bead: {density: 990.0}\n", "bead.density"),  # lighter than water: the model cannot apply
    ],
)
def test_bad_config_one_line_exit_2(tmp_path, capsys, text, key):
    path = _write(tmp_path, text)
    err = _fail(capsys, ["single-particle", path])
    assert f"'{key}'" in err
    assert path in err


def test_missing_file(tmp_path, capsys):
    path = str(tmp_path / "nope.yaml")
    err = _fail(capsys, ["single-particle", path])
    assert path in err and "not found" in err


def test_invalid_yaml(tmp_path, capsys):
    path = _write(tmp_path, "bead: {radius: [1, \n")
    err = _fail(capsys, ["single-particle", path])
    assert path in err and "YAML" in err


def test_bad_override_names_key(tmp_path, capsys):
    path = _write(tmp_path, FAST)
    err = _fail(capsys, ["single-particle", path, "--set", "bead.radius=-1.0e-4"])
    assert "'bead.radius'" in err
    err = _fail(capsys, ["single-particle", path, "--set", "fluid.viscossity=1.0e-3"])
    assert "'fluid.viscossity'" in err


def test_plot_into_a_file_is_an_input_error(tmp_path, capsys):
    path = _write(tmp_path, FAST)
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    err = _fail(capsys, ["single-particle", path, "--plot", str(blocker)])
    assert "afile" in err


def _json_run(capsys, argv):
    rc = main(argv + ["--json"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    return json.loads(cap.out)


def test_json_output_and_set_overrides_change_result(tmp_path, capsys):
    path = _write(tmp_path, FAST)
    base = _json_run(capsys, ["single-particle", path])
    for key in ("critical_frequency_hz", "detachment_angle_deg", "curve", "critical_frequency_uncertainty_hz",
                "config"):
        assert key in base
    assert abs(base["critical_frequency_hz"] - 3.642) < 0.06
    assert base["critical_frequency_uncertainty_hz"] is None  # no ranges in this config
    assert len(base["curve"]) == 9 and set(base["curve"][0]) == {"f_hz", "d_max_m"}
    assert base["config"]["bead"]["radius"] == 145e-6
    # higher viscosity holds the bead closer to the wall: lower f_c
    visc = _json_run(capsys, ["single-particle", path, "--set", "fluid.viscosity=1.2e-3"])
    assert visc["critical_frequency_hz"] < base["critical_frequency_hz"] - 0.02
    assert visc["config"]["fluid"]["viscosity"] == 1.2e-3
    # a size range gives an uncertainty
    rng = _json_run(capsys, ["single-particle", path, "--set", "bead.radius_min=1.4e-4",
                             "--set", "bead.radius_max=1.5e-4"])
    assert rng["critical_frequency_uncertainty_hz"] > 0
    assert rng["critical_frequency_hz"] == pytest.approx(base["critical_frequency_hz"], abs=1e-6)


def test_human_output_and_plots(tmp_path, capsys):
    path = _write(tmp_path, FAST)
    outdir = tmp_path / "fig"
    rc = main(["single-particle", path, "--plot", str(outdir)])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    m = re.search(r"critical frequency f_c = ([0-9.]+) Hz", cap.out)
    assert m and abs(float(m.group(1)) - 3.642) < 0.06 and "3.642" in cap.out
    for name in ("fig6a_trajectories.png", "fig6b_dmax.png", "config.yaml", "single_particle.json"):
        assert (outdir / name).stat().st_size > 0
    with open(outdir / "fig6a_trajectories.png", "rb") as fh:
        assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
    # the stored config reproduces the result
    again = _json_run(capsys, ["single-particle", str(outdir / "config.yaml")])
    stored = json.loads((outdir / "single_particle.json").read_text())
    assert again["critical_frequency_hz"] == pytest.approx(stored["critical_frequency_hz"], abs=1e-9)
    # plots are derived: a second run overwrites them without complaint
    assert main(["single-particle", path, "--plot", str(outdir)]) == 0


def test_console_script_no_traceback(tmp_path):
    path = _write(tmp_path, "tube: {radius: 1.0e-3}\nbead: {radius: 2.0e-3}\n")
    exe = os.path.join(os.path.dirname(sys.executable), "dem-drum")
    cmd = [exe] if os.path.exists(exe) else [sys.executable, "-m", "dem_drum.cli"]
    res = subprocess.run(cmd + ["single-particle", path], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    assert res.stderr.count("\n") == 1 and "Traceback" not in res.stderr
    assert "'bead.radius'" in res.stderr and path in res.stderr
    res = subprocess.run(cmd + ["single-particle", "--help"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and "OVERWRITTEN" in res.stdout and "--json" in res.stdout
