"""The ``retrain`` flow: the stale character x regions (``a2r.retraining``) through the train flow, in parallel.

Regions are independent (their own tables' rows, checkpoints, lock and registered model), so each
stale one is a task on the flow's task runner; one that fails is reported and the others go on.
Errors a retry can outlast (a server that blinked, SQLite's lock held by a writer, a training
of the same region still running) are retried with a growing delay.
"""

from __future__ import annotations

import sqlite3
from dataclasses import dataclass
from pathlib import Path

from prefect import flow, get_run_logger, task
from prefect.cache_policies import NO_CACHE
from prefect.task_runners import ThreadPoolTaskRunner

from a2r.experiment import TrainingBusy
from a2r.retraining import Staleness, staleness
from a2r.training import share_cores
from flows.train import RegionResult, train_region

PARALLEL_REGIONS = 3  # a character's regions (mouth, tongue, upper): all at once
RETRY_DELAYS_S = [30, 120]


@dataclass(frozen=True)
class Retrained:
    """What a retrain did with one character x region: up to date, skipped, would retrain (a dry run),
    promoted, challenger or failed, and why."""

    staleness: Staleness
    outcome: str
    detail: str
    version: int | None = None


def _transient(task, task_run, state) -> bool:
    """Whether the failure is one a retry can outlast."""
    error = state.result(raise_on_failure=False)
    locked = isinstance(error, sqlite3.OperationalError) or "database is locked" in str(error)
    return isinstance(error, (ConnectionError, TimeoutError, TrainingBusy)) or locked


@task(
    name="retrain-region",
    task_run_name="retrain {character} {region}",
    cache_policy=NO_CACHE,
    retries=len(RETRY_DELAYS_S),
    retry_delay_seconds=RETRY_DELAYS_S,
    retry_condition_fn=_transient,
)
def retrain_region(root: str, character: str, region: str) -> RegionResult:
    return train_region(root, character, region)


def _one_line(state) -> str:
    error = state.result(raise_on_failure=False)
    text = str(error) if isinstance(error, BaseException) else (state.message or state.name)
    return (text.strip().splitlines() or [type(error).__name__])[0]


@flow(name="retrain", flow_run_name="retrain", task_runner=ThreadPoolTaskRunner(max_workers=PARALLEL_REGIONS))
def retrain(
    root: str, characters: list[str] | None = None, force: bool = False, dry_run: bool = False
) -> list[Retrained]:
    """Train every stale region of the characters (default: all), in parallel; report each region's outcome."""
    plan = staleness(root, characters, force)
    futures = {
        (s.character, s.region): retrain_region.submit(root, s.character, s.region)
        for s in plan
        if s.stale and not dry_run
    }
    out = []
    for s in plan:
        future = futures.get((s.character, s.region))
        if future is None:
            outcome = "would retrain" if s.stale else ("up to date" if s.champion is not None else "skipped")
            out.append(Retrained(s, outcome, s.reason, s.champion))
            continue
        future.wait()
        if future.state.is_completed():
            registered = future.result().registered
            outcome = "promoted" if registered.champion else "challenger"
            out.append(Retrained(s, outcome, registered.reason, registered.version))
        else:
            out.append(Retrained(s, "failed", _one_line(future.state)))
            get_run_logger().error("%s %s: %s", s.character, s.region, out[-1].detail)
    return out


def run_retrain(
    root: str | Path, characters: list[str] | None = None, force: bool = False, dry_run: bool = False
) -> list[Retrained]:
    """Run the flow, the regions training side by side sharing the cores."""
    share_cores(2 * PARALLEL_REGIONS)  # each region trains two nets at once (flows/train.py)
    return retrain(str(Path(root).resolve()), characters, force, dry_run)
