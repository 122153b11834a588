"""The MLflow model registry of trained regions: what training registers and what tools pull.

Each trained character x region becomes a version of the registered model
``a2r-<character>-<region>``: a pyfunc model logged as models-from-code (``a2r/pyfunc_model.py``,
the bundle's two files as its artifacts) in the training's run, tagged with what built it (table,
params and DVC data digests, git commit), the sha256 of both bundle files, its held-out metrics
and shots. The promotion gate (``a2r.model_gate``) gives it the ``champion`` alias or leaves it
``challenger`` with the reason in a tag; ``promote`` and ``rollback`` move the champion by hand.
Every alias move is recorded in the version's tags, and the registered model keeps the history
of its champions.

``load_character`` is the client for tools: every region's model of a character under an alias,
from a cache keyed by sha256 under ``.a2r/model-cache`` (verified on every load), found without
importing MLflow where ``a2r.model_lookup`` can; MLflow is imported only when it must be used.
"""

from __future__ import annotations

import getpass
import hashlib
import json
import os
import socket
import tempfile
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING

from a2r.bundle import FORMAT, RegionModel
from a2r.layout import ProjectPaths, RunPaths
from a2r.model_lookup import Found, ModelRegistryError, file_sha256, find
from a2r.pyfunc_logging import ARTIFACTS, log_pyfunc
from a2r.tracking import client as tracking_client
from a2r.tracking import git_commit, tracking_uri
from a2r.versioning import tables_version

if TYPE_CHECKING:
    from collections.abc import Callable

    from a2r.dataset import RegionData
    from a2r.experiment import Settings
    from a2r.rig import Character

__all__ = ["ModelRegistryError", "Registered", "list_models", "load_character", "promote", "register", "rollback"]

CHAMPION, CHALLENGER = "champion", "challenger"
METRICS = ("value_rmse", "curve_rmse", "key_f1", "key_density_ratio", "emotion_accuracy", "bilabial_closure")
HISTORY = "champion_history"  # registered-model tag: the champions' versions in order, the current one last
HISTORY_KEPT = 200  # a tag value on PostgreSQL holds 5000 characters
MOVES = "alias_moves"  # version tag: every alias move to or from the version (JSON list)


def model_name(character: str, region: str) -> str:
    return f"a2r-{character}-{region}"


@dataclass(frozen=True)
class Registered:
    """A version registered by a training, and what the gate made of it."""

    name: str
    version: int
    champion: bool
    reason: str  # why it became champion, or why it stays challenger


def _who(what: str) -> str:
    try:
        user = getpass.getuser()
    except (KeyError, OSError):  # no passwd entry (containers)
        user = "unknown"
    return f"{what} by {user}@{socket.gethostname()}"


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def params_digest(settings: Settings) -> str:
    """sha256 of the training params, serialised canonically (what decides a retraining)."""
    return hashlib.sha256(
        json.dumps(settings.flat(), sort_keys=True, separators=(",", ":"), default=str).encode()
    ).hexdigest()


def metrics_of(tags: dict[str, str]) -> dict[str, float]:
    """The held-out metrics a version's tags carry."""
    return {key: float(tags[f"metric.{key}"]) for key in METRICS if f"metric.{key}" in tags}


def _version_tags(root: Path, settings: Settings, data: RegionData, metrics: dict, files: dict[str, Path]) -> dict:
    return {
        "character": data.character,
        "region": data.region,
        "table_digest": data.table_digest,
        "params_digest": params_digest(settings),
        "git_commit": git_commit(root),
        "dvc_tables": tables_version(root),
        **{f"{key}_sha256": file_sha256(path) for key, path in files.items()},
        **{f"metric.{key}": repr(float(metrics[key])) for key in METRICS if metrics.get(key) is not None},
        "held_out_shots": json.dumps(sorted(s.name for s in data.test)),
    }


def _ensure_registered(mlflow_client, name: str, character: str, region: str) -> None:
    from mlflow.exceptions import MlflowException

    try:
        mlflow_client.create_registered_model(name, tags={"character": character, "region": region})
    except MlflowException as exc:
        if exc.error_code != "RESOURCE_ALREADY_EXISTS":
            raise


def _alias(mlflow_client, name: str, alias: str):
    """The ModelVersion under ``alias``, or None."""
    from mlflow.exceptions import MlflowException

    try:
        return mlflow_client.get_model_version_by_alias(name, alias)
    except MlflowException:
        return None


def _history(mlflow_client, name: str) -> list[int]:
    value = mlflow_client.get_registered_model(name).tags.get(HISTORY, "")
    return [int(v) for v in value.split(",") if v]


def _log_move(mlflow_client, name: str, version: int, move: dict) -> None:
    """Append an alias move to the version's log (tag ``alias_moves``): every move to or from it stays."""
    tags = mlflow_client.get_model_version(name, str(version)).tags
    moves = json.loads(tags.get(MOVES, "[]")) + [move]
    mlflow_client.set_model_version_tag(name, str(version), MOVES, json.dumps(moves))


def _move(mlflow_client, name: str, alias: str, version: int, by: str, history: list[int] | None = None) -> None:
    """Give ``alias`` to ``version``; the log of both versions records who moved it, when, and from where.

    A champion move also appends to the registered model's history of champions (``history``:
    the new history instead) and retires a challenger that is not newer than the new champion.
    """
    previous = _alias(mlflow_client, name, alias)
    was = None if previous is None else int(previous.version)
    mlflow_client.set_registered_model_alias(name, alias, str(version))
    move = {"alias": alias, "from": was, "to": version, "by": by, "at": _now()}
    for touched in {version, was} - {None}:
        _log_move(mlflow_client, name, touched, move)
    if alias != CHAMPION:
        return
    if history is None:
        history = [v for v in _history(mlflow_client, name) if v != version] + [version]
    mlflow_client.set_registered_model_tag(name, HISTORY, ",".join(map(str, history[-HISTORY_KEPT:])))
    challenger = _alias(mlflow_client, name, CHALLENGER)
    if challenger is not None and int(challenger.version) <= version:
        mlflow_client.delete_registered_model_alias(name, CHALLENGER)
        retired = {"alias": CHALLENGER, "from": int(challenger.version), "to": None, "by": by, "at": _now()}
        _log_move(mlflow_client, name, int(challenger.version), retired)


def register(
    root: str | Path,
    rig: Character,
    region: str,
    run_id: str,
    *,
    settings: Settings,
    metrics: dict,
    data: RegionData,
    on_progress: Callable[[str], None] | None = None,
) -> Registered:
    """Register a trained region (its bundle in ``models/``, logged in run ``run_id``) as a new version and
    apply the promotion gate. ``data`` and ``metrics`` are the training's own, for the tags and the gate."""
    from a2r.model_gate import RegistryConfig, Verdict, judge

    root = Path(root).resolve()
    config = RegistryConfig.from_params(root)
    name = model_name(rig.character, region)
    bundle = RunPaths(root, rig.character, region).bundle
    files = {key: bundle / file for key, file in ARTIFACTS.items()}
    mlflow_client = tracking_client(root)
    _ensure_registered(mlflow_client, name, rig.character, region)
    tags = _version_tags(root, settings, data, metrics, files)
    model_id = log_pyfunc(mlflow_client, run_id, name, files, {key: tags[f"{key}_sha256"] for key in files})
    version = int(
        mlflow_client.create_model_version(
            name, f"models:/{model_id}", run_id=run_id, tags=tags, model_id=model_id
        ).version
    )
    champion = _alias(mlflow_client, name, CHAMPION)
    if champion is None:
        verdict = Verdict(True, f"the first champion of {name}")
    else:
        if on_progress is not None:
            on_progress(f"{name}: scoring version {version} against the champion, version {champion.version}")
        try:
            found = _checked_found(name, champion)
            their_model = _load(_pull(mlflow_client, ProjectPaths.at(root).model_cache, found), found)
        except ModelRegistryError as exc:
            verdict = Verdict(False, f"the champion, version {champion.version}, cannot be loaded: {exc}")
        else:
            shots = json.loads(found.tags.get("held_out_shots", "[]"))
            verdict = judge(
                root,
                rig,
                settings,
                config,
                (RegionModel.load(bundle), data, metrics),
                (found.version, their_model, metrics_of(found.tags), shots),
            )
    outcome = CHAMPION if verdict.champion else CHALLENGER
    for key, value in (verdict.tags | {"gate.outcome": outcome, "gate.reason": verdict.reason}).items():
        mlflow_client.set_model_version_tag(name, str(version), key, value)
    _move(mlflow_client, name, outcome, version, _who(f"the gate (training run {run_id})"))
    return Registered(name, version, champion=verdict.champion, reason=verdict.reason)


def _model_versions(mlflow_client, name: str) -> list[int]:
    return sorted(int(v.version) for v in mlflow_client.search_model_versions(f"name = '{name}'"))


def promote(root: str | Path, character: str, region: str, version: int) -> int | None:
    """Make ``version`` the champion by hand; returns the version that was champion (None if none)."""
    mlflow_client = tracking_client(root)
    name = _existing(mlflow_client, character, region)
    versions = _model_versions(mlflow_client, name)
    if version not in versions:
        raise ModelRegistryError(f"{name} has no version {version}; its versions: {', '.join(map(str, versions))}")
    current = _alias(mlflow_client, name, CHAMPION)
    if current is not None and int(current.version) == version:
        raise ModelRegistryError(f"{name}: version {version} is already the champion")
    _move(mlflow_client, name, CHAMPION, version, _who("a2r promote"))
    return None if current is None else int(current.version)


def rollback(root: str | Path, character: str, region: str) -> tuple[int, int]:
    """Give the champion alias back to the champion before the current one; returns (from, to)."""
    mlflow_client = tracking_client(root)
    name = _existing(mlflow_client, character, region)
    current = _alias(mlflow_client, name, CHAMPION)
    if current is None:
        raise ModelRegistryError(f"{name} has no champion to roll back")
    history = _history(mlflow_client, name)
    earlier = [v for v in history if v != int(current.version)]
    if not earlier:
        raise ModelRegistryError(f"{name}: no champion before version {current.version} to roll back to")
    # The rolled-back version leaves the history, so a second rollback goes further back.
    _move(mlflow_client, name, CHAMPION, earlier[-1], _who("a2r rollback"), history=earlier)
    return int(current.version), earlier[-1]


def _existing(mlflow_client, character: str, region: str) -> str:
    """The registered model of a character x region, or ModelRegistryError naming what there is."""
    from mlflow.exceptions import MlflowException

    name = model_name(character, region)
    try:
        mlflow_client.get_registered_model(name)
    except MlflowException:
        known = sorted(
            m.name for m in mlflow_client.search_registered_models(f"name LIKE '{model_name(character, '')}%'")
        )
        raise ModelRegistryError(
            f"no registered model {name}"
            + (f"; {character} has {', '.join(known)}" if known else f" (nothing of {character!r} is registered)")
        ) from None
    return name


def list_models(root: str | Path, character: str | None = None) -> list[dict]:
    """Every registered version (of one character), oldest first per model: character, region, version,
    aliases, key metrics, data digest, date."""
    mlflow_client = tracking_client(root)
    query = f"tags.character = '{_checked(character)}'" if character else "name LIKE 'a2r-%'"
    rows = []
    for model in mlflow_client.search_registered_models(query):
        aliases: dict[str, list[str]] = {}
        for alias, version in model.aliases.items():
            aliases.setdefault(str(version), []).append(alias)
        for v in mlflow_client.search_model_versions(f"name = '{model.name}'"):
            rows.append(
                {
                    "name": model.name,
                    "character": v.tags.get("character"),
                    "region": v.tags.get("region"),
                    "version": int(v.version),
                    "aliases": sorted(aliases.get(str(v.version), [])),
                    "metrics": metrics_of(v.tags),
                    "table_digest": v.tags.get("table_digest"),
                    "dvc_tables": v.tags.get("dvc_tables"),
                    "created": datetime.fromtimestamp(v.creation_timestamp / 1000, timezone.utc).isoformat(
                        timespec="seconds"
                    ),
                    "reason": v.tags.get("gate.reason"),
                }
            )
    return sorted(rows, key=lambda r: (r["character"] or "", r["region"] or "", r["version"]))


def _checked(character: str) -> str:
    if "'" in character:
        raise ModelRegistryError(f"{character!r} is not a character name")
    return character


def _checked_found(name: str, version) -> Found:
    """A version as ``a2r.model_lookup`` finds it, refused when it lacks the sha256 a pull checks."""
    if not all(f"{key}_sha256" in version.tags for key in ARTIFACTS):
        raise ModelRegistryError(
            f"{name} version {version.version} carries no sha256 tags of its bundle (not registered by a2r); "
            "refusing to load it"
        )
    return Found(name, int(version.version), dict(version.tags))


def _cached(cache: Path, found: Found) -> Path | None:
    """The verified cache folder of a version, or None when it is not (wholly) cached."""
    folder = cache / found.tags["weights_sha256"]
    if not all((folder / file).is_file() for file in ARTIFACTS.values()):
        return None
    _verify(folder, found, "the cache")
    return folder


def _verify(folder: Path, found: Found, where: str) -> None:
    for key, file in ARTIFACTS.items():
        actual, expected = file_sha256(folder / file), found.tags.get(f"{key}_sha256")
        if actual != expected:
            raise ModelRegistryError(
                f"{found.name} version {found.version}: {file} in {where} ({folder / file}) has sha256 {actual}, "
                f"but the version was registered with {expected}; refusing to load it"
                + (f" (delete {folder} to pull it again)" if where == "the cache" else "")
            )


def _pull(mlflow_client, cache: Path, found: Found) -> Path:
    """The version's bundle in the cache, downloaded and verified first if it is not there."""
    import mlflow.artifacts

    cached = _cached(cache, found)
    if cached is not None:
        return cached
    folder = cache / found.tags["weights_sha256"]
    folder.mkdir(parents=True, exist_ok=True)
    location = mlflow_client.get_model_version_download_uri(found.name, str(found.version))  # the model's folder
    with tempfile.TemporaryDirectory(dir=cache, prefix=".pull-") as tmp:
        for file in ARTIFACTS.values():
            mlflow.artifacts.download_artifacts(
                artifact_uri=f"{location}/artifacts/{file}", dst_path=tmp, tracking_uri=mlflow_client.tracking_uri
            )
        _verify(Path(tmp), found, "the artifact store")
        for file in ARTIFACTS.values():  # each file whole or not at all, so a later load sees no half bundle
            os.replace(Path(tmp) / file, folder / file)
    return folder


def _load(folder: Path, found: Found) -> RegionModel:
    """The bundle of a verified folder, once its format and names are the version's."""
    meta = json.loads((folder / "bundle.json").read_text(encoding="utf-8"))
    problem = (
        f"format {meta.get('format')!r}, expected {FORMAT!r}"
        if meta.get("format") != FORMAT
        else f"a bundle of {meta.get('character')} {meta.get('region')}"
        if (meta.get("character"), meta.get("region")) != (found.tags["character"], found.region)
        else None
    )
    if problem:
        raise ModelRegistryError(f"{found.name} version {found.version}: {folder / 'bundle.json'}: {problem}")
    return RegionModel.load(folder)


def _client_find(mlflow_client, character: str, alias: str) -> list[Found]:
    models = mlflow_client.search_registered_models(f"tags.character = '{_checked(character)}'")
    if not models:
        raise ModelRegistryError(
            f"no registered model of character {character!r} in {mlflow_client.tracking_uri}; "
            f"`a2r train {character}` registers its regions"
        )
    found = []
    for model in sorted(models, key=lambda m: m.name):
        version = _alias(mlflow_client, model.name, alias)
        if version is None:
            raise ModelRegistryError(f"{model.name} has no version with the alias {alias!r}")
        found.append(_checked_found(model.name, version))
    return found


def champions(root: str | Path, character: str) -> dict[str, Found]:
    """Each region's champion version of a character (regions with none are absent), with its tags.

    Read without MLflow when every region has one (what a retrain with nothing to do needs, fast);
    else through ``MlflowClient``.
    """
    found = find(tracking_uri(root), character, CHAMPION)
    if found is None:
        mlflow_client = tracking_client(root)
        found = []
        for model in mlflow_client.search_registered_models(f"tags.character = '{_checked(character)}'"):
            version = _alias(mlflow_client, model.name, CHAMPION)
            if version is not None and "region" in version.tags:
                found.append(Found(model.name, int(version.version), dict(version.tags)))
    return {f.region: f for f in found}


def load_character(name: str, alias: str = CHAMPION, root: str | Path = ".") -> dict[str, RegionModel]:
    """Every region's model of a character under ``alias``, by region, verified against the registry's sha256.

    From the cache when the registry can be read without MLflow and the cache holds every bundle
    (about a tenth of a second before the bundles load); else through ``MlflowClient``, downloading
    what is missing. ModelRegistryError when nothing is registered, a region has no such alias, or
    a file is not the one registered.
    """
    cache = ProjectPaths.at(root).model_cache
    found = find(tracking_uri(root), name, alias)
    if found is not None:
        folders = [_cached(cache, f) for f in found]
        if all(folder is not None for folder in folders):
            return {f.region: _load(folder, f) for f, folder in zip(found, folders)}
    mlflow_client = tracking_client(root)
    return {f.region: _load(_pull(mlflow_client, cache, f), f) for f in _client_find(mlflow_client, name, alias)}
