"""``diverid``: the one command of the product (perception, drivers and mission tools)."""

from __future__ import annotations

import sys
from collections.abc import Sequence

from perception.cli import run_cli


def main(argv: Sequence[str] | None = None) -> int:
    return run_cli("diverid", ["perception", "drivers", "mission"],
                   "Diver identification for AUVs from anthropometric data ratios.", argv)


if __name__ == "__main__":
    sys.exit(main())
