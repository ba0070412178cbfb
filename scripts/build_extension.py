"""Build the Blender extension package(s): fetch the wheels, validate, build per platform.

    python scripts/build_extension.py                 # fetch wheels, write the manifest's list,
                                                      # validate, build one .zip per platform
    python scripts/build_extension.py --no-fetch      # use the wheels already in wheels/
    python scripts/build_extension.py --no-wheels     # a package without wheels (tests)

Steps:
1. Fetch: ``pip download --only-binary=:all: --no-deps`` of :data:`REQUIREMENTS` for every
   platform of :data:`PLATFORMS` and Python of :data:`PYTHONS`, one platform per pip call
   (mixing platforms in one call silently picks the wrong one), into ``wheels/`` (numpy is not
   bundled: Blender ships it).
2. Write the ``wheels = [...]`` list of ``blender_manifest.toml`` (``./wheels/<file>``) when
   building for every platform.
3. Stage the package (root ``__init__.py``, the manifest with ``platforms`` set to those
   built, ``addon/``, ``mocap_core/``, the wheels) in a temporary folder, so the build never
   sees tests, scripts or virtualenvs.
4. Validate with Blender's own extension tool (``blender_ext.py`` of the installed ``bpy``
   module, with Blender's tag list) and build, split per platform when wheels are bundled.

Exit status 0 on success, 1 when a step fails (its message on stderr).
"""

import argparse
import importlib.util
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
MANIFEST = "blender_manifest.toml"

#: Bundled wheels (pinned; pure-Python ones are platform independent).
REQUIREMENTS = ("scipy==1.17.1", "scikit-learn==1.9.1", "hidapi==0.15.0", "joblib==1.6.0",
                "threadpoolctl==3.8.0")

#: Blender platform -> pip ``--platform`` tags, most compatible first.
PLATFORMS = {
    "windows-x64": ("win_amd64",),
    "macos-arm64": ("macosx_11_0_arm64", "macosx_12_0_arm64", "macosx_13_0_arm64",
                    "macosx_14_0_arm64"),
    "macos-x64": ("macosx_10_9_x86_64", "macosx_10_13_x86_64", "macosx_10_14_x86_64",
                  "macosx_10_15_x86_64", "macosx_11_0_x86_64", "macosx_12_0_x86_64",
                  "macosx_13_0_x86_64", "macosx_14_0_x86_64"),
    "linux-x64": ("manylinux2014_x86_64", "manylinux_2_17_x86_64", "manylinux_2_27_x86_64",
                  "manylinux_2_28_x86_64"),
}

#: Python versions of the Blender releases covered: 3.11 (4.2 to 5.0), 3.13 (5.1 and later).
PYTHONS = ("3.11", "3.13")

#: What the package holds (besides the wheels).
PACKAGE_FILES = ("__init__.py", MANIFEST, "addon", "mocap_core")

_WHEELS_LIST = re.compile(r"^wheels\s*=\s*\[.*?\]", re.MULTILINE | re.DOTALL)
_PLATFORMS_LIST = re.compile(r"^platforms\s*=\s*\[.*?\]", re.MULTILINE | re.DOTALL)


class BuildError(Exception):
    """A build step failed; the message says which and why."""


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--no-wheels", action="store_true",
                        help="build without bundled wheels (no fetch, manifest left as is)")
    parser.add_argument("--no-fetch", action="store_true",
                        help="do not download: use the wheels already in --wheels-dir")
    parser.add_argument("--platform", action="append", choices=sorted(PLATFORMS),
                        help="only this platform (repeatable; default: all)")
    parser.add_argument("--wheels-dir", type=Path, default=REPO_ROOT / "wheels",
                        help="where wheels are downloaded (default: wheels/ of the repository)")
    parser.add_argument("--output-dir", type=Path, default=REPO_ROOT / "out" / "extension",
                        help="where the .zip package(s) go (default: out/extension)")
    parser.add_argument("--blender-ext", type=Path, default=None,
                        help="Blender's blender_ext.py (default: the one of the installed bpy)")
    return parser.parse_args(argv)


def fetch_wheels(wheels_dir, platforms, pythons=PYTHONS, requirements=REQUIREMENTS):
    """Download the wheels of ``requirements`` for each platform and Python, one call each."""
    wheels_dir.mkdir(parents=True, exist_ok=True)
    for platform in platforms:
        for python in pythons:
            command = [sys.executable, "-m", "pip", "download", "--only-binary=:all:",
                       "--no-deps", "--implementation", "cp", "--python-version", python,
                       "--dest", str(wheels_dir)]
            for tag in PLATFORMS[platform]:
                command += ["--platform", tag]
            print(f"fetching wheels for {platform}, Python {python}", flush=True)
            result = subprocess.run(command + list(requirements), capture_output=True, text=True)
            if result.returncode != 0:
                raise BuildError(f"pip download for {platform} / Python {python} failed:\n"
                                 f"{result.stderr.strip()}")


def _wheel_name(requirement):
    """The distribution name of ``name==version`` as wheel files spell it (``scikit_learn``)."""
    return re.sub(r"[-.]+", "_", requirement.split("==")[0]).lower()


def _wheel_platforms(filename):
    """The Blender platforms a wheel file fits (``None`` for a pure-Python wheel)."""
    tags = filename[:-len(".whl")].split("-")[-1].split(".")
    if tags == ["any"]:
        return None
    return {platform for platform, pip_tags in PLATFORMS.items() if set(tags) & set(pip_tags)}


def select_wheels(wheels_dir, platforms, pythons=PYTHONS, requirements=REQUIREMENTS):
    """The wheel files in ``wheels_dir`` of ``requirements`` for ``platforms`` and ``pythons``.

    Raises BuildError naming what is missing (a requirement with no wheel for a platform and
    Python).
    """
    files = sorted(p.name for p in wheels_dir.glob("*.whl"))
    chosen, missing = [], []
    for requirement in requirements:
        name, version = _wheel_name(requirement), requirement.split("==")[1]
        mine = [f for f in files if f.lower().startswith(f"{name}-{version}-")]
        pure = [f for f in mine if _wheel_platforms(f) is None]
        if pure:
            chosen += pure
            continue
        for platform in platforms:
            for python in pythons:
                tag = "cp" + python.replace(".", "")
                fits = [f for f in mine if f"-{tag}-" in f and platform in _wheel_platforms(f)]
                if fits:
                    chosen.append(fits[0])
                else:
                    missing.append(f"{requirement} ({platform}, Python {python})")
    if missing:
        raise BuildError(f"no wheel in {wheels_dir} for: {', '.join(missing)} "
                         "(run without --no-fetch to download them)")
    return sorted(set(chosen))


def manifest_with_wheels(text, wheel_files):
    """The manifest ``text`` with its ``wheels = [...]`` list set to ``./wheels/<file>`` entries."""
    if not _WHEELS_LIST.search(text):
        raise BuildError(f"{MANIFEST} has no 'wheels = [...]' list to fill in")
    entries = "".join(f'  "./wheels/{name}",\n' for name in wheel_files)
    replacement = f"wheels = [\n{entries}]" if wheel_files else "wheels = []"
    return _WHEELS_LIST.sub(lambda match: replacement, text, count=1)


def manifest_with_platforms(text, platforms):
    """The manifest ``text`` with its ``platforms = [...]`` list set to ``platforms``."""
    if not _PLATFORMS_LIST.search(text):
        raise BuildError(f"{MANIFEST} has no 'platforms = [...]' list to fill in")
    replacement = "platforms = [" + ", ".join(f'"{p}"' for p in platforms) + "]"
    return _PLATFORMS_LIST.sub(lambda match: replacement, text, count=1)


def stage_package(staging, manifest_text, wheels_dir, wheel_files):
    """Copy the package files, ``manifest_text`` and the chosen wheels into ``staging``."""
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in PACKAGE_FILES:
        source = REPO_ROOT / name
        if source.is_dir():
            shutil.copytree(source, staging / name, ignore=ignore)
        elif name != MANIFEST:
            shutil.copy2(source, staging / name)
    (staging / MANIFEST).write_text(manifest_text, encoding="utf-8")
    if wheel_files:
        (staging / "wheels").mkdir()
        for name in wheel_files:
            shutil.copy2(wheels_dir / name, staging / "wheels" / name)


def find_blender_ext():
    """Blender's ``blender_ext.py`` and tag list of the installed ``bpy`` module."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise BuildError("the bpy module is not installed: pass --blender-ext PATH/blender_ext.py")
    root = Path(next(iter(spec.submodule_search_locations)))
    found = sorted(root.glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not found:
        raise BuildError(f"no blender_ext.py under {root}")
    return found[-1]


def tags_file(blender_ext):
    """Blender's list of valid tags beside ``blender_ext.py`` (None if this Blender has none)."""
    path = blender_ext.parents[3] / "modules" / "_bpy_internal" / "extensions" / "tags.py"
    return path if path.is_file() else None


def run_blender_ext(blender_ext, arguments):
    """Run Blender's extension tool; BuildError with its output if it fails."""
    tags = tags_file(blender_ext)
    command = [sys.executable, str(blender_ext), arguments[0]]
    if tags is not None:
        command += ["--valid-tags", str(tags)]
    result = subprocess.run(command + arguments[1:], capture_output=True, text=True)
    output = (result.stdout + result.stderr).strip()
    if result.returncode != 0:
        raise BuildError(f"blender_ext {arguments[0]} failed:\n{output}")
    return output


def build(args):
    """Run the steps; returns the built package paths."""
    manifest_path = REPO_ROOT / MANIFEST
    manifest_text = manifest_path.read_text(encoding="utf-8")
    platforms = args.platform or list(PLATFORMS)
    wheel_files = []
    if not args.no_wheels:
        if not args.no_fetch:
            fetch_wheels(args.wheels_dir, platforms)
        wheel_files = select_wheels(args.wheels_dir, platforms)
        manifest_text = manifest_with_wheels(manifest_text, wheel_files)
        if set(platforms) == set(PLATFORMS):
            manifest_path.write_text(manifest_text, encoding="utf-8")
            print(f"wrote the wheels list of {manifest_path} ({len(wheel_files)} wheels)")
    else:
        manifest_text = manifest_with_wheels(manifest_text, [])
    blender_ext = args.blender_ext or find_blender_ext()
    args.output_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="mocap-extension-") as folder:
        staging = Path(folder) / "lowcost_mocap"
        staging.mkdir()
        stage_package(staging, manifest_with_platforms(manifest_text, platforms),
                      args.wheels_dir, wheel_files)
        print(run_blender_ext(blender_ext, ["validate", str(staging)]))
        started = time.time()
        command = ["build", "--source-dir", str(staging), "--output-dir", str(args.output_dir)]
        if wheel_files:
            command.append("--split-platforms")
        print(run_blender_ext(blender_ext, command))
    return sorted(path for path in args.output_dir.glob("*.zip")
                  if path.stat().st_mtime >= started - 1.0)


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        built = build(args)
    except BuildError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    for path in built:
        print(f"built {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
