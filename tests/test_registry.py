"""The lazy registry: built-ins through the entry-point group, name clashes named."""

import sys

import pytest

from pidm_bench.core import registry as reg
from pidm_bench.core.errors import UnknownNameError


@pytest.fixture
def fresh_registry():
    reg.registry.cache_clear()
    yield
    reg.registry.cache_clear()


def test_builtins_register_through_the_entry_point_group(fresh_registry):
    entries = reg.registry()
    for name in ("linear-interp", "cubic-spline", "enkf", "pidm-dp", "csdi", "gru-ode", "esn"):
        assert entries[name].distribution == "pidm-bench"
    assert reg.get_method("linear-interp").name == "linear-interp"
    with pytest.raises(UnknownNameError, match="linear-interp"):
        reg.get_entry("linear")


def _fake_distribution(root, name, entry, monkeypatch):
    """A distribution's metadata (no code) on sys.path, registering ``entry``."""
    dist = root / f"{name.replace('-', '_')}-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text(f"[pidm_bench.methods]\n{entry}\n")
    monkeypatch.setattr(sys, "path", [str(root), *sys.path])


def test_a_name_registered_by_two_distributions_is_an_error_naming_both(
    fresh_registry, tmp_path, monkeypatch
):
    _fake_distribution(tmp_path, "other-plugin", "linear-interp = other_plugin:Interp", monkeypatch)
    with pytest.raises(reg.PluginError) as err:
        reg.registry()
    message = str(err.value)
    assert "other-plugin" in message and "pidm-bench" in message and "\n" not in message


def test_a_plugin_that_does_not_import_is_a_one_line_error(fresh_registry, tmp_path, monkeypatch):
    _fake_distribution(tmp_path, "broken-plugin", "broken = no_such_module:Method", monkeypatch)
    with pytest.raises(reg.PluginError, match="does not import.*no_such_module"):
        reg.get_method("broken")
