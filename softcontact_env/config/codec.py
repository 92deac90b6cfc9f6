"""The generic codec between plain mappings (YAML) and typed, frozen dataclasses.

:func:`from_dict` builds a dataclass from a mapping and refuses unknown keys; :func:`convert`
converts one value to an annotated type; :func:`to_dict` is the inverse; :func:`set_dotted`
and :func:`replace` apply dotted overrides (``task.dt_s``); :func:`parse_set` reads
``--set key=value`` items. Every error is a ``ValueError`` naming the dotted field and the
value. Nothing here knows the scenario's schema: benchmark and training settings use the same
functions.
"""

from __future__ import annotations

import dataclasses
import functools
import numbers
import operator
import re
import types
import typing
from collections.abc import Mapping
from typing import Any

from softcontact_env.config.yaml_io import load_yaml

__all__ = ["convert", "from_dict", "to_dict", "set_dotted", "parse_set", "replace"]


def _fail(path: str, value: Any, why: str) -> None:
    # repr of an int of more than 4300 digits raises (sys.int_info.str_digits_check_threshold)
    big = isinstance(value, int) and abs(value) >= 10**30
    text = f"<an integer of {value.bit_length()} bits>" if big else repr(value)
    raise ValueError(f"{path}={text}: {why}")


def _is_number(value: Any) -> bool:
    """A real number (Python or numpy scalar), never a boolean."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _unwrap_optional(tp: Any) -> Any:
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        rest = [a for a in typing.get_args(tp) if a is not type(None)]
        return rest[0] if len(rest) == 1 else functools.reduce(operator.or_, rest)
    return tp


#: a YAML 1.2 float (``1e-3``, ``5E+3``, ``.5``, ``-2.0e-4``); PyYAML's YAML 1.1 resolver reads
#: exponents without a dot as strings, so a float field also takes a string of this form
_FLOAT_TEXT = re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)(?:[eE][-+]?[0-9]+)?$")


def _type_name(tp: Any) -> str:
    names = {float: "a number", int: "an integer", str: "a string", bool: "a bool (true/false)"}
    if tp in names:
        return names[tp]
    origin = typing.get_origin(tp)
    if origin is tuple or origin is list:
        return "a list"
    if origin is dict or dataclasses.is_dataclass(tp):
        return "a mapping"
    return getattr(tp, "__name__", str(tp))


def convert(tp: Any, value: Any, path: str) -> Any:
    """``value`` as the annotated type ``tp`` (dataclasses, ``tuple``/``list``/``dict``
    generics, ``float``/``int``/``str``/``bool``, unions, ``Any``); ``ValueError`` naming
    ``path`` otherwise. A float is also read from a YAML 1.2 float string (``"1e-3"``)."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        options = [a for a in args if a is not type(None)]
        if len(options) == 1:
            return convert(options[0], value, path)
        if float in options and isinstance(value, str) and _FLOAT_TEXT.match(value.strip()):
            return convert(float, value, path)  # "1e-3" is a number, not a word
        # the first member that takes the value as it is, then the first that converts it
        for a in options:
            if a in (float, int, str, bool) and _exact(a, value):
                return convert(a, value, path)
        for a in options:
            try:
                return convert(a, value, path)
            except ValueError:
                continue
        _fail(path, value, "must be " + " or ".join(_type_name(a) for a in options))
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            value = to_dict(value)
        return from_dict(tp, value, path)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            _fail(path, value, "must be a list")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(convert(args[0], v, f"{path}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            _fail(path, value, f"must have {len(args)} entries")
        return tuple(
            convert(a, v, f"{path}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True))
        )
    if origin is list:
        if not isinstance(value, (list, tuple)):
            _fail(path, value, "must be a list")
        (item,) = args or (Any,)
        return [convert(item, v, f"{path}[{i}]") for i, v in enumerate(value)]
    if origin is dict:
        if not isinstance(value, Mapping):
            _fail(path, value, "must be a mapping")
        key_tp, item = args or (Any, Any)
        out = {}
        for k, v in value.items():
            if key_tp is str and not isinstance(k, str):
                _fail(f"{path}.{k}", k, "keys must be strings")
            out[k] = convert(item, v, f"{path}.{k}")
        return out
    if tp is float:
        # numpy scalars are numbers; booleans are not
        if isinstance(value, str) and _FLOAT_TEXT.match(value.strip()):
            return float(value.replace("_", ""))
        if not _is_number(value):
            _fail(path, value, "must be a number")
        try:
            return float(value)
        except OverflowError:  # an integer beyond the largest float
            _fail(path, value, "is too large for a float")
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            _fail(path, value, "must be an integer")
        return int(value)
    if tp is str:
        if not isinstance(value, str):
            _fail(path, value, "must be a string")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            _fail(path, value, "must be a bool (true/false)")
        return bool(value)
    return value


def _exact(tp: type, value: Any) -> bool:
    """``value`` is already of the plain type ``tp`` (a bool is no number)."""
    if tp is bool:
        return isinstance(value, bool)
    if tp is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if tp is float:
        return _is_number(value)
    return isinstance(value, tp)


#: ``typing.get_type_hints`` of each class seen, see :func:`_type_hints`
_HINTS: dict[Any, dict[str, Any]] = {}


def _type_hints(cls: Any) -> dict[str, Any]:
    """``typing.get_type_hints(cls)``, once per class: the annotations are strings (``from
    __future__ import annotations``), evaluated anew on every call otherwise, which was most
    of a procedural scenario's reset (:func:`replace` at every episode start). The dict is
    shared: read it, never change it."""
    hints = _HINTS.get(cls)
    if hints is None:
        hints = _HINTS[cls] = typing.get_type_hints(cls)
    return hints


def from_dict(cls: type, data: Mapping[str, Any] | None, path: str = "") -> Any:
    """Build the dataclass ``cls`` from a mapping, rejecting unknown keys.

    Raises
    ------
    ValueError
        On an unknown or missing key, a value of the wrong type, or any value that fails
        validation; the message names the field as a dotted path.
    """
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        _fail(path or cls.__name__, data, "must be a mapping")
    hints = _type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    where = f"{path}." if path else ""
    unknown = [k for k in data if k not in fields]
    if unknown:
        raise ValueError(
            f"unknown key '{where}{unknown[0]}' for {cls.__name__}; valid keys: {sorted(fields)}"
        )
    for name, f in fields.items():
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        if required and name not in data:
            raise ValueError(f"{where}{name}: missing (required by {cls.__name__})")
    kwargs = {}
    for key, value in data.items():
        kwargs[key] = convert(hints[key], value, f"{where}{key}")
    return cls(**kwargs)


def to_dict(cfg: Any) -> dict[str, Any]:
    """The plain-dictionary (YAML-ready) form of a config, inverse of :func:`from_dict`."""

    def conv(v: Any) -> Any:
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, (tuple, list)):
            return [conv(x) for x in v]
        if isinstance(v, Mapping):
            return {k: conv(x) for k, x in v.items()}
        return v

    return conv(cfg)


def set_dotted(data: dict, cls: Any, key: Any, value: Any, prefix: str) -> None:
    """Set the dotted ``key`` of the plain form ``data`` of ``cls`` to ``value``; a mapping
    given for a section is merged key by key. Below a ``dict[str, ...]`` field the next part
    is a key of that mapping (``backends.reduced.seeds``); when its values are plain, the rest
    of the dotted key is one key (``scenario_overrides.task.duration_s``)."""
    if not isinstance(key, str) or not key:
        raise ValueError(f"override key {key!r} at '{prefix or 'top level'}': must be a string")
    parts = key.split(".")
    node, tp = data, cls
    i = 0
    while i < len(parts):
        part = parts[i]
        done = ".".join(filter(None, [prefix, *parts[:i]]))
        if typing.get_origin(tp) is dict:
            sub = _unwrap_optional(typing.get_args(tp)[1]) if typing.get_args(tp) else Any
            if not dataclasses.is_dataclass(sub):
                part = ".".join(parts[i:])  # a free-form mapping: its keys may hold dots
                parts = [*parts[:i], part]
        elif dataclasses.is_dataclass(tp):
            names = {f.name for f in dataclasses.fields(tp)}
            if part not in names:
                here = ".".join(filter(None, [prefix, *parts[: i + 1]]))
                raise ValueError(
                    f"unknown key '{here}' for {tp.__name__}; valid keys: {sorted(names)}"
                )
            sub = _unwrap_optional(_type_hints(tp)[part])
        else:
            here = ".".join(filter(None, [prefix, *parts[: i + 1]]))
            raise ValueError(f"unknown key '{here}': {done} holds a value, not a section with keys")
        here = ".".join(filter(None, [prefix, *parts[: i + 1]]))
        if i < len(parts) - 1:
            if not isinstance(node.get(part), dict):
                node[part] = {}  # an unset optional section (random_tissue: null)
            node, tp = node[part], sub
            i += 1
            continue
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            value = to_dict(value)
        elif isinstance(value, (tuple, list)):
            value = to_dict(value)
        if (dataclasses.is_dataclass(sub) or typing.get_origin(sub) is dict) and isinstance(
            value, Mapping
        ):
            if not isinstance(node.get(part), dict):
                node[part] = {}
            for k, v in value.items():
                set_dotted(node[part], sub, k, v, here)
        else:
            node[part] = value
        i += 1


def parse_set(items: list[str], option: str = "--set") -> dict[str, Any]:
    """``key=value`` command-line items as ``{key: value}``, each value a YAML scalar or
    collection read by :func:`load_yaml` (``1e-3`` is a float, ``[64, 64]`` a list); the
    field's type is applied by :func:`from_dict` / :func:`replace`.

    Raises
    ------
    ValueError
        On an item without ``=`` or a value that is not YAML, naming the item.
    """
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"{option} {item!r}: expected key=value")
        try:
            out[key.strip()] = load_yaml(value, f"{option} {item!r}")
        except ValueError as exc:
            raise ValueError(f"{exc} (not a YAML value)") from None
    return out


def replace(cfg: Any, **changes: Any) -> Any:
    """A copy of ``cfg`` with ``changes``, validated like a file: dotted keys
    (``replace(s, **{"task.dt_s": 2e-3})``), a mapping for a section merged into it
    (``{"tissue": {"poisson_ratio": 0.45}}``), lists of mappings for tuples of sections
    (``{"tissue.patches": [{...}]}``).

    Raises
    ------
    ValueError
        Naming the dotted path of an unknown key, of a key below a plain value
        (``task.duration_s.x``), or of a value that fails validation.
    """
    data = to_dict(cfg)
    for key, value in changes.items():
        set_dotted(data, type(cfg), key, value, "")
    return from_dict(type(cfg), data)
