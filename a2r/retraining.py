"""What a retrain trains: the character x regions whose tables or training params moved since their champion.

A region is stale when it has no champion, or when the champion's ``table_digest`` tag (the
ingested tables it learnt from) or ``params_digest`` tag (every training number of params.yaml)
differs from the project's now. A character with no tables yet is skipped: there is nothing to
train on until ``a2r ingest``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from a2r.experiment import Settings
from a2r.layout import ProjectPaths
from a2r.model_registry import champions, params_digest
from a2r.rig import load_registry


@dataclass(frozen=True)
class Staleness:
    """One character x region: whether a retrain trains it, and why (for the table it prints)."""

    character: str
    region: str
    stale: bool
    reason: str
    champion: int | None  # the champion's version, if any


def table_digest(paths: ProjectPaths, character: str) -> str | None:
    """The digest of a character's ingested tables (their report's), or None before its first ingest."""
    report = paths.report(character)
    if not report.is_file():
        return None
    return json.loads(report.read_text(encoding="utf-8")).get("table_digest")


def staleness(root: str | Path, characters: Sequence[str] | None = None, force: bool = False) -> list[Staleness]:
    """Every region of the characters named (default: the registry's), stale or not, in registry order."""
    paths = ProjectPaths.at(root)
    registry = load_registry(paths.registry)
    unknown = [name for name in characters or [] if name not in registry]
    if unknown:
        raise KeyError(
            f"no character {', '.join(map(repr, unknown))} in {paths.registry}; it has {', '.join(registry)}"
        )
    params = params_digest(Settings.from_params(paths.root))
    out = []
    for name in characters or sorted(registry):
        tables = table_digest(paths, name)
        found = champions(paths.root, name) if tables is not None else {}
        for region in registry[name].regions:
            champion = found.get(region)
            version = champion.version if champion else None
            if tables is None:
                out.append(Staleness(name, region, False, "no tables yet: `a2r ingest` first", None))
            elif force:
                out.append(Staleness(name, region, True, "forced", version))
            elif champion is None:
                out.append(Staleness(name, region, True, "no champion", None))
            elif champion.tags.get("table_digest") != tables:
                out.append(Staleness(name, region, True, f"tables changed since champion v{version}", version))
            elif champion.tags.get("params_digest") != params:
                out.append(Staleness(name, region, True, f"params changed since champion v{version}", version))
            else:
                out.append(Staleness(name, region, False, f"champion v{version} is up to date", version))
    return out
