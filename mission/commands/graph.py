"""``diverid graph FILE``: the mission's state diagram (Mermaid; an image via Graphviz)."""

from __future__ import annotations

import argparse
from pathlib import Path

from perception.errors import InputError

NAME = "graph"
HELP = ("Draw a mission's state diagram: Mermaid text on stdout, or --out FILE.md/.mmd/.dot, "
        "or an image FILE.png/.svg/.pdf with Graphviz (exit 2 without it). Sub-missions are "
        "drawn as nested boxes, parallel regions side by side.")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="the mission YAML file")
    parser.add_argument("--out", metavar="FILE",
                        help="output file; its suffix picks the format (.md, .mmd, .dot, "
                             ".png, .svg, .pdf)")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override a value (repeatable)")


def run(args: argparse.Namespace) -> int:
    from .. import graph
    from ..preflight import check_vehicle
    from ..spec import load_mission

    # the diagram needs no models (their checks are skipped), but it is drawn only of a
    # mission its vehicle could fly: a state's mode: is checked as validate and run check it
    spec = load_mission(args.file, args.overrides, model_check=None)
    check_vehicle(spec)
    if not args.out:
        print(graph.to_mermaid(spec), end="")
        return 0
    out = Path(args.out)
    suffix = out.suffix.lower().lstrip(".")
    texts = {"md": graph.to_markdown, "markdown": graph.to_markdown, "mmd": graph.to_mermaid,
             "mermaid": graph.to_mermaid, "dot": graph.to_dot, "gv": graph.to_dot}
    if suffix in texts:
        out.write_text(texts[suffix](spec), encoding="utf-8")
        print(f"wrote {out}")
        return 0
    if suffix not in graph.IMAGE_FORMATS:
        raise InputError(f"found the suffix {out.suffix or '(none)'!r}, expected one of .md, "
                         ".mmd, .dot, " + ", ".join(f".{f}" for f in graph.IMAGE_FORMATS),
                         "--out")
    graph.render_image(spec, out)  # no Graphviz: one clear error, exit 2
    print(f"wrote {out}")
    return 0
