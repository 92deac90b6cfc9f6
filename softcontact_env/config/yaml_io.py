"""Safe YAML: no object construction, exponents read as floats (YAML 1.2 style), a key
given twice is an error, and files that are missing, binary or not UTF-8 are ``ValueError``s
naming the field."""

from __future__ import annotations

import copy
import functools
import re
from pathlib import Path
from typing import Any

import yaml

from softcontact_env.tools.io import MAX_NESTING, read_bounded

__all__ = ["load_yaml", "read_yaml_file", "safe_load_bounded"]


class _DepthLimited:
    """A YAML loader mixin: nesting deeper than :data:`MAX_NESTING` levels is a
    ``ComposerError`` at the node that goes too deep (PyYAML composes recursively: without
    the limit, deep nesting is a ``RecursionError``)."""

    _depth = 0

    def compose_node(self, parent, index):
        self._depth += 1
        try:
            if self._depth > MAX_NESTING:
                raise yaml.composer.ComposerError(
                    None,
                    None,
                    f"nested deeper than {MAX_NESTING} levels",
                    self.peek_event().start_mark,
                )
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


class _SafeBounded(_DepthLimited, yaml.SafeLoader):
    """PyYAML's SafeLoader with the nesting limit."""


class _Loader(_DepthLimited, yaml.SafeLoader):
    """SafeLoader that also reads ``5e3`` and ``1.0e-3`` as floats (YAML 1.2 style), with
    the nesting limit."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
        |\.[0-9_]+(?:[eE][-+][0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def _construct_mapping(loader: yaml.SafeLoader, node: yaml.MappingNode, deep: bool = False):
    # a key given twice is an error, not "the last one wins"
    loader.flatten_mapping(node)
    seen = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            duplicate = key in seen
        except TypeError:
            raise yaml.constructor.ConstructorError(
                None, None, f"unhashable key {key!r}", key_node.start_mark
            ) from None
        if duplicate:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r}", key_node.start_mark
            )
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def load_yaml(text: str, source: str = "YAML"):
    """Parse YAML text safely (no object construction), reading exponents as floats.

    Raises
    ------
    ValueError
        On a syntax error or a key given twice in one mapping, naming ``source`` and the line.
    """
    try:
        return yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        what = getattr(exc, "problem", None) or str(exc)
        raise ValueError(f"{source}{where}: {' '.join(str(what).split())}") from None


def safe_load_bounded(text: str, source: str = "YAML") -> Any:
    """``yaml.safe_load(text)`` as it is (YAML 1.1 resolution, the last of duplicate keys
    wins) but with the nesting limit: ``yaml.YAMLError`` on a syntax error or nesting deeper
    than :data:`~softcontact_env.tools.io.MAX_NESTING` levels. For files other tools wrote
    (a run folder's ``config.yaml``), read as those tools read them."""
    return yaml.load(text, Loader=_SafeBounded)


def read_yaml_file(path: str | Path, field_name: str = "file") -> Any:
    """Parse a YAML file with :func:`load_yaml`; ``ValueError`` naming ``field_name`` and the
    file if it is missing, larger than
    :data:`~softcontact_env.tools.io.MAX_INPUT_BYTES`, binary, not UTF-8, nested deeper
    than :data:`~softcontact_env.tools.io.MAX_NESTING` levels, or not valid YAML."""
    path = Path(path)
    try:
        raw = read_bounded(path, field_name)
    except OSError as exc:
        raise ValueError(f"{field_name}={str(path)!r}: cannot be read ({exc.strerror})") from None
    if b"\x00" in raw:
        raise ValueError(f"{field_name}={str(path)!r}: a binary file, not YAML text")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(
            f"{field_name}={str(path)!r}: not UTF-8 text (byte {raw[exc.start]:#04x} at "
            f"offset {exc.start})"
        ) from None
    # a copy: callers may change what they read
    return copy.deepcopy(_parse_cached(text, f"{field_name}={str(path)!r}"))


@functools.lru_cache(maxsize=64)
def _parse_cached(text: str, source: str) -> Any:
    """:func:`load_yaml` of a file's text, cached by the text (a scenario file is read by
    every env made from it; parsing it costs ~30 ms, more than the env itself)."""
    return load_yaml(text, source)
