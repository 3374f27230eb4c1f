"""Reading the YAML configuration files: one loader, one typed reader for dataclasses.

Every config (track, vehicle, MPCC, estimator, sensors, simulator, experiment, predictor)
is a YAML file read by `load_yaml` and, where it maps onto a dataclass, checked field by
field by `dataclass_from_dict`, so that a wrong key, type or file is always an InputError
that names the file and the key.
"""
import dataclasses
import math
import typing
from typing import Any, Optional, Type

import yaml

from .errors import InputError


def load_yaml(path, what: str, error: Type[InputError] = InputError) -> Any:
    """The parsed YAML file at `path`; a missing or malformed file raises `error` naming `what`."""
    try:
        with open(path) as handle:
            return yaml.safe_load(handle)
    except OSError as failure:
        raise error("cannot read %s %s: %s" % (what, path, failure)) from failure
    except UnicodeDecodeError as failure:
        raise error("%s %s is not UTF-8 text: %s" % (what, path, failure)) from failure
    except yaml.YAMLError as failure:
        raise error("%s %s is not valid YAML: %s" % (what, path, failure)) from failure


def check_value(value: Any, kind: Any, where: str, required: bool = False) -> Any:
    """`value` checked against a field type: bool, int, float (finite), str, Optional[...],
    Tuple[...] (from a YAML list), dict, a nested dataclass (from a mapping), or Any (taken as
    it is, for a reader that checks it itself)."""
    if kind is Any:
        return value
    origin = typing.get_origin(kind)
    arguments = typing.get_args(kind)
    if origin is typing.Union:
        if value is None and type(None) in arguments:
            return None
        inner = [argument for argument in arguments if argument is not type(None)]
        return check_value(value, inner[0], where, required)
    if dataclasses.is_dataclass(kind):
        return dataclass_from_dict(kind, value, where, required)
    if kind is bool:
        if not isinstance(value, bool):
            raise InputError("%s must be true or false, got %r" % (where, value))
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError("%s must be an integer, got %r" % (where, value))
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise InputError("%s must be a finite number, got %r" % (where, value))
        return float(value)
    if kind is str:
        if not isinstance(value, str):
            raise InputError("%s must be a string, got %r" % (where, value))
        return value
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise InputError("%s must be a list, got %r" % (where, value))
        if len(arguments) == 2 and arguments[1] is Ellipsis:
            kinds = [arguments[0]] * len(value)
        else:
            kinds = list(arguments)
            if len(kinds) != len(value):
                raise InputError("%s must be a list of %d values, got %r" % (where, len(kinds), value))
        return tuple(check_value(item, item_kind, "%s[%d]" % (where, i))
                     for i, (item, item_kind) in enumerate(zip(value, kinds)))
    if kind in (dict, typing.Dict) or origin is dict:
        if not isinstance(value, dict):
            raise InputError("%s must be a mapping, got %r" % (where, value))
        return dict(value)
    raise TypeError("no YAML check for field type %r (%s)" % (kind, where))


def dataclass_from_dict(cls, data: Optional[dict], where: str, required: bool = False):
    """An instance of dataclass `cls` from a YAML mapping, every field checked by `check_value`.

    Unknown keys are refused; missing keys take the field's default, or are refused when
    `required` (or when the field has no default). Nested dataclass fields read nested
    mappings with the same rules.
    """
    data = {} if data is None and not required else data
    fields = dataclasses.fields(cls)
    known = [field.name for field in fields]
    if not isinstance(data, dict):
        raise InputError("%s must be a mapping with keys %s, got %r" % (where, known, data))
    unknown = sorted(set(data) - set(known), key=str)  # YAML keys may be of any type: no mixed-type comparison
    if unknown:
        raise InputError("%s: unknown key(s) %s; known: %s" % (where, unknown, known))
    hints = typing.get_type_hints(cls)
    missing = [field.name for field in fields if field.name not in data
               and (required or (field.default is dataclasses.MISSING
                                 and field.default_factory is dataclasses.MISSING))]
    if missing:
        raise InputError("%s: missing key(s) %s" % (where, missing))
    values = {name: check_value(value, hints[name], "%s: %s" % (where, name), required)
              for name, value in data.items()}
    return cls(**values)


def check_positive_fields(instance, where: str, names=None) -> None:
    """Refuse a dataclass whose numeric fields (or `names` of them) are not all > 0."""
    for name in names or [field.name for field in dataclasses.fields(instance)]:
        value = getattr(instance, name)
        if not value > 0:
            raise InputError("%s: %s must be positive, got %r" % (where, name, value))
