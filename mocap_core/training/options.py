"""A method's exposed training parameters read from a form's fields (the add-on's Training
panel): which fields the user set, and the toggle that stands for None beside an optional
count ("Auto (BIC)" beside Clusters)."""

from ..methods.registry import METHODS

#: Suffix of the toggle that stands for None beside an optional integer's field.
NONE_SUFFIX = "_none"


def none_toggle(option):
    """The name of the form's toggle standing for None beside ``option``'s field (a registry
    Option; an optional integer, e.g. "Auto (BIC)" beside Clusters), or None if it has none."""
    param = option.param
    return option.name + NONE_SUFFIX if param.optional and param.kind is int else None


def form_params(method, fields):
    """The training parameters of ``method`` from its form fields: ``{name: value}`` of the
    fields the user set (``fields.is_property_set(name)``; the others keep the model's
    defaults exactly), each of ``method``'s own exposed parameters only. Where a None toggle was
    set it decides (on: None, off: the number); a number set with its toggle untouched is used
    as given, 0 meaning None (how files of earlier versions stored None)."""
    params = {}
    for option in METHODS[method].options():
        toggle = none_toggle(option)
        value = getattr(fields, option.name)
        if toggle is not None and fields.is_property_set(toggle):
            params[option.name] = None if getattr(fields, toggle) else value
        elif fields.is_property_set(option.name):
            params[option.name] = None if toggle is not None and value == 0 else value
    return params
