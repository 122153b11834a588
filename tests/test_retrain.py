"""``a2r retrain``: only what new tables or params made stale is trained again, the regions side by side.

Each test works on a copy of the trained tiny project with its own copy of the MLflow database, so
the champions it starts from are the ones the session trained.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from a2r.retraining import staleness
from tests.training_project import copy_project, write_params

pytestmark = pytest.mark.integration


@pytest.fixture()
def project(animatable_project, tmp_path, monkeypatch) -> Path:
    root, _ = animatable_project
    copy = copy_project(root, tmp_path / "show")
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{(copy / 'mlflow.db').as_posix()}")
    return copy


def a2r(root: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "a2r", *args, "--root", str(root)], capture_output=True, text=True, timeout=900
    )


def versions(root: Path) -> dict[str, list[int]]:
    rows = json.loads(a2r(root, "models", "--json").stdout)
    out: dict[str, list[int]] = {}
    for row in rows:
        out.setdefault(row["region"], []).append(row["version"])
    return out


def test_with_nothing_stale_a_retrain_says_so_and_trains_nothing(project):
    before = versions(project)
    done = a2r(project, "retrain")
    assert done.returncode == 0, done.stderr
    assert "nothing is stale" in done.stdout
    assert "mira mouth: kept: champion v1 is up to date" in done.stdout
    assert "bolt mouth: kept: no tables yet" in done.stdout  # bolt was never ingested here
    assert versions(project) == before


def test_new_params_make_every_region_stale_and_a_dry_run_only_says_so(project):
    write_params(project, train={"max_epochs": 2})
    stale = {s.region: s.reason for s in staleness(project, ["mira"]) if s.stale}
    assert stale == {region: "params changed since champion v1" for region in ("mouth", "tongue", "upper")}
    before = versions(project)
    dry = a2r(project, "retrain", "--character", "mira", "--dry-run")
    assert dry.returncode == 0 and dry.stdout.count("stale: params changed since champion v1") == 3, dry.stdout
    assert versions(project) == before


def test_a_retrain_trains_the_stale_regions_registers_them_and_reports_each(project, prefect_harness):
    from flows.retrain import run_retrain

    write_params(project, train={"max_epochs": 2})
    results = run_retrain(project, ["mira"])
    assert {r.staleness.region: r.version for r in results if r.staleness.character == "mira"} == {
        "mouth": 2,
        "tongue": 2,
        "upper": 2,
    }
    assert all(r.outcome in ("promoted", "challenger") and r.detail for r in results), results
    assert {region: max(v) for region, v in versions(project).items()} == {"mouth": 2, "tongue": 2, "upper": 2}
    # what was promoted is up to date now; a challenger's champion still has the old params
    promoted = {r.staleness.region for r in results if r.outcome == "promoted"}
    now = {s.region: s.stale for s in staleness(project, ["mira"])}
    assert all(not now[region] for region in promoted) and all(now[r] for r in now if r not in promoted)
