"""The ``ingest`` flow: wiring of ``a2r.ingest`` into Prefect tasks.

Per character: lock -> plan -> extract and store changed shots (concurrent tasks) -> rebuild
tables -> record with DVC -> emit ``a2r.shots.ingested``.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
from prefect import flow, get_run_logger, task
from prefect.cache_policies import NO_CACHE
from prefect.events import emit_event
from prefect.futures import as_completed
from prefect.task_runners import ThreadPoolTaskRunner

from a2r.config import IngestConfig, load_params, section
from a2r.extract import ShotOutcome, extract_shot
from a2r.ingest import (
    IngestSummary,
    ProjectPaths,
    character_lock,
    forget_shot,
    plan_ingest,
    rebuild_tables,
    store_outcome,
    summary_from_report,
)
from a2r.progress import track
from a2r.rig import Character, load_registry
from a2r.shots import Delivery
from a2r.versioning import record_ingest

EVENT = "a2r.shots.ingested"


@task(name="extract-shot", task_run_name="extract {delivery.shot_id}", cache_policy=NO_CACHE)
def extract(paths: ProjectPaths, delivery: Delivery, character: Character, config: IngestConfig) -> ShotOutcome:
    """Extract one shot and store its outcome on the task's thread (shots write to files of their own)."""
    outcome = extract_shot(delivery, character, config)
    store_outcome(paths, character.character, outcome)
    return outcome


@task(name="rebuild-tables", cache_policy=NO_CACHE)
def rebuild(paths: ProjectPaths, character: Character, summary: IngestSummary, fresh: dict[str, pd.DataFrame]) -> IngestSummary:
    return rebuild_tables(paths, character, summary, fresh)


@task(name="record-versions", cache_policy=NO_CACHE)
def record(paths: ProjectPaths, timeout_s: float) -> list[str]:
    return record_ingest(paths.root, paths.shots, timeout_s)


def ingest_character(paths: ProjectPaths, character: Character, config: IngestConfig) -> IngestSummary:
    """One character, under its lock: only new or changed shots are extracted."""
    name = character.character
    logger = get_run_logger()
    with character_lock(paths, name, config.lock_timeout_s):
        plan = plan_ingest(paths, name)
        summary = IngestSummary(name, skipped=[d.shot_id for d in plan.unchanged + plan.unchanged_quarantined], removed=plan.removed)
        futures = [extract.submit(paths, d, character, config) for d in plan.extract]
        fresh = {}  # rows of the shots accepted now, handed to the rebuild rather than read back
        for future in track(as_completed(futures), len(futures), f"extract {name}"):
            outcome = future.result()
            summary.add(outcome)
            if outcome.accepted:
                fresh[outcome.delivery.shot_id] = outcome.frames
            else:
                logger.warning("quarantined %s: %s", outcome.delivery.shot_id, "; ".join(map(str, outcome.problems)))
        for shot_id in plan.removed:
            forget_shot(paths, name, shot_id)
        summary.extracted.sort()
        # Nothing new: keep the tables as they are (byte for byte) and report from the last run.
        if plan.extract or plan.removed or summary_from_report(paths, summary) is None:
            rebuild(paths, character, summary, fresh)
        summary.collect_quarantine(paths, plan)
    return summary


@flow(name="ingest")
def ingest(root: str = ".", character: str | None = None, shots: str | None = None, record_versions: bool = True) -> list[IngestSummary]:
    """Ingest the deliveries of one character (or of every character in the registry)."""
    paths = ProjectPaths.at(root, shots)
    config = section(load_params(paths.root / "params.yaml"), "ingest", IngestConfig)
    registry = load_registry(paths.registry)
    names = [character] if character else sorted(n for n in registry if (paths.shots / n).is_dir())
    summaries = [ingest_character(paths, registry[n], config) for n in names]
    if record_versions:
        for line in record(paths, config.lock_timeout_s):
            get_run_logger().info(line)
    for summary in summaries:
        if summary.changed:
            emit_event(
                event=EVENT,
                resource={"prefect.resource.id": f"a2r.character.{summary.character}", "prefect.resource.name": summary.character},
                payload={
                    "character": summary.character,
                    "changed": summary.changed,
                    "removed": summary.removed,
                    "quarantined": sorted(summary.quarantined),
                    "table_digest": summary.table_digest,
                },
            )
    return summaries


def run_ingest(root: str | Path = ".", character: str | None = None, shots: str | Path | None = None, record_versions: bool = True) -> list[IngestSummary]:
    """Run the flow with as many extraction threads as params.yaml asks for."""
    paths = ProjectPaths.at(root, shots)
    config = section(load_params(paths.root / "params.yaml"), "ingest", IngestConfig)
    runner = ThreadPoolTaskRunner(max_workers=config.workers)
    return ingest.with_options(task_runner=runner)(str(paths.root), character, str(paths.shots) if shots is not None else None, record_versions)
