"""Our ``.npz`` file kinds (database, model file): the shared header and skeleton arrays, and
checked reading that never unpickles and names the file and the field in every error.

Every reader takes ``error`` (the :class:`~mocap_core.errors.MocapError` subclass to raise) and
``noun`` (what the file should be, e.g. ``"database file"``), so each file kind keeps its own
exception type and wording. Members are read only when needed and only after their .npy header
was checked (:class:`NpzArchive`), so no size the file claims is allocated unchecked.
"""

import json
import zipfile
import zlib
from collections.abc import Mapping

import numpy as np

from . import limits
from .bvh import joint_name_problem
from .fileio import LongInteger, bounded_int, not_a_regular_file, replacing
from .skeleton import Skeleton

#: The first bytes of a zip archive (``np.load`` reads such a file as an npz).
_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")
#: What reading a damaged zip archive raises (RuntimeError: an encrypted member;
#: NotImplementedError: an unknown compression method).
_ZIP_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, OSError, zlib.error,
               RuntimeError, NotImplementedError)
#: Largest 0-d string member read for the header (``meta`` is JSON text): 64 MiB.
_MAX_SCALAR_BYTES = 2 ** 26


def header_arrays(fmt, version, meta):
    """The ``format`` (0-d str), ``version`` (0-d int64) and ``meta`` (0-d JSON str) arrays."""
    return {"format": np.array(fmt), "version": np.array(version, dtype=np.int64),
            "meta": np.array(json.dumps(meta))}


def skeleton_arrays(skeleton, prefix=""):
    """``parents (J,) int32``, ``offsets (J, 3) float64 m``, ``end_site_joints (E,) int32`` and
    ``end_site_offsets (E, 3) float64 m`` of ``skeleton``, keyed ``prefix + name``."""
    end_joints = sorted(int(j) for j in skeleton.end_sites)
    arrays = {
        "parents": np.asarray(skeleton.parents, dtype=np.int32),
        "offsets": np.asarray(skeleton.offsets, dtype=np.float64),
        "end_site_joints": np.asarray(end_joints, dtype=np.int32),
        "end_site_offsets": np.asarray([skeleton.end_sites[j] for j in end_joints],
                                       dtype=np.float64).reshape(len(end_joints), 3),
    }
    return {prefix + name: value for name, value in arrays.items()}


def write_npz(path, arrays, compressed=False):
    """Write ``arrays`` (``{name: array}``) to ``path`` as an npz that ``np.load`` reads (one
    .npy member per array, deflated if ``compressed``; pickles refused), through
    ``fileio.replacing``: a failed write (a full disk) leaves an existing file as it was and
    nothing half-closed behind."""
    method = zipfile.ZIP_DEFLATED if compressed else zipfile.ZIP_STORED
    with replacing(path) as partial, \
            zipfile.ZipFile(partial, "w", compression=method, allowZip64=True) as archive:
        for name, value in arrays.items():
            with archive.open(f"{name}.npy", "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)


def read_npz(path, error, noun):
    """The npz file ``path`` as an :class:`NpzArchive`: its zip directory and every member's
    .npy header are read and checked now, the arrays only when asked for."""
    return NpzArchive(path, error, noun)


class NpzArchive(Mapping):
    """The array members of an npz file, ``{name: ndarray}``, each read on first access.

    Opening reads only the zip directory and each member's .npy header, and refuses (``error``
    naming the file and the field) a file that is not a zip archive, more than
    ``limits.MAX_NPZ_MEMBERS`` members, a member that is not an .npy array, one that holds
    Python objects (pickles are never read), one whose header declares more data than the member
    holds, and one larger than ``limits.MAX_ARRAY_BYTES``. So an array is never allocated from
    a size the file merely claims, and a member nobody asks for costs nothing.
    :meth:`declared` gives a member's ``(shape, dtype)`` without reading it. The file stays open
    from the first member read until :meth:`close` (or the end of a ``with`` block, or the
    archive's deletion).
    """

    def __init__(self, path, error, noun):
        self.path, self._error, self._noun = path, error, noun
        self._values = {}
        self._zip = None  # open while members are read: see close()
        problem = not_a_regular_file(path)
        if problem:
            raise error(f"{path}: cannot read: {problem}")
        try:
            with open(path, "rb") as stream:
                magic = stream.read(4)
        except FileNotFoundError as exc:
            raise error(f"{path}: no such file") from exc
        except OSError as exc:
            raise error(f"{path}: cannot read ({exc.strerror or exc})") from exc
        if magic not in _ZIP_MAGIC:
            raise error(f"{path}: not a {noun} (not an .npz archive)")
        try:
            with zipfile.ZipFile(path) as archive:
                self._headers = self._read_headers(archive)
        except _ZIP_ERRORS as exc:
            raise error(f"{path}: damaged or truncated {noun} ({exc})") from exc

    def _fail(self, key, message):
        raise self._error(f"{self.path}: damaged {self._noun}: field '{key}' {message}")

    def _read_headers(self, archive):
        """``{name: (member, shape, dtype)}`` of every member, checked (see the class doc)."""
        members = archive.infolist()
        if len(members) > limits.MAX_NPZ_MEMBERS:
            raise self._error(f"{self.path}: damaged {self._noun}: {len(members)} members, "
                              f"more than {limits.MAX_NPZ_MEMBERS}")
        headers = {}
        for member in members:
            key = member.filename[:-len(".npy")]
            if not member.filename.endswith(".npy"):
                self._fail(member.filename, "is not an .npy array")
            if key in headers:
                self._fail(key, "appears twice")
            with archive.open(member) as stream:
                shape, dtype, header_bytes = self._npy_header(key, stream)
            if any(n < 0 for n in shape):
                self._fail(key, f"declares the impossible shape {shape}")
            size = int(np.prod(shape, dtype=object)) * dtype.itemsize
            if size > limits.MAX_ARRAY_BYTES:
                self._fail(key, f"declares {size / 2 ** 30:.3g} GiB (shape {shape}), more than "
                                f"the {limits.MAX_ARRAY_BYTES / 2 ** 30:g} GiB this program "
                                "reads")
            if member.file_size != header_bytes + size:
                self._fail(key, f"declares shape {shape} of {dtype} ({size} bytes) but holds "
                                f"{member.file_size - header_bytes} bytes")
            headers[key] = (member, shape, dtype)
        return headers

    def _npy_header(self, key, stream):
        """``(shape, dtype, header length in bytes)`` of the .npy member ``key``."""
        try:
            version = np.lib.format.read_magic(stream)
            read = {(1, 0): np.lib.format.read_array_header_1_0,
                    (2, 0): np.lib.format.read_array_header_2_0}.get(version)
            if read is None:
                self._fail(key, f"is an .npy array of unsupported version {version}")
            shape, _fortran, dtype = read(stream)
        except ValueError as exc:
            self._fail(key, f"is not an .npy array ({exc})")
        if dtype.hasobject:
            raise self._error(f"{self.path}: field '{key}' holds Python objects (pickles are "
                              "refused)")
        return tuple(int(n) for n in shape), dtype, stream.tell()

    def declared(self, key):
        """``(shape, dtype)`` of the member ``key`` from its header (nothing is read)."""
        _member, shape, dtype = self._headers[key]
        return shape, dtype

    def __getitem__(self, key):
        if key not in self._values:
            member = self._headers[key][0]
            try:
                if self._zip is None:
                    self._zip = zipfile.ZipFile(self.path)
                with self._zip.open(member) as stream:
                    self._values[key] = np.lib.format.read_array(stream, allow_pickle=False)
            except (*_ZIP_ERRORS, ValueError) as exc:
                self._fail(key, f"cannot be read ({exc})")
        return self._values[key]

    def close(self):
        """Close the file (it is opened again if another member is asked for)."""
        if self._zip is not None:
            self._zip.close()
            self._zip = None

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.close()

    def __iter__(self):
        return iter(self._headers)

    def __len__(self):
        return len(self._headers)

    def __contains__(self, key):
        return key in self._headers


def declared_shape(arrays, key):
    """``(shape, dtype)`` of ``arrays[key]``, from the header when ``arrays`` is an archive."""
    if isinstance(arrays, NpzArchive):
        return arrays.declared(key)
    value = arrays[key]
    return value.shape, value.dtype


def read_header(path, arrays, error, noun, fmt, version):
    """Check ``format == fmt`` and ``1 <= version <=`` the given ``version`` and decode the
    JSON ``meta`` -> dict."""
    found = _scalar(arrays, "format", "U")
    if found is None or str(found) != fmt:
        raise error(f"{path}: not a {noun} (field 'format' is not '{fmt}')")
    found = _scalar(arrays, "version", "iu")
    if found is None or int(found) < 1:
        raise error(f"{path}: field 'version' missing or not a positive integer")
    if int(found) > version:
        raise error(f"{path}: field 'version': {noun} version {int(found)} is newer than this "
                    f"program reads ({version}); update the program")
    raw = _scalar(arrays, "meta", "U")
    if raw is None:
        raise error(f"{path}: damaged {noun}: field 'meta' missing or not a JSON string")
    try:
        meta = json.loads(str(raw), parse_int=bounded_int)
    except json.JSONDecodeError as exc:
        raise error(f"{path}: damaged {noun}: field 'meta' is not JSON ({exc})") from exc
    except RecursionError:
        raise error(f"{path}: damaged {noun}: field 'meta' is not JSON (nested too "
                    "deeply)") from None
    except LongInteger as exc:
        raise error(f"{path}: damaged {noun}: field 'meta' holds {exc}") from None
    if not isinstance(meta, dict):
        raise error(f"{path}: damaged {noun}: field 'meta' is not a JSON object")
    return meta


def _scalar(arrays, key, kinds):
    """The 0-d member ``key`` of dtype kind in ``kinds``, or None if it is missing or not that
    (checked on the header before it is read)."""
    if key not in arrays:
        return None
    shape, dtype = declared_shape(arrays, key)
    if shape != () or dtype.kind not in kinds or dtype.itemsize > _MAX_SCALAR_BYTES:
        return None
    return arrays[key]


def read_array(path, arrays, key, kinds, shape, error, noun):
    """``arrays[key]`` checked for presence, dtype kind (``"f"``, ``"iu"``), shape (``None``
    entries match any length) -- on the header, before it is read -- and, for floats, finite
    values."""
    if key not in arrays:
        raise error(f"{path}: damaged {noun}: field '{key}' missing")
    found, dtype = declared_shape(arrays, key)
    if dtype.kind not in kinds or len(found) != len(shape) or any(
            want is not None and have != want for have, want in zip(found, shape)):
        want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
        raise error(f"{path}: damaged {noun}: field '{key}' has shape {found} dtype "
                    f"{dtype}, expected {want} of kind {kinds!r}")
    value = arrays[key]
    if value.dtype.kind == "f" and not np.all(np.isfinite(value)):
        raise error(f"{path}: damaged {noun}: field '{key}' has non-finite values")
    return value


def read_skeleton(path, arrays, names, error, noun, prefix=""):
    """The :class:`~mocap_core.skeleton.Skeleton` of joints ``names`` from the arrays written
    by :func:`skeleton_arrays` with ``prefix``."""
    n_joints = len(names)
    if n_joints > limits.MAX_JOINTS:
        raise error(f"{path}: damaged {noun}: {n_joints} joints, more than {limits.MAX_JOINTS}")
    for name in names:
        problem = joint_name_problem(name)
        if problem:
            raise error(f"{path}: damaged {noun}: joint name {name!r}: {problem}")
    parents = read_array(path, arrays, prefix + "parents", "iu", (n_joints,), error, noun)
    offsets = read_array(path, arrays, prefix + "offsets", "f", (n_joints, 3), error, noun)
    end_joints = read_array(path, arrays, prefix + "end_site_joints", "iu", (None,), error, noun)
    end_offsets = read_array(path, arrays, prefix + "end_site_offsets", "f",
                             (len(end_joints), 3), error, noun)
    if np.any((end_joints < 0) | (end_joints >= n_joints)):
        raise error(f"{path}: damaged {noun}: field '{prefix}end_site_joints' out of range")
    try:
        return Skeleton(list(names), parents, offsets,
                        {int(j): end_offsets[k] for k, j in enumerate(end_joints)})
    except ValueError as exc:
        raise error(f"{path}: damaged {noun}: field '{prefix}parents' is not a valid "
                    f"hierarchy ({exc})") from exc
