"""The scripts use the core through its public API only (``mocap_core/__init__.py``'s
``_EXPORTS``; that every public name imports with numpy only is tests/test_methods.py's)."""

import ast
from pathlib import Path

import pytest

import mocap_core

ROOT = Path(__file__).resolve().parents[1]
#: How the scripts reach the core: as ``mocap_core`` from the repository, or inside the
#: installed add-on as ``lowcost_mocap.mocap_core``.
CORE = ("mocap_core", "lowcost_mocap.mocap_core")


def _core_imports(path):
    """``[(line, module, names)]`` of every import from the core in the file ``path``, and of
    every ``module("mocap_core...")`` lookup of ``scripts/blender_ui_check.py``."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if any(node.module == core or node.module.startswith(core + ".") for core in CORE):
                found.append((node.lineno, node.module, [alias.name for alias in node.names]))
        elif isinstance(node, ast.Import):
            found += [(node.lineno, alias.name, []) for alias in node.names
                      if any(alias.name.startswith(core + ".") for core in CORE)]
        elif (isinstance(node, ast.Call) and getattr(node.func, "id", None) == "module"
              and node.args and isinstance(node.args[0], ast.Constant)
              and str(node.args[0].value).startswith("mocap_core")):
            found.append((node.lineno, str(node.args[0].value), []))
    return found


@pytest.mark.parametrize("path", sorted((ROOT / "scripts").glob("*.py")), ids=lambda p: p.name)
def test_a_script_imports_only_public_names_of_the_core(path):
    for line, module, names in _core_imports(path):
        assert module in CORE, f"{path.name}:{line}: imports the core's internal {module}"
        private = [name for name in names if name not in mocap_core.__all__]
        assert not private, f"{path.name}:{line}: {private} not in mocap_core's public API"

