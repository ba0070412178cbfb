"""The add-on is a shell over the core's public API: everything ``addon/`` takes from
``mocap_core`` (``..mocap_core`` inside the extension) is a name ``mocap_core/__init__.py``
lists, never a module inside the package (the scripts' imports: tests/test_public_api.py). No
Blender needed: the files are read."""

import ast
from pathlib import Path

import mocap_core

REPO_ROOT = Path(__file__).resolve().parents[1]
#: The add-on's files.
SHELL = sorted((REPO_ROOT / "addon").rglob("*.py"))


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
    public = set(mocap_core.__all__)
    wrong = []
    for path in SHELL:
        for line, module, names in core_imports(path):
            inside = module.split(".")[module.split(".").index("mocap_core") + 1:]
            if inside or not set(names) <= public:
                wrong.append(f"{path.relative_to(REPO_ROOT)}:{line}: from {module} import "
                             f"{', '.join(names)}")
    assert wrong == []
