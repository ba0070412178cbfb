"""The scripts use the core through its public API only (``mocap_core/__init__.py``'s
``_EXPORTS``; that every public name imports with numpy only is tests/test_methods.py's)."""

import ast
import textwrap
from pathlib import Path

import pytest

import mocap_core

ROOT = Path(__file__).resolve().parents[1]
#: How the scripts reach the core: as ``mocap_core`` from the repository, or inside the
#: installed add-on as ``lowcost_mocap.mocap_core``.
CORE = ("mocap_core", "lowcost_mocap.mocap_core")


def _sources(path):
    """``[(tree, first line - 1)]``: the file ``path`` parsed, and every string constant in it
    that is Python code with an import (the code a script runs in a child process, e.g.
    ``python -c``), parsed."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    sources = [(tree, 0)]
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) \
                and "import" in node.value:
            try:
                sources.append((ast.parse(textwrap.dedent(node.value)), node.lineno - 1))
            except SyntaxError:  # prose, not code
                continue
    return sources


def _core_imports(path):
    """``[(line, module, names)]`` of every import from the core in the file ``path`` (its code
    and the code in its strings, :func:`_sources`), and of every ``module("mocap_core...")``
    lookup of ``scripts/blender_ui_check.py``."""
    found = []
    for tree, before in _sources(path):
        for node in ast.walk(tree):
            found += _core_import(node, before)
    return found


def _core_import(node, before):
    """``[(line, module, names)]`` of the core import or lookup ``node`` is (none if it is
    none), its line counted after ``before`` lines."""
    if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
        if any(node.module == core or node.module.startswith(core + ".") for core in CORE):
            return [(before + node.lineno, node.module, [alias.name for alias in node.names])]
    elif isinstance(node, ast.Import):
        return [(before + node.lineno, alias.name, []) for alias in node.names
                if any(alias.name.startswith(core + ".") for core in CORE)]
    elif (isinstance(node, ast.Call) and getattr(node.func, "id", None) == "module"
          and node.args and isinstance(node.args[0], ast.Constant)
          and str(node.args[0].value).startswith("mocap_core")):
        return [(before + node.lineno, str(node.args[0].value), [])]
    return []


@pytest.mark.parametrize("path", sorted((ROOT / "scripts").glob("*.py")), ids=lambda p: p.name)
def test_a_script_imports_only_public_names_of_the_core(path):
    for line, module, names in _core_imports(path):
        assert module in CORE, f"{path.name}:{line}: imports the core's internal {module}"
        private = [name for name in names if name not in mocap_core.__all__]
        assert not private, f"{path.name}:{line}: {private} not in mocap_core's public API"



def test_imports_in_the_code_a_script_runs_as_a_child_are_seen(tmp_path):
    script = tmp_path / "child.py"
    script.write_text('import sys\nCHILD = """\n    from mocap_core.training.job import train\n'
                      '"""\nDOC = "prose that mentions import but is no code"\n',
                      encoding="utf-8")
    assert _core_imports(script) == [(3, "mocap_core.training.job", ["train"])]
