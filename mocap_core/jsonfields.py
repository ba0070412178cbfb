"""Checked values of parsed JSON documents: the one place a number, a name or a rotation read
from a file (layouts, mounts, sensor assignments, the metadata of databases and model files,
training jobs) is checked before it is used.

Every checker takes the parsed ``value``, the ``field`` it came from as the message should name
it (``"m.json: field 'sensors[0].rotation'"``) and the ``error`` class to raise, and returns the
value converted (a float, an int, a tuple, a str); a bad value raises ``error("<field> <why>")``,
one line (``field`` ends as the file's messages do: ``"...field 'offset':"`` or
``"...'offset'"``). :func:`~mocap_core.fileio.parse_json` already refuses integers too long to
convert (``limits.MAX_INTEGER_DIGITS``), so every number here converts to a float without
overflowing. Numpy is needed by :func:`rotation` only.
"""

import math

from .limits import MAX_NAME_CHARS


def is_number(value):
    """True for a JSON number (int or float, not bool) that is finite."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    return isinstance(value, int) or math.isfinite(value)


def shown(value, limit=40):
    """``value`` as a short one-line text for a message: long texts cut, long integers told by
    their number of digits."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10 ** limit:
        return f"an integer of about {int(abs(value).bit_length() * math.log10(2)) + 1} digits"
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def number(value, field, error, low=-math.inf, high=math.inf, unit=""):
    """``value`` as a float: a finite JSON number within ``[low, high]`` (``unit`` for the
    message)."""
    if not is_number(value):
        raise error(f"{field} must be a finite number (got {shown(value)})")
    if not low <= value <= high:
        raise error(f"{field} must be {_range(low, high, unit)} (got {shown(value)})")
    return float(value)


def integer(value, field, error, low=None, high=None):
    """``value`` as an int: a JSON integer (not a bool, not 1.0) within ``[low, high]`` (None:
    unbounded)."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise error(f"{field} must be an integer (got {shown(value)})")
    if (low is not None and value < low) or (high is not None and value > high):
        low = -math.inf if low is None else low
        high = math.inf if high is None else high
        raise error(f"{field} must be an integer {_range(low, high)} (got {shown(value)})")
    return value


def numbers(value, size, field, error, low=-math.inf, high=math.inf, unit=""):
    """``value`` as a tuple of ``size`` floats: a JSON list of finite numbers within
    ``[low, high]``."""
    if not isinstance(value, list) or len(value) != size or not all(map(is_number, value)):
        raise error(f"{field} missing or not a list of {size} finite numbers (got "
                    f"{shown(value)})")
    for item in value:
        if not low <= item <= high:
            raise error(f"{field} numbers must be {_range(low, high, unit)} (got "
                        f"{shown(item)})")
    return tuple(float(item) for item in value)


def rotation(value, field, error):
    """``value`` as a unit quaternion, a tuple of 4 floats wxyz: a JSON list of 4 finite
    numbers, not all 0, scaled to unit length (huge or tiny components, ``[1e308, ...]`` or
    ``[5e-324, 0, 0, 0]``, are scaled first: see :func:`~mocap_core.quat.as_unit`)."""
    if not isinstance(value, list) or len(value) != 4 or not all(map(is_number, value)):
        raise error(f"{field} must be 4 finite numbers wxyz, not all 0 (got {shown(value)})")
    if not any(value):
        raise error(f"{field} is a zero quaternion, not a rotation")
    from . import quat  # numpy: only for rotations (this module imports without it)

    return tuple(quat.as_unit([float(v) for v in value]).tolist())


def name(value, field, error, max_chars=MAX_NAME_CHARS, printable=True):
    """``value`` as a name: a non-empty JSON string of at most ``max_chars`` characters,
    printable ones (no line breaks, tabs or escapes) unless ``printable`` is False (the caller
    checks them its own way)."""
    if not isinstance(value, str) or not value:
        raise error(f"{field} must be a non-empty string (got {shown(value)})")
    if len(value) > max_chars:
        raise error(f"{field} has {len(value)} characters, more than the {max_chars} a name "
                    "may have")
    if printable and not value.isprintable():
        raise error(f"{field} has non-printable characters (line breaks, tabs, escapes): "
                    f"{shown(value)}")
    return value


def _range(low, high, unit=""):
    """``"0 to 180 deg"``, ``"within +-10 m"``, ``">= 0"``, ``"<= 10"``."""
    unit = f" {unit}" if unit else ""
    if low == -high:
        return f"within +-{_bound(high)}{unit}"
    if low == -math.inf:
        return f"<= {_bound(high)}{unit}"
    if high == math.inf:
        return f">= {_bound(low)}{unit}"
    return f"{_bound(low)} to {_bound(high)}{unit}"


def _bound(value):
    """A bound as written: integers in full, other numbers with :g."""
    return str(value) if isinstance(value, int) else f"{value:g}"
