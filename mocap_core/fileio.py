"""Small file helpers: safe writes (a file is written beside its target, synced and renamed over
it when complete), and reads of text and JSON files whose errors name the file and the line."""

import contextlib
import json
import os
import secrets
import shutil
import stat

from . import limits
from .jsonfields import shown

#: Suffix of the temporary file :func:`replacing` writes beside its target.
PARTIAL_SUFFIX = ".part"


@contextlib.contextmanager
def replacing(path):
    """Yield the path of a new temporary file beside ``path`` to write; when the block ends
    without error, sync it to the disk and rename it over ``path`` (atomic), then sync the
    folder. On any error or interruption (a full disk, Ctrl+C) the temporary file is removed and
    an existing ``path`` is left as it was.

    The temporary file, ``<name>.<random>.part`` in the same folder, is created empty with the
    usual permissions (those of an existing ``path``). An :class:`OSError` of writing, syncing or
    renaming is raised again naming ``path`` (``strerror`` ``"cannot write: <reason>"``).
    """
    target = os.fspath(path)
    partial = None
    try:
        while partial is None:  # named before it exists: an interruption removes it too
            partial = _partial_name(target)
            try:
                os.close(os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            except FileExistsError:
                partial = None  # another file's name: draw again
        if os.path.isfile(target):
            shutil.copymode(target, partial)
        yield partial
        _sync(partial)
        os.replace(partial, target)
        partial = None
        _sync_folder(target)
    except OSError as error:
        if error.filename not in (None, partial, target):
            raise  # an error of another file, e.g. one read while writing
        raise _naming(error, target) from None
    finally:
        if partial is not None:
            with contextlib.suppress(OSError):
                os.remove(partial)


def _partial_name(target):
    """A new name ``<name>.<random>.part`` beside ``target``."""
    folder, name = os.path.split(target)
    return os.path.join(folder, f"{name}.{secrets.token_hex(4)}{PARTIAL_SUFFIX}")


def _sync(path):
    """Flush the file ``path`` to the disk."""
    descriptor = os.open(path, os.O_RDWR)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)


def _sync_folder(target):
    """Flush the folder entry of ``target`` (where the platform can; Windows cannot open one)."""
    if os.name != "posix":
        return
    descriptor = os.open(os.path.dirname(target) or ".", os.O_RDONLY)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)


def _naming(error, target):
    """``error`` as an OSError of the same type naming ``target``: ``cannot write: <reason>``."""
    reason = error.strerror or str(error)
    if not reason.startswith("cannot write"):
        reason = f"cannot write: {reason}"
    return type(error)(error.errno, reason, target)


def write_text(path, text):
    """Write ``text`` to ``path`` as UTF-8 through :func:`replacing`."""
    with replacing(path) as partial, open(partial, "w", encoding="utf-8") as handle:
        handle.write(text)


def read_text(path, error, what, max_bytes=limits.MAX_JSON_BYTES):
    """The UTF-8 text of the file ``path`` (a JSON file: a layout, mounts, a bone map), at most
    ``max_bytes`` bytes.

    ``error``: the exception class raised, ``"<path>: cannot read <what>: <reason>"``, when the
    file cannot be opened, is not a regular file (a folder, a device such as /dev/zero, a pipe
    that would block), is larger or is not UTF-8.
    """
    problem = not_a_regular_file(path)
    if problem:
        raise error(f"{path}: cannot read {what}: {problem}")
    try:
        with open(path, encoding="utf-8") as handle:
            text = handle.read(max_bytes + 1)
    except (OSError, UnicodeDecodeError) as exc:
        reason = getattr(exc, "strerror", None) or exc
        raise error(f"{path}: cannot read {what}: {reason}") from None
    if len(text) > max_bytes:
        raise error(f"{path}: cannot read {what}: more than {max_bytes // 2 ** 20} MiB")
    return text


def not_a_regular_file(path):
    """Why ``path`` is not a regular file to read (``"is a folder"``, ``"is a device or a pipe,
    not a file"``), or None if it is one (or does not exist: opening it says so)."""
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):
        return None
    if stat.S_ISDIR(mode):
        return "is a folder, not a file"
    if not stat.S_ISREG(mode):
        return "is a device, a pipe or a socket, not a file"
    return None


def parse_json(text, source, error):
    """``json.loads(text)``; ``error`` ``"<source>:<line>: not valid JSON: <why>"`` if it is not,
    ``"<source>: not valid JSON: nested too deeply"`` for nesting beyond Python's recursion
    limit, ``"<source>: not valid JSON: an integer of <n> digits ..."`` for an integer longer
    than ``limits.MAX_INTEGER_DIGITS`` (so every number of the document converts to a float;
    see :mod:`~mocap_core.jsonfields` for the checks of its values)."""
    try:
        return json.loads(text, parse_int=bounded_int)
    except json.JSONDecodeError as exc:
        raise error(f"{source}:{exc.lineno}: not valid JSON: {exc.msg}") from None
    except RecursionError:
        raise error(f"{source}: not valid JSON: nested too deeply") from None
    except LongInteger as exc:
        raise error(f"{source}: not valid JSON: {exc}") from None


class LongInteger(ValueError):
    """An integer of a JSON text longer than ``limits.MAX_INTEGER_DIGITS``."""


def bounded_int(digits):
    """``int(digits)`` for ``json.loads(parse_int=...)``: LongInteger for an integer too long to
    be a count or a seed (more than ``limits.MAX_INTEGER_DIGITS`` digits)."""
    if len(digits.lstrip("-")) > limits.MAX_INTEGER_DIGITS:
        raise LongInteger(f"an integer of {len(digits.lstrip('-'))} digits (at most "
                           f"{limits.MAX_INTEGER_DIGITS})")
    return int(digits)


def check_format(document, source, error, what, fmt, version):
    """Check that the parsed JSON ``document`` is an object with ``"format": fmt`` and an integer
    ``"version"`` of 1 to ``version``; ``error`` naming ``source`` and the field otherwise."""
    if not isinstance(document, dict) or document.get("format") != fmt:
        raise error(f"{source}: not a {what} (field 'format' must be {fmt!r})")
    found = document.get("version")
    if not isinstance(found, int) or isinstance(found, bool) or not 1 <= found <= version:
        raise error(f"{source}: field 'version': unsupported version {shown(found)} (this "
                    f"program reads up to {version})")
