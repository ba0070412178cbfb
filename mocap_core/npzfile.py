"""Our ``.npz`` file kinds (database, model file): the shared header and skeleton arrays, and
checked reading that never unpickles and names the file and the field in every error.

Every reader takes ``error`` (the :class:`~mocap_core.errors.MocapError` subclass to raise) and
``noun`` (what the file should be, e.g. ``"database file"``), so each file kind keeps its own
exception type and wording.
"""

import json

import numpy as np

from .skeleton import Skeleton

#: The first bytes of a zip archive (``np.load`` reads such a file as an npz).
_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")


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


def read_npz(path, error, noun):
    """Every array of the npz file ``path`` -> ``{name: ndarray}`` (pickles refused, every
    member read, so a damaged member is reported here)."""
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
        npz = np.load(path, allow_pickle=False)
    except Exception as exc:  # zipfile.BadZipFile, EOFError, OSError, ValueError: damaged
        raise error(f"{path}: damaged or truncated {noun} ({exc})") from exc
    with npz:
        return {key: _member(path, npz, key, error, noun) for key in npz.files}


def _member(path, npz, key, error, noun):
    """``npz[key]``; ``error`` naming the field if it holds a pickle or cannot be read."""
    try:
        return npz[key]
    except ValueError as exc:
        if "pickle" in str(exc):
            raise error(f"{path}: field '{key}' holds Python objects (pickles are refused)") \
                from exc
        raise error(f"{path}: damaged {noun}: field '{key}' cannot be read ({exc})") from exc
    except Exception as exc:  # zipfile.BadZipFile, zlib.error, EOFError, OSError
        raise error(f"{path}: damaged {noun}: field '{key}' cannot be read ({exc})") from exc


def read_header(path, arrays, error, noun, fmt, version):
    """Check ``format == fmt`` and ``1 <= version <=`` the given ``version`` and decode the
    JSON ``meta`` -> dict."""
    found = arrays.get("format")
    if found is None or found.shape != () or found.dtype.kind != "U" or str(found) != fmt:
        raise error(f"{path}: not a {noun} (field 'format' is not '{fmt}')")
    found = arrays.get("version")
    if found is None or found.shape != () or found.dtype.kind not in "iu" or int(found) < 1:
        raise error(f"{path}: field 'version' missing or not a positive integer")
    if int(found) > version:
        raise error(f"{path}: field 'version': {noun} version {int(found)} is newer than this "
                    f"program reads ({version}); update the program")
    raw = arrays.get("meta")
    if raw is None or raw.shape != () or raw.dtype.kind != "U":
        raise error(f"{path}: damaged {noun}: field 'meta' missing or not a JSON string")
    try:
        meta = json.loads(str(raw))
    except json.JSONDecodeError as exc:
        raise error(f"{path}: damaged {noun}: field 'meta' is not JSON ({exc})") from exc
    if not isinstance(meta, dict):
        raise error(f"{path}: damaged {noun}: field 'meta' is not a JSON object")
    return meta


def read_array(path, arrays, key, kinds, shape, error, noun):
    """``arrays[key]`` checked for presence, dtype kind (``"f"``, ``"iu"``), shape (``None``
    entries match any length) and, for floats, finite values."""
    if key not in arrays:
        raise error(f"{path}: damaged {noun}: field '{key}' missing")
    value = arrays[key]
    if value.dtype.kind not in kinds or value.ndim != len(shape) or any(
            want is not None and have != want for have, want in zip(value.shape, shape)):
        want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
        raise error(f"{path}: damaged {noun}: field '{key}' has shape {value.shape} dtype "
                    f"{value.dtype}, expected {want} of kind {kinds!r}")
    if value.dtype.kind == "f" and not np.all(np.isfinite(value)):
        raise error(f"{path}: damaged {noun}: field '{key}' has non-finite values")
    return value


def read_skeleton(path, arrays, names, error, noun, prefix=""):
    """The :class:`~mocap_core.skeleton.Skeleton` of joints ``names`` from the arrays written
    by :func:`skeleton_arrays` with ``prefix``."""
    n_joints = len(names)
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
