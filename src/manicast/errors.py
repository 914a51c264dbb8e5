"""One error type for bad input: it always names the file, the field and the offending value."""

from __future__ import annotations

from pathlib import Path
from typing import Any


class DataError(ValueError):
    """Bad input data.

    The message has the shape ``"<file>: <field>: <problem> (got <value>)"`` so a user can find the
    offending place at once.

    Attributes:
        path: the file (or directory) being read, or ``None`` for in-memory data.
        field: where in the file: a key, a ``frame 12 marker 3`` locator, a column name.
        value: the offending value (shortened in the middle in the message when long, see
            :func:`shorten`); the file, field and problem always come first, uncut.
    """

    def __init__(self, path: str | Path | None, field: str, problem: str, value: Any = None):
        self.path = None if path is None else str(path)
        self.field = field
        self.problem = problem
        self.value = value
        where = self.path if self.path is not None else "<memory>"
        super().__init__(f"{where}: {field}: {problem} (got {shorten(repr(value))})")


def shorten(text: str, limit: int = 160) -> str:
    """``text`` within ``limit`` characters, keeping its start and its end (``'[1, 2, ... 9]'``).

    A long value is cut in the middle, never at the end, so what follows it in a message (and the
    value's own last part, often where the problem lies) stays visible.
    """
    if len(text) <= limit:
        return text
    head = (limit - 5) * 2 // 3
    tail = limit - 5 - head
    return f"{text[:head]} ... {text[-tail:]}"
