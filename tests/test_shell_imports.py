"""The add-on is a shell over the core's public API: everything ``addon/`` (and the add-on's
scripts) takes from ``mocap_core`` is a name ``mocap_core/__init__.py`` lists, never a module
inside the package; and every listed name resolves. No Blender needed: the files are read."""

import ast
from pathlib import Path

import mocap_core

REPO_ROOT = Path(__file__).resolve().parents[1]
#: The add-on's files, and the scripts that drive or build it.
SHELL = sorted((REPO_ROOT / "addon").rglob("*.py")) + [
    REPO_ROOT / "scripts" / name for name in ("blender_ui_check.py", "bench_addon.py",
                                              "build_extension.py", "draw_strapping.py")]


def core_imports(path):
    """``[(line, module, names)]`` of the imports from ``mocap_core`` in ``path`` (relative
    ones from the add-on's ``..mocap_core`` included)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            module = node.module or ""
            core = module.split(".")
            if "mocap_core" in core:
                found.append((node.lineno, module, [alias.name for alias in node.names]))
        elif isinstance(node, ast.Import):
            found += [(node.lineno, alias.name, []) for alias in node.names
                      if "mocap_core" in alias.name.split(".")]
    return found


def test_the_add_on_imports_only_names_of_the_public_api():
    public = set(mocap_core.__all__) | {"__version__"}
    wrong = []
    for path in SHELL:
        for line, module, names in core_imports(path):
            inside = module.split(".")[module.split(".").index("mocap_core") + 1:]
            if inside or not set(names) <= public:
                wrong.append(f"{path.relative_to(REPO_ROOT)}:{line}: from {module} import "
                             f"{', '.join(names)}")
    assert wrong == []


def test_every_public_name_resolves():
    for name in mocap_core.__all__:
        assert getattr(mocap_core, name) is not None, name
