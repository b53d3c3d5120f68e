"""docs/config.md, the reference of every config key, is rendered from the config dataclasses
(dem_drum.config_reference) and cannot drift from them."""

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest
from dem_drum import config_reference as cr
from dem_drum.config import Config, load_config, parse_overrides

ROOT = Path(__file__).resolve().parents[1]


def _leaf_fields(cls, prefix=""):
    """The dataclass leaves of ``cls``, walked independently of config_reference."""
    out = []
    for f in dataclasses.fields(cls):
        d = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        if dataclasses.is_dataclass(d):
            out += _leaf_fields(type(d), prefix + f.name + ".")
        else:
            out.append(prefix + f.name)
    return out


def test_every_config_field_has_an_entry():
    keys = [k.key for k in cr.config_keys()]
    assert keys == _leaf_fields(Config)
    missing = [k for k in keys if k not in cr.KEYS]
    assert not missing, (f"config keys without unit/meaning in dem_drum.config_reference.KEYS: {missing}; add them "
                         "and run python -m dem_drum.config_reference --write")
    for k in keys:
        unit, text = cr.KEYS[k]
        assert isinstance(unit, str) and text.strip(), k


def test_no_entry_names_a_key_that_does_not_exist():
    keys = {k.key for k in cr.config_keys()}
    assert sorted(set(cr.KEYS) - keys) == []
    sections = {k.rsplit(".", 1)[0] if "." in k else "" for k in keys}
    assert set(cr.SECTIONS) == sections


def test_committed_reference_is_the_rendered_one():
    committed = (ROOT / "docs" / "config.md").read_text(encoding="utf-8")
    assert committed == cr.render(), "docs/config.md is out of date: run python -m dem_drum.config_reference --write"


def test_documented_defaults_are_the_configs_defaults():
    """Every default as printed, set back through the YAML override path, gives the default
    config (the printed form is valid YAML for that key and is the value the code uses)."""
    over = parse_overrides([f"{k.key}={cr.format_default(k.default)}" for k in cr.config_keys()])
    assert set(over) == {k.key for k in cr.config_keys()}
    assert load_config(None, over) == Config()
    text = cr.render()
    assert "| `tube.radius` | m | `0.011865` |" in text
    assert "| `rotation.steps` | Hz, s | `[]` |" in text
    assert "| `bead.radius_min` | m | `null` |" in text


def test_a_key_without_entry_is_refused(monkeypatch):
    monkeypatch.delitem(cr.KEYS, "tube.radius")
    with pytest.raises(KeyError, match="tube.radius"):
        cr.render()


def test_command_line_prints_and_checks():
    r = subprocess.run([sys.executable, "-m", "dem_drum.config_reference"], capture_output=True, text=True,
                       cwd=ROOT, timeout=60)
    assert r.returncode == 0 and r.stdout == cr.render()
    r = subprocess.run([sys.executable, "-m", "dem_drum.config_reference", "--check"], capture_output=True,
                       text=True, cwd=ROOT, timeout=60)
    assert r.returncode == 0, r.stderr
