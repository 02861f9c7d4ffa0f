"""The one error type users see.

Anything wrong with what a user handed us (a file, a row, a field, a model
directory) raises :class:`InputError` with a message that names *where* and
*what was expected*. The command line prints that message alone and exits
with code 2 — no traceback.
"""

from __future__ import annotations


class InputError(Exception):
    """Bad user input, reported as ``location: problem (expected ...)``.

    Args:
        message: what is wrong and what was expected.
        location: where — a path, ``path:row``, ``path:line:column`` or a
            field/key path. Prefixed to the message when given.
    """

    def __init__(self, message: str, location: str | None = None):
        self.location = location
        self.problem = message
        super().__init__(f"{location}: {message}" if location else message)


class InputErrors(InputError):
    """Several input errors reported together (e.g. every problem of a file)."""

    def __init__(self, errors: list[InputError]):
        self.errors = list(errors)
        super().__init__("\n".join(str(e) for e in self.errors))
