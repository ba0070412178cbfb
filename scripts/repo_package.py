"""Import this repository as the package ``lowcost_mocap``, as the extension install does.

Installed as an extension the add-on is ``bl_ext.<repo>.lowcost_mocap`` and reaches the core as
its sibling subpackage (``from ..mocap_core import ...``). The scripts and tests run from a
checkout, where the repository folder is not a package of that name:
:func:`import_repository_package` registers it as one (no copy, no link), so
``import lowcost_mocap.addon`` works.
"""

import importlib.util
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "lowcost_mocap"


def import_repository_package():
    """The repository imported as the package ``lowcost_mocap`` (once per process)."""
    if PACKAGE in sys.modules:
        return sys.modules[PACKAGE]
    spec = importlib.util.spec_from_file_location(
        PACKAGE, REPO_ROOT / "__init__.py", submodule_search_locations=[str(REPO_ROOT)])
    package = importlib.util.module_from_spec(spec)
    sys.modules[PACKAGE] = package
    spec.loader.exec_module(package)
    return package
