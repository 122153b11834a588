"""The one error every curves reader raises: it names the file, the line and what was expected."""

from __future__ import annotations

from pathlib import Path


class ParseError(ValueError):
    """A curves file that cannot be read: ``file:line: message``."""

    def __init__(self, path: str | Path, line: int | None, message: str) -> None:
        self.path = Path(path)
        self.line = line
        self.message = message
        where = f"{self.path}:{line}" if line is not None else f"{self.path}"
        super().__init__(f"{where}: {message}")
