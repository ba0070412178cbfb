"""Build the Blender extension package(s): resolve and fetch the wheels, validate, build.

    python scripts/build_extension.py                 # resolve + fetch the wheels, write the
                                                      # manifest's list, validate, build one
                                                      # .zip per platform
    python scripts/build_extension.py --platform linux-x64 --python 3.13   # one platform/Python
    python scripts/build_extension.py --no-fetch      # the manifest's list, wheels already in wheels/
    python scripts/build_extension.py --no-wheels     # a package without wheels (tests)

Steps:
1. Resolve: for every platform of :data:`PLATFORMS` and Python of :data:`PYTHONS`, pip's own
   resolver (``pip install --dry-run --report``, one call per platform and Python: mixing
   platforms in one call silently picks the wrong one) over :data:`REQUIREMENTS`, the add-on's
   real needs, with numpy pinned to the numpy Blender ships for that Python
   (:data:`BLENDER_NUMPY`): the resolution fails if a bundled package cannot run on Blender's
   numpy. The bundle is the dependency closure of :data:`REQUIREMENTS` in that resolution, its
   markers evaluated for the target platform (pip evaluates them for the machine it runs on),
   without numpy (Blender's own stays the one imported). Never a hand-written list.
2. Fetch: ``pip download --no-deps`` of exactly the resolved files into ``wheels/``.
3. Write the ``wheels = [...]`` list of ``blender_manifest.toml`` (``./wheels/<file>``) when
   building for every platform and Python.
4. Stage the package (root ``__init__.py``, the manifest with ``platforms`` set to those
   built, ``addon/``, ``mocap_core/``, the wheels) in a temporary folder, so the build never
   sees tests, scripts or virtualenvs.
5. Validate with Blender's own extension tool (``blender_ext.py`` of the installed ``bpy``
   module, with Blender's tag list) and build, split per platform when wheels are bundled.

Exit status 0 on success, 1 when a step fails (its message on stderr).
"""

import argparse
import importlib.util
import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mocap_core import write_text

try:
    from packaging.requirements import Requirement
    from packaging.utils import canonicalize_name
except ImportError:  # pip always carries a copy
    from pip._vendor.packaging.requirements import Requirement
    from pip._vendor.packaging.utils import canonicalize_name

REPO_ROOT = Path(__file__).resolve().parents[1]
MANIFEST = "blender_manifest.toml"

#: What the add-on itself imports besides numpy (pinned); their dependencies come from pip.
REQUIREMENTS = ("scipy==1.17.1", "scikit-learn==1.9.1", "hidapi==0.15.0")

#: Python of the supported Blenders -> the numpy that Blender ships with it (never bundled;
#: the resolution must accept it). 3.11: Blender 4.2 to 5.0; 3.13: Blender 5.1 and later and
#: distribution builds such as Debian's Blender 4.3 (numpy 2.2.4).
BLENDER_NUMPY = {"3.11": "1.26.4", "3.13": "2.2.4"}
PYTHONS = tuple(BLENDER_NUMPY)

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

#: Blender platform -> the environment markers of a Python running there (PEP 508).
PLATFORM_MARKERS = {
    "windows-x64": {"sys_platform": "win32", "platform_system": "Windows", "os_name": "nt",
                    "platform_machine": "AMD64"},
    "macos-arm64": {"sys_platform": "darwin", "platform_system": "Darwin", "os_name": "posix",
                    "platform_machine": "arm64"},
    "macos-x64": {"sys_platform": "darwin", "platform_system": "Darwin", "os_name": "posix",
                  "platform_machine": "x86_64"},
    "linux-x64": {"sys_platform": "linux", "platform_system": "Linux", "os_name": "posix",
                  "platform_machine": "x86_64"},
}

#: Never bundled: Blender ships it.
BLENDER_PROVIDED = {"numpy"}

#: What the package holds (besides the wheels).
PACKAGE_FILES = ("__init__.py", MANIFEST, "addon", "mocap_core")

_WHEELS_LIST = re.compile(r"^wheels\s*=\s*\[.*?\]", re.MULTILINE | re.DOTALL)
_WHEELS_ENTRY = re.compile(r'"\./wheels/([^"]+\.whl)"')
_PLATFORMS_LIST = re.compile(r"^platforms\s*=\s*\[.*?\]", re.MULTILINE | re.DOTALL)


class BuildError(Exception):
    """A build step failed; the message says which and why."""


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--no-wheels", action="store_true",
                        help="build without bundled wheels (no fetch, manifest left as is)")
    parser.add_argument("--no-fetch", action="store_true",
                        help="no network: the manifest's wheel list, files already in --wheels-dir")
    parser.add_argument("--platform", action="append", choices=sorted(PLATFORMS),
                        help="only this platform (repeatable; default: all)")
    parser.add_argument("--python", action="append", choices=PYTHONS,
                        help="only wheels for this Python (repeatable; default: all)")
    parser.add_argument("--wheels-dir", type=Path, default=REPO_ROOT / "wheels",
                        help="where wheels are downloaded (default: wheels/ of the repository)")
    parser.add_argument("--output-dir", type=Path, default=REPO_ROOT / "out" / "extension",
                        help="where the .zip package(s) go (default: out/extension)")
    parser.add_argument("--blender-ext", type=Path, default=None,
                        help="Blender's blender_ext.py (default: the one of the installed bpy)")
    return parser.parse_args(argv)


def _pip_target(platform, python):
    """pip options selecting binary wheels for ``platform`` and ``python``."""
    options = ["--only-binary=:all:", "--implementation", "cp", "--python-version", python]
    for tag in PLATFORMS[platform]:
        options += ["--platform", tag]
    return options


def _run_pip(arguments, what):
    command = [sys.executable, "-m", "pip", "--disable-pip-version-check", *arguments]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        raise BuildError(f"pip {what} failed:\n{result.stderr.strip()}")
    return result


def pip_resolution(platform, python, requirements=REQUIREMENTS):
    """pip's resolution of ``requirements`` for ``platform`` and ``python``, numpy pinned to
    Blender's: ``{canonical name: (version, wheel file name, requires_dist list)}``."""
    with tempfile.TemporaryDirectory(prefix="mocap-resolve-") as folder:
        report = Path(folder) / "report.json"
        _run_pip(["install", "--quiet", "--dry-run", "--ignore-installed", "--report", str(report),
                  "--target", str(Path(folder) / "target"), *_pip_target(platform, python),
                  *requirements, f"numpy=={BLENDER_NUMPY[python]}"],
                 f"resolution for {platform} / Python {python} (with Blender's numpy "
                 f"{BLENDER_NUMPY[python]})")
        items = json.loads(report.read_text(encoding="utf-8"))["install"]
    return {canonicalize_name(item["metadata"]["name"]):
            (item["metadata"]["version"], item["download_info"]["url"].rsplit("/", 1)[-1],
             item["metadata"].get("requires_dist") or [])
            for item in items}


def marker_environment(platform, python):
    """The PEP 508 marker values of Blender's Python ``python`` on ``platform``."""
    return {**PLATFORM_MARKERS[platform], "python_version": python,
            "python_full_version": f"{python}.0", "implementation_name": "cpython",
            "platform_python_implementation": "CPython", "extra": ""}


def bundle_closure(resolution, platform, python, requirements=REQUIREMENTS):
    """The wheel files to bundle: every package reachable from ``requirements`` through the
    resolved packages' dependencies that apply on ``platform`` / ``python`` (no extras), minus
    :data:`BLENDER_PROVIDED`. BuildError if a dependency that applies there is not resolved."""
    environment = marker_environment(platform, python)
    pending = [canonicalize_name(Requirement(r).name) for r in requirements]
    seen = set()
    while pending:
        name = pending.pop()
        if name in seen:
            continue
        if name not in resolution:
            raise BuildError(f"{name} is needed on {platform} / Python {python} but pip did not "
                             "resolve it (a dependency behind a platform marker?)")
        seen.add(name)
        for text in resolution[name][2]:
            requirement = Requirement(text)
            if requirement.marker is None or requirement.marker.evaluate(environment):
                pending.append(canonicalize_name(requirement.name))
    return sorted(resolution[name][1] for name in seen - BLENDER_PROVIDED)


def resolve_wheels(platforms, pythons):
    """``{(platform, python): [wheel file, ...]}`` from pip's resolver (see the module doc)."""
    wheels = {}
    for platform in platforms:
        for python in pythons:
            print(f"resolving wheels for {platform}, Python {python}", flush=True)
            wheels[platform, python] = bundle_closure(pip_resolution(platform, python),
                                                      platform, python)
    return wheels


def fetch_wheels(wheels_dir, wanted):
    """Download exactly the files of ``wanted`` (:func:`resolve_wheels`) into ``wheels_dir``."""
    wheels_dir.mkdir(parents=True, exist_ok=True)
    for (platform, python), files in wanted.items():
        missing = [name for name in files if not (wheels_dir / name).is_file()]
        if not missing:
            continue
        print(f"fetching {len(missing)} wheel(s) for {platform}, Python {python}", flush=True)
        pins = ["==".join(name.split("-")[:2]) for name in missing]
        _run_pip(["download", "--quiet", "--no-deps", "--dest", str(wheels_dir),
                  *_pip_target(platform, python), *pins],
                 f"download for {platform} / Python {python}")
        still = [name for name in missing if not (wheels_dir / name).is_file()]
        if still:
            raise BuildError(f"pip download did not bring {', '.join(still)}")


def _wheel_platforms(filename):
    """The Blender platforms a wheel file fits (``None`` for a pure-Python wheel)."""
    tags = filename[:-len(".whl")].split("-")[-1].split(".")
    if tags == ["any"]:
        return None
    return {platform for platform, pip_tags in PLATFORMS.items() if set(tags) & set(pip_tags)}


def _wheel_pythons(filename):
    """The Pythons of :data:`PYTHONS` a wheel file fits (all of them for ``py3`` wheels)."""
    tag = filename[:-len(".whl")].split("-")[-3]
    return [p for p in PYTHONS if tag.startswith("py3") or f"cp{p.replace('.', '')}" in tag]


def manifest_wheels(text, platforms, pythons):
    """The manifest's listed wheel files that fit ``platforms`` and ``pythons``."""
    listed = _WHEELS_ENTRY.findall(_WHEELS_LIST.search(text).group(0))
    return sorted(name for name in listed
                  if (_wheel_platforms(name) is None or _wheel_platforms(name) & set(platforms))
                  and set(_wheel_pythons(name)) & set(pythons))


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
    write_text(staging / MANIFEST, manifest_text)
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


def chosen_wheels(args, manifest_text, platforms, pythons):
    """The wheel files to bundle: pip's resolution (fetched), or with ``--no-fetch`` the
    manifest's list, whose files must be in ``--wheels-dir`` already."""
    if args.no_fetch:
        files = manifest_wheels(manifest_text, platforms, pythons)
        missing = [name for name in files if not (args.wheels_dir / name).is_file()]
        if missing:
            raise BuildError(f"not in {args.wheels_dir}: {', '.join(missing)} "
                             "(run without --no-fetch to download them)")
        return files
    wanted = resolve_wheels(platforms, pythons)
    fetch_wheels(args.wheels_dir, wanted)
    return sorted({name for files in wanted.values() for name in files})


def build(args):
    """Run the steps; returns the built package paths."""
    manifest_path = REPO_ROOT / MANIFEST
    manifest_text = manifest_path.read_text(encoding="utf-8")
    platforms = args.platform or list(PLATFORMS)
    pythons = args.python or list(PYTHONS)
    wheel_files = []
    if not args.no_wheels:
        wheel_files = chosen_wheels(args, manifest_text, platforms, pythons)
        manifest_text = manifest_with_wheels(manifest_text, wheel_files)
        if set(platforms) == set(PLATFORMS) and set(pythons) == set(PYTHONS) and not args.no_fetch:
            write_text(manifest_path, manifest_text)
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
