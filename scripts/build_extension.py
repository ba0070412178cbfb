"""Build the Blender extension package(s): the wheels, the pretrained model, validate, build.

    python scripts/build_extension.py                 # resolve + fetch the wheels, write the
                                                      # manifest's list, train (or reuse) the
                                                      # default model, check the wheels alone,
                                                      # validate, build one .zip per platform
    python scripts/build_extension.py --platform linux-x64 --python 3.13   # one platform/Python
    python scripts/build_extension.py --no-fetch      # the manifest's list, the wheels in wheels/
    python scripts/build_extension.py --no-wheels --no-model    # a bare package (tests)

Steps:
1. Resolve: for every platform of :data:`PLATFORMS` and Python of :data:`PYTHONS`, pip's own
   resolver (``pip install --dry-run --report``, one call per platform and Python: mixing
   platforms in one call silently picks the wrong one) over that Python's
   :data:`REQUIREMENTS`, the add-on's real needs, with numpy pinned to the oldest numpy a
   Blender ships for that Python (:data:`BLENDER_NUMPY`): the resolution fails if a bundled
   package cannot run on Blender's numpy. The bundle is the dependency closure of those
   requirements in that resolution, its
   markers evaluated for the target platform (pip evaluates them for the machine it runs on),
   without numpy (Blender's own stays the one imported). Never a hand-written list.
2. Fetch: ``pip download --no-deps`` of exactly the resolved files into ``wheels/``.
3. Write the ``wheels = [...]`` list of ``blender_manifest.toml`` (``./wheels/<file>``) when
   building for every platform and Python.
4. Stage the package (root ``__init__.py``, the manifest with ``platforms`` set to those
   built, ``addon/``, ``mocap_core/``, the wheels) in a temporary folder, so the build never
   sees tests, scripts or virtualenvs.
5. The pretrained default model (``models/default_model.npz`` in the package): the core's
   default method trained on the embedded takes through the very path of the add-on's Train
   Default Model (a :class:`~mocap_core.training.progress.TrainingJob` child), with its fixed
   seeds: a rebuild on the same machine writes the same bytes (two trainings of the default,
   one on an idle and one on a loaded 2-core machine, gave the same file). Whatever
   the core's default is at build time is what ships: the model is never checked in. It is
   cached in ``out/extension-model/`` under a hash of everything it depends on (the core's
   modules its training loads, its data, Python, numpy, scipy and scikit-learn); ``--retrain``
   trains anew.
   Beside it ``default_model.json`` records its size, hash and the training's stage times
   with a speed probe of the build machine (the add-on scales them to the user's machine to
   say how long Train Default Model will take).
6. The wheels alone: for every Python of the build found on this machine (``pythonX.Y`` on
   ``PATH``, pyenv's, or ``--test-python X.Y=PATH``), the bundled wheels of this machine's
   platform are unpacked into an empty folder and, in an interpreter without site-packages
   (``-I -S``) beside only the numpy that Blender ships for that Python, the add-on's
   libraries are imported and the bundled model is loaded and run (or, without one, a small
   model trained). Pythons not found are named.
7. Validate with Blender's own extension tool (``blender_ext.py`` of the installed ``bpy``
   module, with Blender's tag list) and build, split per platform when wheels are bundled.

Exit status 0 on success, 1 when a step fails (its message on stderr).
"""

import argparse
import glob
import hashlib
import importlib.util
import json
import os
import platform as machine
import re
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
import zipfile
from importlib.metadata import version as installed_version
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

#: What the add-on itself imports besides numpy, per Python (pinned); their dependencies come
#: from pip. Python 3.11 serves Blender 4.2 LTS, whose numpy 1.24.3 the newest scipy (1.16 on
#: needs numpy 1.25.2) no longer runs on: scipy 1.15.3 there.
REQUIREMENTS = {"3.11": ("scipy==1.15.3", "scikit-learn==1.9.1", "hidapi==0.15.0"),
                "3.13": ("scipy==1.17.1", "scikit-learn==1.9.1", "hidapi==0.15.0"),
                "3.14": ("scipy==1.17.1", "scikit-learn==1.9.1", "hidapi==0.15.0")}

#: Python of the supported Blenders -> the oldest numpy a Blender ships with it (never bundled;
#: the resolution must accept it). 3.11: blender.org's Blender 4.2 LTS (numpy 1.24.3) to 5.0
#: (1.26.4); 3.13: blender.org's 5.1 to 5.3 (numpy 2.3.4) and distribution builds such as
#: Debian's Blender 4.3 (numpy 2.2.4); 3.14: distribution builds such as Debian unstable's
#: Blender 5.2.2 (numpy 2.4.6).
BLENDER_NUMPY = {"3.11": "1.24.3", "3.13": "2.2.4", "3.14": "2.4.6"}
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

#: What the package holds (besides the wheels and the model).
PACKAGE_FILES = ("__init__.py", MANIFEST, "addon", "mocap_core")

#: The pretrained model in the package: ``models/<file>`` (the add-on's ``BUNDLED_MODEL``).
MODEL_DIR = "models"
MODEL_FILE = "default_model.npz"
MODEL_INFO = "default_model.json"
#: Where built models are cached, under a hash of their inputs.
MODEL_CACHE = REPO_ROOT / "out" / "extension-model"

_WHEELS_LIST = re.compile(r"^wheels\s*=\s*\[.*?\]", re.MULTILINE | re.DOTALL)
_WHEELS_ENTRY = re.compile(r'"\./wheels/([^"]+\.whl)"')
_PLATFORMS_LIST = re.compile(r"^platforms\s*=\s*\[.*?\]", re.MULTILINE | re.DOTALL)
_VERSION_LINE = re.compile(r'^version\s*=\s*"[^"]*"', re.MULTILINE)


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
    parser.add_argument("--no-model", action="store_true",
                        help="no pretrained model in the package (tests)")
    parser.add_argument("--model-file", type=Path, default=None,
                        help="bundle this model file instead of training the default one (with "
                             "what a build recorded of it, FILE.json beside it, if it is its)")
    parser.add_argument("--retrain", action="store_true",
                        help="train the default model even if the cache holds it")
    parser.add_argument("--no-wheel-check", action="store_true",
                        help="skip importing the bundled wheels alone")
    parser.add_argument("--test-python", action="append", default=[], metavar="X.Y=PATH",
                        help="an interpreter for the wheel check (repeatable; default: "
                             "pythonX.Y on PATH and pyenv's)")
    args = parser.parse_args(argv)
    for name in ("wheels_dir", "output_dir", "model_file", "blender_ext"):
        if getattr(args, name) is not None:
            setattr(args, name, getattr(args, name).resolve())
    return args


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


def pip_resolution(platform, python, requirements=None):
    """pip's resolution of ``requirements`` (default: ``python``'s :data:`REQUIREMENTS`) for
    ``platform`` and ``python``, numpy pinned to Blender's: ``{canonical name: (version, wheel
    file name, requires_dist list)}``."""
    requirements = REQUIREMENTS[python] if requirements is None else requirements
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


def bundle_closure(resolution, platform, python, requirements=None):
    """The wheel files to bundle: every package reachable from ``requirements`` (default:
    ``python``'s :data:`REQUIREMENTS`) through the resolved packages' dependencies that apply on
    ``platform`` / ``python`` (no extras), minus :data:`BLENDER_PROVIDED`. BuildError if a
    dependency that applies there is not resolved."""
    requirements = REQUIREMENTS[python] if requirements is None else requirements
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


def manifest_with_version(text, version):
    """The manifest ``text`` with its ``version = "..."`` line set to ``version``."""
    if not _VERSION_LINE.search(text):
        raise BuildError(f"{MANIFEST} has no 'version = \"...\"' line to fill in")
    return _VERSION_LINE.sub(f'version = "{version}"', text, count=1)


def stage_package(staging, manifest_text, wheels_dir, wheel_files, model=None, info=None):
    """Copy the package files, ``manifest_text``, the chosen wheels and the ``model`` file with
    its ``info`` (as :data:`MODEL_DIR`/:data:`MODEL_FILE` and :data:`MODEL_INFO`) into
    ``staging``."""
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
    if model is not None:
        (staging / MODEL_DIR).mkdir()
        shutil.copyfile(model, staging / MODEL_DIR / MODEL_FILE)
        write_text(staging / MODEL_DIR / MODEL_INFO, json.dumps(info, indent=2) + "\n")


# ------------------------------------------------------------------ the pretrained model

#: Run in a child: the default method's training path on two short takes with the smallest
#: networks, then the files of every ``mocap_core`` module it loaded (lazy imports included).
TRAINING_MODULES = textwrap.dedent('''
    import json, sys, tempfile
    from pathlib import Path
    from mocap_core import DEFAULT_METHOD, TrainingSpec, cmu_index, train
    takes = [str(i.path) for i in sorted(cmu_index(), key=lambda i: i.frames)[:2]]
    with tempfile.TemporaryDirectory() as folder:
        spec = TrainingSpec(inputs=takes, method=DEFAULT_METHOD, output=str(Path(folder) / "m.npz"),
                            params=json.loads(sys.argv[1]))
        train(spec, lambda message: None)
    print(json.dumps(sorted({m.__file__ for n, m in list(sys.modules.items())
                             if n.split(".")[0] == "mocap_core" and getattr(m, "__file__", None)})))
''')
#: The smallest networks of the default method for :data:`TRAINING_MODULES` (any method's
#: parameters it does not have are left out).
TINY_TRAINING = {"members": 1, "hidden": 4, "epochs": 1, "batch": 32, "ahead_members": 1,
                 "ahead_epochs": 1}


def model_inputs():
    """The files the default model depends on: the core's modules its training loads (found by
    running it small, :data:`TRAINING_MODULES`) and the embedded data."""
    from mocap_core import DEFAULT_METHOD, METHODS

    own = set(METHODS[DEFAULT_METHOD].model.params)
    params = {name: value for name, value in TINY_TRAINING.items() if name in own}
    result = subprocess.run([sys.executable, "-c", TRAINING_MODULES, json.dumps(params)],
                            capture_output=True, text=True, cwd=REPO_ROOT,
                            env={**os.environ, "PYTHONPATH": str(REPO_ROOT)})
    if result.returncode != 0:
        raise BuildError(f"the training's modules could not be listed:\n{result.stderr[-2000:]}")
    modules = [Path(path) for path in json.loads(result.stdout.strip().splitlines()[-1])]
    data = REPO_ROOT / "mocap_core" / "data"
    return sorted(set(modules) | {path for path in data.rglob("*") if path.is_file()
                                  and "__pycache__" not in path.parts})


def model_key():
    """The cache key of the default model: a hash of :func:`model_inputs` (paths and bytes),
    the default method, this Python, numpy, scipy and scikit-learn's versions and the
    machine."""
    from mocap_core import DEFAULT_METHOD

    digest = hashlib.sha256()
    for path in model_inputs():
        digest.update(path.relative_to(REPO_ROOT).as_posix().encode() + b"\0")
        digest.update(path.read_bytes())
    versions = [DEFAULT_METHOD, sys.version, machine.machine()] + [
        installed_version(name) for name in ("numpy", "scipy", "scikit-learn")]
    digest.update(json.dumps(versions).encode())
    return digest.hexdigest()[:20]


def train_default_model(output):
    """Train the core's default method on the embedded takes into ``output`` through the
    add-on's own training path (a TrainingJob child, the takes named relative to the
    repository so no path of this machine lands in the file), printing its progress ->
    ``{stage: seconds}`` (reading, fitting, saving). BuildError if the training fails."""
    from mocap_core import DEFAULT_METHOD, TrainingJob, default_takes

    stage_names = ("reading data", "fitting the model")
    takes = [path.relative_to(REPO_ROOT).as_posix() for path in default_takes()]
    print(f"training the default model ({DEFAULT_METHOD} on {len(takes)} embedded takes: "
          "minutes)", flush=True)
    previous_dir = os.getcwd()
    os.chdir(REPO_ROOT)
    try:
        job = TrainingJob(takes, DEFAULT_METHOD, {}, output, seed=0)
        job.start()
        seconds, stage, started, shown = {}, None, time.monotonic(), ""
        while not job.finished:
            if job.stage != stage:
                now = time.monotonic()
                if stage is not None:
                    seconds[stage] = now - started
                stage, started = job.stage, now
            text = job.poll()[2]
            done, total, _ = job.takes
            if text != shown and (job.stage != stage_names[0] or done in (total, 0)
                                  or done % 10 == 0):
                print(f"  {job.elapsed_s:6.0f} s  {text}", flush=True)
            shown = text
            time.sleep(0.5)
        seconds[stage] = time.monotonic() - started
    finally:
        os.chdir(previous_dir)
    if job.error is not None:
        raise BuildError(f"training the default model failed: {job.error}")
    return {name: round(value, 2) for name, value in seconds.items() if name != "done"}


def default_model(retrain=False):
    """``(model file, info dict)`` of the default model: from the cache when its key matches
    (and ``retrain`` is not set), else trained now and cached."""
    import mocap_core
    from mocap_core import DEFAULT_METHOD, speed_probe

    key = model_key()
    cached, info_path = MODEL_CACHE / f"{key}.npz", MODEL_CACHE / f"{key}.json"
    if cached.is_file() and info_path.is_file() and not retrain:
        print(f"the default model of these sources is cached: {cached}")
        return cached, json.loads(info_path.read_text(encoding="utf-8"))
    MODEL_CACHE.mkdir(parents=True, exist_ok=True)
    before = speed_probe()
    stages = train_default_model(cached)
    after = speed_probe()  # the fastest of both: a shared machine's load comes and goes
    probe = {stage: min(before[stage], after[stage]) for stage in before}
    data = cached.read_bytes()
    info = {"format": "mocap-default-model-info", "version": 1, "method": DEFAULT_METHOD,
            "core_version": mocap_core.__version__, "bytes": len(data),
            "sha256": hashlib.sha256(data).hexdigest(), "stage_seconds": stages,
            "probe_seconds": {name: round(value, 4) for name, value in probe.items()},
            "machine": f"{machine.system()} {machine.machine()}, {os.cpu_count()} CPUs",
            "built": time.strftime("%Y-%m-%d")}
    write_text(info_path, json.dumps(info, indent=2) + "\n")
    return cached, info


def model_for_package(args):
    """``(model file, info dict)`` to bundle, or ``(None, None)`` with ``--no-model``."""
    if args.no_model:
        return None, None
    if args.model_file is not None:
        from mocap_core import load_model

        data = args.model_file.read_bytes()
        digest = hashlib.sha256(data).hexdigest()
        recorded = args.model_file.with_suffix(".json")  # what a build recorded of it
        if recorded.is_file():
            info = json.loads(recorded.read_text(encoding="utf-8"))
            if info.get("sha256") == digest:
                return args.model_file, info
        package = load_model(args.model_file)
        return args.model_file, {"format": "mocap-default-model-info", "version": 1,
                                 "method": package.method, "bytes": len(data),
                                 "sha256": digest}
    return default_model(args.retrain)


def model_sentence(info):
    """One line naming the bundled model and its size."""
    seconds = sum(info.get("stage_seconds", {}).values())
    trained = f", trained in {seconds:.0f} s on {info['machine']}" if seconds else ""
    return (f"bundled model: {info['method']}, {info['bytes'] / 1e6:.1f} MB, sha256 "
            f"{info['sha256'][:12]}{trained}")


# ----------------------------------------------------------------------- the wheels alone

#: (system, machine) -> the Blender platform of a machine.
MACHINE_PLATFORMS = {("Linux", "x86_64"): "linux-x64", ("Windows", "AMD64"): "windows-x64",
                     ("Darwin", "arm64"): "macos-arm64", ("Darwin", "x86_64"): "macos-x64"}

#: Run by a test interpreter: ``site numpy_only package_root [model]``; prints one REPORT line.
WHEEL_CHECK = textwrap.dedent('''
    import json, sys
    site, numpy_only, root, model = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4:]
    sys.path[:0] = [site, numpy_only, root]
    import numpy, scipy, scipy.linalg, scipy.spatial, sklearn, sklearn.manifold
    import sklearn.mixture, sklearn.neural_network, joblib, hid
    from mocap_core import SensorLayout, load_model
    if model:
        package = load_model(model[0])
        frames = numpy.zeros((30, package.layout.n_channels), dtype=numpy.float32)
        frames[:, 1::3] = -1.0
        poses = package.model.synthesizer().run(frames)
        ran = [package.method, list(poses.shape)]
    else:
        from sklearn.neural_network import MLPRegressor
        rng = numpy.random.default_rng(0)
        MLPRegressor(hidden_layer_sizes=(8,), max_iter=3).fit(rng.normal(size=(64, 4)),
                                                             rng.normal(size=64))
        ran = ["MLPRegressor", [64, 4]]
    modules = {name: sys.modules[name].__file__ for name in
               ("numpy", "scipy", "sklearn", "joblib", "threadpoolctl", "hid")
               if name in sys.modules}
    print("REPORT " + json.dumps({"ran": ran, "modules": modules, "numpy": numpy.__version__,
                                  "python": sys.version.split()[0]}))
''')


def this_platform():
    """The Blender platform of this machine (None if it is none of :data:`PLATFORMS`)."""
    return MACHINE_PLATFORMS.get((machine.system(), machine.machine()))


def test_interpreters(pythons, given):
    """``{python: interpreter path}`` for the wheel check: ``given`` (``X.Y=PATH`` strings),
    else pyenv's newest ``X.Y.*``, else ``pythonX.Y`` on ``PATH`` (not a pyenv shim, which
    runs only the version pyenv is set to); Pythons with none are left out."""
    found = dict(item.split("=", 1) for item in given)
    for python in pythons:
        if python in found:
            continue
        candidates = sorted(glob.glob(os.path.expanduser(
            f"~/.pyenv/versions/{python}.*/bin/python{python}")), reverse=True)
        candidates.append(shutil.which(f"python{python}"))
        path = next((c for c in candidates if c and "/shims/" not in c), None)
        if path is not None:
            found[python] = path
    return {python: found[python] for python in pythons if python in found}


def blender_numpy(wheels_dir, platform, python):
    """The numpy wheel Blender ships for ``python`` (:data:`BLENDER_NUMPY`), downloaded into
    ``wheels_dir/blender-numpy`` (never bundled)."""
    folder = wheels_dir / "blender-numpy"
    pin = f"numpy=={BLENDER_NUMPY[python]}"
    tag = f"cp{python.replace('.', '')}"
    found = [p for p in folder.glob(f"numpy-{BLENDER_NUMPY[python]}-{tag}-*.whl")
             if _wheel_platforms(p.name) and platform in _wheel_platforms(p.name)]
    if not found:
        _run_pip(["download", "--quiet", "--no-deps", "--dest", str(folder),
                  *_pip_target(platform, python), pin], f"download of {pin} for Python {python}")
        found = [p for p in folder.glob(f"numpy-{BLENDER_NUMPY[python]}-{tag}-*.whl")]
    return found[0]


def check_wheels_alone(staging, wheels_dir, wheel_files, platform, python, interpreter, model):
    """Unpack the wheels of ``wheel_files`` that fit ``platform`` / ``python`` and Blender's
    numpy into empty folders, and in ``interpreter -I -S`` import the add-on's libraries and
    run ``model`` (a path in ``staging``, or None: a small network is fitted) from them alone.
    Returns the report line's dict; BuildError if it fails or imports from elsewhere."""
    wanted = [name for name in wheel_files
              if (_wheel_platforms(name) is None or platform in _wheel_platforms(name))
              and python in _wheel_pythons(name)]
    with tempfile.TemporaryDirectory(prefix="mocap-wheels-alone-") as folder:
        site, numpy_only = Path(folder) / "site", Path(folder) / "numpy"
        for name in wanted:
            zipfile.ZipFile(wheels_dir / name).extractall(site)
        zipfile.ZipFile(blender_numpy(wheels_dir, platform, python)).extractall(numpy_only)
        command = [interpreter, "-I", "-S", "-c", WHEEL_CHECK, str(site), str(numpy_only),
                   str(staging)] + ([str(model)] if model else [])
        result = subprocess.run(command, capture_output=True, text=True, timeout=600)
        if result.returncode != 0:
            raise BuildError(f"the wheels alone fail on Python {python} ({interpreter}):\n"
                             + result.stderr.strip()[-3000:])
        line = next(l for l in result.stdout.splitlines() if l.startswith("REPORT "))
        report = json.loads(line[len("REPORT "):])
        for name, path in report["modules"].items():
            expected = numpy_only if name == "numpy" else (site if name != "mocap_core"
                                                            else staging)
            if not Path(path).resolve().is_relative_to(Path(expected).resolve()):
                raise BuildError(f"Python {python}: {name} was imported from {path}, not from "
                                 "the bundled wheels")
    return report


def check_wheels(args, staging, wheel_files, pythons, model):
    """:func:`check_wheels_alone` for every Python of ``pythons`` this machine has, on its
    platform; prints what ran and which Pythons were not found."""
    platform = this_platform()
    if platform is None or platform not in (args.platform or PLATFORMS):
        print(f"wheel check: skipped (this machine's platform is not built)")
        return
    interpreters = test_interpreters(pythons, args.test_python)
    for python, interpreter in interpreters.items():
        report = check_wheels_alone(staging, args.wheels_dir, wheel_files, platform, python,
                                    interpreter, model)
        print(f"wheel check: Python {report['python']} with Blender's numpy {report['numpy']}: "
              f"the bundled wheels alone import and run {report['ran'][0]}")
    missing = [python for python in pythons if python not in interpreters]
    if missing:
        print(f"wheel check: no interpreter here for Python {', '.join(missing)} (pass "
              "--test-python X.Y=PATH)")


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
    import mocap_core

    version = mocap_core.__version__
    manifest_text = manifest_path.read_text(encoding="utf-8")
    if manifest_with_version(manifest_text, version) != manifest_text:
        manifest_text = manifest_with_version(manifest_text, version)
        write_text(manifest_path, manifest_text)
        print(f"wrote the version of {manifest_path}: {version} (mocap_core.__version__)")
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
    model, info = model_for_package(args)
    args.output_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="mocap-extension-") as folder:
        staging = Path(folder) / "lowcost_mocap"
        staging.mkdir()
        stage_package(staging, manifest_with_platforms(manifest_text, platforms),
                      args.wheels_dir, wheel_files, model, info)
        if model is not None:
            print(model_sentence(info))
        if wheel_files and not args.no_wheel_check:
            check_wheels(args, staging, wheel_files, pythons,
                         staging / MODEL_DIR / MODEL_FILE if model is not None else None)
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
        print(f"  {path.stat().st_size / 1e6:.1f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
