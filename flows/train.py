"""The ``train`` flow: wiring of ``a2r.training`` and ``a2r.evaluation`` into Prefect tasks.

Per character x region: ``features`` -> (``train-cvae`` -> ``train-audionet``) concurrently with
``train-keynet`` -> ``evaluate`` -> ``log`` -> ``register`` (a model version, and the promotion
gate) -> ``dvc commit`` of the region's train stage when it ran outside ``dvc repro``. The
``train-character`` flow runs it for each region.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

from prefect import flow, get_run_logger, task
from prefect.cache_policies import NO_CACHE
from prefect.task_runners import ThreadPoolTaskRunner

from a2r.atomic import write_text_atomic
from a2r.checkpoints import History
from a2r.dataset import RegionData, closure_of, load_region
from a2r.evaluation import evaluate, write_metrics
from a2r.experiment import Settings, assemble, feature_cache, net_checkpoints, training_lock, write_plots
from a2r.layout import ProjectPaths, RunPaths
from a2r.model_registry import Registered, register
from a2r.nets.audionet import AudioNet
from a2r.nets.cvae import CVAE
from a2r.nets.keynet import KeyNet
from a2r.rig import Character, Region, load_registry
from a2r.tracking import log_training
from a2r.training import share_cores, train_audionet, train_cvae, train_keynet
from a2r.versioning import Recorded, record_training

Net = TypeVar("Net", CVAE, AudioNet, KeyNet)


@dataclass(frozen=True)
class RegionResult:
    character: str
    region: str
    metrics: dict
    run_id: str
    plots: list[Path]
    bundle: Path
    registered: Registered  # the model version, and whether it became champion (else why not)
    versions: Recorded  # the DVC stage committed, or why not


@task(name="features", cache_policy=NO_CACHE)
def features(root: str, rig: Character, region: str, settings: Settings) -> RegionData:
    return load_region(
        ProjectPaths.at(root),
        rig,
        region,
        settings.features,
        settings.train.val_share,
        feature_cache(root),
        augment=settings.augment,
        seed=settings.train.seed,
    )


def _reported(trained: tuple[Net, History]) -> tuple[Net, History]:
    """A trained net and its history, after logging how its training went."""
    history = trained[1]
    if history.resumed_from is not None:
        # A warning, so the terminal shows it: an earlier run of this net was interrupted.
        get_run_logger().warning("%s: resumed after epoch %d from its checkpoint", history.net, history.resumed_from)
    get_run_logger().info(
        "%s: best validation loss %.5f at epoch %d of %d",
        history.net,
        history.best_val,
        history.best_epoch,
        len(history.epochs),
    )
    return trained


@task(name="train-cvae", cache_policy=NO_CACHE)
def cvae_task(data: RegionData, settings: Settings, paths: RunPaths) -> tuple[CVAE, History]:
    return _reported(
        train_cvae(data, settings.cvae, settings.train, net_checkpoints(paths, "cvae", data, settings, settings.cvae))
    )


@task(name="train-audionet", cache_policy=NO_CACHE)
def audionet_task(
    data: RegionData, cvae: tuple[CVAE, History], settings: Settings, paths: RunPaths, region: Region
) -> tuple[AudioNet, History]:
    closure = closure_of(data, region)
    upstream = net_checkpoints(paths, "cvae", data, settings, settings.cvae).fingerprint
    checkpoints = net_checkpoints(
        paths, "audionet", data, settings, settings.audionet, settings.cvae.model_dump(), upstream, closure
    )
    return _reported(train_audionet(data, cvae[0], settings.audionet, settings.train, checkpoints, closure))


@task(name="train-keynet", cache_policy=NO_CACHE)
def keynet_task(data: RegionData, settings: Settings, paths: RunPaths) -> tuple[KeyNet, History]:
    return _reported(
        train_keynet(
            data, settings.keynet, settings.train, net_checkpoints(paths, "keynet", data, settings, settings.keynet)
        )
    )


@task(name="evaluate", cache_policy=NO_CACHE)
def evaluate_task(
    data: RegionData,
    cvae: tuple[CVAE, History],
    audionet: tuple[AudioNet, History],
    keynet: tuple[KeyNet, History],
    settings: Settings,
    paths: RunPaths,
    region: Region,
    train_seconds: float,
) -> tuple[dict, list[Path]]:
    model = assemble(data, region, settings, cvae[0], audionet[0], keynet[0])
    metrics, results = evaluate(model, data, region, settings.reduce_tolerance, train_seconds)
    write_metrics(paths.metrics, metrics)
    model.save(paths.bundle)
    return metrics, write_plots(model, results, [cvae[1], audionet[1], keynet[1]], paths.plots)


@task(name="log", cache_policy=NO_CACHE)
def log_task(
    paths: RunPaths, settings: Settings, histories: list[History], metrics: dict, plots: list[Path], digest: str
) -> str:
    losses = {h.net: h.epochs for h in histories}
    tags = {
        "table_digest": digest,
        **{f"{h.net}.resumed_from": str(h.resumed_from) for h in histories if h.resumed_from is not None},
    }
    artifacts = {
        "plots": plots,
        "bundle": [paths.bundle / "bundle.json", paths.bundle / "weights.safetensors"],
        "metrics": [paths.metrics],
    }
    run_id = log_training(paths.root, paths.character, paths.region, settings.flat(), losses, metrics, tags, artifacts)
    write_text_atomic(paths.bundle / "run.json", json.dumps({"run_id": run_id}) + "\n")
    return run_id


@task(name="register", cache_policy=NO_CACHE)
def register_task(
    paths: RunPaths, rig: Character, settings: Settings, metrics: dict, data: RegionData, run_id: str
) -> Registered:
    registered = register(
        paths.root,
        rig,
        paths.region,
        run_id,
        settings=settings,
        metrics=metrics,
        data=data,
        on_progress=get_run_logger().info,
    )
    outcome = "champion" if registered.champion else "challenger"
    get_run_logger().info("%s version %d: %s (%s)", registered.name, registered.version, outcome, registered.reason)
    return registered


@flow(name="train", flow_run_name="train {character} {region}", task_runner=ThreadPoolTaskRunner(max_workers=2))
def train_region(root: str, character: str, region: str) -> RegionResult:
    """Train, evaluate, log and register one character x region (one process at a time)."""
    settings = Settings.from_params(root)
    paths = RunPaths(Path(root).resolve(), character, region)
    rig = load_registry(ProjectPaths.at(root).registry)[character]  # read once, handed to the tasks
    with training_lock(paths):
        data = features(root, rig, region, settings)
        started = time.perf_counter()
        keynet = keynet_task.submit(data, settings, paths)  # independent of the other two: runs beside them
        cvae = cvae_task.submit(data, settings, paths)
        audionet = audionet_task.submit(data, cvae, settings, paths, rig.regions[region])
        cvae_result, audionet_result, keynet_result = cvae.result(), audionet.result(), keynet.result()
        train_seconds = time.perf_counter() - started
        metrics, plots = evaluate_task(
            data, cvae_result, audionet_result, keynet_result, settings, paths, rig.regions[region], train_seconds
        )
        run_id = log_task(
            paths, settings, [cvae_result[1], audionet_result[1], keynet_result[1]], metrics, plots, data.table_digest
        )
        registered = register_task(paths, rig, settings, metrics, data, run_id)
    # In the flow, not a task, as ingest's: so that `dvc status` is clean and `dvc repro` does not train it again.
    versions = record_training(paths.root, character, region)
    for line in versions.done:
        get_run_logger().info(line)
    get_run_logger().info(
        "%s %s: value_rmse %.4f, key_f1 %.3f, MLflow run %s",
        character,
        region,
        metrics["value_rmse"],
        metrics["key_f1"],
        run_id,
    )
    return RegionResult(
        character=character,
        region=region,
        metrics=metrics,
        run_id=run_id,
        plots=plots,
        bundle=paths.bundle,
        registered=registered,
        versions=versions,
    )


@flow(name="train-character", flow_run_name="train {character}")
def train_character(root: str, character: str, regions: list[str] | None = None) -> list[RegionResult]:
    """Every region of a character (or the ones asked for), one after the other."""
    rig = load_registry(ProjectPaths.at(root).registry)[character]
    return [train_region(root, character, region) for region in regions or list(rig.regions)]


def run_training(root: str | Path, character: str, regions: list[str] | None = None) -> list[RegionResult]:
    """Run the flow, the two concurrent branches each on half of the cores."""
    share_cores(2)
    return train_character(str(Path(root).resolve()), character, regions)
