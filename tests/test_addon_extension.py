"""The built extension package installs into bpy, registers its operators and panels, and
disables and uninstalls cleanly."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from addon_support import REPO_ROOT, import_addon, temp_dir

import_addon()
import addon_utils  # noqa: E402
import bpy  # noqa: E402

MODULE = "bl_ext.user_default.lowcost_mocap"
OPERATORS = ["MOCAP_OT_live", "MOCAP_OT_bake", "MOCAP_OT_load_model", "MOCAP_OT_train_model",
             "MOCAP_OT_bone_map_auto", "MOCAP_OT_record_start", "MOCAP_OT_devices_scan"]
PANELS = ["VIEW3D_PT_mocap_model", "VIEW3D_PT_mocap_source", "VIEW3D_PT_mocap_rig",
          "VIEW3D_PT_mocap_live", "VIEW3D_PT_mocap_bake"]


@pytest.fixture(scope="module")
def package_zip():
    out = temp_dir() / "extension"
    result = subprocess.run([sys.executable, str(REPO_ROOT / "scripts" / "build_extension.py"),
                             "--no-wheels", "--output-dir", str(out)],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    built = [Path(line.split(" ", 1)[1]) for line in result.stdout.splitlines()
             if line.startswith("built ")]
    assert len(built) == 1 and built[0].is_file()
    return built[0]


def test_package_holds_the_add_on_but_no_tests_or_scripts(package_zip):
    import zipfile

    names = zipfile.ZipFile(package_zip).namelist()
    assert "blender_manifest.toml" in names and "__init__.py" in names
    assert "addon/live.py" in names and "mocap_core/quat.py" in names
    assert not [n for n in names if n.startswith(("tests/", "scripts/", ".ci/", "docs/"))]
    assert not [n for n in names if "__pycache__" in n]


def user_repo_index():
    repos = bpy.context.preferences.extensions.repos
    return next(i for i, repo in enumerate(repos) if repo.module == "user_default")


def test_install_enable_disable_uninstall(package_zip):
    result = bpy.ops.extensions.package_install_files(
        filepath=str(package_zip), repo="user_default", enable_on_install=True)
    assert result == {'FINISHED'}
    try:
        assert MODULE in {addon.module for addon in bpy.context.preferences.addons}
        for name in OPERATORS + PANELS:
            assert hasattr(bpy.types, name), name
        assert bpy.types.VIEW3D_PT_mocap_rig.bl_category == "Mocap"
        assert hasattr(bpy.types.Scene, "lowcost_mocap")
        assert bpy.types.MOCAP_OT_bake.__module__.startswith(MODULE)
    finally:
        addon_utils.disable(MODULE, default_set=True)
    for name in OPERATORS + PANELS:
        assert not hasattr(bpy.types, name), name
    assert not hasattr(bpy.types.Scene, "lowcost_mocap")
    result = bpy.ops.extensions.package_uninstall(repo_index=user_repo_index(),
                                                  pkg_id="lowcost_mocap")
    assert result == {'FINISHED'}
    installed = Path(bpy.utils.user_resource('EXTENSIONS', path="user_default")) / "lowcost_mocap"
    assert str(installed).startswith(os.environ["BLENDER_USER_RESOURCES"])  # isolated config
    assert not installed.exists()
    assert MODULE not in {addon.module for addon in bpy.context.preferences.addons}
