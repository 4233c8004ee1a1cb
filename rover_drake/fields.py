"""Type checks of config fields that name the field, the value and the expected form.

The config dataclasses (TtsConfig, LoopSettings, EvalConfig and the checkpoint configs through
`checkpoints.JsonConfig`) check their fields' types here first, so that a wrong type (a string where a number
goes, say from a JSON file or a CLI override) raises "<Config>.<field> must be <form>, got <value>" instead of a
bare comparison error from deeper down. Range checks stay with each config. No torch, no Drake.
"""

from __future__ import annotations

import dataclasses
import functools
import numbers
import os
import types
import typing
from typing import Any

import numpy as np

_NAMES = {float: ("a number", "numbers"), int: ("an integer", "integers"), bool: ("true or false", "booleans"),
          str: ("a string", "strings")}


def _is_union(annotation) -> bool:
    return typing.get_origin(annotation) in (typing.Union, types.UnionType)


def expected_form(annotation, plural: bool = False) -> str:
    """What a field of this annotation takes, in words ("a number", "a list of integers", "a string or null")."""
    if annotation in _NAMES:
        return _NAMES[annotation][plural]
    if annotation is type(None):
        return "null"
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if _is_union(annotation):
        forms = [expected_form(a, plural) for a in args if a is not type(None)]
        return " or ".join(forms) + (" or null" if type(None) in args else "")
    if annotation in (list, tuple) or origin in (list, tuple):
        inner = [a for a in args if a is not Ellipsis]
        if len(inner) == 1:
            return f"a list of {expected_form(inner[0], True)}"
        if inner and origin is tuple and len(set(inner)) == 1:  # tuple[int, int, int]
            return f"a list of {len(inner)} {expected_form(inner[0], True)}"
        if inner and origin is tuple:
            return f"a list of {len(inner)}: [{', '.join(expected_form(a) for a in inner)}]"
        return "a list"
    if annotation is dict or origin is dict:
        return "a mapping"
    return f"a {getattr(annotation, '__name__', annotation)}"


def matches(value: Any, annotation) -> bool:
    """Whether `value` has the JSON form of `annotation` (ints where an int goes, also integral floats such as 8.0
    and numpy integers; any real number but a bool where a float goes; a list or tuple where a tuple goes; a
    path where a str goes). Annotations it does not know (Any, classes) accept anything."""
    if annotation is Any:
        return True
    if _is_union(annotation):
        return any(matches(value, a) for a in typing.get_args(annotation))
    if annotation is type(None):
        return value is None
    if annotation is bool:
        return isinstance(value, (bool, np.bool_))
    if annotation is int:
        if isinstance(value, bool):
            return False
        return isinstance(value, numbers.Integral) or (isinstance(value, numbers.Real) and float(value).is_integer())
    if annotation is float:
        return isinstance(value, numbers.Real) and not isinstance(value, bool)
    if annotation is str:
        return isinstance(value, (str, os.PathLike))
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if annotation in (list, tuple) or origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            return False
        inner = [a for a in args if a is not Ellipsis]
        if len(inner) == 1 or (origin is tuple and Ellipsis in args):
            return all(matches(v, inner[0]) for v in value)
        if inner and origin is tuple:
            return len(value) == len(inner) and all(matches(v, a) for v, a in zip(value, inner))
        return True
    if annotation is dict or origin is dict:
        return isinstance(value, dict)
    return True


@functools.lru_cache(maxsize=None)
def _hints(cls: type) -> dict:
    return typing.get_type_hints(cls)


def check_fields(config: Any, label: str | None = None, names=None) -> None:
    """Raises ValueError "<label>.<field> must be <form>, got <value>" for the first field of the dataclass
    instance `config` (or of `names` only) whose value does not match its annotation."""
    label = label or type(config).__name__
    hints = _hints(type(config))
    for f in dataclasses.fields(config):
        if names is not None and f.name not in names:
            continue
        value = getattr(config, f.name)
        annotation = hints.get(f.name, Any)
        if not matches(value, annotation):
            raise ValueError(f"{label}.{f.name} must be {expected_form(annotation)}, got {value!r}")


def check_mapping(cls: type, data: dict, label: str) -> None:
    """The same check on `data` (field name -> value) before it builds the dataclass `cls`: unknown names are
    left to the caller."""
    hints = _hints(cls)
    for name, value in data.items():
        annotation = hints.get(name, Any)
        if not matches(value, annotation):
            raise ValueError(f"{label}.{name} must be {expected_form(annotation)}, got {value!r}")


def require(ok: bool, label: str, name: str, value: Any, form: str) -> None:
    """Raises ValueError "<label>.<name> must be <form>, got <value>" unless `ok`."""
    if not ok:
        raise ValueError(f"{label}.{name} must be {form}, got {value!r}")
