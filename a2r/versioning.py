"""Data versioning with DVC: after a direct ingest, record the new deliveries and tables so that
``dvc status`` is clean and ``dvc repro`` would rebuild exactly what is there."""

from __future__ import annotations

import os
from collections.abc import Callable
from contextlib import chdir
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from a2r.atomic import exclusive
from a2r.layout import ProjectPaths

INGEST_STAGE = "ingest"


class VersioningBusy(RuntimeError):
    """Another process held DVC's lock for longer than the timeout; the tables are written, their versions not."""


@dataclass
class Recorded:
    """What recording an ingest did (``done``), and why some data is left unversioned (``unversioned``)."""

    done: list[str] = field(default_factory=list)
    unversioned: list[str] = field(default_factory=list)


def train_stage(character: str, region: str) -> str:
    """The name of a character x region's stage in dvc.yaml's train matrix."""
    return f"train@{character}-{region}"


def _record(
    root: Path, timeout_s: float, unversioned: str, busy: str, work: Callable[[Any, Recorded], None]
) -> Recorded:
    """Run ``work(repo, recorded)`` on the project's DVC repository, one DVC writer at a time; nothing inside
    ``dvc repro`` (DVC records the stage itself) or outside a DVC repository (said in ``unversioned``).

    ``unversioned`` names the outputs; ``busy`` says, with ``{lock}`` and ``{timeout_s}``, what is left to do
    when another process holds DVC's lock past the timeout.
    """
    if os.environ.get("DVC_STAGE"):
        return Recorded(done=["inside `dvc repro`: DVC records the stage itself"])
    from dvc.exceptions import NotDvcRepoError
    from dvc.repo import Repo

    try:
        repo = Repo(str(root))
    except NotDvcRepoError:
        return Recorded(
            unversioned=[f"{root} is not a DVC repository: {unversioned} are not versioned (`dvc init` makes it one)"]
        )
    recorded = Recorded()
    lock = ProjectPaths.at(root).dvc_lock
    message = busy.format(lock=lock, timeout_s=f"{timeout_s:g}")
    # One DVC writer at a time across characters; DVC resolves paths (its stage cache too)
    # against the working directory, so work from the repository root.
    with exclusive(lock, timeout_s, lambda: VersioningBusy(message)), chdir(root), repo:
        work(repo, recorded)
    return recorded


def record_ingest(root: Path, shots: Path, timeout_s: float = 600.0) -> Recorded:
    """``dvc add`` the deliveries and ``dvc commit`` the ingest stage."""

    def work(repo: Any, recorded: Recorded) -> None:
        if shots.is_relative_to(root) and shots.is_dir():
            repo.add([shots.relative_to(root).as_posix()])
            recorded.done.append(f"dvc add {shots.relative_to(root).as_posix()}")
        else:
            recorded.unversioned.append(f"{shots} is outside the repository {root}: the deliveries are not versioned")
        if any(stage.name == INGEST_STAGE for stage in repo.index.stages):
            repo.commit(INGEST_STAGE, force=True)
            recorded.done.append(f"dvc commit {INGEST_STAGE}")

    busy = (
        "the tables are written but their data versions are not: another process still holds {lock} after "
        "{timeout_s} s; run `a2r ingest` again to record them (it extracts nothing new)"
    )
    return _record(root, timeout_s, "the deliveries and tables", busy, work)


def record_training(root: Path, character: str, region: str, timeout_s: float = 600.0) -> Recorded:
    """``dvc commit`` the train stage of a character x region trained outside ``dvc repro`` (``a2r train``, a
    retrain), so that ``dvc status`` is clean and ``dvc repro`` does not train it again."""
    stage = train_stage(character, region)

    def work(repo: Any, recorded: Recorded) -> None:
        if any(s.addressing == stage for s in repo.index.stages):
            repo.commit(stage, force=True)
            recorded.done.append(f"dvc commit {stage}")
        else:
            recorded.unversioned.append(f"dvc.yaml has no stage {stage} (params.yaml's characters and regions)")

    busy = (
        f"{character} {region} is trained and registered but its DVC stage is not committed: another process still "
        "holds {lock} after {timeout_s} s; `dvc commit " + stage + "` records it"
    )
    return _record(root, timeout_s, f"the model, plots and metrics of {character} {region}", busy, work)


def tables_version(root: str | Path) -> str:
    """The md5 DVC recorded for ``data/tables`` (an output in ``dvc.lock``, or ``data/tables.dvc``), or
    ``none`` when DVC records no version of them; a model tagged with it names the data it came from."""
    import yaml

    paths = ProjectPaths.at(root)
    tables = paths.tables.relative_to(paths.root).as_posix()
    lock, single = paths.root / "dvc.lock", paths.tables.with_name(f"{paths.tables.name}.dvc")
    if lock.is_file():
        for stage in (yaml.safe_load(lock.read_text(encoding="utf-8")) or {}).get("stages", {}).values():
            for out in stage.get("outs", []):
                if out.get("path") == tables and out.get("md5"):
                    return out["md5"]
    if single.is_file():
        for out in (yaml.safe_load(single.read_text(encoding="utf-8")) or {}).get("outs", []):
            if out.get("md5"):
                return out["md5"]
    return "none"
