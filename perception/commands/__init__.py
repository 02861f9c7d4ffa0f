"""Command-line subcommands of perception, one module each.

A command module defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int`` (the exit code), and imports heavy libraries (torch,
sklearn) only inside ``run`` so that ``diverid --help`` stays fast.
"""

COMMANDS = ("synth", "train", "evaluate", "extract", "annotate")
