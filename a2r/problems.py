"""What is wrong with a delivered shot: one record per failure, precise enough to fix it."""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True, slots=True)
class Problem:
    """One failure: which file (relative to the shot folder), where in it, which check, and what.

    ``line`` is a line of a text file; ``row`` is a row of the extracted table (pandera checks).
    """

    check: str
    message: str
    file: str | None = None
    line: int | None = None
    row: int | None = None

    def __str__(self) -> str:
        where = self.file or "shot"
        if self.line is not None:
            where += f":{self.line}"
        if self.row is not None:
            where += f" row {self.row}"
        return f"{where}: {self.message} [{self.check}]"

    def to_json(self) -> dict:
        return {k: v for k, v in asdict(self).items() if v is not None}
