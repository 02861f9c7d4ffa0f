"""Command-line subcommands of mission (same module protocol as perception.commands)."""

COMMANDS = ("validate", "schema", "graph", "run", "trials", "plot")
