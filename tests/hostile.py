"""The harness of the hostile-input tests (``test_hostile_*.py``) and of every test that runs a
command line and checks the promise for bad input: exit status 2, exactly one line on stderr
starting ``error:``, no traceback, and no file lost.

:func:`mocap` runs ``python -m mocap_core ARGV`` **in this process**, through the command line's
entry point (:func:`mocap_core.cli.main`), as a fresh interpreter would: stdout and stderr
captured (UTF-8, stderr with ``backslashreplace``, newlines as a text-mode pipe reads them), an
empty stdin, a fresh interpreter's warning filters (a warning is a line on stderr) and numpy
error state, ``SystemExit`` turned into the exit status, any other exception into a traceback
on stderr and status 1, the signal handlers, working folder and environment put back after.
Under a memory limit, a file-size limit or as a root that obeys file permissions, the limit is
applied to the command alone:

- ``memory_mib``: an address-space limit (``RLIMIT_AS``) for the command, in process: the
  space the command may add is what a fresh interpreter has left under ``memory_mib`` MiB once
  it has imported the command line (measured once per session);
- ``obey_permissions``: as root, the command runs without the capabilities that bypass file
  permissions (CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH), dropped from the calling thread's
  effective set and given back after, so a mode-000 file or a read-only folder is one for the
  command too;
- ``file_size`` (RLIMIT_FSIZE, a full disk) and ``fresh=True`` run a real child process
  (``python -m mocap_core``): a file-size limit applies to every file the process writes, so
  it cannot be given to one call; ``fresh`` is for the cases that are about the process
  itself (its exit status as the shell sees it, signals, an interpreter's start).

Usage::

    from hostile import assert_refused, assert_succeeded, mocap, refused

    refused("synthesize", model, bad_csv, "-o", out, fragments=("bad.csv:3", "not finite"))
    result = mocap("info", database, memory_mib=MEMORY_LIMIT_MIB)
    assert_succeeded(result)
    assert "frames:" in result.stdout
"""

import contextlib
import dataclasses
import io
import json
import logging
import os
import re
import signal
import subprocess
import sys
import traceback
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

try:
    import resource
except ImportError:  # Windows: no resource limits
    resource = None

from mocap_core import cli
from mocap_core.data import CMU_DIR

#: A short real take (run, 129 frames at 120 Hz) and another one for held-out tests.
TRAIN_TAKE = CMU_DIR / "09_03.bvh.xz"
TEST_TAKE = CMU_DIR / "09_02.bvh.xz"

#: Address-space limit of the memory cases, MiB, for a fresh interpreter running the command:
#: the commands' own needs on these small files fit in it (every memory case also runs a
#: command that succeeds under it), the sizes the hostile files ask for (2.7 GiB and more) do
#: not.
MEMORY_LIMIT_MIB = 1024

#: Linux capabilities that let root ignore file permissions (CAP_DAC_OVERRIDE,
#: CAP_DAC_READ_SEARCH) and ``prctl``'s PR_CAPBSET_DROP: dropped from the bounding set before
#: a child interpreter starts, or from the calling thread's effective set in process.
_PERMISSION_CAPABILITIES = (1, 2)
_PR_CAPBSET_DROP = 24
_LINUX_CAPABILITY_VERSION_3 = 0x20080522
#: ``prctl``'s securebits: with SECBIT_NO_SETUID_FIXUP, ``access()`` checks a root process
#: with its effective capabilities (the dropped ones) instead of its permitted ones.
_PR_GET_SECUREBITS, _PR_SET_SECUREBITS, _SECBIT_NO_SETUID_FIXUP = 27, 28, 1 << 2

#: The interpreter's warning filters at start (CPython's defaults, release build).
_FRESH_WARNING_FILTERS = (DeprecationWarning, PendingDeprecationWarning, ImportWarning,
                          ResourceWarning)


@dataclasses.dataclass
class Result:
    """What a command did: ``args`` (the argv), ``returncode``, ``stdout``, ``stderr`` (text),
    as :class:`subprocess.CompletedProcess` has them."""

    args: list
    returncode: int
    stdout: str
    stderr: str


def mocap(*argv, memory_mib=None, file_size=None, obey_permissions=False, fresh=False,
          timeout=300):
    """Run the command line ``mocap_core *argv`` -> :class:`Result`: in this process (see the
    module's docstring), or in a fresh interpreter with ``file_size`` or ``fresh``.

    ``memory_mib``: the address-space limit, MiB, of a fresh interpreter running the command;
    ``file_size``: RLIMIT_FSIZE in bytes (a write past it fails like a full disk: Python ignores
    SIGXFSZ, so the write raises OSError); ``obey_permissions``: when running as root, without
    the capabilities that bypass file permissions; ``timeout`` (s): of a child process only.
    """
    argv = [str(arg) for arg in argv]
    if (memory_mib or file_size) and resource is None:
        pytest.skip("resource limits need a POSIX system")
    if fresh or file_size is not None:
        return _in_child(argv, memory_mib, file_size, obey_permissions, timeout)
    with contextlib.ExitStack() as limits:
        if memory_mib is not None:
            limits.enter_context(_address_space_limit(memory_mib))
        if obey_permissions and os.geteuid() == 0:
            limits.enter_context(_without_permission_capabilities())
        return _in_process(argv)


def _in_process(argv):
    """``cli.main(argv)`` as a fresh interpreter runs it -> :class:`Result`."""
    stdout, stderr = _captured_stream("strict"), _captured_stream("backslashreplace")
    with _process_state_kept(), _fresh_interpreter_settings(stderr), \
            contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        sys.stdin = io.StringIO("")
        try:
            status = cli.main(argv)
        except SystemExit as exit_:
            status = _exit_status(exit_.code, stderr)
        except Exception:  # noqa: BLE001  (what the interpreter would print)
            traceback.print_exc(file=stderr)
            status = 1
    return Result(argv, int(status or 0), _text(stdout), _text(stderr))


def _captured_stream(errors):
    """A text stream writing UTF-8 bytes to memory, as a pipe's ``sys.stdout`` does."""
    return io.TextIOWrapper(io.BytesIO(), encoding="utf-8", errors=errors, write_through=True)


def _text(stream):
    """What was written to ``stream``, read back as a text-mode pipe reads it."""
    stream.flush()
    text = stream.buffer.getvalue().decode("utf-8")
    return text.replace("\r\n", "\n").replace("\r", "\n")


def _exit_status(code, stderr):
    """The exit status of ``SystemExit(code)`` (a message is printed to stderr, status 1)."""
    if code is None or isinstance(code, int):
        return code or 0
    print(code, file=stderr)
    return 1


@contextlib.contextmanager
def _process_state_kept():
    """Put back stdin, the SIGINT/SIGTERM handlers, the working folder and the environment."""
    stdin, cwd, environ = sys.stdin, os.getcwd(), dict(os.environ)
    handlers = {number: signal.getsignal(number) for number in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        sys.stdin = stdin
        for number, handler in handlers.items():
            signal.signal(number, handler)
        os.chdir(cwd)
        if dict(os.environ) != environ:
            os.environ.clear()
            os.environ.update(environ)


@contextlib.contextmanager
def _fresh_interpreter_settings(stderr):
    """A fresh interpreter's warning filters (warnings printed to ``stderr``), numpy error
    state and logging (no handler on the root logger: warnings reach stderr)."""
    root = logging.getLogger()
    handlers, level = root.handlers[:], root.level
    with warnings.catch_warnings(), np.errstate(divide="warn", over="warn", under="ignore",
                                                invalid="warn"):
        warnings.resetwarnings()
        for category in _FRESH_WARNING_FILTERS:
            warnings.filterwarnings("ignore", category=category)

        def show(message, category, filename, lineno, file=None, line=None):
            stderr.write(warnings.formatwarning(message, category, filename, lineno, line))

        warnings.showwarning = show
        root.handlers, root.level = [], logging.WARNING
        try:
            yield
        finally:
            root.handlers, root.level = handlers, level


def _address_space_bytes():
    """This process's address space (VmSize), bytes."""
    with open("/proc/self/statm", encoding="ascii") as stream:
        return int(stream.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")


_FRESH_INTERPRETER_BYTES = {}


def _fresh_interpreter_bytes():
    """The address space of a fresh interpreter that has imported the command line, bytes
    (one BLAS thread, as :func:`_in_child` runs it; measured once)."""
    if "bytes" not in _FRESH_INTERPRETER_BYTES:
        probe = ("import os, mocap_core.cli; "
                 "print(int(open('/proc/self/statm').read().split()[0]) * "
                 "os.sysconf('SC_PAGE_SIZE'))")
        result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                                env=_child_environment(), check=True, timeout=120)
        _FRESH_INTERPRETER_BYTES["bytes"] = int(result.stdout)
    return _FRESH_INTERPRETER_BYTES["bytes"]


@contextlib.contextmanager
def _address_space_limit(memory_mib):
    """RLIMIT_AS for the block: the space a fresh interpreter has left under ``memory_mib``
    MiB once it has imported the command line, on top of what this process uses now."""
    headroom = memory_mib * 2 ** 20 - _fresh_interpreter_bytes()
    assert headroom > 0, f"a fresh interpreter needs more than {memory_mib} MiB"
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    resource.setrlimit(resource.RLIMIT_AS, (_address_space_bytes() + headroom, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


@contextlib.contextmanager
def _without_permission_capabilities():
    """The calling thread without CAP_DAC_OVERRIDE and CAP_DAC_READ_SEARCH in its effective
    set for the block, ``access()`` included (they stay permitted, so they are given back
    after)."""
    import ctypes

    class Header(ctypes.Structure):
        _fields_ = [("version", ctypes.c_uint32), ("pid", ctypes.c_int)]

    class Data(ctypes.Structure):
        _fields_ = [("effective", ctypes.c_uint32), ("permitted", ctypes.c_uint32),
                    ("inheritable", ctypes.c_uint32)]

    libc = ctypes.CDLL(None, use_errno=True)
    header, saved = Header(_LINUX_CAPABILITY_VERSION_3, 0), (Data * 2)()
    if libc.capget(ctypes.byref(header), saved) != 0:
        raise OSError(ctypes.get_errno(), "capget failed")
    dropped = (Data * 2)(*(Data(d.effective, d.permitted, d.inheritable) for d in saved))
    for capability in _PERMISSION_CAPABILITIES:
        dropped[capability // 32].effective &= ~(1 << capability % 32)
    securebits = libc.prctl(_PR_GET_SECUREBITS, 0, 0, 0, 0)
    if securebits < 0 or libc.prctl(_PR_SET_SECUREBITS, securebits | _SECBIT_NO_SETUID_FIXUP,
                                    0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_SECUREBITS) failed")
    if libc.capset(ctypes.byref(header), dropped) != 0:
        raise OSError(ctypes.get_errno(), "capset failed")
    try:
        yield
    finally:
        if (libc.capset(ctypes.byref(header), saved) != 0
                or libc.prctl(_PR_SET_SECUREBITS, securebits, 0, 0, 0) != 0):
            raise OSError(ctypes.get_errno(), "cannot give the capabilities back")


def _child_environment():
    """The environment of a child interpreter: one BLAS thread, so the address space needed
    does not depend on the machine's cores."""
    return dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")


def _in_child(argv, memory_mib, file_size, obey_permissions, timeout):
    """``python -m mocap_core argv`` in a fresh interpreter under the limits -> :class:`Result`."""
    def limits():
        if memory_mib is not None:
            resource.setrlimit(resource.RLIMIT_AS, (memory_mib * 2 ** 20,) * 2)
        if file_size is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (file_size,) * 2)
        if obey_permissions and os.geteuid() == 0:
            _drop_permission_capabilities()

    done = subprocess.run([sys.executable, "-m", "mocap_core", *argv], capture_output=True,
                          text=True, timeout=timeout, preexec_fn=limits,
                          env=_child_environment(), stdin=subprocess.DEVNULL)
    return Result(argv, done.returncode, done.stdout, done.stderr)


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
