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

    def __reduce__(self):  # picklable, so it crosses process and cluster task runners intact
        return (type(self), (self.path, self.line, self.message))


def read_text(path: Path, errors: str = "strict") -> str:
    """A curves file's text (UTF-8, BOM dropped); unreadable files raise ParseError, not OSError."""
    try:
        return path.read_bytes().decode("utf-8-sig", errors=errors)
    except OSError as exc:
        raise ParseError(path, None, f"cannot read file: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ParseError(path, None, f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
