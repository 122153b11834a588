"""The train flow end to end on a tiny demo show: real Prefect (test harness), real MLflow on SQLite."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mlflow import MlflowClient

from a2r.bundle import RegionModel
from a2r.layout import RunPaths
from tests.deliveries import lock_held_elsewhere
from tests.training_project import copy_project, tracking_in

pytestmark = pytest.mark.integration

METRIC_KEYS = {
    "value_rmse",
    "curve_rmse",
    "key_f1",
    "key_density_ratio",
    "baseline_mean_rmse",
    "baseline_ridge_rmse",
    "baseline_reduce_key_f1",
    "baseline_reduce_density_ratio",
    "emotion_accuracy",
    "bilabial_closure",
    "speech_pause_motion_ratio",
    "speech_pause_motion_ratio_dense",
    "speech_pause_motion_ratio_animator",
    "pause_rmse",
    "pause_rmse_delivered",
    "n_train_frames",
    "n_val_frames",
    "n_test_frames",
    "n_test_shots",
    "train_seconds",
}


def task_runs(flow_run_id) -> dict[str, object]:
    from prefect import get_client
    from prefect.client.schemas.filters import FlowRunFilter, FlowRunFilterId

    with get_client(sync_client=True) as client:
        runs = client.read_task_runs(flow_run_filter=FlowRunFilter(id=FlowRunFilterId(any_=[flow_run_id])))
    return {run.name.rsplit("-", 1)[0]: run for run in runs}  # "train-cvae-1a2" -> "train-cvae"


@pytest.fixture(scope="module")
def trained(trainable_project, tmp_path_factory, prefect_harness):
    """The mouth of the tiny show trained once through the flow, with its own MLflow database."""
    root = copy_project(trainable_project, tmp_path_factory.mktemp("train") / "show")
    with tracking_in(root) as uri:
        from flows.train import train_region

        state = train_region(str(root), "mira", "mouth", return_state=True)
    return root, uri, state


def test_cvae_precedes_audionet_and_keynet_runs_beside_them(trained):
    _, _, state = trained
    runs = task_runs(state.state_details.flow_run_id)
    assert {"features", "train-cvae", "train-audionet", "train-keynet", "evaluate", "log"} <= set(runs)
    cvae, audionet, keynet = runs["train-cvae"], runs["train-audionet"], runs["train-keynet"]
    assert all(r.state.is_completed() for r in runs.values())
    assert cvae.end_time <= audionet.start_time  # AudioNet learns the finished C-VAE's latents
    assert keynet.start_time < cvae.end_time and cvae.start_time < keynet.end_time  # overlapping
    assert runs["features"].end_time <= min(cvae.start_time, keynet.start_time)
    assert max(audionet.end_time, keynet.end_time) <= runs["evaluate"].start_time


def test_the_mlflow_run_holds_params_losses_metrics_plots_and_weights(trained):
    root, uri, state = trained
    result = state.result()
    client = MlflowClient(tracking_uri=uri)
    run = client.get_run(result.run_id)
    assert run.info.status == "FINISHED"
    assert run.data.tags["character"] == "mira" and run.data.tags["region"] == "mouth"
    assert len(run.data.tags["table_digest"]) == 64 and run.data.tags["git_commit"]
    assert run.data.params["cvae.latent"] == "4" and run.data.params["train.max_epochs"] == "6"
    assert {k for k in METRIC_KEYS if result.metrics[k] is not None} <= set(run.data.metrics)
    for net in ("cvae", "audionet", "keynet"):
        history = client.get_metric_history(result.run_id, f"{net}.val_loss")
        assert sorted(m.step for m in history) == list(range(len(history))) and len(history) >= 1
    artifacts = {
        a.path for folder in ("plots", "bundle", "metrics") for a in client.list_artifacts(result.run_id, folder)
    }
    assert {
        "plots/curves.png",
        "plots/key-timing.png",
        "plots/errors.png",
        "plots/losses.png",
        "bundle/bundle.json",
        "bundle/weights.safetensors",
        "metrics/mira-mouth.json",
    } <= artifacts
    local = Path(client.download_artifacts(result.run_id, "plots/curves.png", str(root / "dl")))
    assert local.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_metrics_file_and_bundle_agree_with_the_run(trained):
    root, _, state = trained
    result = state.result()
    paths = RunPaths(root, "mira", "mouth")
    metrics = json.loads(paths.metrics.read_text())
    assert set(metrics) == METRIC_KEYS and metrics == result.metrics
    assert (
        metrics["bilabial_closure"] is not None and metrics["emotion_accuracy"] is None
    )  # mouth: closure, no emotion content
    assert metrics["n_test_shots"] == 12 and metrics["n_train_frames"] > 0
    assert 0 <= metrics["key_f1"] <= 1 and metrics["value_rmse"] > 0
    assert json.loads((paths.bundle / "run.json").read_text())["run_id"] == result.run_id
    model = RegionModel.load(paths.bundle)
    assert (
        model.controllers and model.controllers[0] == "jaw_ctl.open" and len(model.thresholds) == len(model.controllers)
    )
    assert (
        model.contact is not None and model.controllers[model.contact.controller] == "lips_ctl.press"
    )  # the registry's closure
    assert 0.2 < model.contact.level <= 0.8


def test_a_loaded_bundle_animates_like_the_trained_model(trained, trainable_project):
    """Saved and reloaded without pickle, the model gives the evaluation's own numbers."""
    from a2r.evaluation import evaluate
    from a2r.experiment import Settings, data_as_heard_by
    from a2r.rig import load_registry

    root, _, state = trained
    model = RegionModel.load(RunPaths(root, "mira", "mouth").bundle)
    rig = load_registry(root / "registry")["mira"]
    settings = Settings.from_params(root)
    data = data_as_heard_by(model, root, rig, settings.train.val_share)
    metrics, _ = evaluate(
        model, data, rig.regions["mouth"], settings.reduce_tolerance, state.result().metrics["train_seconds"]
    )
    for key in ("value_rmse", "curve_rmse", "key_f1", "baseline_ridge_rmse", "bilabial_closure"):
        assert metrics[key] == pytest.approx(state.result().metrics[key], rel=1e-6), key
    assert np.isfinite(metrics["value_rmse"])


def test_a2r_evaluate_rescores_the_bundle_and_logs_to_its_run(trained, monkeypatch):
    from typer.testing import CliRunner

    from a2r.cli import app

    root, uri, state = trained
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    result = CliRunner().invoke(app, ["evaluate", "mira", "--region", "mouth", "--root", str(root)])
    assert result.exit_code == 0, result.output
    assert "value rmse (dense)" in result.output and "baseline: ridge on audio" in result.output
    metrics = json.loads(RunPaths(root, "mira", "mouth").metrics.read_text())
    trained_metrics = state.result().metrics
    assert metrics["value_rmse"] == pytest.approx(trained_metrics["value_rmse"], rel=1e-6)
    assert metrics["train_seconds"] == trained_metrics["train_seconds"]  # kept from the training
    history = MlflowClient(tracking_uri=uri).get_metric_history(state.result().run_id, "value_rmse")
    assert sorted(m.step for m in history) == [0, 1]


def test_the_bundle_keeps_its_split_and_a_reevaluation_scores_on_it(trained, tmp_path, monkeypatch):
    """Shots delivered after training stay out of the baselines; a shot it trained on, marked held
    out since, still counts as training and is not scored."""
    import shutil

    import pandas as pd

    from a2r.experiment import Settings, reevaluate
    from a2r.layout import ProjectPaths
    from a2r.rig import load_registry

    source, _, state = trained
    root = Path(shutil.copytree(source, tmp_path / "show"))
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{(root / 'mlflow.db').as_posix()}")
    bundle = RunPaths(root, "mira", "mouth").bundle
    split = RegionModel.load(bundle).split
    assert split is not None and split.train and split.val and not set(split.train) & set(split.val)
    shots = pd.read_parquet(ProjectPaths.at(root).shots_table("mira")).set_index("shot")
    assert state.result().metrics["n_train_frames"] == shots.loc[list(split.train), "n_frames"].sum()

    # As if the first training shot were delivered after the training, and the second marked held out since.
    unseen, trained_on = split.train[0], split.train[1]
    config = json.loads((bundle / "bundle.json").read_text())
    config["split"]["train"] = [n for n in config["split"]["train"] if n != unseen]
    (bundle / "bundle.json").write_text(json.dumps(config))
    shots.loc[trained_on, "holdout"] = True
    shots.reset_index().to_parquet(ProjectPaths.at(root).shots_table("mira"), index=False)

    rig = load_registry(root / "registry")["mira"]
    metrics = reevaluate(root, rig, "mouth", Settings.from_params(root))
    assert metrics["n_train_frames"] == state.result().metrics["n_train_frames"] - shots.loc[unseen, "n_frames"]
    assert metrics["n_test_shots"] == state.result().metrics["n_test_shots"]  # not the shot it trained on
    assert metrics["n_val_frames"] == state.result().metrics["n_val_frames"]


def test_a2r_evaluate_names_what_is_missing(trained, tmp_path):
    from typer.testing import CliRunner

    from a2r.cli import app

    root, _, _ = trained
    result = CliRunner().invoke(app, ["evaluate", "mira", "--region", "tongue", "--root", str(root)])
    assert (
        result.exit_code == 2
        and "no trained model" in result.output
        and "a2r train mira --region tongue" in result.output
    )
    result = CliRunner().invoke(app, ["evaluate", "mira", "--region", "ears", "--root", str(root)])
    assert result.exit_code == 2 and "has no region 'ears'" in result.output
    metrics_before = RunPaths(root, "mira", "mouth").metrics.read_bytes()
    with lock_held_elsewhere(RunPaths(root, "mira", "mouth").lock):  # the region is being trained again
        result = CliRunner().invoke(app, ["evaluate", "mira", "--region", "mouth", "--root", str(root)])
    assert result.exit_code == 2 and "another process is training or evaluating mira mouth" in result.output
    assert RunPaths(root, "mira", "mouth").metrics.read_bytes() == metrics_before


def test_a2r_train_refuses_clearly_before_any_work(tmp_path):
    """No tables, an unknown region, a bad params.yaml: exit 2 and one line saying what to do."""
    import shutil

    from typer.testing import CliRunner

    from a2r.cli import app
    from tests.deliveries import REPO

    shutil.copytree(REPO / "registry", tmp_path / "registry")
    runner = CliRunner()
    result = runner.invoke(app, ["train", "mira", "--root", str(tmp_path)])
    assert result.exit_code == 2 and "no table for 'mira'; run `a2r ingest` first" in result.output
    result = runner.invoke(app, ["train", "mira", "--region", "ears", "--root", str(tmp_path)])
    assert result.exit_code == 2 and "mira has no region 'ears'; regions: mouth, tongue, upper" in result.output
    result = runner.invoke(app, ["train", "nobody", "--root", str(tmp_path)])
    assert result.exit_code == 2 and "unknown character 'nobody'" in result.output
    (tmp_path / "params.yaml").write_text("cvae:\n  latnet: 4\n")
    result = runner.invoke(app, ["train", "mira", "--root", str(tmp_path)])
    assert result.exit_code == 2 and "params.yaml: cvae.latnet" in result.output


def test_tables_without_a_held_out_shot_are_refused_by_name(trainable_project, tmp_path):
    import pandas as pd

    from a2r.dataset import DataError, load_region
    from a2r.experiment import Settings, feature_cache
    from a2r.layout import ProjectPaths
    from a2r.rig import load_registry

    root = copy_project(trainable_project, tmp_path / "show")
    paths = ProjectPaths.at(root)
    shots = pd.read_parquet(paths.shots_table("mira"))
    shots.assign(holdout=False).to_parquet(paths.shots_table("mira"), index=False)
    settings = Settings.from_params(root)
    with pytest.raises(DataError, match="no shot is marked `holdout: true`"):
        load_region(
            paths,
            load_registry(root / "registry")["mira"],
            "mouth",
            settings.features,
            settings.train.val_share,
            feature_cache(root),
        )
    # a2r train says so in one line before any flow runs: no task's traceback, no Prefect error log
    run = subprocess.run(
        [sys.executable, "-m", "a2r", "train", "mira", "--root", str(root)], capture_output=True, text=True, timeout=120
    )
    assert run.returncode == 2 and "no shot is marked `holdout: true`" in run.stderr
    assert "Traceback" not in run.stderr and "ERROR" not in run.stderr and len(run.stderr.splitlines()) == 1


def test_audio_or_phones_that_changed_since_ingest_are_named_in_one_line(trainable_project, tmp_path):
    import shutil

    root = copy_project(trainable_project, tmp_path / "show")
    first, second = sorted((root / "data" / "shots" / "mira").iterdir())[:2]
    ingested = (first / "audio.wav").read_bytes()
    shutil.copy(second / "audio.wav", first / "audio.wav")  # re-recorded, not ingested again
    command = [sys.executable, "-m", "a2r", "train", "mira", "--region", "mouth", "--root", str(root)]
    run = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert (
        run.returncode == 2
        and f"error: {first / 'audio.wav'}: changed since ingest" in run.stderr
        and "run `a2r ingest`" in run.stderr
    )
    assert "Traceback" not in run.stderr and "ERROR" not in run.stderr, (
        run.stderr
    )  # the features task failed inside the flow

    (first / "audio.wav").write_bytes(ingested)
    (second / "phones.json").write_text("{")  # edited by hand after the ingest
    run = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert run.returncode == 2 and f"error: {second / 'phones.json'}: phones.json:1: not valid JSON" in run.stderr, (
        run.stderr
    )
    assert "Traceback" not in run.stderr and "ERROR" not in run.stderr, run.stderr


def test_tables_made_under_another_registry_entry_are_refused_until_ingested_again(trainable_project, tmp_path):
    from a2r.dataset import region_tables
    from a2r.layout import ProjectPaths
    from a2r.rig import load_registry
    from flows.ingest import run_ingest

    root = copy_project(trainable_project, tmp_path / "show")
    registry = root / "registry" / "mira.yaml"
    edited = registry.read_text().replace(
        "{name: jaw_ctl.side, min: -1.0, max: 1.0", "{name: jaw_ctl.side, min: -2.0, max: 2.0"
    )
    assert edited != registry.read_text()
    registry.write_text(edited)  # a range corrected in the registry after the ingest
    run = subprocess.run(
        [sys.executable, "-m", "a2r", "train", "mira", "--root", str(root)], capture_output=True, text=True, timeout=120
    )
    assert (
        run.returncode == 2
        and "the registry entry of 'mira' changed since the last ingest; run `a2r ingest` first" in run.stderr
    )
    assert len(run.stderr.splitlines()) == 1, run.stderr
    [summary] = run_ingest(root, "mira", record_versions=False)
    assert summary.rechecked and not summary.quarantined
    region_tables(ProjectPaths.at(root), load_registry(root / "registry")["mira"], "mouth", 0.2)  # accepted now


def test_tables_made_under_other_ingest_checks_are_refused_until_ingested_again(trainable_project, tmp_path):
    from a2r.config import IngestConfig, load_params, section
    from a2r.dataset import DataError, region_tables
    from a2r.layout import ProjectPaths
    from a2r.rig import load_registry
    from flows.ingest import run_ingest
    from tests.training_project import write_params

    root = copy_project(trainable_project, tmp_path / "show")
    paths, rig = ProjectPaths.at(root), load_registry(root / "registry")["mira"]
    report = json.loads(paths.report("mira").read_text())
    train = [sys.executable, "-m", "a2r", "train", "mira", "--root", str(root)]
    write_params(root, ingest={"silence_dbfs": "quiet"})
    run = subprocess.run(train, capture_output=True, text=True, timeout=120)
    assert (
        run.returncode == 2 and "params.yaml: ingest.silence_dbfs: " in run.stderr and len(run.stderr.splitlines()) == 1
    ), run.stderr
    write_params(root, ingest={"silence_dbfs": -60.0})  # a silence threshold changed after the ingest
    run = subprocess.run(train, capture_output=True, text=True, timeout=120)
    expected = "the ingest checks (ingest.silence_dbfs, ingest.audio_slack_frames) changed since the last ingest; run `a2r ingest` first"
    assert (
        run.returncode == 2
        and f"{root / 'params.yaml'}: {expected}" in run.stderr
        and len(run.stderr.splitlines()) == 1
    ), run.stderr
    [summary] = run_ingest(root, "mira", record_versions=False)
    assert sorted(summary.rechecked) == sorted(report["accepted"]) and not summary.quarantined
    region_tables(paths, rig, "mouth", 0.2)  # accepted now

    # Tables from before the report kept its checks: an ingest that finds no shot to extract rebuilds them.
    stale = json.loads(paths.report("mira").read_text())
    del stale["checks_sha256"]
    paths.report("mira").write_text(json.dumps(stale))
    with pytest.raises(DataError, match="the ingest checks .* changed since the last ingest"):
        region_tables(paths, rig, "mouth", 0.2)
    [summary] = run_ingest(root, "mira", record_versions=False)
    checks = section(load_params(root / "params.yaml"), "ingest", IngestConfig).checks_digest(rig)
    assert not summary.extracted and json.loads(paths.report("mira").read_text()) == stale | {"checks_sha256": checks}
    region_tables(paths, rig, "mouth", 0.2)


def test_one_process_at_a_time_trains_a_region(trainable_project, tmp_path):
    from a2r.experiment import TrainingBusy, training_lock
    from flows.train import train_region

    root = copy_project(trainable_project, tmp_path / "show")
    paths = RunPaths(root, "mira", "mouth")
    with lock_held_elsewhere(paths.lock):  # another training of the region
        run = subprocess.run(
            [sys.executable, "-m", "a2r", "train", "mira", "--region", "mouth", "--root", str(root)],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert run.returncode == 2 and "another process is training or evaluating mira mouth" in run.stderr
        assert "Traceback" not in run.stderr and len(run.stderr.splitlines()) == 1  # said before any flow starts
        # The flow checks too: two trainings started at the same moment both pass the command's look.
        with pytest.raises(TrainingBusy, match="another process is training or evaluating mira mouth"):
            train_region(str(root), "mira", "mouth")
        assert not paths.bundle.exists() and not paths.checkpoints.exists()
    with training_lock(paths):  # free again once the other process is gone, even killed
        pass
