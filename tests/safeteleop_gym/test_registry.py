import pytest

from safeteleop_gym.errors import ConfigError
from safeteleop_gym.registry import Registry, SpecFactory


def make_thing(size: int, colour: str = "red"):
    return (size, colour)


def test_names_resolve_to_factories_lazily_and_case_insensitively():
    reg = Registry("thing")
    reg.register("Big_Thing", make_thing, "a thing")
    reg.register("lazy", "test_registry:make_thing")
    assert reg.names() == ("big-thing", "lazy")
    assert "BIG-thing" in reg and "other" not in reg
    assert reg.resolve("big_thing") is make_thing and reg.resolve("lazy") is make_thing
    assert reg.entry("lazy").summary == ""


def test_unknown_names_are_config_errors_that_list_and_suggest():
    reg = Registry("thing")
    reg.register("waypoint", make_thing)
    with pytest.raises(
        ConfigError, match=r"^pilots: unknown thing 'waypont' \(did you mean 'waypoint'\?\); known: waypoint"
    ):
        reg.entry("waypont", "pilots")
    with pytest.raises(ConfigError, match="already registered"):
        reg.register("waypoint", make_thing)
    reg.register("waypoint", make_thing, overwrite=True)
    with pytest.raises(ConfigError, match="^target: must be 'module:attribute'"):
        reg.register("x", "no_colon")
    with pytest.raises(ConfigError, match="^target: expected a callable"):
        reg.register("x", 42)


def test_parameters_come_from_the_signature():
    reg = Registry("thing")
    reg.check_params("t", make_thing, {"size", "colour"})
    with pytest.raises(
        ConfigError, match=r"^shape: not a parameter of the 't' thing; accepted: size, colour"
    ):
        reg.check_params("t", make_thing, {"size", "shape"})
    with pytest.raises(ConfigError, match=r"^size: the 't' thing needs size="):
        reg.check_params("t", make_thing, set())
    assert reg.accepts(make_thing, "colour") and not reg.accepts(make_thing, "shape")


def test_discovery_imports_the_package_modules_once(tmp_path, monkeypatch):
    pkg = tmp_path / "plugins_for_test"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "one.py").write_text("from conftest_registry import REG\nREG.register('one', len)\n")
    (pkg / "_private.py").write_text("raise RuntimeError('private modules are not imported')\n")
    (tmp_path / "conftest_registry.py").write_text(
        "from safeteleop_gym.registry import Registry\n"
        "REG = Registry('plugin', packages=('plugins_for_test',))\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    from conftest_registry import REG

    assert REG.names() == ("one",) and REG.resolve("one") is len


def test_spec_factories_hand_out_copies():
    spec = {"a": [1, 2]}
    make = SpecFactory(spec)
    first = make()
    first["a"].append(3)
    assert make() == {"a": [1, 2]} and spec == {"a": [1, 2]}
