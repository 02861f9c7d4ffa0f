"""Loading a mission file: YAML in, a validated :class:`~mission.declarations.MissionSpec` out.

:func:`load_mission` takes the :class:`~mission.catalog.Catalog` of what
exists — the state classes a ``class:`` may name, the vehicle drivers and
perception backends, their models-directory checks and the checks run
before anything is built — as an argument, and validates *everything*
before anything moves: it raises one :class:`~perception.errors.InputErrors`
listing every problem as ``file:line:column: key.path: found X, expected
Y``. ``--set key=value`` overrides (:func:`apply_overrides`) are merged into
the YAML tree first and validated the same way; their errors are located at
the ``--set``.

The loader imports no driver and no integration module: the catalog names
them, and they are imported when a mission is built, not when it is read.
"""

from __future__ import annotations

import dataclasses
import difflib
import re
import stat
from collections import deque
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml
from yaml.error import Mark
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from perception.errors import InputError, InputErrors

from . import catalog as _catalog
from .catalog import Catalog
from .declarations import (SUBMISSION_DOCUMENT, document_section, CHANGEABLE_PARAMETERS,
                           FRAMEWORKS, MachineSpec, MissionSpec, ModelCheck, ONLINE_MODEL_NAMES,
                           OUTCOME_PATTERN, PolicySpec, RESERVED_OUTCOMES,
                           RESERVED_OUTCOME_PREFIXES, STATE_NAME_PATTERN, StateSpec, VehicleSpec,
                           online_diver_names, _Document, _plain_value, _state_section,
                           _StateSection)
from .fields import (INVALID, MAX_DEPTH, MAX_FILE_CHARS, REPORTED_TAG, Checker, Section,
                     abbreviate, compose, describe_node, join_path, MapOf, Str, mapping_items)
from .guards import GUARD_KINDS, GuardSpec
from .preflight import model_check_for, preflight

#: ``model_check`` default: the perception backend's check from the catalog,
#: and the catalog's checks of everything building the parts would refuse.
CATALOG_CHECKS: Any = object()


# --------------------------------------------------------------------------- overrides

_OVERRIDE = re.compile(r"\s*([A-Za-z_][\w]*(?:\.[A-Za-z_][\w]*|\[\d+\])*)\s*=(.*)", re.S)
_PATH_TOKEN = re.compile(r"\.?([A-Za-z_]\w*)|\[(\d+)\]")


def _mark(origin: str) -> Mark:
    return Mark(origin, 0, 0, 0, None, None)


def _register(node: Node, origin: str, origins: dict[int, str]) -> None:
    """Locate every node of an override subtree at its ``--set``."""
    origins[id(node)] = origin
    if isinstance(node, MappingNode):
        for k, v in node.value:
            _register(k, origin, origins)
            _register(v, origin, origins)
    elif isinstance(node, SequenceNode):
        for v in node.value:
            _register(v, origin, origins)


def _is_null(node: Node) -> bool:
    return isinstance(node, ScalarNode) and node.tag == "tag:yaml.org,2002:null"


def _new_node(kind: type, origin: str, origins: dict[int, str], value: Any = None) -> Node:
    tag = "tag:yaml.org,2002:map" if kind is MappingNode else "tag:yaml.org,2002:str"
    node = kind(tag, [] if value is None else value, start_mark=_mark(origin))
    origins[id(node)] = origin
    return node


def _set_path(root: Node, tokens: list[str | int], value: Node, origin: str,
              origins: dict[int, str]) -> InputError | None:
    """Put ``value`` at ``tokens`` in the tree, creating missing mappings."""
    node, walked = root, ""
    for i, token in enumerate(tokens):
        last = i == len(tokens) - 1
        if isinstance(token, int):
            if not isinstance(node, SequenceNode) or token >= len(node.value):
                found = (f"a list of {len(node.value)}" if isinstance(node, SequenceNode)
                         else describe_node(node, True))
                return InputError(f"found {found}, expected a list with an item [{token}]",
                                  f"{origin}: {walked}")
            if last:
                node.value[token] = value
            node, walked = node.value[token], join_path(walked, token)
            continue
        if not isinstance(node, MappingNode):
            return InputError(f"found {describe_node(node, True)}, expected a mapping to set "
                              f"{token!r} in", f"{origin}: {walked}")
        walked = join_path(walked, token)
        entry = next((j for j, (k, _) in enumerate(node.value)
                      if isinstance(k, ScalarNode) and k.value == token), None)
        if entry is None:
            key = _new_node(ScalarNode, origin, origins, token)
            node.value.append((key, value if last else _new_node(MappingNode, origin, origins)))
            entry = len(node.value) - 1
        elif last:
            node.value[entry] = (node.value[entry][0], value)
        elif _is_null(node.value[entry][1]):  # ``world:`` left empty in the file
            node.value[entry] = (node.value[entry][0], _new_node(MappingNode, origin, origins))
        node = node.value[entry][1]
    return None


def apply_overrides(root: Node | None, overrides: Sequence[str],
                    origins: dict[int, str], errors: list[InputError]) -> Node | None:
    """Merge ``key.path=value`` overrides into a composed YAML tree.

    The value is read as YAML (``20`` is an int, ``[a, b]`` a list). Keys
    missing on the way are created, so ``--set world.fov_deg=60`` works
    without a ``world:`` section; the merged tree is then validated like
    the file.
    """
    for text in overrides:
        shown = text if text.isprintable() else text.encode("unicode_escape").decode("ascii")
        origin = f"--set {abbreviate(shown, 200)}"
        match = _OVERRIDE.fullmatch(text)
        if match is None:
            errors.append(InputError(f"found {text!r}, expected key.path=value "
                                     "(e.g. parameters.F=20)", origin))
            continue
        path_text, value_text = match.group(1), match.group(2)
        tokens = [int(i) if i else k for k, i in _PATH_TOKEN.findall(path_text)]
        if len(tokens) > MAX_DEPTH:
            errors.append(InputError(f"found a key path of {len(tokens)} parts, expected at "
                                     f"most {MAX_DEPTH}", origin))
            continue
        local = Checker(origin, location=origin)
        value = _compose(value_text, origin, local, path_text) if value_text.strip() else None
        if value is _FAILED or local.errors:
            errors.extend(local.errors)
            continue
        if value is None:
            value = ScalarNode("tag:yaml.org,2002:null", "", start_mark=_mark(origin))
        _register(value, origin, origins)
        if root is None or _is_null(root):
            root = _new_node(MappingNode, origin, origins)
        problem = _set_path(root, tokens, value, origin, origins)
        if problem is not None:
            errors.append(problem)
    return root


# --------------------------------------------------------------------------- loading

def _find(node: Node | None, *keys: str | int, key_node: bool = False) -> Node | None:
    """The node at ``keys`` (or, with ``key_node``, the key node of the last one)."""
    found_key = None
    for key in keys:
        if isinstance(key, int) and isinstance(node, SequenceNode) and key < len(node.value):
            node, found_key = node.value[key], None
        elif isinstance(key, str) and isinstance(node, MappingNode):
            hit = next(((k, v) for k, v in node.value
                        if isinstance(k, ScalarNode) and k.value == key), None)
            if hit is None:
                return None
            found_key, node = hit
        else:
            return None
    return found_key if key_node else node


def _locations(root: Node, ck: Checker) -> dict[str, str]:
    """Where every value of the tree is, by key path."""
    found: dict[str, str] = {}
    stack: list[tuple[str, Node]] = [("", root)]
    while stack:
        path, node = stack.pop()
        if path:
            found[path] = ck.where(node)
        if isinstance(node, MappingNode):
            stack.extend((join_path(path, k.value), v) for k, v in node.value
                         if isinstance(k, ScalarNode))
        elif isinstance(node, SequenceNode):
            stack.extend((join_path(path, i), v) for i, v in enumerate(node.value))
    return found


def resolve_state_class(name: str, search_dir: Path | None = None,
                        catalog: Catalog | None = None) -> tuple[type | None, str | None]:
    """``(class, None)`` for a name the catalog registers (default: the one of
    the load in progress) or an import path, else ``(None, what is wrong)``.

    A mission that names its own classes is code: the module it names runs
    when the mission is loaded (``diverid validate`` too). Only that module
    runs, and only once it is known to define the class:

    - ``file.py:Class`` (or ``dir/file.py:Class``) is a file relative to the
      mission file's directory (``search_dir``);
    - ``package.module:Class`` is an installed module (on ``sys.path``), or,
      when none is installed under that name, ``package/module.py`` next to
      the mission file. A name that is both is refused (write the file form).

    The module's source is read first, without running it: it must define
    (or import) ``Class`` at its top level, so ``os:system`` or ``this:x``
    import nothing. A file next to the mission is loaded under a private
    module name and the mission's folder is never put on ``sys.path``, so it
    can shadow no installed module.
    """
    if ":" not in name:
        states = (catalog or _catalog.active()).states
        ref = states.get(name)
        if ref is None:
            close = difflib.get_close_matches(name, list(states), n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            return None, ("a built-in state class (" + ", ".join(states)
                          + ") or package.module:Class" + hint)
        module_name, _, attr = ref.partition(":") if isinstance(ref, str) else (
            getattr(ref, "__module__", "?"), "", getattr(ref, "__name__", name))
        return _check_state_class(_catalog.resolve(ref) if isinstance(ref, str) else ref,
                                  name, module_name, attr)
    module_name, _, attr = name.rpartition(":")
    if module_name.endswith(".py") or "/" in module_name:
        file = Path(module_name).expanduser()
        if not file.is_absolute():
            file = (search_dir or Path(".")) / file
        try:
            found = file.is_file()
        except (OSError, ValueError):
            found = False
        if not found:
            return None, f"a Python file {module_name} (relative to the mission file's folder)"
        origin, installed = file, False
    else:
        installed_origin = _installed_module_file(module_name)
        sidecar = (search_dir or Path(".")) / (module_name.replace(".", "/") + ".py")
        try:
            sidecar_origin = sidecar if sidecar.is_file() else None
        except (OSError, ValueError):
            sidecar_origin = None
        if installed_origin is not None and sidecar_origin is not None \
                and _same_file(installed_origin, sidecar_origin) is False:
            return None, (f"one module {module_name}: both {sidecar.name} next to the mission "
                          f"file and the installed module {module_name} exist (write "
                          f"'{sidecar.name}:{attr}' for the file)")
        if installed_origin is None and sidecar_origin is None:
            return None, (f"an importable module: {module_name.replace('.', '/')}.py next to "
                          f"the mission file, or an installed module {module_name} (found "
                          "neither)")
        installed = installed_origin is not None
        origin = installed_origin if installed else sidecar_origin
    if origin == "built-in":
        return None, (f"a state class defined in a Python source file ({module_name} is built "
                      "into Python or compiled; it was not imported)")
    problem = _defines_class(Path(origin), attr)
    if problem is not None:
        return None, problem
    try:
        if installed:
            import importlib
            module = importlib.import_module(module_name)
        else:
            module = _load_file_module(Path(origin))
    except (Exception, SystemExit) as exc:  # the user's module failed: say how
        return None, (f"a module that imports ({module_name} failed: "
                      f"{type(exc).__name__}: {abbreviate(str(exc), 200)})")
    return _check_state_class(getattr(module, attr, None), name, module_name, attr)


def _installed_module_file(module_name: str) -> Path | str | None:
    """The source file of an installed module, found on ``sys.path`` without
    importing it or its packages (``"built-in"`` for a module without one)."""
    import importlib.machinery
    import importlib.util
    import sys

    parts = module_name.split(".")
    if any(not part.isidentifier() for part in parts):
        return None
    if module_name in sys.builtin_module_names:
        return "built-in"
    locations: list[str] | None = None
    spec = None
    for i, part in enumerate(parts):
        try:
            # The top level through every finder (editable installs have their
            # own), which imports nothing; submodules in their package's folders.
            spec = (importlib.util.find_spec(part) if i == 0 else
                    importlib.machinery.PathFinder.find_spec(".".join(parts[:i + 1]), locations))
        except (ImportError, ValueError, OSError):
            return None
        if spec is None:
            return None
        if i < len(parts) - 1:
            locations = list(spec.submodule_search_locations or [])
            if not locations:
                return None
    if spec is None or not spec.origin or spec.origin in ("built-in", "frozen"):
        return "built-in" if spec is not None else None
    if not spec.origin.endswith(".py"):
        return "built-in"  # an extension module: no source to read
    return Path(spec.origin)


def _same_file(a: Path | str, b: Path | str) -> bool | None:
    try:
        return Path(a).resolve() == Path(b).resolve()
    except (OSError, ValueError):
        return None


def _defines_class(path: Path, attr: str) -> str | None:
    """None when the module source at ``path`` defines or imports ``attr`` at
    its top level; else what was expected. Reads, never runs, the module."""
    import ast

    try:
        source = path.read_text(encoding="utf-8")
        tree = ast.parse(source, filename=str(path))
    except (OSError, UnicodeDecodeError, SyntaxError, ValueError) as exc:
        return f"a readable Python module ({path.name}: {type(exc).__name__}: {exc})"
    for statement in tree.body:
        if isinstance(statement, ast.ClassDef) and statement.name == attr and statement.bases:
            return None
        if isinstance(statement, ast.ImportFrom) and any(
                (alias.asname or alias.name) == attr for alias in statement.names):
            return None
    return (f"a state class {attr} defined in {path.name} (class {attr}(State): ... at its top "
            "level); the module was not imported")


_FILE_MODULES: dict[str, tuple[tuple[int, int], Any]] = {}


def _load_file_module(path: Path):
    """Run the Python file ``path`` as a module of a private name (never one an
    installed module could have), once per version of the file."""
    import hashlib
    import importlib.util
    import sys

    path = path.resolve()
    info = path.stat()
    stamp = (info.st_mtime_ns, info.st_size)
    key = str(path)
    cached = _FILE_MODULES.get(key)
    if cached is not None and cached[0] == stamp:
        return cached[1]
    digest = hashlib.sha1(key.encode("utf-8", "surrogatepass")).hexdigest()[:12]
    stem = re.sub(r"\W", "_", path.stem)
    private = f"_diverid_mission_states_{digest}_{stem}"
    spec = importlib.util.spec_from_file_location(private, path)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot load {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[private] = module  # dataclasses look their module up while it runs
    try:
        spec.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(private, None)
        raise
    _FILE_MODULES[key] = (stamp, module)
    return module


def _check_state_class(cls: Any, name: str, module_name: str, attr: str
                       ) -> tuple[type | None, str | None]:
    """Is ``cls`` a state class the engine can construct and run?"""
    import inspect

    from .states.base import State

    if cls is None:
        return None, f"a class {attr} in module {module_name}"
    if not (isinstance(cls, type) and issubclass(cls, State)):
        return None, f"a subclass of mission.states.base.State ({name} is not)"
    if inspect.isabstract(cls):
        missing = ", ".join(sorted(getattr(cls, "__abstractmethods__", ())))
        return None, f"a state class that defines {missing}() ({name} does not)"
    outcomes = getattr(cls, "outcomes", None)
    if not isinstance(outcomes, (tuple, list)) or not all(isinstance(o, str) for o in outcomes):
        return None, f"a state class whose outcomes are a tuple of names ({name}: {outcomes!r})"
    bad = [o for o in outcomes if not re.fullmatch(OUTCOME_PATTERN, o) or _reserved(o)]
    if bad:
        return None, f"a state class whose outcomes are valid names ({name} declares {bad})"
    params = getattr(cls, "Params", None)
    if not (isinstance(params, type) and dataclasses.is_dataclass(params)):
        return None, f"a state class whose Params is a dataclass ({name}.Params is not)"
    undeclared = [f.name for f in dataclasses.fields(params)
                  if f.init and "kind" not in f.metadata]
    if undeclared:
        return None, (f"Params fields declared with mission.fields.param() ({name}.Params."
                      f"{undeclared[0]} is not)")
    for framework in FRAMEWORKS:
        try:
            raised = tuple(cls.outcomes_for(framework))
        except Exception as exc:  # the user's classmethod failed
            return None, (f"a state class whose outcomes_for({framework!r}) works ({name}: "
                          f"{type(exc).__name__}: {abbreviate(str(exc), 200)})")
        if not set(raised) <= set(outcomes) or not all(isinstance(o, str) for o in raised):
            return None, (f"outcomes_for({framework!r}) within the class's outcomes ({name} "
                          f"gives {list(raised)})")
    return cls, None


def _reserved(outcome: str) -> bool:
    return outcome in RESERVED_OUTCOMES or outcome.startswith(RESERVED_OUTCOME_PREFIXES)


_FAILED: Any = object()


def _compose(text: str, source: str, ck: Checker, path: str = "") -> Node | None:
    """The node tree of YAML text (:func:`mission.fields.compose`), or
    :data:`_FAILED` with the problems in ``ck`` (a YAML syntax error
    located at its line and column)."""
    try:
        root, ok = compose(text, ck, path)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        if ck.location is not None:
            where = ck.location
        else:
            where = f"{source}:{mark.line + 1}:{mark.column + 1}" if mark else source
        problem = " ".join((exc.problem or "unreadable YAML").split())
        if ck.location is not None:  # a --set value
            ck.errors.append(InputError(f"found a value that is not valid YAML ({problem}), "
                                        "expected a YAML scalar, list or mapping", where))
            return _FAILED
        if exc.context:
            problem = f"{exc.context}, {problem}"
        ck.errors.append(InputError(f"found invalid YAML ({problem}), expected well-formed "
                                    "YAML", where))
        return _FAILED
    except yaml.reader.ReaderError as exc:  # a character YAML does not allow
        before = text[:exc.position]
        line, column = before.count("\n") + 1, exc.position - (before.rfind("\n") + 1) + 1
        char = chr(exc.character) if isinstance(exc.character, int) else exc.character
        ck.errors.append(InputError(f"found the character {char!r} ({exc.reason}), expected "
                                    "printable text (YAML allows no control characters; write "
                                    "\\0, \\t ... inside double quotes)",
                                    ck.location or f"{source}:{line}:{column}"))
        return _FAILED
    except yaml.YAMLError as exc:
        problem = " ".join(str(exc).split())
        ck.errors.append(InputError(f"found invalid YAML ({problem}), expected well-formed YAML",
                                    ck.location or source))
        return _FAILED
    return root if ok else _FAILED


def _read_yaml_file(path: Path, what: str) -> str:
    """The text of a mission (or sub-mission) file.

    Raises:
        InputErrors: missing, a directory or special file, too big, not UTF-8, unreadable.
    """
    source = str(path)
    try:
        info = path.stat()
        if stat.S_ISDIR(info.st_mode):
            raise IsADirectoryError
        if not stat.S_ISREG(info.st_mode):  # a FIFO or a device would block or never end
            raise InputErrors([InputError(f"found a special file (a pipe or a device), expected "
                                          f"a regular {what} YAML file", source)])
        if info.st_size > 4 * MAX_FILE_CHARS:
            raise InputErrors([InputError(f"found a file of {info.st_size:,} bytes, expected a "
                                          f"{what} file of at most {MAX_FILE_CHARS:,} "
                                          "characters", source)])
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputErrors([InputError(f"found no such file, expected a {what} YAML file",
                                      source)]) from None
    except IsADirectoryError:
        raise InputErrors([InputError(f"found a directory, expected a {what} YAML file",
                                      source)]) from None
    except UnicodeDecodeError as exc:
        raise InputErrors([InputError(f"found bytes that are not UTF-8 text (at byte "
                                      f"{exc.start}), expected a YAML text file",
                                      source)]) from None
    except (OSError, ValueError) as exc:  # ValueError: a NUL byte in the path
        problem = getattr(exc, "strerror", None) or str(exc)
        raise InputErrors([InputError(f"found an unreadable file ({problem}), expected a "
                                      f"readable {what} YAML file", source)]) from None
    return text


def load_mission(path: str | Path, overrides: Sequence[str] = (), *, catalog: Catalog,
                 model_check: ModelCheck | None | object = CATALOG_CHECKS) -> MissionSpec:
    """Read, override and validate a mission file.

    Args:
        path: the YAML file.
        overrides: ``key.path=value`` strings (``--set``).
        catalog: what the mission may name (states, vehicle drivers,
            perception backends) and the checks run on a valid mission.
        model_check: checks the models directory of the mission; default:
            the one the catalog gives the perception backend (none for
            ``scripted``), and the catalog's checks. None skips both.

    Raises:
        InputErrors: every problem found, each with file:line:column.
    """
    path = Path(path)
    text = _read_yaml_file(path, "mission")
    return load_mission_text(text, source=str(path), base_dir=path.parent, overrides=overrides,
                             catalog=catalog, model_check=model_check)


def load_mission_text(text: str, *, catalog: Catalog, source: str = "<mission>",
                      base_dir: Path | str = ".", overrides: Sequence[str] = (),
                      model_check: ModelCheck | None | object = CATALOG_CHECKS) -> MissionSpec:
    """:func:`load_mission` on YAML text (``source`` names it in errors)."""
    with _catalog.using(catalog):
        return _load_text(text, source, Path(base_dir), overrides, model_check)


def _load_text(text: str, source: str, base_dir: Path, overrides: Sequence[str],
               model_check: ModelCheck | None | object) -> MissionSpec:
    if len(text) > MAX_FILE_CHARS:
        raise InputErrors([InputError(f"found a text of {len(text):,} characters, expected a "
                                      f"mission file of at most {MAX_FILE_CHARS:,}", source)])
    ck = Checker(source)
    root = _compose(text, source, ck)
    if root is _FAILED:
        raise InputErrors(sorted(ck.errors, key=ck.sort_key))
    origins: dict[int, str] = {}
    errors: list[InputError] = []
    root = apply_overrides(root, overrides, origins, errors)
    composed = ck.errors
    ck = Checker(source, origins)
    ck.errors.extend(composed + errors)
    if root is None or _is_null(root):
        ck.error(None, "", "an empty document",
                 "a mission: a mapping with mission, framework and states")
        raise InputErrors(ck.errors)
    catalog = _catalog.active()
    document = document_section(catalog.vehicle_configs(), catalog.mission_sections())
    doc = document.check(root, "", ck)
    spec = _build(doc, root, ck, source, Path(base_dir), model_check) \
        if doc is not INVALID else _partial_checks(root, ck, Path(base_dir))
    if ck.errors:
        raise InputErrors(sorted(ck.errors, key=ck.sort_key))
    return spec


def _partial_checks(root: Node, ck: Checker, base_dir: Path) -> None:
    """When the document has errors, still check the states' classes and graph
    so that every error is reported in one run."""
    states = _find(root, "states")
    if not isinstance(states, MappingNode):
        return None
    framework_node = _find(root, "framework")
    framework = _plain_value(framework_node)
    if framework not in FRAMEWORKS:
        framework = "offline"
    sections: dict[str, _StateSection] = {}
    quiet = Checker(ck.source, ck.origins)  # the document check already reported these
    for key, _k, value in ((k.value, k, v) for k, v in states.value if isinstance(k, ScalarNode)):
        section = _state_section().check(value, join_path("states", key), quiet)
        if section is not INVALID:
            sections[key] = section
    names = [k.value for k, _ in states.value if isinstance(k, ScalarNode)]
    if sections:
        initial_node = _find(root, "initial")
        initial = _plain_value(initial_node) or names[0]
        _Machines(ck, framework).check(
            root, sections, initial if isinstance(initial, str) else None, path="",
            exits=(), base_dir=base_dir, all_names=names)
    return None


#: Deepest nesting of sub-missions (a sub-mission inside a sub-mission ...).
MAX_SUBMISSION_DEPTH = 16
_PARAMETER_REFERENCE = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_]*)\}")


class _Machines:
    """Checks a machine's states — classes, sub-missions, parallel regions —
    its outcomes, guards and graph, recursively; builds the specs."""

    def __init__(self, ck: Checker, framework: str):
        self.ck = ck
        self.framework = framework
        self.files: list[Path] = []  # the sub-mission files being read (cycle check)

    # -------------------------------------------------------------- one machine
    def check(self, node: Node, sections: dict[str, _StateSection], initial: str | None, *,
              path: str, exits: tuple[str, ...], base_dir: Path | None,
              all_names: list[str] | None = None, guards_node: Node | None = None,
              top_transitions: dict[str, str] | None = None, source: str = "",
              parameters: dict[str, Any] | None = None,
              description: str | None = None) -> MachineSpec | None:
        """``node`` holds ``states`` (and ``initial``, ``guards``); ``path`` is its key path."""
        ck = self.ck
        names = all_names or list(sections)
        clash = [o for o in exits if o in names]
        for outcome in clash:
            ck.error(_find(node, "states", outcome, key_node=True),
                     join_path(path, f"states.{outcome}"), f"a state named like the outcome "
                     f"{outcome!r}", "state names apart from the sub-mission's outcomes")
        resolved: dict[str, StateSpec] = {}
        for name, section in sections.items():
            spec = self.state(node, name, section, path=path, names=names, exits=exits,
                              base_dir=base_dir)
            if spec is not None:
                resolved[name] = spec
        guards = self.guards(node, guards_node, path, exits, top_transitions, names)
        if initial is not None and initial not in names:
            close = difflib.get_close_matches(initial, names, n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            ck.error(_find(node, "initial"), join_path(path, "initial"), repr(initial),
                     "one of the states " + ", ".join(names) + hint)
            return None
        if initial is None:
            return None
        # With unresolved classes, terminals are unknown: judge reachability only.
        # a guard of the mission can lead to a state from any other: reachable too
        guarded = set((top_transitions or {}).values())
        self.graph(resolved, sections, initial, node, path, exits,
                   complete=len(resolved) == len(names), also_reached=guarded)
        if len(resolved) != len(names):
            return None
        return MachineSpec(resolved, initial, exits, guards, source, dict(parameters or {}),
                           description)

    def state(self, node: Node, name: str, section: _StateSection, *, path: str,
              names: list[str], exits: tuple[str, ...], base_dir: Path | None
              ) -> StateSpec | None:
        ck = self.ck
        where = join_path(path, join_path("states", name))
        state_path = name  # placed under its sub-mission's path by _placed
        state_node = _find(node, "states", name)
        kinds = [key for key, value in (("class", section.class_), ("mission", section.mission),
                                        ("states", section.states),
                                        ("parallel", section.parallel)) if value is not None]
        if kinds == ["mission", "states"]:
            kinds = ["mission"]  # states beside mission patch the sub-mission file's states
        if len(kinds) != 1:
            found = ("none of them" if not kinds else " and ".join(kinds))
            ck.error(state_node, where, found, "one of class (a state class), mission or "
                     "states (a sub-mission), parallel (regions)")
            return None
        machine = regions = policy = None
        cls = params = None
        if section.class_ is not None:
            for key in ("outcomes", "initial", "parameters", "guards", "policy"):
                if getattr(section, key) is not None:
                    ck.error(_find(node, "states", name, key, key_node=True),
                             join_path(where, key), f"{key} on a state with a class",
                             "it only on a sub-mission (mission or states) or a parallel state")
            cls, problem = resolve_state_class(section.class_, base_dir)
            if cls is None:
                ck.error(_find(node, "states", name, "class"), join_path(where, "class"),
                         repr(section.class_), problem)
                return None
            params_node = section.params
            if params_node is None:
                params_node = MappingNode("tag:yaml.org,2002:map", [],
                                          start_mark=state_node.start_mark if state_node else None)
                if state_node is not None and id(state_node) in ck.origins:
                    ck.origins[id(params_node)] = ck.origins[id(state_node)]
            params = Section(cls.Params, what=f"the parameters of {section.class_}").check(
                params_node, join_path(where, "params"), ck)
            class_name = section.class_
        elif section.parallel is not None:
            if section.policy is None:
                ck.error(state_node, join_path(where, "policy"), "a parallel state without "
                         "a policy", "policy: all, first or {map: ..., default: ...}")
            for key in ("outcomes", "initial", "parameters", "guards", "params"):
                if getattr(section, key) is not None:
                    ck.error(_find(node, "states", name, key, key_node=True),
                             join_path(where, key), f"{key} on a parallel state",
                             "it on each region (under parallel)")
            regions = {}
            for region, region_node in section.parallel.items():
                region_where = join_path(join_path(where, "parallel"), region)
                region_section = _state_section().check(region_node, region_where, ck)
                if region_section is INVALID:
                    regions = None
                    continue
                extra = [k for k in ("class_", "parallel", "timeout", "retries", "on_error",
                                     "transitions", "policy")
                         if getattr(region_section, k) is not None]
                if extra or (region_section.mission is None and region_section.states is None):
                    ck.error(region_node, region_where, "a region with " + (
                        ", ".join(k.rstrip("_") for k in extra) if extra else "no states"),
                        "a sub-mission: {mission: file.yaml, params: ...} or {states: ..., "
                        "outcomes: [...]}")
                    regions = None
                    continue
                inner = self.submission(region_node, region_section, region_where,
                                        f"{state_path}.{region}", base_dir)
                if inner is None:
                    regions = None
                elif regions is not None:
                    regions[region] = inner
            if regions is None:
                return None
            if section.policy is not None:
                policy = self.policy(section.policy, join_path(where, "policy"), regions)
                if policy is None:
                    return None
            class_name = "parallel"
        else:
            if section.mission is not None:
                for key in ("outcomes", "initial", "parameters", "guards"):
                    if getattr(section, key) is not None:
                        ck.error(_find(node, "states", name, key, key_node=True),
                                 join_path(where, key), f"{key} beside mission",
                                 f"it in {section.mission} (the sub-mission file)")
            if section.policy is not None:
                ck.error(_find(node, "states", name, "policy", key_node=True),
                         join_path(where, "policy"), "policy on a sub-mission",
                         "policy only on a parallel state")
            machine = self.submission(state_node, section, where, state_path, base_dir)
            if machine is None:
                return None
            class_name = f"mission {section.mission}" if section.mission else "sub-mission"
        transitions = dict(section.transitions or {})
        timeout = section.timeout
        spec = StateSpec(name, cls, class_name, params, timeout, transitions,
                         section.description, section.retries, section.on_error, machine,
                         regions, policy, state_path)
        self.outcomes(node, spec, section, where, names, exits)
        return spec

    def outcomes(self, node: Node, spec: StateSpec, section: _StateSection, where: str,
                 names: list[str], exits: tuple[str, ...]) -> None:
        """Terminal states have no exits; every other state maps each outcome it
        can raise, to a state or (in a sub-mission) one of its outcomes."""
        ck, name = self.ck, spec.name
        transitions, timeout, framework = spec.transitions, spec.timeout, self.framework
        what = spec.class_name
        if spec.terminal:
            for key, value in (("transitions", transitions), ("timeout", timeout),
                               ("retries", spec.retries), ("on_error", spec.on_error)):
                if value:
                    ck.error(_find(node, "states", name, key, key_node=True),
                             join_path(where, key), f"{key.replace('_', ' ')} on a terminal "
                             "state" if key != "transitions" else "transitions on a terminal "
                             "state", f"none: the outcomes of {what} "
                             f"({', '.join(spec.cls.outcomes)}) end the mission"
                             if key == "transitions" else "none: a terminal state ends the "
                             "mission at once")
            return
        for key, outcome in (("timeout.outcome", timeout.outcome if timeout else None),
                             ("retries.then", spec.retries.then if spec.retries else None),
                             ("on_error", spec.on_error)):
            if outcome is not None and _reserved(outcome):
                ck.error(_find(node, "states", name, *key.split(".")), join_path(where, key),
                         repr(outcome), "an outcome name other than state, trigger, may_*, "
                         "is_*, to_*")
        allowed = set(spec.declared_outcomes()) | {o for o in (
            timeout.outcome if timeout else None, spec.retries.then if spec.retries else None,
            spec.on_error) if o}
        targets = names + [o for o in exits if o not in names]
        for outcome, dest in transitions.items():
            at = join_path(join_path(where, "transitions"), outcome)
            if outcome not in allowed:
                close = difflib.get_close_matches(outcome, sorted(allowed), n=1)
                hint = f" (did you mean {close[0]}?)" if close else ""
                ck.error(_find(node, "states", name, "transitions", outcome, key_node=True),
                         at, f"the outcome {outcome!r}, which {what} never raises",
                         "one of " + ", ".join(sorted(allowed)) + hint)
            if dest not in targets:
                close = difflib.get_close_matches(dest, targets, n=1)
                hint = f" (did you mean {close[0]}?)" if close else ""
                also = (" or one of the sub-mission's outcomes " + ", ".join(exits)) \
                    if exits else ""
                ck.error(_find(node, "states", name, "transitions", outcome), at,
                         f"a transition to {dest!r}, a state that does not exist",
                         "one of the states " + ", ".join(names) + also + hint)
        for outcome in spec.outcomes(framework):
            if outcome not in transitions:
                found = (_find(node, "states", name, "transitions")
                         or _find(node, "states", name, key_node=True))
                ck.error(found, join_path(join_path(where, "transitions"), outcome),
                         f"no transition for the outcome {outcome!r} of {what}",
                         f"{outcome}: NEXT_STATE (the {framework} framework can raise it)")
        if spec.retries is not None:
            node_at = _find(node, "states", name, "retries", key_node=True)
            if name not in transitions.values():
                ck.error(node_at, join_path(where, "retries"), "retries on a state none of "
                         "whose outcomes leads back to it", f"an outcome mapped to {name} "
                         "(a retry), or no retries")
            elif transitions.get(spec.retries.then) == name:
                ck.error(_find(node, "states", name, "transitions", spec.retries.then),
                         join_path(join_path(where, "transitions"), spec.retries.then),
                         f"retries.then {spec.retries.then!r} leading back to {name}",
                         "the outcome after the last retry to lead to another state")

    # -------------------------------------------------------------- sub-missions
    def submission(self, state_node: Node | None, section: _StateSection, where: str,
                   state_path: str, base_dir: Path | None) -> MachineSpec | None:
        """The machine of a ``mission: file.yaml`` or inline ``states:`` sub-mission,
        with its parameters substituted."""
        ck = self.ck
        if len(self.files) >= MAX_SUBMISSION_DEPTH:
            ck.error(state_node, where, f"sub-missions nested more than "
                     f"{MAX_SUBMISSION_DEPTH} deep", "fewer levels of sub-missions")
            return None
        pushed = False
        if section.mission is not None:
            file = Path(section.mission).expanduser()
            if not file.is_absolute():
                file = (base_dir or Path(".")) / file
            resolved_file = file.resolve()
            if resolved_file in self.files:
                chain = " -> ".join(p.name for p in self.files + [resolved_file])
                ck.error(_find(state_node, "mission"), join_path(where, "mission"),
                         f"a sub-mission that includes itself ({chain})",
                         "sub-missions that do not include their own file")
                return None
            text = _read_submission(file, _find(state_node, "mission"),
                                    join_path(where, "mission"), ck)
            if text is None:
                return None
            source = str(file)
            file_ck = Checker(source)
            root = _compose(text, source, file_ck)
            ck.errors.extend(file_ck.errors)
            if root is _FAILED or root is None:
                if root is None:
                    ck.error(_find(state_node, "mission"), join_path(where, "mission"),
                             f"an empty file {section.mission}",
                             "a sub-mission: a mapping with outcomes and states")
                return None
            _locate_file(root, source, ck.origins)
            if isinstance(root, MappingNode):
                for key in ("mission", "framework"):
                    if _find(root, key) is not None:
                        ck.error(_find(root, key, key_node=True), key, f"{key}: in a sub-mission "
                                 "file", "a sub-mission (outcomes, parameters, guards, states); "
                                 "a mission file cannot be used as a sub-mission")
                        return None
            if section.states is not None:
                _patch(_find(root, "states"), section.states)
            doc = SUBMISSION_DOCUMENT.check(root, "", ck)
            if doc is INVALID:
                return None
            machine_node, prefix = root, ""
            outcomes, initial, parameters_node = doc.outcomes, doc.initial, doc.parameters
            guards_node, states_node, description = doc.guards, doc.states, doc.description
            inner_dir = file.parent
            self.files.append(resolved_file)
            pushed = True
        else:
            if section.outcomes is None:
                ck.error(state_node, join_path(where, "outcomes"), "an inline sub-mission "
                         "without outcomes", "outcomes: [...], the names its transitions may "
                         "lead to instead of a state")
                return None
            source = ck.source
            machine_node, prefix = state_node, where
            outcomes, initial, parameters_node = section.outcomes, section.initial, \
                section.parameters
            guards_node, states_node, description = section.guards, section.states, \
                section.description
            inner_dir = base_dir
        try:
            values = self.parameters(parameters_node, section.params, prefix, where)
            if values is None:
                return None
            _substitute(states_node, values, join_path(prefix, "states"), ck)
            if guards_node is not None:
                _substitute(guards_node, values, join_path(prefix, "guards"), ck)
            sections = MapOf(Str(pattern=STATE_NAME_PATTERN,
                                 what="a state name (letters, digits, _)"),
                             _state_section()).check(states_node, join_path(prefix, "states"),
                                                     ck)
            if sections is INVALID:
                return None
            if not sections:
                ck.error(states_node, join_path(prefix, "states"), "no states",
                         "at least the sub-mission's first state")
                return None
            machine = self.check(machine_node, sections, initial or next(iter(sections)),
                                 path=prefix, exits=tuple(outcomes), base_dir=inner_dir,
                                 guards_node=guards_node, source=source,
                                 parameters={k: _plain_value(v) for k, v in values.items()},
                                 description=description)
        finally:
            if pushed:
                self.files.pop()
        if machine is None:
            return None
        # Paths of the inner states are relative to the sub-mission: place them under it.
        return _placed(machine, state_path)

    def parameters(self, declared: Node | None, given: Node | None, prefix: str,
                   where: str) -> dict[str, Node] | None:
        """Parameter name → value node: the sub-mission's defaults, overridden by
        the state's ``params``."""
        ck = self.ck
        values: dict[str, Node] = {}
        if declared is not None:
            for key, _key_node, value in mapping_items(declared, join_path(prefix, "parameters"),
                                                        ck):
                if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", key):
                    ck.error(_key_node, join_path(join_path(prefix, "parameters"), key),
                             repr(key), "a parameter name (letters, digits, _)")
                    return None
                values[key] = value
        ok = True
        if given is not None:
            for key, key_node, value in mapping_items(given, join_path(where, "params"), ck):
                if key not in values:
                    names = sorted(values)
                    close = difflib.get_close_matches(key, names, n=1)
                    hint = f" (did you mean {close[0]}?)" if close else ""
                    ck.error(key_node, join_path(join_path(where, "params"), key),
                             f"the unknown parameter {key!r}",
                             ("one of the sub-mission's parameters " + ", ".join(names)
                              if names else "none: the sub-mission declares no parameters")
                             + hint)
                    ok = False
                    continue
                values[key] = value
        return values if ok else None

    def policy(self, node: Node, where: str, regions: dict[str, MachineSpec]
               ) -> PolicySpec | None:
        ck = self.ck
        if isinstance(node, ScalarNode):
            return PolicySpec(_plain_value(node))
        keys = {k: (kn, v) for k, kn, v in mapping_items(node, where, ck)}
        ok = True
        for key, (key_node, _v) in keys.items():
            if key not in ("map", "default"):
                ck.error(key_node, join_path(where, key), f"the unknown key {key!r}",
                         "map and default")
                ok = False
        for key in ("map", "default"):
            if key not in keys:
                ck.error(node, join_path(where, key), "no such key",
                         "map: {outcome: {REGION: region_outcome}} and default: outcome")
                ok = False
        if not ok:
            return None
        default = Str(pattern=OUTCOME_PATTERN, what="an outcome name").check(
            keys["default"][1], join_path(where, "default"), ck)
        entries = MapOf(Str(pattern=OUTCOME_PATTERN, what="an outcome name"),
                        MapOf(Str(pattern=STATE_NAME_PATTERN, what="a region name"),
                              Str(pattern=OUTCOME_PATTERN, what="an outcome name"))).check(
            keys["map"][1], join_path(where, "map"), ck)
        if default is INVALID or entries is INVALID:
            return None
        map_node = keys["map"][1]
        for outcome, conditions in entries.items():
            if not conditions:
                ck.error(_find(map_node, outcome), join_path(join_path(where, "map"), outcome),
                         "no condition", "{REGION: region_outcome, ...}")
                ok = False
            for region, region_outcome in conditions.items():
                at = join_path(join_path(join_path(where, "map"), outcome), region)
                if region not in regions:
                    close = difflib.get_close_matches(region, list(regions), n=1)
                    hint = f" (did you mean {close[0]}?)" if close else ""
                    ck.error(_find(map_node, outcome, region, key_node=True), at,
                             f"the region {region!r}", "one of the regions "
                             + ", ".join(regions) + hint)
                    ok = False
                elif region_outcome not in regions[region].outcomes:
                    exits = regions[region].outcomes
                    close = difflib.get_close_matches(region_outcome, list(exits), n=1)
                    hint = f" (did you mean {close[0]}?)" if close else ""
                    ck.error(_find(map_node, outcome, region), at,
                             f"{region_outcome!r}, which region {region} never ends with",
                             "one of its outcomes " + ", ".join(exits) + hint)
                    ok = False
        return PolicySpec("map", entries, default) if ok else None

    # -------------------------------------------------------------- guards
    def guards(self, node: Node, guards_node: Node | None, path: str, exits: tuple[str, ...],
               top_transitions: dict[str, str] | None, names: list[str]
               ) -> dict[str, GuardSpec]:
        ck = self.ck
        where = join_path(path, "guards")
        if guards_node is None:
            if top_transitions:
                for outcome in top_transitions:
                    ck.error(_find(node, "transitions", outcome, key_node=True),
                             join_path("transitions", outcome), f"the outcome {outcome!r}, "
                             "which no guard of the mission raises",
                             "only the mission's guards' outcomes here")
            return {}
        found: dict[str, GuardSpec] = {}
        failed = False
        for name, key_node, value in mapping_items(guards_node, where, ck):
            at = join_path(where, name)
            kind_node = _find(value, "kind") if isinstance(value, MappingNode) else None
            kind = _plain_value(kind_node) if kind_node is not None else name
            if kind not in GUARD_KINDS:
                close = difflib.get_close_matches(str(kind), list(GUARD_KINDS), n=1)
                hint = f" (did you mean {close[0]}?)" if close else ""
                ck.error(kind_node or key_node, join_path(at, "kind") if kind_node else at,
                         f"the guard kind {kind!r}", "one of " + ", ".join(GUARD_KINDS)
                         + (" (or kind: one of them)" if kind_node is None else "") + hint)
                failed = True
                continue
            params = Section(GUARD_KINDS[kind].Params, what=f"a {kind} guard").check(
                value, at, ck)
            if params is INVALID:
                failed = True
                continue
            found[name] = GuardSpec(name, kind, params)
        if top_transitions is not None:  # the mission's: outcomes mapped at the top level
            raised = {g.outcome for g in found.values()}
            for guard in found.values():
                if guard.outcome not in top_transitions:
                    ck.error(_find(node, "transitions") or _find(node, "guards", key_node=True),
                             join_path("transitions", guard.outcome),
                             f"no transition for the outcome {guard.outcome!r} of the guard "
                             f"{guard.name}", f"{guard.outcome}: STATE in the mission's "
                             "transitions")
            for outcome, dest in top_transitions.items():
                if outcome not in raised and not failed:  # else: reported with its guard
                    ck.error(_find(node, "transitions", outcome, key_node=True),
                             join_path("transitions", outcome), f"the outcome {outcome!r}, "
                             "which no guard of the mission raises",
                             "one of " + ", ".join(sorted(raised)))
                if dest not in names:
                    close = difflib.get_close_matches(dest, names, n=1)
                    hint = f" (did you mean {close[0]}?)" if close else ""
                    ck.error(_find(node, "transitions", outcome),
                             join_path("transitions", outcome),
                             f"a transition to {dest!r}, a state that does not exist",
                             "one of the states " + ", ".join(names) + hint)
        else:
            for guard in found.values():
                if guard.outcome not in exits:
                    ck.error(_find(guards_node, guard.name, "outcome"),
                             join_path(join_path(where, guard.name), "outcome"),
                             repr(guard.outcome), "one of the sub-mission's outcomes "
                             + ", ".join(exits) if exits else "an outcome of the machine")
        return found

    # -------------------------------------------------------------- graph
    def graph(self, states: dict[str, StateSpec], sections: dict[str, _StateSection],
              initial: str, node: Node, path: str, exits: tuple[str, ...],
              complete: bool, also_reached: set[str] = frozenset()) -> None:
        ck = self.ck
        ends_here = {n for n, s in states.items()
                     if s.terminal or any(inner.terminal for inner in _inner(s))}
        edges = {n: {d for d in (s.transitions or {}).values() if d in sections}
                 for n, s in sections.items()}
        exiting = {n for n, s in sections.items()
                   if any(d in exits for d in (s.transitions or {}).values())}
        if initial not in edges:
            return
        targets = set(sections) | set(exits)
        if any(d not in targets for s in sections.values() for d in (s.transitions or {}).values()):
            return  # a transition to a missing state is reported; the rest would only cascade
        every_terminal = [s for s in states.values() if s.terminal] + [
            inner for s in states.values() for inner in _inner(s) if inner.terminal]
        if complete and not exits and not every_terminal:
            ck.error(_find(node, "states", key_node=True), "states", "no terminal state",
                     "a state of class Conclusion (or another terminal class) to end the mission")
            return
        starts = {initial} | {n for n in also_reached if n in edges}
        reachable, queue = set(starts), deque(starts)
        while queue:
            for dest in edges[queue.popleft()]:
                if dest not in reachable:
                    reachable.add(dest)
                    queue.append(dest)
        for name in sections:
            if name not in reachable:
                ck.error(_find(node, "states", name, key_node=True),
                         join_path(path, join_path("states", name)),
                         f"a state that no transition from {initial} leads to",
                         f"every state reachable from the initial state {initial}")
        if not complete or not (ends_here | exiting):
            if complete and exits and not (ends_here | exiting):
                ck.error(_find(node, "states", key_node=True), join_path(path, "states"),
                         "no state leading to one of the sub-mission's outcomes",
                         "a transition to one of " + ", ".join(exits))
            return
        reverse: dict[str, set[str]] = {n: set() for n in states}
        for src, dests in edges.items():
            for dest in dests:
                if dest in reverse:
                    reverse[dest].add(src)
        ends = ends_here | exiting
        queue = deque(ends)
        while queue:
            for src in reverse.get(queue.popleft(), ()):
                if src not in ends:
                    ends.add(src)
                    queue.append(src)
        goal = ("a terminal state or one of the sub-mission's outcomes" if exits else
                " or ".join(sorted(n for n in ends_here)) or "a terminal state")
        for name in states:
            if name in reachable and name not in ends:
                ck.error(_find(node, "states", name, key_node=True),
                         join_path(path, join_path("states", name)),
                         "no path from this state to a terminal state"
                         if not exits else "no path from this state out of the sub-mission",
                         "every state to lead to " + goal)


def _inner(state: StateSpec):
    """The states inside a sub-mission or parallel state, at any depth."""
    for machine in ([state.machine] if state.machine else []) + list(
            (state.regions or {}).values()):
        yield from machine.walk()


def _placed(machine: MachineSpec, prefix: str) -> MachineSpec:
    """The machine with each state's path under ``prefix`` (``FIND`` + ``SEARCH``)."""
    states = {}
    for name, state in machine.states.items():
        inner = _placed(state.machine, f"{prefix}.{name}") if state.machine else None
        regions = ({region: _placed(m, f"{prefix}.{name}.{region}")
                    for region, m in state.regions.items()} if state.regions else None)
        states[name] = dataclasses.replace(state, path=f"{prefix}.{name}", machine=inner,
                                           regions=regions)
    return dataclasses.replace(machine, states=states)


def _read_submission(file: Path, node: Node | None, where: str, ck: Checker) -> str | None:
    """The text of a sub-mission file, or None with the problem reported at ``mission:``."""
    try:
        return _read_yaml_file(file, "sub-mission")
    except InputErrors as errors:
        for error in errors.errors:
            found, _, expected = error.problem.removeprefix("found ").partition(
                ", expected ")
            ck.error(node, where, f"{file.name}: {found}", expected or "a sub-mission file")
        return None


def _patch(base: Node | None, patch: Node) -> None:
    """Merge ``patch`` (a mapping) into ``base`` key by key, as ``--set`` would:
    a mission's ``states:`` beside ``mission: file.yaml`` overrides the file's
    states (their class, params, timeout, transitions ...)."""
    if not isinstance(base, MappingNode) or not isinstance(patch, MappingNode):
        return
    for key, value in patch.value:
        entry = next((i for i, (k, _) in enumerate(base.value) if isinstance(k, ScalarNode)
                      and isinstance(key, ScalarNode) and k.value == key.value), None)
        if entry is None:
            base.value.append((key, value))
        elif isinstance(value, MappingNode) and isinstance(base.value[entry][1], MappingNode):
            _patch(base.value[entry][1], value)
        else:
            base.value[entry] = (base.value[entry][0], value)


def _locate_file(root: Node, source: str, origins: dict[int, str]) -> None:
    """Locate every node of a sub-mission file's tree in that file (the mission's
    checker reports its errors there)."""
    stack = [root]
    while stack:
        node = stack.pop()
        mark = node.start_mark
        origins[id(node)] = f"{source}:{mark.line + 1}:{mark.column + 1}"
        if isinstance(node, MappingNode):
            for k, v in node.value:
                stack.extend((k, v))
        elif isinstance(node, SequenceNode):
            stack.extend(node.value)


def _substitute(node: Node | None, values: dict[str, Node], path: str, ck: Checker) -> None:
    """Replace each ``${name}`` scalar under ``node`` by the parameter's value node."""
    if node is None:
        return
    stack: list[tuple[Node, str]] = [(node, path)]
    while stack:
        parent, at = stack.pop()
        if isinstance(parent, MappingNode):
            children = [(i, v, join_path(at, k.value if isinstance(k, ScalarNode) else "?"))
                        for i, (k, v) in enumerate(parent.value)]
        elif isinstance(parent, SequenceNode):
            children = [(i, v, join_path(at, i)) for i, v in enumerate(parent.value)]
        else:
            continue
        for i, child, child_at in children:
            if isinstance(child, ScalarNode) and child.tag == "tag:yaml.org,2002:str" \
                    and "${" in child.value:
                match = _PARAMETER_REFERENCE.fullmatch(child.value)
                if match is None or match.group(1) not in values:
                    names = sorted(values)
                    wanted = match.group(1) if match else child.value
                    close = difflib.get_close_matches(wanted, names, n=1)
                    hint = f" (did you mean ${{{close[0]}}}?)" if close else ""
                    ck.error(child, child_at, f"{child.value!r}", (
                        "${name} of one of the sub-mission's parameters " + ", ".join(names)
                        if names else "a value (the sub-mission declares no parameters)")
                        + hint)
                    child.tag = REPORTED_TAG  # reported once, not again as a wrong type
                    continue
                replacement = values[match.group(1)]
                if isinstance(parent, MappingNode):
                    parent.value[i] = (parent.value[i][0], replacement)
                else:
                    parent.value[i] = replacement
            else:
                stack.append((child, child_at))


def _build(doc: _Document, root: Node, ck: Checker, source: str, base_dir: Path,
           model_check: ModelCheck | None | object) -> MissionSpec | None:
    initial = doc.initial or (next(iter(doc.states)) if doc.states else None)
    if not doc.states:
        ck.error(_find(root, "states"), "states", "no states",
                 "at least an initial state and a terminal state")
    machine = _Machines(ck, doc.framework).check(
        root, doc.states, initial, path="", exits=(), base_dir=base_dir, guards_node=doc.guards,
        top_transitions=dict(doc.transitions or {}), source=source)
    states = machine.states if machine is not None else {}
    guards = machine.guards if machine is not None else {}
    p = doc.parameters
    if p.approach_tolerance >= p.approach_distance:
        ck.error(_find(root, "parameters", "approach_tolerance") or _find(root, "parameters"),
                 "parameters.approach_tolerance", f"{p.approach_tolerance:g}",
                 f"less than parameters.approach_distance ({p.approach_distance:g} m)")
    target_node = _find(root, "parameters", "target") or _find(root, "parameters") or root
    if doc.framework == "offline":
        if p.target is None or p.target == "random":
            ck.error(target_node, "parameters.target",
                     "no target" if p.target is None else "'random'",
                     "the label of the target diver (offline missions pre-assign it)")
    else:
        names = online_diver_names(p.divers)
        _check_online_target(p.target, names, target_node, "parameters.target", ck)
        if p.model not in ONLINE_MODEL_NAMES:
            ck.error(_find(root, "parameters", "model"), "parameters.model", repr(p.model),
                     "a model trainable online: " + ", ".join(ONLINE_MODEL_NAMES))
    for i, event in enumerate(doc.events):
        changes = event.set.changes()
        set_node = _find(root, "events", i, "set")
        path = f"events[{i}].set"
        if not changes:
            ck.error(set_node, path, "no change",
                     "at least one of " + ", ".join(CHANGEABLE_PARAMETERS))
        if doc.framework == "online" and "target" in changes:
            _check_online_target(changes["target"], online_diver_names(p.divers),
                                 _find(root, "events", i, "set", "target"), path + ".target", ck)
        if doc.framework == "offline" and changes.get("target") == "random":
            ck.error(_find(root, "events", i, "set", "target"), path + ".target", "'random'",
                     "a diver label (offline models know their divers)")
        distance = changes.get("approach_distance", p.approach_distance)
        tolerance = changes.get("approach_tolerance", p.approach_tolerance)
        if tolerance >= distance:
            ck.error(set_node, path, f"approach_tolerance {tolerance:g} m with "
                     f"approach_distance {distance:g} m", "a tolerance less than the distance")
    catalog = _catalog.active()
    sections = {key: getattr(doc, key) for key, _ in catalog.mission_sections()}
    for key, section in sections.items():
        _check_section(key, section, root, ck)
    spec = MissionSpec(doc.mission, doc.framework, doc.description, p, doc.vehicle,
                       doc.perception, doc.control, doc.events, initial or "",
                       states, source, base_dir, _locations(root, ck), sections,
                       guards, dict(doc.transitions or {}), catalog=catalog,
                       named_modes=tuple(dict.fromkeys(ck.named_modes)))
    if model_check is CATALOG_CHECKS:
        # what building the parts would refuse, checked before anything is built
        model_check = model_check_for(spec, catalog)
        ck.errors.extend(preflight(spec, catalog))
    if model_check is not None:
        problem = model_check(spec.models_path, p.model, doc.framework)
        if problem is not None:
            found, expected = problem
            ck.error(_find(root, "parameters", "models_dir") or _find(root, "parameters")
                     or root, "parameters.models_dir", found, expected)
    return spec


def _check_online_target(target: str | None, names: list[str], node: Node | None, path: str,
                         ck: Checker) -> None:
    if target is not None and target != "random" and target not in names:
        ck.error(node, path, repr(target),
                 "random or one of " + ", ".join(names) + " (the names the robot gives the "
                 "divers in the order it meets them)")


def _check_section(key: str, section: Any, root: Node, ck: Checker) -> None:
    """A part's section's rules across its fields (its ``problems``,
    :data:`mission.fields.SectionProblem`), each located at the deepest of its
    keys the file has."""
    problems = getattr(section, "problems", None)
    if problems is None:
        return
    for keys, found, expected in problems(key):
        path = key
        for part in keys:
            path = join_path(path, part)
        node = next((n for n in (_find(root, key, *keys[:i]) for i in range(len(keys), -1, -1))
                     if n is not None), None)
        ck.error(node, path, found, expected)
