"""Declared learned arrays of a model file (numpy only): :class:`Array` (dtype, symbolic shape,
value checks), :class:`ArrayError`, :data:`STANDARDIZATION` and :func:`prefixed`.

Shape symbols ``C`` (sensor channels) and ``P`` (pose width, 4 per joint) come from the model's
context, other symbols (``n``, ``k``, ...) must agree between the arrays that use them.
"""

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

#: How far a stored quaternion's norm may be from 1.
UNIT_TOLERANCE = 1e-3


class ArrayError(ValueError):
    """A learned array missing or not matching its declaration; ``name`` is the array."""

    def __init__(self, name, message):
        super().__init__(f"array {name!r}: {message}")
        self.name = name
        self.detail = message


@dataclass(frozen=True)
class Array:
    """Declaration of one learned array of the model file.

    ``dtype``: ``"float64"``, ``"float32"``, ``"float16"``, ``"int64"`` or ``"int32"`` (the
    stored array is converted to it; an integer array must be stored as integers); ``shape``: a tuple of ints and symbols (``C``,
    ``P`` from the context; others bound by the first array that uses them); ``positive``: every
    value > 0; ``unit_quaternions``: every group of 4 numbers along the last axis has norm 1
    (within :data:`UNIT_TOLERANCE`).
    """

    dtype: str
    shape: tuple
    positive: bool = False
    unit_quaternions: bool = False

    def load(self, name, value, dims):
        """``value`` checked and converted -> ndarray; binds new shape symbols in ``dims``."""
        value = np.asarray(value)
        kind = np.dtype(self.dtype).kind
        if value.dtype.kind not in ("iu" if kind in "iu" else "fiu"):
            raise ArrayError(name, f"dtype {value.dtype}, expected {self.dtype}")
        if value.ndim != len(self.shape):
            raise ArrayError(name, f"shape {value.shape}, expected {self._wanted(dims)}")
        for size, want in zip(value.shape, self.shape):
            if isinstance(want, str) and want not in dims:
                dims[want] = size
        if value.shape != tuple(dims[w] if isinstance(w, str) else w for w in self.shape):
            raise ArrayError(name, f"shape {value.shape}, expected {self._wanted(dims)}")
        if kind in "iu" and value.size and not _fits_integer(value, self.dtype):
            raise ArrayError(name, f"has values outside {self.dtype}")
        value = value.astype(self.dtype, copy=False)
        if kind == "f" and not np.all(np.isfinite(value)):
            raise ArrayError(name, "has non-finite values")
        if self.positive and value.size and not np.all(value > 0):
            raise ArrayError(name, "has values <= 0")
        if self.unit_quaternions and value.size:
            _check_unit_quaternions(name, value)
        return value

    def _wanted(self, dims):
        return "(" + ", ".join(f"{w}={dims[w]}" if isinstance(w, str) and w in dims else str(w)
                               for w in self.shape) + ")"


def _fits_integer(value, dtype):
    info = np.iinfo(dtype)
    return info.min <= int(value.min()) and int(value.max()) <= info.max


def _check_unit_quaternions(name, value):
    if value.shape[-1] % 4:
        raise ArrayError(name, f"last axis {value.shape[-1]} is not 4 numbers per joint")
    quaternions = value.reshape(-1, 4)
    if quaternions.dtype.itemsize < 4:  # float16: sum in float32 (fast, and precise enough)
        quaternions = quaternions.astype(np.float32)
    squared = np.einsum("ij,ij->i", quaternions, quaternions)
    bad = np.abs(squared - 1.0) > 2.0 * UNIT_TOLERANCE  # |norm - 1| <~ UNIT_TOLERANCE
    if np.any(bad):
        first = int(np.flatnonzero(bad)[0])
        raise ArrayError(name, f"quaternion {first} has norm {np.sqrt(squared[first]):.4g}, "
                               f"not 1")


#: The arrays of every model that standardizes its readings (:func:`standardization`).
STANDARDIZATION = {"c_mean": Array("float64", ("C",)),
                   "c_scale": Array("float64", ("C",), positive=True)}


def prefixed(arrays, prefix):
    """The entries of the mapping ``arrays`` whose key starts with ``prefix``, the prefix
    removed: a view, each value read from ``arrays`` only when asked for (a model file's
    members are read lazily)."""
    return _Prefixed(arrays, prefix)


class _Prefixed(Mapping):
    """See :func:`prefixed`."""

    def __init__(self, arrays, prefix):
        self._arrays, self._prefix = arrays, prefix

    def __getitem__(self, name):
        return self._arrays[self._prefix + name]

    def __contains__(self, name):
        return self._prefix + name in self._arrays

    def __iter__(self):
        return (key[len(self._prefix):] for key in self._arrays if key.startswith(self._prefix))

    def __len__(self):
        return sum(1 for _ in self)
