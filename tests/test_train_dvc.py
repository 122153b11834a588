"""The train stage of dvc.yaml: a matrix over characters x regions that DVC really runs."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.deliveries import REPO, run
from tests.training_project import copy_project

pytestmark = pytest.mark.integration


@pytest.mark.skipif(not (REPO / ".git").exists(), reason="needs the git checkout")
def test_dvc_can_write_its_own_files_in_this_repository():
    """DVC refuses to write a git-ignored dvc.lock or .dvc file: ingest and repro would fail here."""
    for name in ("dvc.lock", "data/shots.dvc", "data/.gitignore"):
        ignored = subprocess.run(["git", "check-ignore", "-q", name], cwd=REPO)
        assert ignored.returncode == 1, f"{name} is git-ignored"


def test_the_matrix_names_one_stage_per_character_and_region(tmp_path):
    from dvc.repo import Repo

    for name in ("dvc.yaml", "params.yaml"):
        shutil.copy(REPO / name, tmp_path / name)
    run("git", "init", "-q", cwd=tmp_path)
    run(sys.executable, "-m", "dvc", "init", "-q", cwd=tmp_path)
    with Repo(str(tmp_path)) as repo:
        stages = {s.name: s for s in repo.index.stages}
    assert {"ingest", "train@mira-mouth", "train@mira-tongue", "train@mira-upper"} <= set(stages)
    stage = stages["train@mira-upper"]
    assert stage.cmd == "a2r train mira --region upper"
    assert {str(o.def_path) for o in stage.outs} == {"models/mira-upper", "plots/mira-upper", "metrics/mira-upper.json"}
    assert any(o.metric for o in stage.outs if str(o.def_path) == "metrics/mira-upper.json")


def dvc_copy(trainable_project: Path, tmp_path: Path) -> tuple[Path, dict]:
    """The trained-ready tiny project as a git + DVC repository with this repository's code, and the
    environment its commands run in (the venv's a2r first on the PATH, MLflow on a temporary database)."""
    root = copy_project(trainable_project, tmp_path / "show")
    shutil.copy(REPO / "dvc.yaml", root / "dvc.yaml")
    for package in ("a2r", "flows", "dcc/a2r_dcc"):
        shutil.copytree(REPO / package, root / package, ignore=shutil.ignore_patterns("__pycache__"))
    run("git", "init", "-q", cwd=root)
    run(sys.executable, "-m", "dvc", "init", "-q", cwd=root)
    env = {
        **os.environ,
        "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
        "MLFLOW_TRACKING_URI": f"sqlite:///{(tmp_path / 'mlflow.db').as_posix()}",
    }
    return root, env


def dvc_status(root: Path, env: dict, *stages: str) -> str:
    return run(sys.executable, "-m", "dvc", "status", *stages, cwd=root, env=env).stdout.strip()


def test_dvc_repro_trains_one_region(trainable_project, tmp_path):
    root, env = dvc_copy(trainable_project, tmp_path)
    run(sys.executable, "-m", "dvc", "repro", "--single-item", "train@mira-tongue", cwd=root, env=env)
    metrics = json.loads((root / "metrics" / "mira-tongue.json").read_text())
    assert metrics["n_test_shots"] == 12 and metrics["value_rmse"] > 0
    assert (root / "models" / "mira-tongue" / "weights.safetensors").is_file()
    lock = (root / "dvc.lock").read_text()
    assert "train@mira-tongue" in lock and "metrics/mira-tongue.json" in lock
    status = dvc_status(root, env, "train@mira-tongue")
    assert "up to date" in status or status == ""


def test_a2r_train_commits_the_stages_it_ran_so_dvc_status_stays_clean(trainable_project, tmp_path):
    from a2r.versioning import record_ingest

    root, env = dvc_copy(trainable_project, tmp_path)
    record_ingest(root, root / "data" / "shots")  # what `a2r ingest` records: the tables are already there
    assert "changed outs" in dvc_status(root, env, "train@mira-tongue")  # never trained: its outputs are missing
    trained = run(
        sys.executable, "-m", "a2r", "train", "mira", "--region", "tongue", "--root", str(root), cwd=root, env=env
    )
    assert "tongue: dvc commit train@mira-tongue" in trained.stdout
    for stage in ("ingest", "train@mira-tongue"):
        status = dvc_status(root, env, stage)
        assert "up to date" in status or status == "", (stage, status)
    lock = (root / "dvc.lock").read_text()
    assert "train@mira-tongue" in lock and "metrics/mira-tongue.json" in lock
