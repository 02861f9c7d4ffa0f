"""A small typed schema for YAML node trees: validation, defaults, JSON Schema.

The mission format is declared once with these kinds (see :mod:`mission.spec`);
the same declaration

- validates a ``yaml.compose`` node tree, reporting *every* problem as
  ``file:line:column: key.path: found X, expected Y`` (never stopping at the
  first), and builds frozen dataclasses with the defaults filled in;
- prints as a JSON Schema (draft 2020-12) for editors (``diverid schema``).

Dataclass fields carry their kind, default and documentation through
:func:`param`, so a parameter's default and doc live in exactly one place.
"""

from __future__ import annotations

import abc
import dataclasses
import difflib
import math
import re
from collections.abc import Callable, Mapping
from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from perception.errors import InputError

#: Marks a field without default (the key is required).
REQUIRED: Any = dataclasses.MISSING


class _Invalid:
    """The value of a node that failed validation (its error is recorded)."""

    def __repr__(self) -> str:
        return "INVALID"


INVALID: Any = _Invalid()

_TAG_NAMES = {
    "tag:yaml.org,2002:str": "a string",
    "tag:yaml.org,2002:int": "an integer",
    "tag:yaml.org,2002:float": "a number",
    "tag:yaml.org,2002:bool": "a boolean",
    "tag:yaml.org,2002:null": "null",
    "tag:yaml.org,2002:timestamp": "a date",
}


def construct_scalar(node: ScalarNode) -> Any:
    """The Python value YAML's safe loader gives a scalar node (1 → int, 'x' → str)."""
    return yaml.SafeLoader("").construct_object(node, deep=True)


def describe_node(node: Node | None, with_type: bool = False) -> str:
    """How a node reads in an error message: ``'abc' (a string)``, ``a list``..."""
    if node is None:
        return "nothing"
    if isinstance(node, MappingNode):
        return "a mapping"
    if isinstance(node, SequenceNode):
        return "a list"
    try:
        value = construct_scalar(node)
    except yaml.YAMLError:
        return repr(node.value)
    if value is None:
        return "nothing (null)"
    text = repr(value) if isinstance(value, str) else yaml.safe_dump(value).split("\n")[0]
    if with_type:
        text += f" ({_TAG_NAMES.get(node.tag, node.tag)})"
    return text


class Checker:
    """Collects the errors of one document.

    Args:
        source: the file name used as prefix of every location.
        origins: ``id(node) → text`` for nodes that did not come from the file
            (``--set`` overrides); their errors are located at that text.
    """

    def __init__(self, source: str, origins: Mapping[int, str] | None = None):
        self.source = source
        self.origins = dict(origins or {})
        self.errors: list[InputError] = []

    def where(self, node: Node | None) -> str:
        if node is None:
            return self.source
        origin = self.origins.get(id(node))
        if origin is not None:
            return origin
        mark = node.start_mark
        return f"{self.source}:{mark.line + 1}:{mark.column + 1}"

    def error(self, node: Node | None, path: str, found: str, expected: str) -> None:
        location = self.where(node) + (f": {path}" if path else "")
        self.errors.append(InputError(f"found {found}, expected {expected}", location))

    def sort_key(self, error: InputError) -> tuple:
        """Overrides first, then file order (line, column)."""
        match = re.match(r".*?:(\d+):(\d+):", error.location or "")
        if match and not (error.location or "").startswith("--set"):
            return (1, int(match.group(1)), int(match.group(2)))
        return (0, 0, 0)


def join_path(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else key


class Kind(abc.ABC):
    """A type of YAML value: checks a node, describes itself, emits JSON Schema."""

    @abc.abstractmethod
    def check(self, node: Node, path: str, ck: Checker) -> Any:
        """The value of ``node`` (errors recorded in ``ck``; INVALID if any)."""

    @abc.abstractmethod
    def expected(self) -> str:
        """What a valid value is, for messages ("an integer >= 1")."""

    @abc.abstractmethod
    def json_schema(self) -> dict:
        """The JSON Schema of a valid value."""

    def to_json(self, value: Any) -> Any:
        """A default value as JSON (dataclasses → dicts, tuples → lists)."""
        if dataclasses.is_dataclass(value):
            return {f.name: _field_kind(f).to_json(getattr(value, f.name))
                    for f in dataclasses.fields(value)}
        if isinstance(value, tuple):
            return [self.to_json(v) for v in value]
        return value


class _Scalar(Kind):
    """A scalar node, constructed with YAML's safe typing, then checked."""

    def check(self, node: Node, path: str, ck: Checker) -> Any:
        if not isinstance(node, ScalarNode):
            ck.error(node, path, describe_node(node), self.expected())
            return INVALID
        try:
            value = construct_scalar(node)
        except yaml.YAMLError as exc:
            ck.error(node, path, f"{node.value!r} ({exc.problem or 'unreadable'})", self.expected())
            return INVALID
        return self.check_value(value, node, path, ck)

    @abc.abstractmethod
    def check_value(self, value: Any, node: Node, path: str, ck: Checker) -> Any:
        """Check a constructed Python value."""


class Bool(_Scalar):
    def check_value(self, value, node, path, ck):
        if not isinstance(value, bool):
            ck.error(node, path, describe_node(node, True), self.expected())
            return INVALID
        return value

    def expected(self) -> str:
        return "true or false"

    def json_schema(self) -> dict:
        return {"type": "boolean"}


class _Number(_Scalar):
    integer = False

    def __init__(self, minimum: float | None = None, maximum: float | None = None, *,
                 exclusive_minimum: float | None = None,
                 exclusive_maximum: float | None = None, unit: str = ""):
        self.minimum, self.maximum = minimum, maximum
        self.exclusive_minimum, self.exclusive_maximum = exclusive_minimum, exclusive_maximum
        self.unit = unit

    def _bounds(self) -> str:
        parts = []
        if self.minimum is not None:
            parts.append(f">= {self.minimum:g}")
        if self.exclusive_minimum is not None:
            parts.append(f"> {self.exclusive_minimum:g}")
        if self.maximum is not None:
            parts.append(f"<= {self.maximum:g}")
        if self.exclusive_maximum is not None:
            parts.append(f"< {self.exclusive_maximum:g}")
        return " and ".join(parts)

    def expected(self) -> str:
        text = "an integer" if self.integer else "a number"
        bounds = self._bounds()
        if bounds:
            text += " " + bounds
        if self.unit:
            text += f" ({self.unit})"
        return text

    def check_value(self, value, node, path, ck):
        wrong_type = isinstance(value, bool) or not isinstance(
            value, int if self.integer else (int, float))
        if wrong_type or (isinstance(value, float) and not math.isfinite(value)):
            ck.error(node, path, describe_node(node, True), self.expected())
            return INVALID
        if ((self.minimum is not None and value < self.minimum)
                or (self.maximum is not None and value > self.maximum)
                or (self.exclusive_minimum is not None and value <= self.exclusive_minimum)
                or (self.exclusive_maximum is not None and value >= self.exclusive_maximum)):
            ck.error(node, path, describe_node(node), self.expected())
            return INVALID
        return value if self.integer else float(value)

    def json_schema(self) -> dict:
        schema: dict = {"type": "integer" if self.integer else "number"}
        for key in ("minimum", "maximum"):
            if getattr(self, key) is not None:
                schema[key] = getattr(self, key)
        if self.exclusive_minimum is not None:
            schema["exclusiveMinimum"] = self.exclusive_minimum
        if self.exclusive_maximum is not None:
            schema["exclusiveMaximum"] = self.exclusive_maximum
        return schema


class Int(_Number):
    integer = True


class Float(_Number):
    integer = False


class Str(_Scalar):
    """A string, optionally one of ``choices`` or matching ``pattern`` (full match)."""

    def __init__(self, choices: tuple[str, ...] | Callable[[], tuple[str, ...]] | None = None,
                 pattern: str | None = None, what: str = "a string"):
        self._choices = choices
        self.pattern = pattern
        self.what = what

    @property
    def choices(self) -> tuple[str, ...] | None:
        return self._choices() if callable(self._choices) else self._choices

    def expected(self) -> str:
        if self.choices is not None:
            return "one of " + ", ".join(self.choices)
        return self.what

    def check_value(self, value, node, path, ck):
        if not isinstance(value, str) or not value:
            ck.error(node, path, describe_node(node, True), self.expected())
            return INVALID
        if self.choices is not None and value not in self.choices:
            close = difflib.get_close_matches(value, self.choices, n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            ck.error(node, path, repr(value), self.expected() + hint)
            return INVALID
        if self.pattern is not None and not re.fullmatch(self.pattern, value):
            ck.error(node, path, repr(value), self.expected())
            return INVALID
        return value

    def json_schema(self) -> dict:
        schema: dict = {"type": "string", "minLength": 1}
        if self.choices is not None:
            schema["enum"] = list(self.choices)
        if self.pattern is not None:
            schema["pattern"] = f"^(?:{self.pattern})$"
        return schema


class Nullable(Kind):
    """``kind`` or null (``~`` / empty)."""

    def __init__(self, kind: Kind):
        self.kind = kind

    def check(self, node, path, ck):
        if isinstance(node, ScalarNode) and node.tag == "tag:yaml.org,2002:null":
            return None
        return self.kind.check(node, path, ck)

    def expected(self) -> str:
        return self.kind.expected() + " or null"

    def json_schema(self) -> dict:
        return {"anyOf": [self.kind.json_schema(), {"type": "null"}]}

    def to_json(self, value):
        return None if value is None else self.kind.to_json(value)


class ListOf(Kind):
    """A YAML sequence of ``item``, returned as a tuple."""

    def __init__(self, item: Kind, min_items: int = 0, max_items: int | None = None):
        self.item, self.min_items, self.max_items = item, min_items, max_items

    def expected(self) -> str:
        count = ""
        if self.min_items and self.max_items == self.min_items:
            count = f" of {self.min_items}"
        elif self.min_items:
            count = f" of at least {self.min_items}"
        return f"a list{count} of {self.item.expected()}"

    def check(self, node, path, ck):
        if not isinstance(node, SequenceNode):
            ck.error(node, path, describe_node(node, True), self.expected())
            return INVALID
        n = len(node.value)
        if n < self.min_items or (self.max_items is not None and n > self.max_items):
            ck.error(node, path, f"a list of {n}", self.expected())
            return INVALID
        values = tuple(self.item.check(child, join_path(path, i), ck)
                       for i, child in enumerate(node.value))
        return INVALID if any(v is INVALID for v in values) else values

    def json_schema(self) -> dict:
        schema: dict = {"type": "array", "items": self.item.json_schema()}
        if self.min_items:
            schema["minItems"] = self.min_items
        if self.max_items is not None:
            schema["maxItems"] = self.max_items
        return schema

    def to_json(self, value):
        return None if value is None else [self.item.to_json(v) for v in value]


def mapping_items(node: MappingNode, path: str, ck: Checker,
                  key_kind: Str | None = None) -> list[tuple[str, Node, Node]]:
    """The (key, key node, value node) of a mapping; reports non-string and
    duplicate keys (which ``yaml.compose`` accepts silently)."""
    items: list[tuple[str, Node, Node]] = []
    seen: dict[str, Node] = {}
    for key_node, value_node in node.value:
        key = construct_scalar(key_node) if isinstance(key_node, ScalarNode) else None
        if not isinstance(key, str):
            ck.error(key_node, path, f"the key {describe_node(key_node, True)}",
                     "a string key")
            continue
        if key in seen:
            first = seen[key].start_mark.line + 1
            ck.error(key_node, join_path(path, key),
                     f"a duplicate key (first given on line {first})", "each key once")
            continue
        seen[key] = key_node
        if key_kind is not None and key_kind.check_value(key, key_node, join_path(path, key),
                                                         ck) is INVALID:
            continue
        items.append((key, key_node, value_node))
    return items


class MapOf(Kind):
    """A mapping with free keys (checked by ``key``) and values of one kind;
    returned as a dict in file order."""

    def __init__(self, key: Str, value: Kind):
        self.key, self.value = key, value

    def expected(self) -> str:
        return f"a mapping of {self.key.expected()} to {self.value.expected()}"

    def check(self, node, path, ck):
        if not isinstance(node, MappingNode):
            ck.error(node, path, describe_node(node, True), self.expected())
            return INVALID
        result = {}
        ok = True
        for key, _key_node, value_node in mapping_items(node, path, ck, self.key):
            value = self.value.check(value_node, join_path(path, key), ck)
            ok &= value is not INVALID
            result[key] = value
        return result if ok else INVALID

    def json_schema(self) -> dict:
        return {"type": "object", "propertyNames": self.key.json_schema(),
                "additionalProperties": self.value.json_schema()}

    def to_json(self, value):
        return {k: self.value.to_json(v) for k, v in value.items()}


class RawNode(Kind):
    """Any mapping, returned unvalidated as its node (checked later against
    something only known then, e.g. a state class's parameters)."""

    def __init__(self, schema: dict | None = None, what: str = "a mapping"):
        self.schema = schema or {"type": "object"}
        self.what = what

    def expected(self) -> str:
        return self.what

    def check(self, node, path, ck):
        if not isinstance(node, MappingNode):
            ck.error(node, path, describe_node(node, True), self.expected())
            return INVALID
        return node

    def json_schema(self) -> dict:
        return dict(self.schema)


def param(kind: Kind, default: Any = REQUIRED, doc: str = "") -> Any:
    """A dataclass field declared with its YAML kind, default and documentation."""
    metadata = {"kind": kind, "doc": doc}
    if default is REQUIRED:
        return dataclasses.field(metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def _field_kind(field: dataclasses.Field) -> Kind:
    kind = field.metadata.get("kind")
    if kind is None:
        raise TypeError(f"field {field.name!r} is not declared with mission.fields.param()")
    return kind


class Section(Kind):
    """A mapping with fixed keys, built from a dataclass declared with :func:`param`.

    Unknown keys, missing required keys and every field's own problems are
    reported; the result is ``cls(**values)`` with defaults filled in.
    """

    def __init__(self, cls: type, what: str = "a mapping", doc: str = "",
                 keys: Mapping[str, str] | None = None):
        if not dataclasses.is_dataclass(cls):
            raise TypeError(f"{cls!r} is not a dataclass")
        self.cls, self.what, self.doc = cls, what, doc or (cls.__doc__ or "").strip()
        # YAML key → dataclass attribute (``keys`` renames, e.g. class → class_).
        renamed = {attr: key for key, attr in (keys or {}).items()}
        self.fields = {renamed.get(f.name, f.name): f for f in dataclasses.fields(cls) if f.init}

    def expected(self) -> str:
        return self.what

    def build_default(self) -> Any:
        """The section as if given empty (None when a key is required)."""
        if any(f.default is REQUIRED and f.default_factory is REQUIRED
               for f in self.fields.values()):
            return None
        return self.cls()

    def check(self, node, path, ck):
        if not isinstance(node, MappingNode):
            ck.error(node, path, describe_node(node, True), self.expected())
            return INVALID
        values: dict[str, Any] = {}
        ok = True
        for key, key_node, value_node in mapping_items(node, path, ck):
            field = self.fields.get(key)
            if field is None:
                names = list(self.fields)
                close = difflib.get_close_matches(key, names, n=1)
                hint = f" (did you mean {close[0]}?)" if close else ""
                ck.error(key_node, join_path(path, key), f"the unknown key {key!r}",
                         "one of " + ", ".join(names) + hint)
                ok = False
                continue
            value = _field_kind(field).check(value_node, join_path(path, key), ck)
            ok &= value is not INVALID
            values[key] = value
        for name, field in self.fields.items():
            if name in values:
                continue
            if field.default is REQUIRED and field.default_factory is REQUIRED:
                ck.error(node, join_path(path, name), "no such key",
                         f"{name}: {_field_kind(field).expected()}")
                ok = False
        if not ok:
            return INVALID
        return self.cls(**{self.fields[k].name: v for k, v in values.items()})

    def json_schema(self) -> dict:
        properties = {}
        required = []
        for name, field in self.fields.items():
            kind = _field_kind(field)
            schema = kind.json_schema()
            doc = field.metadata.get("doc") or ""
            unit = getattr(kind, "unit", "") or getattr(getattr(kind, "kind", None), "unit", "")
            if unit:
                doc = f"{doc} [{unit}]".strip()
            if doc:
                schema["description"] = doc
            if field.default is not REQUIRED:
                schema["default"] = kind.to_json(field.default)
            elif field.default_factory is not REQUIRED:
                schema["default"] = kind.to_json(field.default_factory())
            else:
                required.append(name)
            properties[name] = schema
        schema = {"type": "object", "properties": properties, "additionalProperties": False}
        if self.doc:
            schema["description"] = self.doc
        if required:
            schema["required"] = required
        return schema
