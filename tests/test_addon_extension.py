"""The built extension package installs into bpy, registers its operators and panels, finds and
loads its pretrained model, and disables and uninstalls cleanly, with nothing left registered.

The install runs in a fresh Python process with its own ``BLENDER_USER_RESOURCES`` (other tests
reload Blender's home file, which resets the extension repositories of this process); that
process must also exit by itself, which bpy 4.5.15 only does when nothing stays registered.
"""

import json
import os
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

from addon_support import remove_addon_temp_dir  # noqa: F401  (session fixture)
from addon_support import REPO_ROOT, import_addon, small_model_files, temp_dir

import_addon()  # the small model is made with the repository's core

INSTALL_SCRIPT = textwrap.dedent('''
    import json, os, sys
    from pathlib import Path
    import bpy
    import addon_utils

    MODULE = "bl_ext.user_default.lowcost_mocap"
    NAMES = ["LOWCOST_MOCAP_OT_live", "LOWCOST_MOCAP_OT_bake", "LOWCOST_MOCAP_OT_load_model",
             "LOWCOST_MOCAP_OT_train_model", "LOWCOST_MOCAP_OT_bone_map_auto",
             "LOWCOST_MOCAP_OT_record_start", "LOWCOST_MOCAP_OT_devices_scan",
             "LOWCOST_MOCAP_OT_try_demo", "VIEW3D_PT_mocap_start", "VIEW3D_PT_mocap_model",
             "VIEW3D_PT_mocap_source", "VIEW3D_PT_mocap_rig", "VIEW3D_PT_mocap_live",
             "VIEW3D_PT_mocap_bake"]
    report = {}
    result = bpy.ops.extensions.package_install_files(
        filepath=sys.argv[1], repo="user_default", enable_on_install=True)
    report["install"] = sorted(result)
    report["enabled"] = MODULE in {a.module for a in bpy.context.preferences.addons}
    report["found"] = [n for n in NAMES if hasattr(bpy.types, n)]
    panel = getattr(bpy.types, "VIEW3D_PT_mocap_rig", None)
    report["category"] = getattr(panel, "bl_category", None)
    report["module"] = getattr(getattr(bpy.types, "LOWCOST_MOCAP_OT_bake", None), "__module__", "")
    report["scene_settings"] = hasattr(bpy.types.Scene, "lowcost_mocap")
    addon = sys.modules[MODULE + ".addon"]
    runtime = sys.modules[MODULE + ".addon.runtime"]
    report["bundled"] = runtime.state.bundled_model
    addon._set_up_scene()  # what the enabling timer does (timers never fire in background)
    report["model_status"] = runtime.state.model_status
    report["demo_poll"] = bpy.ops.lowcost_mocap.try_demo.poll()
    addon_utils.disable(MODULE, default_set=True)
    report["left_after_disable"] = [n for n in NAMES if hasattr(bpy.types, n)]
    report["scene_settings_after_disable"] = hasattr(bpy.types.Scene, "lowcost_mocap")
    repos = bpy.context.preferences.extensions.repos
    index = next(i for i, repo in enumerate(repos) if repo.module == "user_default")
    report["uninstall"] = sorted(bpy.ops.extensions.package_uninstall(
        repo_index=index, pkg_id="lowcost_mocap"))
    folder = Path(bpy.utils.user_resource("EXTENSIONS", path="user_default")) / "lowcost_mocap"
    report["folder"] = str(folder)
    report["folder_left"] = folder.exists()
    report["enabled_after"] = MODULE in {a.module for a in bpy.context.preferences.addons}
    print("REPORT " + json.dumps(report), flush=True)
    if bpy.app.version < (4, 5, 0):
        # bpy 4.2's module crashes at interpreter exit once any property with a Python callback
        # was registered, even if unregistered again: leave without finalizing. (4.5 hangs at
        # exit if anything stays registered, so there a clean exit proves nothing is left.)
        os._exit(0)
''')


@pytest.fixture(scope="module")
def package_zip():
    out = temp_dir() / "extension"
    result = subprocess.run([sys.executable, str(REPO_ROOT / "scripts" / "build_extension.py"),
                             "--no-wheels", "--model-file", str(small_model_files()[0]),
                             "--output-dir", str(out)],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    built = [Path(line.split(" ", 1)[1]) for line in result.stdout.splitlines()
             if line.startswith("built ")]
    assert len(built) == 1 and built[0].is_file()
    return built[0]


def test_package_holds_the_add_on_but_no_tests_or_scripts(package_zip):
    names = zipfile.ZipFile(package_zip).namelist()
    assert "blender_manifest.toml" in names and "__init__.py" in names
    assert "addon/panels.py" in names and "mocap_core/quat.py" in names
    assert "models/default_model.npz" in names and "models/default_model.json" in names
    assert "addon/images/strapping.png" in names and "addon/images/strapping-8.png" in names
    assert not [n for n in names if n.startswith(("tests/", "scripts/", ".ci/", "docs/"))]
    assert not [n for n in names if "__pycache__" in n]


def test_install_enable_disable_uninstall(package_zip):
    user = temp_dir() / "extension-user"
    env = {**os.environ, "BLENDER_USER_RESOURCES": str(user)}
    result = subprocess.run([sys.executable, "-c", INSTALL_SCRIPT, str(package_zip)], env=env,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    line = next(l for l in result.stdout.splitlines() if l.startswith("REPORT "))
    report = json.loads(line[len("REPORT "):])
    assert report["install"] == ["FINISHED"] and report["enabled"]
    assert len(report["found"]) == 14 and report["category"] == "Mocap"
    assert report["bundled"].endswith("lowcost_mocap/models/default_model.npz")
    assert report["model_status"] == "pretrained knn model, 21 joints, 8 sensors"
    assert report["demo_poll"]
    assert report["module"].startswith("bl_ext.user_default.lowcost_mocap.addon")
    assert report["scene_settings"]
    assert report["left_after_disable"] == [] and not report["scene_settings_after_disable"]
    assert report["uninstall"] == ["FINISHED"] and not report["folder_left"]
    assert report["folder"].startswith(str(user)) and not report["enabled_after"]
