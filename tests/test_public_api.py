"""Every public module says what it exports, and the short way in works."""

import ast
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MODULES = sorted(
    ".".join(p.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
    for package in ("agcctl", "runtime") for p in (ROOT / package).rglob("*.py")
    if p.name == "__init__.py" or not p.name.startswith("_"))


def _defined(module_name: str) -> set[str]:
    """Public functions and classes defined at the top of a module's source."""
    path = importlib.util.find_spec(module_name).origin
    tree = ast.parse(Path(path).read_text(encoding="utf-8"))
    return {n.name for n in tree.body
            if isinstance(n, (ast.FunctionDef, ast.ClassDef)) and not n.name.startswith("_")}


@pytest.mark.parametrize("name", MODULES)
def test_a_public_module_declares_all_and_lists_what_it_defines(name):
    module = importlib.import_module(name)
    exported = getattr(module, "__all__", None)
    if exported is None:
        assert name.endswith(("agcctl.resources", "runtime")) or not _defined(name), \
            f"{name} has no __all__"
        return
    missing = [n for n in exported if not hasattr(module, n)]
    assert not missing, f"{name}.__all__ names what it does not have: {missing}"
    unlisted = _defined(name) - set(exported)
    assert not unlisted, f"{name} defines public {sorted(unlisted)} not in __all__"


def test_the_facade_gives_the_functions_not_the_modules():
    import agcctl
    from agcctl import Plant, PlantState, build_controller, load_config, simulate

    assert callable(simulate) and simulate.__name__ == "simulate"
    assert Plant.__module__ == PlantState.__module__ == "agcctl.model.loop"
    assert {load_config.__name__, build_controller.__name__} == {"load_config",
                                                                "build_controller"}
    assert set(agcctl.__all__) == {"Plant", "PlantState", "build_controller", "load_config",
                                   "load_plugins", "simulate"}
    assert agcctl.load_plugins.__module__ == "agcctl.plugins"
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        agcctl.nothing  # noqa: B018
