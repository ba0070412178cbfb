"""One version string: ``mocap_core.__version__``, which the package metadata and the extension
manifest carry."""

import tomllib
from pathlib import Path

import mocap_core

ROOT = Path(__file__).resolve().parents[1]


def test_the_package_metadata_reads_its_version_from_mocap_core():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    assert "version" not in project["project"] and "version" in project["project"]["dynamic"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {
        "attr": "mocap_core.__version__"}


def test_the_extension_manifest_carries_the_version_of_mocap_core():
    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text(encoding="utf-8"))
    assert manifest["version"] == mocap_core.__version__
