"""Errors that reach the user: bad input (exit 2 / HTTP 4xx) carries the input's name and a code."""

from __future__ import annotations


class InputError(Exception):
    """A user-supplied input is unusable.

    ``source`` names the input (a file path or form field), ``code`` is a stable
    machine-readable reason (``shape_corrupt``, ``shape_too_many_faces``, ...).
    """

    def __init__(self, source: str, code: str, message: str) -> None:
        super().__init__(f"{source}: {message}")
        self.source = source
        self.code = code
        self.message = message
