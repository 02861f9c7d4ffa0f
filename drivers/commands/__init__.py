"""Command-line subcommands of drivers (same module protocol as perception.commands)."""

COMMANDS = ("sim",)
