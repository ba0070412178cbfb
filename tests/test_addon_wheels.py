"""The extension's bundled wheels: resolved by pip, complete, importable on their own.

Builds the package for this machine's platform and Python (pip resolves and downloads the
wheels, Blender's extension tool validates and builds), then unpacks the bundled wheels alone
into a folder and, in a clean interpreter (``-I -S``: no site-packages, so nothing of this
virtualenv but numpy, which Blender ships), imports scikit-learn, scipy and hidapi and trains the
``lle`` and ``pca`` models through the core, as the add-on's Train button does.
"""

import json
import os
import platform
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("bpy")  # the build validates with the bpy module's extension tool

pytestmark = pytest.mark.slow  # pip resolves and downloads the wheels: the slow tier

from addon_support import remove_addon_temp_dir  # noqa: E402,F401  (session fixture)
from addon_support import REPO_ROOT, import_addon, shortest_takes, temp_dir  # noqa: E402

sys.path.insert(0, str(REPO_ROOT / "scripts"))
import build_extension  # noqa: E402

import_addon()

#: (system, machine) -> Blender platform of this machine.
MACHINE_PLATFORMS = {("Linux", "x86_64"): "linux-x64", ("Windows", "AMD64"): "windows-x64",
                     ("Darwin", "arm64"): "macos-arm64", ("Darwin", "x86_64"): "macos-x64"}
PLATFORM = MACHINE_PLATFORMS[platform.system(), platform.machine()]
PYTHON = f"{sys.version_info.major}.{sys.version_info.minor}"

IMPORT_SCRIPT = textwrap.dedent('''
    import json, sys
    site, numpy_only, core_parent, takes = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4:]
    sys.path[:0] = [site, numpy_only, core_parent]
    import numpy, scipy, scipy.spatial, sklearn, sklearn.manifold, sklearn.mixture, joblib
    import hid
    from mocap_core import build_database, fit_package
    database = build_database(takes, progress=False)
    methods = {m: fit_package(m, database).method for m in ("lle", "pca")}
    modules = {name: sys.modules[name].__file__ for name in
               ("numpy", "scipy", "sklearn", "joblib", "cloudpickle", "narwhals",
                "threadpoolctl", "hid") if name in sys.modules}
    print("REPORT " + json.dumps({"methods": methods, "modules": modules,
                                  "site_packages": [p for p in sys.path if "site-packages" in p]}))
''')


@pytest.fixture(scope="module")
def built_package():
    """This platform's package, built with the wheels pip resolves for this Python."""
    out = temp_dir() / "extension-wheels"
    result = subprocess.run(
        [sys.executable, str(REPO_ROOT / "scripts" / "build_extension.py"), "--platform", PLATFORM,
         "--python", PYTHON, "--wheels-dir", str(out / "wheels"), "--output-dir", str(out)],
        capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr
    built = [Path(line.split(" ", 1)[1]) for line in result.stdout.splitlines()
             if line.startswith("built ")]
    assert len(built) == 1
    return built[0]


def bundled_wheels(package):
    with zipfile.ZipFile(package) as archive:
        return sorted(Path(n).name for n in archive.namelist() if n.endswith(".whl"))


def test_the_wheels_are_the_resolved_closure_and_the_manifest_lists_them(built_package):
    names = {name.split("-")[0].lower() for name in bundled_wheels(built_package)}
    assert {"scipy", "scikit_learn", "hidapi"} <= names  # the add-on's own needs
    assert "numpy" not in names  # Blender's numpy is never shadowed
    manifest = (REPO_ROOT / "blender_manifest.toml").read_text(encoding="utf-8")
    assert build_extension.manifest_wheels(manifest, [PLATFORM], [PYTHON]) == \
        bundled_wheels(built_package), "the manifest's list is stale: run build_extension.py"


def test_the_bundled_wheels_alone_import_and_train(built_package):
    import numpy

    root = temp_dir() / "wheels-alone"
    site, numpy_only, core_parent = root / "site", root / "numpy", root / "core"
    for folder in (site, numpy_only, core_parent):
        folder.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(built_package) as archive:
        for name in archive.namelist():
            if name.endswith(".whl"):
                with archive.open(name) as wheel:
                    zipfile.ZipFile(wheel).extractall(site)
    numpy_dir = Path(numpy.__file__).parent
    for name in ("numpy", "numpy.libs"):
        if (numpy_dir.parent / name).exists() and not (numpy_only / name).exists():
            os.symlink(numpy_dir.parent / name, numpy_only / name)
    if not (core_parent / "mocap_core").exists():
        os.symlink(REPO_ROOT / "mocap_core", core_parent / "mocap_core")
    takes = [str(path) for path in shortest_takes(2)]
    result = subprocess.run([sys.executable, "-I", "-S", "-c", IMPORT_SCRIPT, str(site),
                             str(numpy_only), str(core_parent), *takes],
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    line = next(l for l in result.stdout.splitlines() if l.startswith("REPORT "))
    report = json.loads(line[len("REPORT "):])
    assert report["methods"] == {"lle": "lle", "pca": "pca"}
    assert report["site_packages"] == []  # nothing of this virtualenv's site-packages
    for name, path in report["modules"].items():
        expected = numpy_only if name == "numpy" else site
        assert Path(path).resolve().is_relative_to(expected.resolve()) or \
            Path(path).is_relative_to(expected), (name, path)
    assert {"cloudpickle", "narwhals", "joblib", "threadpoolctl"} <= set(report["modules"])
