"""The config loader's YAML reading: exponent floats without a dot (YAML 1.2) are numbers."""

import pytest

from dem_drum.config import ConfigError, load_config, parse_overrides


def test_exponent_without_dot_is_a_float(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("tube:\n  roughness: 1e-9\nbead:\n  radius: 145e-6\n")
    cfg = load_config(p)
    assert cfg.tube.roughness == 1e-9
    assert cfg.bead.radius == 145e-6


def test_set_override_with_exponent():
    ov = parse_overrides(["tube.roughness=1e-9", "initial.n_beads=3", "rotation.kind=quench"])
    assert ov == {"tube.roughness": 1e-9, "initial.n_beads": 3, "rotation.kind": "quench"}
    assert load_config(None, ov).tube.roughness == 1e-9


def test_integer_key_refuses_float_with_fraction():
    with pytest.raises(ConfigError, match="initial.n_beads"):
        load_config(None, {"initial.n_beads": 2.5})


def test_string_for_number_is_refused():
    with pytest.raises(ConfigError, match="tube.radius.*expected a number"):
        load_config(None, {"tube.radius": "wide"})
