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

_MAP_TAG = "tag:yaml.org,2002:map"
_SEQ_TAG = "tag:yaml.org,2002:seq"
_STR_TAG = "tag:yaml.org,2002:str"
_INT_TAG = "tag:yaml.org,2002:int"
_FLOAT_TAG = "tag:yaml.org,2002:float"
_BOOL_TAG = "tag:yaml.org,2002:bool"
#: The tag of a scalar the composer already reported (its kind stays silent).
REPORTED_TAG = "tag:diverid,2024:reported"

# ------------------------------------------------------------------ limits of a mission file
#: Bigger mission files are refused before parsing (a mission is a few KB).
MAX_FILE_CHARS = 1_000_000
#: Deepest nesting of mappings and lists (a mission nests about 6 levels).
MAX_DEPTH = 50
#: Most values (nodes) a document may hold, aliases counted expanded: an
#: "alias bomb" (aliases of aliases of ...) is refused, not expanded.
MAX_NODES = 20_000
#: Longest scalar (characters).
MAX_SCALAR_CHARS = 10_000
#: Integers are 64-bit.
INT_LIMIT = 2 ** 63

_CONSTRUCT = yaml.constructor.SafeConstructor()
_RESOLVER = yaml.resolver.Resolver()
_SCALAR_TAGS = {_STR_TAG: "str", _INT_TAG: "int", _FLOAT_TAG: "float", _BOOL_TAG: "bool",
                "tag:yaml.org,2002:null": "null", "tag:yaml.org,2002:timestamp": "timestamp"}
# YAML 1.1 forms PyYAML resolves to numbers that YAML 1.2 (and every reader) would not:
_SURPRISING_INT = [
    (re.compile(r"[-+]?0x[0-9a-fA-F_]+"), "a hexadecimal integer"),
    (re.compile(r"[-+]?0b[01_]+"), "a binary integer"),
    (re.compile(r"[-+]?0[0-7_]+"), "an octal integer"),
    (re.compile(r"[-+]?[0-9][0-9_]*(?::[0-5]?[0-9])+(?:\.[0-9_]*)?"), "a sexagesimal (base 60) number"),
]
# YAML 1.2 floats PyYAML leaves as strings (1e3, 1E-9): plain, they are numbers.
_YAML12_FLOAT = re.compile(r"[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)[eE][-+]?[0-9]+")
_YAML11_BOOL_WORDS = {"yes", "no", "on", "off"}


def abbreviate(text: str, limit: int = 60) -> str:
    """``text`` cut to ``limit`` characters for a message (with its length)."""
    if len(text) <= limit:
        return text
    return f"{text[:limit - 20]}…{text[-8:]} ({len(text):,} characters)"


def _short_tag(tag: str) -> str:
    return "!!" + tag[len("tag:yaml.org,2002:"):] if tag.startswith("tag:yaml.org,2002:") else tag


def construct_scalar(node: ScalarNode) -> Any:
    """The Python value of a scalar node (1 → int, 'x' → str), read as YAML's
    safe loader reads it.

    Raises:
        yaml.constructor.ConstructorError: the node cannot be read (an
            explicit tag its text does not fit, a tag no loader constructs,
            or a value the composer already reported).
    """
    kind = _SCALAR_TAGS.get(node.tag)
    if node.tag == REPORTED_TAG or kind is None:
        raise yaml.constructor.ConstructorError(
            None, None, "already reported" if node.tag == REPORTED_TAG
            else f"the tag {_short_tag(node.tag)}", node.start_mark)
    if kind == "str":
        return node.value
    try:
        return getattr(_CONSTRUCT, f"construct_yaml_{kind}")(node)
    except Exception:  # ValueError, KeyError, AttributeError: the text does not fit the tag
        raise yaml.constructor.ConstructorError(
            None, None, f"not {_TAG_NAMES[node.tag]}", node.start_mark) from None


def is_reported(node: Node | None) -> bool:
    """True for a value whose problem the composer already reported."""
    return node is not None and node.tag == REPORTED_TAG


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
        return repr(abbreviate(node.value))
    if value is None:
        return "nothing (null)"
    if (isinstance(value, bool) and node.style is None
            and node.value.lower() in _YAML11_BOOL_WORDS):
        # YAML 1.1 reads yes/no/on/off as booleans: say so, where text was meant.
        return (f"{node.value} (which YAML reads as the boolean {str(value).lower()}; quote it, "
                f"'{node.value}', for the text)")
    if isinstance(value, str):
        text = repr(abbreviate(value))
    else:
        text = abbreviate(yaml.safe_dump(value).split("\n")[0])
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

    def __init__(self, source: str, origins: Mapping[int, str] | None = None,
                 location: str | None = None):
        self.source = source
        self.origins = dict(origins or {})
        self.location = location
        self.errors: list[InputError] = []
        #: Every :class:`ModeName` value read: ``(mode, "file:line:column: key.path")``.
        self.named_modes: list[tuple[str, str]] = []

    def where(self, node: Node | None) -> str:
        if self.location is not None:  # every node of a ``--set`` value is at the --set
            return self.location
        if node is None:
            return self.source
        origin = self.origins.get(id(node))
        if origin is not None:
            return origin
        mark = node.start_mark
        return f"{self.source}:{mark.line + 1}:{mark.column + 1}"

    def error(self, node: Node | None, path: str, found: str, expected: str) -> None:
        if is_reported(node):
            return  # the composer reported this value already
        if len(path) > 120:
            path = f"{path[:70]}…{path[-40:]}"
        location = self.where(node) + (f": {path}" if path else "")
        self.errors.append(InputError(f"found {found}, expected {expected}", location))

    def sort_key(self, error: InputError) -> tuple:
        """Overrides first, then file order (line, column)."""
        match = re.match(r".*?:(\d+):(\d+):", error.location or "")
        if match and not (error.location or "").startswith("--set"):
            return (1, int(match.group(1)), int(match.group(2)))
        return (0, 0, 0)


class _Fatal(Exception):
    """The document cannot be composed further (too deep, too big, recursive)."""


def compose(text: str, ck: Checker, path: str = "") -> tuple[Node | None, bool]:
    """Compose YAML text into a node tree, safely: ``(root, ok)``.

    Like ``yaml.compose`` but iterative and bounded, so that no input makes
    it recurse, hang or eat memory; every problem goes to ``ck`` as
    ``location: key.path: found X, expected Y`` (``path`` prefixes the key
    paths, for ``--set`` values):

    - nesting deeper than :data:`MAX_DEPTH`, more than :data:`MAX_NODES`
      values with aliases expanded (an alias bomb), an alias of a value that
      contains it, a second document: fatal (``ok`` is False);
    - a tag no mission value has (``!foo``, ``!!python/...``, ``!!set``), an
      explicit tag its text does not fit (``!!int abc``), YAML 1.1's
      surprising numbers (``1:30`` is 90, ``0x32`` is 50, ``010`` is 8), an
      integer beyond 64 bits, a scalar longer than :data:`MAX_SCALAR_CHARS`:
      reported, and the value is marked (:data:`REPORTED_TAG`) so that the
      schema check does not report it twice.

    Aliases are expanded into copies, so the tree is a tree. YAML 1.2 floats
    written with an exponent only (``1e3``) are numbers, as in YAML 1.2.

    Raises:
        yaml.YAMLError: the text is not well-formed YAML (the caller locates it).
    """
    events = yaml.parse(text, Loader=yaml.SafeLoader)
    budget = [MAX_NODES]
    anchors: dict[str, Node] = {}
    open_anchors: set[str] = set()
    # stack entries: [node, path, pending key node (mappings), anchor]
    stack: list[list] = []
    root: Node | None = None
    documents = 0

    def count(node: Node, n: int = 1) -> None:
        budget[0] -= n
        if budget[0] < 0:
            ck.error(node, path, f"more than {MAX_NODES:,} values (with its aliases expanded: "
                     "an alias bomb?)", f"a mission file of at most {MAX_NODES:,} values")
            raise _Fatal

    def child_path() -> str:
        if not stack:
            return path
        parent, parent_path, key, _ = stack[-1]
        if isinstance(parent, SequenceNode):
            return join_path(parent_path, len(parent.value))
        if key is None:  # the key itself
            return parent_path
        return join_path(parent_path, key.value) if isinstance(key, ScalarNode) else parent_path

    def attach(node: Node) -> None:
        nonlocal root
        if not stack:
            root = node
            return
        entry = stack[-1]
        parent = entry[0]
        if isinstance(parent, SequenceNode):
            parent.value.append(node)
        elif entry[2] is None:
            entry[2] = node
        else:
            parent.value.append((entry[2], node))
            entry[2] = None

    def copy(node: Node) -> Node:
        """A deep copy of a composed (acyclic) subtree, counted against the budget."""
        def clone(n: Node) -> Node:
            count(n)
            return type(n)(n.tag, n.value if isinstance(n, ScalarNode) else [], n.start_mark,
                           n.end_mark, **({"style": n.style} if isinstance(n, ScalarNode)
                                          else {"flow_style": n.flow_style}))
        top = clone(node)
        work = [(node, top)]
        while work:
            src, dst = work.pop()
            if isinstance(src, SequenceNode):
                for item in src.value:
                    c = clone(item)
                    dst.value.append(c)
                    work.append((item, c))
            elif isinstance(src, MappingNode):
                for k, v in src.value:
                    ck_, cv = clone(k), clone(v)
                    dst.value.append((ck_, cv))
                    work.extend([(k, ck_), (v, cv)])
        return top

    def collection_tag(event, kind: type, default: str) -> str:
        tag = event.tag
        if tag is None or tag == "!":
            return default
        if tag != default:
            node = kind(tag, [], event.start_mark, event.end_mark)
            ck.error(node, child_path(), f"the tag {_short_tag(tag)}",
                     f"a plain {'mapping' if kind is MappingNode else 'list'} (no tags)")
            return REPORTED_TAG  # composed (for locations), never validated
        return default

    try:
        for event in events:
            if isinstance(event, yaml.DocumentStartEvent):
                documents += 1
                if documents > 1:
                    node = ScalarNode(_STR_TAG, "", event.start_mark, event.end_mark)
                    ck.error(node, path, "a second YAML document",
                             "one mission per file (no second ---)")
                    raise _Fatal
            elif isinstance(event, yaml.AliasEvent):
                node = ScalarNode(_STR_TAG, "", event.start_mark, event.end_mark)
                if event.anchor in open_anchors:
                    ck.error(node, child_path(), f"the alias *{event.anchor} inside the value it "
                             "names (a recursive alias)", "an alias of a value defined before it")
                    raise _Fatal
                if event.anchor not in anchors:
                    ck.error(node, child_path(), f"the undefined alias *{event.anchor}",
                             f"an anchor &{event.anchor} defined before it")
                    raise _Fatal
                attach(copy(anchors[event.anchor]))
            elif isinstance(event, yaml.ScalarEvent):
                is_key = bool(stack) and isinstance(stack[-1][0], MappingNode) \
                    and stack[-1][2] is None
                node = _scalar(event, ck, join_path(stack[-1][1], event.value) if is_key
                               else child_path())
                if is_key and is_reported(node):
                    node.tag = _STR_TAG  # reported; the key still names its value
                if node.tag == _MERGE_TAG and not is_key:
                    ck.error(node, child_path(), "<< as a value", "<< only as a key (a merge "
                             "key: <<: *anchor)")
                    node.tag = REPORTED_TAG
                count(node)
                if event.anchor is not None:
                    anchors[event.anchor] = node
                attach(node)
            elif isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
                is_map = isinstance(event, yaml.MappingStartEvent)
                kind = MappingNode if is_map else SequenceNode
                tag = collection_tag(event, kind, _MAP_TAG if is_map else _SEQ_TAG)
                node = kind(tag, [], event.start_mark, None, flow_style=event.flow_style)
                count(node)
                if len(stack) >= MAX_DEPTH:
                    ck.error(node, child_path(), f"values nested more than {MAX_DEPTH} levels "
                             "deep", f"at most {MAX_DEPTH} levels of mappings and lists")
                    raise _Fatal
                node_path = child_path() if not (stack and isinstance(stack[-1][0], MappingNode)
                                                 and stack[-1][2] is None) else stack[-1][1]
                if event.anchor is not None:
                    if event.anchor in open_anchors:
                        ck.error(node, node_path, f"the anchor &{event.anchor} inside a value "
                                 "of the same anchor", "each anchor once")
                        raise _Fatal
                    open_anchors.add(event.anchor)
                attach(node)
                stack.append([node, node_path, None, event.anchor])
            elif isinstance(event, (yaml.SequenceEndEvent, yaml.MappingEndEvent)):
                node, node_path, _, anchor = stack.pop()
                node.end_mark = event.end_mark
                if isinstance(node, MappingNode):
                    _merge(node, node_path, ck)
                if anchor is not None:
                    open_anchors.discard(anchor)
                    anchors[anchor] = node
    except _Fatal:
        return None, False
    return root, True


def _scalar(event: yaml.ScalarEvent, ck: Checker, path: str) -> ScalarNode:
    """The node of a scalar event, its tag resolved and its text checked."""
    value, tag = event.value, event.tag
    explicit = tag is not None and tag != "!"
    if not explicit:
        tag = _RESOLVER.resolve(ScalarNode, value, event.implicit)
        if tag == "tag:yaml.org,2002:value":  # a plain '=' is text
            tag = _STR_TAG
    node = ScalarNode(tag, value, event.start_mark, event.end_mark, style=event.style)
    plain = event.style is None and not explicit

    def reported(found: str, expected: str) -> ScalarNode:
        ck.error(node, path, found, expected)
        node.tag = REPORTED_TAG
        return node

    if len(value) > MAX_SCALAR_CHARS:
        return reported(f"a value of {len(value):,} characters",
                        f"at most {MAX_SCALAR_CHARS:,} characters")
    if tag == _MERGE_TAG and not explicit:
        return node  # a mapping's merge key (<<): merged when the mapping ends
    if tag not in _SCALAR_TAGS:
        return reported(f"the tag {_short_tag(tag)} on {abbreviate(value)!r}",
                        "a plain value (no tags; quote text)")
    if plain and tag == _STR_TAG and _YAML12_FLOAT.fullmatch(value):
        node.tag = tag = _FLOAT_TAG
    if plain and tag in (_INT_TAG, _FLOAT_TAG):
        digits = value.lstrip("+-").replace("_", "")
        for pattern, what in _SURPRISING_INT:
            if pattern.fullmatch(value) and digits != "0":
                try:
                    read = construct_scalar(node)
                except yaml.YAMLError:
                    read = None
                as_read = f" (YAML 1.1 reads it as {read})" if read is not None else ""
                return reported(f"{abbreviate(value)}, {what}{as_read}",
                                "a decimal number (or quote it for text: "
                                f"'{abbreviate(value)}')")
    if tag == _INT_TAG:
        digits = value.lstrip("+-").replace("_", "")
        if len(digits) > 19:
            return reported(f"an integer of {len(digits):,} digits ({value[:12]}…)",
                            f"an integer between -2^63 and 2^63 - 1")
    try:
        read = construct_scalar(node)
    except yaml.YAMLError as exc:
        return reported(f"{abbreviate(value)!r} tagged {_short_tag(tag)}, which is "
                        f"{exc.problem}", f"{_TAG_NAMES[tag]} or no tag")
    if isinstance(read, int) and not isinstance(read, bool) and not -INT_LIMIT <= read < INT_LIMIT:
        return reported(f"{abbreviate(value)}, beyond 64 bits",
                        "an integer between -2^63 and 2^63 - 1")
    return node


_MERGE_TAG = "tag:yaml.org,2002:merge"


def _merge(node: MappingNode, path: str, ck: Checker) -> None:
    """YAML's merge key: ``<<: *anchor`` (or ``<<: [*a, *b]``) puts the keys of
    the mapping(s) named into this one, as PyYAML's ``flatten_mapping`` does:
    the mapping's own keys win, then the first mapping listed."""
    merges = [v for k, v in node.value if isinstance(k, ScalarNode) and k.tag == _MERGE_TAG]
    if not merges:
        return
    own = [(k, v) for k, v in node.value
           if not (isinstance(k, ScalarNode) and k.tag == _MERGE_TAG)]
    taken = {k.value for k, _ in own if isinstance(k, ScalarNode)}
    merged: list[tuple[Node, Node]] = []
    for value in merges:
        sources = value.value if isinstance(value, SequenceNode) else [value]
        for source in sources:
            if not isinstance(source, MappingNode):
                ck.error(source, join_path(path, "<<"), describe_node(source, True),
                         "a mapping (or a list of mappings) to merge: <<: *anchor")
                continue
            for k, v in source.value:
                if isinstance(k, ScalarNode) and k.value not in taken:
                    taken.add(k.value)
                    merged.append((k, v))
    node.value = own + merged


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
        if is_reported(node):
            return INVALID
        if not isinstance(node, ScalarNode):
            ck.error(node, path, describe_node(node), self.expected())
            return INVALID
        try:
            value = construct_scalar(node)
        except yaml.YAMLError as exc:  # (silent for a value the composer reported)
            ck.error(node, path, f"{abbreviate(node.value)!r} ({exc.problem or 'unreadable'})",
                     self.expected())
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


_CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f]")


class Str(_Scalar):
    """A string, optionally one of ``choices`` or matching ``pattern`` (full match),
    of at most ``max_length`` characters and without control characters (tabs
    and newlines excepted)."""

    def __init__(self, choices: tuple[str, ...] | Callable[[], tuple[str, ...]] | None = None,
                 pattern: str | None = None, what: str = "a string", max_length: int = 1000):
        self._choices = choices
        self.pattern = pattern
        self.what = what
        self.max_length = max_length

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
        if len(value) > self.max_length:
            ck.error(node, path, f"a text of {len(value):,} characters",
                     f"{self.expected()} of at most {self.max_length:,} characters")
            return INVALID
        control = _CONTROL.search(value)
        if control:
            ck.error(node, path, f"{abbreviate(value)!r}, with the control character "
                     f"{control.group()!r}", f"{self.expected()} without control characters")
            return INVALID
        return self.check_text(value, node, path, ck)

    def check_text(self, value: str, node: Node, path: str, ck: Checker) -> Any:
        """Check a string of acceptable length and characters."""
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
        schema: dict = {"type": "string", "minLength": 1, "maxLength": self.max_length}
        if self.choices is not None:
            schema["enum"] = list(self.choices)
        if self.pattern is not None:
            schema["pattern"] = f"^(?:{self.pattern})$"
        return schema


class ModeName(Str):
    """A vehicle flight mode's name (a state's ``mode:``).

    Which names exist is the vehicle driver's to say (its ``modes`` in the
    catalog, e.g. ArduSub's table in :mod:`drivers.ardusub`), so reading the
    file only notes each name and where it is (:attr:`Checker.named_modes`):
    :func:`mission.preflight.check_vehicle_modes` checks them against the
    mission's driver when it is validated or run, and loading imports no
    driver module. The JSON Schema lists the registered drivers' modes.
    """

    def __init__(self) -> None:
        super().__init__(what="a flight mode of the vehicle driver (e.g. ALT_HOLD)", max_length=64)

    def check_text(self, value: str, node: Node, path: str, ck: Checker) -> Any:
        ck.named_modes.append((value, f"{ck.where(node)}: {path}"))
        return value

    def json_schema(self) -> dict:
        from .catalog import registered_modes

        schema = super().json_schema()
        modes = registered_modes()
        if modes is not None:
            schema["enum"] = list(modes)
        return schema


class PathStr(Str):
    """A file-system path: at most 4,096 characters, each part at most 255
    (what Linux accepts), no NUL or other control characters."""

    def __init__(self, what: str = "a path"):
        super().__init__(what=what, max_length=4096)

    def check_text(self, value, node, path, ck):
        long_part = next((part for part in re.split(r"[/\\]", value) if len(part.encode(
            "utf-8", "surrogatepass")) > 255), None)
        if long_part is not None:
            ck.error(node, path, f"a path with a part of {len(long_part):,} characters "
                     f"({abbreviate(long_part, 40)!r})",
                     f"{self.what} whose every part is at most 255 bytes")
            return INVALID
        return super().check_text(value, node, path, ck)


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
        if is_reported(node):
            return INVALID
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
        if is_reported(key_node):
            continue
        try:
            key = construct_scalar(key_node) if isinstance(key_node, ScalarNode) else None
        except yaml.YAMLError:
            key = None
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
        if is_reported(node):
            return INVALID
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
        if is_reported(node):
            return INVALID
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


#: A rule across the fields of a section that its fields' kinds cannot check: a
#: section class may define ``problems(self, where) -> Iterator[SectionProblem]``
#: (``where``: its key in the file) yielding ``(keys inside the section, found,
#: expected)``; the loader locates each at those keys (file:line:column).
SectionProblem = tuple[tuple[str | int, ...], str, str]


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
        if is_reported(node):
            return INVALID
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
