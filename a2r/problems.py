"""What is wrong with a delivered shot: one record per failure, precise enough to fix it."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

MOST_SHOWN = 10  # problem lines of one shot printed or logged; its quarantine report keeps them all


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


def clipped(lines: Sequence[str], most: int = MOST_SHOWN) -> list[str]:
    """The first ``most`` of a shot's problem lines, then one counting the others: curves from the
    wrong rig fail every controller of every shot, and the console should stay readable."""
    if len(lines) <= most:
        return list(lines)
    return [*lines[:most], f"... and {len(lines) - most} more (the quarantine report has them all)"]
