"""Hostile arguments of the headless batch script (``scripts/batch_synthesize.py``, under plain
Python with the bpy module): one ``error:`` line on stderr, exit 2, no traceback, nothing
created where the command line refuses."""

import subprocess
import sys

import pytest

bpy = pytest.importorskip("bpy")  # without bpy the add-on tests are skipped

from addon_support import remove_addon_temp_dir  # noqa: F401  (session fixture)
from addon_support import REPO_ROOT, import_addon, small_model_files

import_addon()

SCRIPT = REPO_ROOT / "scripts" / "batch_synthesize.py"


def refused(*arguments, fragment):
    """Run the script -> its one error line, checked to hold ``fragment``."""
    result = subprocess.run([sys.executable, str(SCRIPT), *map(str, arguments)],
                            capture_output=True, text=True, timeout=300)
    lines = result.stderr.splitlines()
    assert "Traceback" not in result.stderr, result.stderr
    assert result.returncode == 2, (result.returncode, result.stderr)
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert fragment in lines[0], (fragment, lines[0])
    return lines[0]


@pytest.fixture()
def common():
    model_path, csv_path, _ = small_model_files()
    return ["--model", model_path, "--sensors", csv_path, "--create-armature"]


@pytest.mark.parametrize("content, fragment", [
    (b"time,a_x,a_y,a_z\n0,1,2,3\n", "not a .blend file"), (b"", "not a .blend file"),
    (b"BLENDER-v402RENDH" + b"\0" * 64, "cannot open it as a .blend file"),
])
def test_a_blend_that_is_not_one(tmp_path, common, content, fragment):
    """Blender's RuntimeError was a traceback."""
    blend = tmp_path / "scene.blend"
    blend.write_bytes(content)
    output = tmp_path / "out.blend"
    refused("--blend", blend, *common, "--output", output, fragment=f"scene.blend: {fragment}")
    assert not output.exists()


def test_a_missing_output_folder_is_refused_not_created(tmp_path, common):
    """As the command line refuses it (the script created it)."""
    refused(*common, "--output", tmp_path / "no" / "such" / "out.blend",
            fragment="out.blend: folder")
    assert not (tmp_path / "no").exists()


@pytest.mark.parametrize("arguments, fragment", [
    (["--jobs", "0"], "--jobs must be a positive integer, got 0"),
    (["--jobs", "9" * 5000], "argument --jobs: invalid int value"),
    (["--empty-scene", "--blend", "x.blend"], "--empty-scene and --blend exclude each other"),
])
def test_option_errors_are_one_line(tmp_path, common, arguments, fragment):
    refused(*common, *arguments, "--output", tmp_path / "out.blend",
            fragment=f"batch_synthesize.py: {fragment}")


def test_the_output_is_never_one_of_its_inputs(tmp_path, common):
    refused(*common, "--output", common[3], fragment="is an input of this command")


def test_mounts_of_thousands_of_digits(tmp_path, common):
    mounts = tmp_path / "mounts.json"
    mounts.write_text('{"format": "mocap-sensor-mounts", "version": 1, "sensors": [{"sensor": '
                      '"left_forearm", "bone": "LeftForeArm", "rotation": [1' + "0" * 4000
                      + ', 0, 0, 0]}]}')
    refused(*common, "--mounts", mounts, "--output", tmp_path / "out.blend",
            fragment="mounts.json: not valid JSON: an integer of 4001 digits")
