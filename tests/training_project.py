"""A tiny trainable project: the demo show's real speech and animator-style keys, sized for seconds.

Mira's registry from the repository, a few seconds of dialogue per emotion plus the held-out
pick-up lines, ingested through the real ingest flow, and params.yaml with nets and epochs cut
down so a whole training takes seconds on a CPU.
"""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
import yaml

from tests.deliveries import REPO

TINY_PARAMS = {
    "train": {"max_epochs": 6, "patience": 20, "chunk_frames": 48, "chunks_per_batch": 8, "val_share": 0.2},
    "cvae": {"latent": 4, "hidden": 32},
    "audionet": {"channels": 16, "gru": 16, "hidden": 32},
    "keynet": {"channels": 16},
    "augment": {"copies": 1},  # one other recording per line: augmentation runs, at a third of its cost
}


def write_params(root: Path, **overrides: dict) -> None:
    """The repository's params.yaml with TINY_PARAMS, then ``overrides``, merged into its sections."""
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    for name in set(TINY_PARAMS) | set(overrides):
        params[name] = {**params.get(name, {}), **TINY_PARAMS.get(name, {}), **overrides.get(name, {})}
    (root / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))


def make_project(root: Path) -> Path:
    """Registry, tiny params and an ingested tiny demo show (mira only); returns the root."""
    from a2r.demo.show import generate_show
    from a2r.rig import load_registry
    from flows.ingest import run_ingest

    shutil.copytree(REPO / "registry", root / "registry")
    write_params(root)
    registry = load_registry(root / "registry")
    # two lines for some emotions: with one line each the decoder need not learn what an emotion changes
    generate_show(root / "data" / "shots", registry, "small", seed=3, seconds_per_emotion=5.0)
    shutil.rmtree(root / "data" / "shots" / "bolt")  # one character is enough here
    run_ingest(root, "mira", record_versions=False)
    return root


def copy_project(source: Path, root: Path) -> Path:
    """A fresh copy of an ingested project (tables and deliveries), without any training state."""
    shutil.copytree(source, root, ignore=shutil.ignore_patterns(".a2r", "models", "plots", "metrics"))
    return root


@contextmanager
def tracking_in(root: Path) -> Iterator[str]:
    """MLflow on a SQLite database of ``root`` for the block (for session and module fixtures, which
    cannot use the ``monkeypatch`` fixture); yields its URI."""
    uri = f"sqlite:///{(root / 'mlflow.db').as_posix()}"
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("MLFLOW_TRACKING_URI", uri)
        yield uri
