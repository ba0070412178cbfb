"""Shared parts of the hostile-input tests (``test_hostile_*.py``): run a command of
``python -m mocap_core`` in a fresh interpreter, optionally under a memory limit, a file-size
limit (a full disk) or as an unprivileged user, and check the promise for bad input: exit status
2, exactly one line on stderr starting ``error:``, no traceback, and no file lost."""

import contextlib
import json
import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

try:
    import resource
except ImportError:  # Windows: no resource limits
    resource = None

from mocap_core.data import CMU_DIR

#: A short real take (run, 129 frames at 120 Hz) and another one for held-out tests.
TRAIN_TAKE = CMU_DIR / "09_03.bvh.xz"
TEST_TAKE = CMU_DIR / "09_02.bvh.xz"

#: Address-space limit of the memory cases, MiB: the commands' own needs on these small files
#: fit in it (every memory case also runs a command that succeeds under it), the sizes the
#: hostile files ask for (2.7 GiB and more) do not.
MEMORY_LIMIT_MIB = 1024

#: Linux capabilities that let root ignore file permissions (CAP_DAC_OVERRIDE,
#: CAP_DAC_READ_SEARCH) and ``prctl``'s PR_CAPBSET_DROP: dropped from the bounding set before
#: the interpreter starts, root's process then obeys permission bits like any user's.
_PERMISSION_CAPABILITIES = (1, 2)
_PR_CAPBSET_DROP = 24


def mocap(*argv, memory_mib=None, file_size=None, obey_permissions=False, timeout=300):
    """Run ``python -m mocap_core *argv`` in a fresh interpreter -> CompletedProcess (text).

    ``memory_mib``: RLIMIT_AS in MiB; ``file_size``: RLIMIT_FSIZE in bytes (a write past it
    fails like a full disk: Python ignores SIGXFSZ, so the write raises OSError);
    ``obey_permissions``: when running as root, without the capabilities that bypass file
    permissions (so a mode-000 file or a read-only folder is one for the command too). One BLAS
    thread, so the address space needed does not depend on the machine's cores.
    """
    if (memory_mib or file_size) and resource is None:
        pytest.skip("resource limits need a POSIX system")

    def limits():
        if memory_mib is not None:
            resource.setrlimit(resource.RLIMIT_AS, (memory_mib * 2 ** 20,) * 2)
        if file_size is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (file_size,) * 2)
        if obey_permissions and os.geteuid() == 0:
            _drop_permission_capabilities()

    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "mocap_core", *map(str, argv)],
                          capture_output=True, text=True, timeout=timeout, preexec_fn=limits,
                          env=env, stdin=subprocess.DEVNULL)


def _drop_permission_capabilities():
    """Drop root's permission-bypassing capabilities from the bounding set (Linux)."""
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    for capability in _PERMISSION_CAPABILITIES:
        if libc.prctl(_PR_CAPBSET_DROP, capability, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP) failed")


def assert_refused(result, *fragments, after_progress=False):
    """Exit 2, one stderr line ``error: ...`` holding every fragment, no traceback -> the line.

    ``after_progress``: the command failed after finishing a step whose progress summary
    (``<label>: <done>/<total> in <s> s``) is the one line allowed before the error.
    """
    lines = result.stderr.splitlines()
    assert "Traceback" not in result.stderr, result.stderr
    if after_progress:
        assert len(lines) == 2 and re.fullmatch(r"\w+: \d+/\d+ in [\d.]+ s", lines[0]), lines
        lines = lines[1:]
    assert result.returncode == 2, (result.returncode, result.stderr)
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    return lines[0]


def assert_succeeded(result):
    """Exit 0 and no traceback."""
    assert result.returncode == 0 and "Traceback" not in result.stderr, result.stderr


def refused(*argv, fragments=(), **options):
    """:func:`mocap` then :func:`assert_refused` -> the error line."""
    return assert_refused(mocap(*argv, **options), *fragments)


@contextlib.contextmanager
def kept(*paths):
    """Assert that the files ``paths`` hold the same bytes after the block as before it and
    that no temporary file of a safe write was left beside them."""
    before = {Path(p): Path(p).read_bytes() for p in paths}
    yield
    for path, content in before.items():
        assert path.read_bytes() == content, f"{path} changed"
        assert not list(path.parent.glob(f"{path.name}.*.part")), f"partial file beside {path}"


def bvh_text(joints=(("Hips", None),), frames=None, frame_time="0.0083333",
             channels=None):
    """A small BVH: ``joints`` ``(name, parent name)`` (parents first), 6 channels on the root
    and 3 on the others, OFFSET 0 1 0; ``frames``: rows of numbers (default two zero frames)."""
    names = [name for name, _ in joints]
    children = {name: [] for name in names}
    for name, parent in joints[1:]:
        children[parent].append(name)
    widths = [6] + [3] * (len(names) - 1)
    lines = ["HIERARCHY"]
    stack = [(names[0], 0, False)]
    while stack:
        name, depth, closing = stack.pop()
        pad = "  " * depth
        if closing:
            lines.append(pad + "}")
            continue
        root = name == names[0]
        lines += [f"{pad}{'ROOT' if root else 'JOINT'} {name}", pad + "{",
                  f"{pad}  OFFSET 0 1 0",
                  f"{pad}  CHANNELS " + (channels or (
                      "6 Xposition Yposition Zposition Zrotation Yrotation Xrotation" if root
                      else "3 Zrotation Yrotation Xrotation"))]
        if not children[name]:
            lines += [f"{pad}  End Site", pad + "  {", f"{pad}    OFFSET 0 1 0", pad + "  }"]
        stack.append((name, depth, True))
        stack.extend((child, depth + 1, False) for child in reversed(children[name]))
    if frames is None:
        frames = [[0.0] * sum(widths)] * 2
    lines += ["MOTION", f"Frames: {len(frames)}", f"Frame Time: {frame_time}"]
    lines += [" ".join(str(v) for v in row) for row in frames]
    return "\n".join(lines) + "\n"


def chain(n):
    """Joints of a chain ``n`` deep: ``J0`` the root, ``J<k>`` the child of ``J<k-1>``."""
    return tuple((f"J{k}", f"J{k - 1}" if k else None) for k in range(n))


def make_small_files(folder):
    """Real small inputs written to ``folder``: ``database`` (one take, 09_03), ``knn`` and ``mean`` model
    files trained on it, ``csv`` (the simulated sensors of 09_02), ``bvh`` (09_02 as plain
    BVH), ``layout`` (the default layout's JSON)."""
    import lzma

    from mocap_core import build_database, read_take
    from mocap_core.modelfile import save_model
    from mocap_core.sensorfile import write_sensor_csv
    from mocap_core import SensorLayout, simulate_readings
    from mocap_core.training.fit import fit_package

    paths = {name: folder / file for name, file in (
        ("database", "train.npz"), ("knn", "knn.npz"), ("mean", "mean.npz"),
        ("csv", "sensors.csv"), ("bvh", "09_02.bvh"), ("layout", "layout.json"))}
    database = build_database([TRAIN_TAKE], progress=False)
    database.save(paths["database"])
    save_model(paths["knn"], fit_package("knn", database, paths["database"]))
    save_model(paths["mean"], fit_package("mean", database, paths["database"]))
    paths["bvh"].write_bytes(lzma.decompress(TEST_TAKE.read_bytes()))
    layout = SensorLayout.default()
    layout.save(paths["layout"])
    motion, _ = read_take(paths["bvh"])
    frames = simulate_readings(motion, layout, seed=5)
    write_sensor_csv(paths["csv"], np.arange(len(frames)) / 60.0, frames, layout.names)
    return paths


def npz_arrays(path):
    """Every member of the npz file ``path`` -> ``{name: ndarray}`` (to craft variants)."""
    with np.load(path, allow_pickle=False) as npz:
        return {name: npz[name] for name in npz.files}


def write_npz(path, arrays, meta=None):
    """Write ``arrays`` as an npz to ``path``; ``meta``: a dict to store as the JSON ``meta``
    member instead of the one in ``arrays``."""
    arrays = dict(arrays)
    if meta is not None:
        arrays["meta"] = np.array(json.dumps(meta))
    np.savez(path, **arrays)
    return path


def meta_of(arrays):
    """The decoded JSON ``meta`` of npz ``arrays``."""
    return json.loads(str(arrays["meta"]))


def add_zip_member(path, name, data, compress=False):
    """Append the raw member ``name`` (``bytes``) to the zip archive ``path``."""
    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with zipfile.ZipFile(path, "a", compression=method) as archive:
        archive.writestr(name, data)


def npy_header(shape, dtype="<f4"):
    """The bytes of an .npy version 1.0 magic and header declaring ``shape`` and ``dtype``."""
    import io

    buffer = io.BytesIO()
    np.lib.format.write_array_header_1_0(buffer, {"descr": dtype, "fortran_order": False,
                                                  "shape": tuple(shape)})
    return buffer.getvalue()
