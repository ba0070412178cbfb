"""Declared constructor parameters (numpy-free): :class:`Param`, :func:`param`,
:func:`nested_params`, :class:`Parameterized` and :class:`ParamError`.

A method's constructor parameters are dataclass fields, each made by :func:`param`: the default
and one :class:`Param` (kind, bounds, unit, help); the dataclass writes the constructor,
``params`` lists the declarations and :meth:`Parameterized.check_params` checks every value
against its declaration, before fitting and before a model file's arrays are touched, so a
crafted file with a parameter of ``10**12`` is refused before anything is allocated.
"""

import math
from dataclasses import dataclass, field, fields

from ..jsonfields import is_number, shown


class ParamError(ValueError):
    """A parameter value outside its declaration; ``name`` is the parameter."""

    def __init__(self, name, message):
        super().__init__(f"parameter {name!r}: {message}")
        self.name = name
        self.detail = message


@dataclass(frozen=True)
class Param:
    """Declaration of one constructor parameter.

    ``kind``: ``int``, ``float``, ``str``, ``list`` or ``dict``; ``low``, ``high``: inclusive
    bounds of a number (``None``: unbounded); ``choices``: the allowed strings (``str``), or the
    allowed items (``list``); ``optional``: ``None`` is allowed (its meaning goes in ``help``,
    and for an exposed integer in ``none_label``: a few words, "auto (BIC)", shown by the
    panel's toggle and ``train --help``, where 0 stands for None);
    ``item``: the :class:`Param` of each entry of a ``list``; ``max_items``: longest list;
    ``unit``: ``"s"``, ``"Hz"``, ``"g"`` ... or ``""``; ``help``: one line for users (CLI,
    panel); ``label``: a short title for the panel ("" : from the name); ``check``: optional
    callable ``check(value)`` raising ValueError (e.g. a ``dict`` of another model's parameters).
    """

    kind: type
    low: float = None
    high: float = None
    choices: tuple = ()
    optional: bool = False
    item: "Param" = None
    max_items: int = 1000
    unit: str = ""
    help: str = ""
    label: str = ""
    check: object = None
    none_label: str = ""

    def validate(self, name, value):
        """Raise :class:`ParamError` unless ``value`` fits this declaration."""
        if value is None:
            if not self.optional:
                raise ParamError(name, "must be given (None is not allowed)")
            return
        if not _is_kind(value, self.kind):
            raise ParamError(name, f"{shown(value)} is not of kind {self.kind.__name__}")
        if self.kind in (int, float):
            self._check_bounds(name, value)
        if self.kind is str and self.choices and value not in self.choices:
            raise ParamError(name, f"{shown(value)} is not one of {', '.join(self.choices)}")
        if self.kind is list:
            if len(value) > self.max_items:
                raise ParamError(name, f"{len(value)} entries, at most {self.max_items}")
            for i, entry in enumerate(value):
                if self.choices and entry not in self.choices:
                    raise ParamError(name, f"entry {entry!r} is not one of "
                                           f"{', '.join(map(str, self.choices))}")
                if self.item is not None:
                    self.item.validate(f"{name}[{i}]", entry)
        if self.check is not None:
            try:
                self.check(value)
            except ValueError as error:
                raise ParamError(name, str(error)) from error

    def _check_bounds(self, name, value):
        if not is_number(value):  # NaN or infinite (an integer of any size is finite)
            raise ParamError(name, f"{value!r} is not finite")
        low = -math.inf if self.low is None else self.low
        high = math.inf if self.high is None else self.high
        if not low <= value <= high:
            unit = f" {self.unit}" if self.unit else ""
            raise ParamError(name, f"{shown(value)} is outside {low:g} .. {high:g}{unit}")


def _is_kind(value, kind):
    """``value`` is of ``kind`` (a bool is no number; an int is also a float)."""
    if isinstance(value, bool):
        return kind is bool
    if kind is float:
        return isinstance(value, (int, float))
    if kind is list:
        return isinstance(value, (list, tuple))
    return isinstance(value, kind)


#: The dataclass field metadata key of a parameter's :class:`Param`.
_PARAM = "mocap_param"


def param(default, kind=None, low=None, high=None, *, declaration=None, **keywords):
    """A constructor parameter of a method: a dataclass field with ``default`` and its
    declaration, ``declaration`` or ``Param(kind, low, high, **keywords)``."""
    if declaration is None:
        declaration = Param(kind, low, high, **keywords)
    return field(default=default, metadata={_PARAM: declaration})


def nested_params(model_class, method):
    """A ``check`` for a ``dict`` parameter holding another model's constructor parameters:
    ValueError unless they are valid ``model_class`` parameters (``method``: its name)."""
    def check(params):
        try:
            model_class(**params).check_params()
        except TypeError as error:
            raise ValueError(f"not a parameter of {method}: {error}") from None
    return check


class _Declarations:
    """``cls.params``: ``{name: Param}`` of the class's parameter fields, in order."""

    def __get__(self, instance, owner):
        return {f.name: f.metadata[_PARAM] for f in fields(owner)}


class Parameterized:
    """Constructor parameters declared as dataclass fields by :func:`param`; ``params`` lists
    their :class:`Param` s, :meth:`check_params` checks the values against them."""

    params = _Declarations()

    @classmethod
    def param_names(cls):
        """The constructor's parameter names, in order."""
        return [f.name for f in fields(cls)]

    @classmethod
    def defaults(cls):
        """``{name: default}`` of the constructor's parameters."""
        return {f.name: f.default for f in fields(cls)}

    def get_params(self):
        """The constructor parameters as a dict (JSON-ready values)."""
        return {name: getattr(self, name) for name in self.param_names()}

    def check_params(self):
        """Raise :class:`ParamError` for the first parameter outside its :class:`Param`."""
        for name, value in self.get_params().items():
            self.params[name].validate(name, value)

    def __repr__(self):
        changed = {k: v for k, v in self.get_params().items() if v != self.defaults()[k]}
        return f"{type(self).__name__}({', '.join(f'{k}={v!r}' for k, v in changed.items())})"
