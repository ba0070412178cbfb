"""The errors a user can cause, and how each becomes one line.

One exception type per concern, all subclasses of :class:`MocapError`, carrying the file and the
line or field in their message. The policy of the command line, the product scripts and the
training child (:func:`guarded`): a :class:`MocapError` or an :class:`OSError` (``<file>:
<reason>``) is a user error, written as one line ``error: <message>`` on stderr with exit status
:data:`USER_ERROR_STATUS` and no traceback; Ctrl+C is exit status :data:`INTERRUPTED_STATUS`;
anything else is a bug and keeps its traceback.
"""

import sys

from .terminal import printable

#: The start of every one-line error.
ERROR_PREFIX = "error: "
#: Exit status of a user error (bad input, a bad argument).
USER_ERROR_STATUS = 2
#: Exit status of a run stopped by Ctrl+C (or by the program that started it).
INTERRUPTED_STATUS = 130


class MocapError(Exception):
    """Base of every error the command line reports as one line (no traceback)."""


class BVHError(MocapError):
    """A BVH file that cannot be read: the message names the file and line."""


class SensorFileError(MocapError):
    """A sensor CSV or layout file that cannot be read: names the file and line or field."""


class DatabaseError(MocapError):
    """A database file that is damaged, not ours, or inconsistent."""


class ModelFileError(MocapError):
    """A model file that is damaged, not ours, of a newer version, or does not fit the input."""


class DeviceError(MocapError):
    """A sensor device or capture that cannot be opened, decoded or used."""


class CalibrationError(MocapError):
    """A calibration recording that cannot be used, or a sensor mounts file that cannot be read."""


def os_error_message(error):
    """``<file>: <reason>`` of an OSError (the reason alone if it names no file)."""
    reason = error.strerror or str(error)
    return reason if error.filename is None else f"{error.filename}: {reason}"


def user_error_message(error):
    """The one-line message of a user error (a :class:`MocapError` or an :class:`OSError`), or
    None for any other exception (a bug)."""
    if isinstance(error, MocapError):
        return str(error)
    if isinstance(error, OSError):
        return os_error_message(error)
    return None


def guarded(function, *args):
    """Run ``function(*args)`` as a command does: a user error (:func:`user_error_message`)
    becomes the one line ``error: <message>`` on stderr and exit status
    :data:`USER_ERROR_STATUS`, Ctrl+C exit status :data:`INTERRUPTED_STATUS`; otherwise the exit
    status is its return value (None: 0)."""
    try:
        status = function(*args)
    except (MocapError, OSError) as error:
        print(ERROR_PREFIX + printable(user_error_message(error)), file=sys.stderr)
        return USER_ERROR_STATUS
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return INTERRUPTED_STATUS
    return 0 if status is None else int(status)
