"""Data versioning with DVC: after a direct ingest, record the new deliveries and tables so that
``dvc status`` is clean and ``dvc repro`` would rebuild exactly what is there."""

from __future__ import annotations

import os
from contextlib import chdir
from pathlib import Path

from a2r.atomic import exclusive

INGEST_STAGE = "ingest"


class VersioningBusy(RuntimeError):
    """Another process held DVC's lock for longer than the timeout; the tables are written, their versions not."""


def record_ingest(root: Path, shots: Path, timeout_s: float = 600.0) -> list[str]:
    """``dvc add`` the deliveries and ``dvc commit`` the ingest stage; returns what was done or skipped."""
    if os.environ.get("DVC_STAGE"):
        return ["inside `dvc repro`: DVC records the stage itself"]
    from dvc.exceptions import NotDvcRepoError
    from dvc.repo import Repo

    try:
        repo = Repo(str(root))
    except NotDvcRepoError:
        return [f"{root} is not a DVC repository: nothing versioned"]
    done = []
    lock = root / ".a2r" / "locks" / "dvc.lock"
    message = (
        f"the tables are written but their data versions are not: another process still holds {lock} after {timeout_s:g} s; "
        "run `a2r ingest` again to record them (it extracts nothing new)"
    )
    # One DVC writer at a time across characters; DVC resolves paths (its stage cache too)
    # against the working directory, so work from the repository root.
    with exclusive(lock, timeout_s, lambda: VersioningBusy(message)), chdir(root), repo:
        if shots.is_relative_to(root) and shots.is_dir():
            repo.add([shots.relative_to(root).as_posix()])
            done.append(f"dvc add {shots.relative_to(root).as_posix()}")
        else:
            done.append(f"{shots} is outside the repository: deliveries not versioned")
        if any(stage.name == INGEST_STAGE for stage in repo.index.stages):
            repo.commit(INGEST_STAGE, force=True)
            done.append(f"dvc commit {INGEST_STAGE}")
    return done
