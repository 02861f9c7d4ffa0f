"""The mission's state diagram, drawn from the same spec the engine runs."""

from __future__ import annotations

import shutil
import subprocess
from collections import defaultdict
from pathlib import Path

from perception.errors import InputError

from .spec import MissionSpec


def _edges(spec: MissionSpec) -> list[tuple[str, str, str]]:
    """(source, dest, label) with the outcomes between two states merged;
    timeouts show their delay."""
    merged: dict[tuple[str, str], list[str]] = defaultdict(list)
    for name, state in spec.states.items():
        for outcome, dest in state.transitions.items():
            label = outcome
            if state.timeout is not None and outcome == state.timeout.outcome:
                also = "also " if outcome in state.cls.outcomes else ""
                label += f" ({also}after {state.timeout.after:g} s)"
            merged[(name, dest)].append(label)
    return [(src, dst, " / ".join(labels)) for (src, dst), labels in merged.items()]


def to_mermaid(spec: MissionSpec) -> str:
    """A Mermaid ``stateDiagram-v2`` of the mission."""
    lines = ["---", f"title: {spec.name} ({spec.framework})", "---", "stateDiagram-v2"]
    for name, state in spec.states.items():
        lines.append(f"    {name} : {state.class_name}")
    lines.append(f"    [*] --> {spec.initial}")
    for src, dst, label in _edges(spec):
        lines.append(f"    {src} --> {dst} : {label}")
    for name in spec.terminal_states:
        outcomes = " / ".join(spec.states[name].cls.outcomes)
        lines.append(f"    {name} --> [*] : {outcomes}")
    return "\n".join(lines) + "\n"


def to_markdown(spec: MissionSpec) -> str:
    """Mermaid in a Markdown code fence (renders on GitHub and in most editors)."""
    return f"# {spec.name}\n\n```mermaid\n{to_mermaid(spec)}```\n"


def _dot_quote(text: str) -> str:
    escaped = text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
    return f'"{escaped}"'


def to_dot(spec: MissionSpec) -> str:
    """The diagram in Graphviz DOT."""
    lines = [f"digraph {_dot_quote(spec.name)} {{",
             f"  label={_dot_quote(f'{spec.name} ({spec.framework})')}; labelloc=t;",
             "  node [shape=box, style=rounded, fontname=Helvetica];",
             "  edge [fontname=Helvetica, fontsize=10];",
             "  __start [shape=point, width=0.15, label=\"\"];"]
    for name, state in spec.states.items():
        shape = ", peripheries=2" if state.terminal else ""
        label = _dot_quote(name + "\n" + state.class_name)
        lines.append(f"  {name} [label={label}{shape}];")
    lines.append(f"  __start -> {spec.initial};")
    for src, dst, label in _edges(spec):
        lines.append(f"  {src} -> {dst} [label={_dot_quote(label)}];")
    for i, name in enumerate(spec.terminal_states):
        lines.append(f"  __end{i} [shape=doublecircle, width=0.15, label=\"\"];")
        outcomes = " / ".join(spec.states[name].cls.outcomes)
        lines.append(f"  {name} -> __end{i} [label={_dot_quote(outcomes)}];")
    lines.append("}")
    return "\n".join(lines) + "\n"


IMAGE_FORMATS = ("png", "svg", "pdf")


def render_image(spec: MissionSpec, out: Path, dot: str | None = None) -> bool:
    """Render with Graphviz ``dot``; False (nothing written) when it is not installed.

    Raises:
        InputError: ``dot`` failed on the diagram or could not write ``out``.
    """
    dot = dot or shutil.which("dot")
    if dot is None:
        return False
    fmt = out.suffix.lstrip(".").lower()
    proc = subprocess.run([dot, f"-T{fmt}", "-o", str(out)], input=to_dot(spec).encode(),
                          capture_output=True, timeout=60)
    if proc.returncode != 0:
        problem = proc.stderr.decode(errors="replace").strip() or f"exit code {proc.returncode}"
        raise InputError(f"found graphviz dot failing ({problem}), expected it to write the "
                         f"{fmt} image", str(out))
    return True
