"""The mission's state diagram, drawn from the same spec the engine runs.

Sub-missions are nested boxes (their outcomes lead out of the box: ``[*]``
in Mermaid, a small exit node in DOT, and the parent's edges leave the box);
parallel regions are drawn side by side inside their state's box (Mermaid's
``--`` separator, DOT clusters). The mission's guards label the diagram.
"""

from __future__ import annotations

import shutil
import subprocess
from collections import defaultdict
from pathlib import Path

from perception.errors import InputError

from .declarations import MachineSpec, MissionSpec, StateSpec


def _node_ids(spec: MissionSpec) -> dict[str, str]:
    """Diagram ids by state path: a state's name where no other state has it (the
    name the log and the live page use), else its path (``FIND.SEARCH`` →
    ``FIND__SEARCH``)."""
    every = [s.path for s in spec.machine.walk()]
    names = [p.rpartition(".")[2] for p in every]
    return {p: (n if names.count(n) == 1 else p.replace(".", "__"))
            for p, n in zip(every, names)}


class _Ids(dict):
    """Path → id, with region paths (not states) spelled out."""

    def __missing__(self, path: str) -> str:
        return path.replace(".", "__")


def _label(state: StateSpec, outcome: str) -> str:
    label = outcome
    if state.timeout is not None and outcome == state.timeout.outcome:
        also = "also " if outcome in state.declared_outcomes() else ""
        label += f" ({also}after {state.timeout.after:g} s)"
    if state.on_error == outcome:
        label += " (on error)"
    if state.retries is not None and outcome == state.retries.then:
        label += f" (after {state.retries.max} retries)"
    return label


def _edges(machine: MachineSpec, at: str) -> list[tuple[str, str, str]]:
    """(source path, dest path or ``@outcome``, label) of one machine, with the
    outcomes between two states merged; timeouts show their delay."""
    merged: dict[tuple[str, str], list[str]] = defaultdict(list)
    for name, state in machine.states.items():
        for outcome, dest in state.transitions.items():
            target = "@" + dest if dest in machine.outcomes else (f"{at}.{dest}" if at else dest)
            merged[(state.path, target)].append(_label(state, outcome))
    return [(src, dst, " / ".join(labels)) for (src, dst), labels in merged.items()]


def _guards_text(machine: MachineSpec) -> list[str]:
    return [f"guard {g.name}: {g.describe()} → {g.outcome}" for g in machine.guards.values()]


# ------------------------------------------------------------------ Mermaid
def _mermaid_machine(machine: MachineSpec, at: str, indent: str, ids: dict[str, str]
                     ) -> list[str]:
    lines = []
    for name, state in machine.states.items():
        sid = ids[state.path]
        if state.machine is not None:
            lines.append(f"{indent}state \"{name} ({state.class_name})\" as {sid} {{")
            lines += _mermaid_machine(state.machine, state.path, indent + "    ", ids)
            lines.append(f"{indent}}}")
        elif state.regions is not None:
            lines.append(f"{indent}state \"{name} (parallel, {_policy_text(state)})\" as {sid} {{")
            for i, (region, inner) in enumerate(state.regions.items()):
                if i:
                    lines.append(f"{indent}    --")
                rid = ids[f"{state.path}.{region}"]
                lines.append(f"{indent}    state \"{region}\" as {rid} {{")
                lines += _mermaid_machine(inner, f"{state.path}.{region}", indent + "        ",
                                          ids)
                lines.append(f"{indent}    }}")
            lines.append(f"{indent}}}")
        else:
            lines.append(f"{indent}{sid} : " + (state.class_name if sid == name
                                                 else f"{name} ({state.class_name})"))
    if at:
        lines.append(f"{indent}[*] --> {ids[f'{at}.{machine.initial}']}")
    for src, dst, label in _edges(machine, at):
        dest = "[*]" if dst.startswith("@") else ids[dst]
        if dst.startswith("@"):
            label = f"{label} → {dst[1:]}" if label != dst[1:] else label
        lines.append(f"{indent}{ids[src]} --> {dest} : {label}")
    for text in _guards_text(machine) if at else []:
        lines.append(f"{indent}note right of {ids[f'{at}.{machine.initial}']} : {text}")
    return lines


def _policy_text(state: StateSpec) -> str:
    policy = state.policy
    if policy is None:
        return ""
    if policy.kind != "map":
        return policy.kind
    entries = "; ".join(f"{o} when " + ", ".join(f"{r} {ro}" for r, ro in c.items())
                        for o, c in policy.map.items())
    return f"{entries}; else {policy.default}"


def to_mermaid(spec: MissionSpec) -> str:
    """A Mermaid ``stateDiagram-v2`` of the mission."""
    lines = ["---", f"title: {spec.name} ({spec.framework})", "---", "stateDiagram-v2"]
    machine = spec.machine
    ids = _Ids(_node_ids(spec))
    lines += _mermaid_machine(machine, "", "    ", ids)
    lines.insert(4 + 0, f"    [*] --> {ids[spec.initial]}")
    for guard in machine.guards.values():
        dest = spec.transitions.get(guard.outcome)
        if dest:
            lines.append(f"    note left of {ids[dest]} : guard {guard.name} "
                         f"({guard.describe()}) → {guard.outcome}, from any state")
    for name in spec.terminal_states:
        outcomes = " / ".join(spec.states[name].cls.outcomes)
        lines.append(f"    {ids[name]} --> [*] : {outcomes}")
    return "\n".join(lines) + "\n"


def to_markdown(spec: MissionSpec) -> str:
    """Mermaid in a Markdown code fence (renders on GitHub and in most editors)."""
    return f"# {spec.name}\n\n```mermaid\n{to_mermaid(spec)}```\n"


# ------------------------------------------------------------------ DOT
def _dot_quote(text: str) -> str:
    escaped = text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
    return f'"{escaped}"'


def _first_leaf(state: StateSpec) -> str:
    """A node inside a box, for edges that enter or leave it (``lhead``/``ltail``)."""
    if state.machine is not None:
        return _first_leaf(state.machine.states[state.machine.initial])
    if state.regions is not None:
        inner = next(iter(state.regions.values()))
        return _first_leaf(inner.states[inner.initial])
    return state.path


def _dot_machine(machine: MachineSpec, at: str, indent: str, lines: list[str],
                 edges: list[str], ids: dict[str, str]) -> None:
    for name, state in machine.states.items():
        if state.machine is not None or state.regions is not None:
            cid = "cluster_" + ids[state.path]
            title = (f"{name}\n{state.class_name}" if state.machine is not None
                     else f"{name}\nparallel: {_policy_text(state)}")
            lines.append(f"{indent}subgraph {cid} {{")
            lines.append(f"{indent}  label={_dot_quote(title)}; style=rounded;")
            if state.machine is not None:
                _dot_machine(state.machine, state.path, indent + "  ", lines, edges, ids)
            else:
                for region, inner in state.regions.items():
                    rpath = f"{state.path}.{region}"
                    lines.append(f"{indent}  subgraph cluster_{ids[rpath]} {{")
                    lines.append(f"{indent}    label={_dot_quote(region)}; style=dashed;")
                    _dot_machine(inner, rpath, indent + "    ", lines, edges, ids)
                    lines.append(f"{indent}  }}")
            lines.append(f"{indent}}}")
        else:
            shape = ", peripheries=2" if state.terminal else ""
            label = _dot_quote(name + "\n" + state.class_name)
            lines.append(f"{indent}{ids[state.path]} [label={label}{shape}];")
    if at:
        start = f"__start_{ids[at]}"
        lines.append(f"{indent}{start} [shape=point, width=0.08, label=\"\"];")
        edges.append(f"  {start} -> {_dot_endpoint(machine.states[machine.initial], 'head', ids)};")
        for outcome in machine.outcomes:
            lines.append(f"{indent}{ids[at]}__exit_{outcome} [shape=circle, width=0.1, "
                         f"label=\"\", xlabel={_dot_quote(outcome)}];")
    for src, dst, label in _edges(machine, at):
        source = _dot_endpoint(machine.states[src.rpartition(".")[2]], "tail", ids)
        if dst.startswith("@"):
            target = f"{ids[at]}__exit_{dst[1:]}"
        else:
            target = _dot_endpoint(machine.states[dst.rpartition(".")[2]], "head", ids)
        edges.append(f"  {_merge_attributes(source, target, label)};")


def _dot_endpoint(state: StateSpec, end: str, ids: dict[str, str]) -> str:
    """``node`` or ``node [lhead=cluster]`` pieces for an edge end at a state or a box."""
    if state.cls is not None:
        return ids[state.path]
    return f"{ids[_first_leaf(state)]}|l{end}=cluster_{ids[state.path]}"


def _merge_attributes(source: str, target: str, label: str) -> str:
    src, _, tail = source.partition("|")
    dst, _, head = target.partition("|")
    attributes = [f"label={_dot_quote(label)}"] if label else []
    attributes += [a for a in (tail, head) if a]
    return f"{src} -> {dst}" + (f" [{', '.join(attributes)}]" if attributes else "")


def to_dot(spec: MissionSpec) -> str:
    """The diagram in Graphviz DOT (sub-missions and regions as clusters)."""
    lines = [f"digraph {_dot_quote(spec.name)} {{",
             f"  label={_dot_quote(f'{spec.name} ({spec.framework})')}; labelloc=t;",
             "  compound=true;",
             "  node [shape=box, style=rounded, fontname=Helvetica];",
             "  edge [fontname=Helvetica, fontsize=10];",
             "  __start [shape=point, width=0.15, label=\"\"];"]
    edges: list[str] = []
    ids = _Ids(_node_ids(spec))
    _dot_machine(spec.machine, "", "  ", lines, edges, ids)
    lines.append(f"  __start -> {_dot_endpoint(spec.states[spec.initial], 'head', ids)};")
    lines += edges
    for guard in spec.guards.values():
        dest = spec.transitions.get(guard.outcome)
        if dest in spec.states:
            gid = f"__guard_{guard.name}"
            lines.append(f"  {gid} [shape=note, label="
                         f"{_dot_quote(f'guard {guard.name}: {guard.describe()}')}];")
            lines.append(f"  {_merge_attributes(gid, _dot_endpoint(spec.states[dest], 'head', ids), guard.outcome)};")
    for i, name in enumerate(spec.terminal_states):
        lines.append(f"  __end{i} [shape=doublecircle, width=0.15, label=\"\"];")
        outcomes = " / ".join(spec.states[name].cls.outcomes)
        lines.append(f"  {ids[name]} -> __end{i} [label={_dot_quote(outcomes)}];")
    lines.append("}")
    return "\n".join(lines) + "\n"


IMAGE_FORMATS = ("png", "svg", "pdf")


def render_image(spec: MissionSpec, out: Path, dot: str | None = None) -> None:
    """Render with Graphviz ``dot``.

    Raises:
        InputError: ``dot`` is not installed, failed on the diagram or could
            not write ``out``.
    """
    dot = dot or shutil.which("dot")
    fmt = out.suffix.lstrip(".").lower()
    if dot is None:
        raise InputError(f"found no Graphviz `dot` on PATH, expected it to render the {fmt} "
                         "image (install graphviz, e.g. apt-get install graphviz, or write "
                         "--out FILE.md / FILE.dot, which need no Graphviz)", str(out))
    proc = subprocess.run([dot, f"-T{fmt}", "-o", str(out)], input=to_dot(spec).encode(),
                          capture_output=True, timeout=60)
    if proc.returncode != 0:
        problem = proc.stderr.decode(errors="replace").strip() or f"exit code {proc.returncode}"
        raise InputError(f"found graphviz dot failing ({problem}), expected it to write the "
                         f"{fmt} image", str(out))
