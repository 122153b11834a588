"""``a2r characters``, ``a2r models``, ``a2r promote``, ``a2r rollback``, ``a2r retrain``: the characters,
their registered models, their champions, and retraining the ones new data or params made stale."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich import box
from rich.table import Table

from a2r.cli import _fail, _line, _one_line_for, app, console

ROOT_HELP = "Project folder (.a2r/ holds the embedded MLflow; MLFLOW_TRACKING_URI points elsewhere)."
# The metrics the table shows (`--json` has them all): (key, column, format).
SHOWN = (("value_rmse", "value rmse", "{:.4f}"), ("key_f1", "key F1", "{:.3f}"))


def _registry(root: Path):
    """``a2r.model_registry``, with MLflow's defaults set for the project (before MLflow is imported)."""
    from a2r.env import use_embedded_defaults

    use_embedded_defaults(root)
    from a2r import model_registry

    return model_registry


@app.command()
def characters(
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON for tools (the DCC dialogs read it).")] = False,
    root: Annotated[Path, typer.Option(help="Project folder (its registry/ is read).")] = Path("."),
) -> None:
    """List the registry's characters: fps, emotions (the dialogs' sliders) and regions with their controllers."""
    from a2r.layout import ProjectPaths
    from a2r.rig import RegistryError, load_registry

    try:
        registry = load_registry(ProjectPaths.at(root).registry)
    except RegistryError as exc:
        _fail(str(exc))
    rows = [
        {
            "character": name,
            "fps": character.fps,
            "emotions": list(character.emotions),
            "regions": {region: character.region_controllers(region) for region in character.regions},
        }
        for name, character in sorted(registry.items())
    ]
    if as_json:
        typer.echo(json.dumps(rows, indent=1))
        return
    table = Table(title="characters", title_justify="left", box=box.SIMPLE_HEAD, pad_edge=False)
    for column in ("character", "fps", "emotions", "regions"):
        table.add_column(column)
    for row in rows:
        regions = ", ".join(f"{r} ({len(c)})" for r, c in row["regions"].items())
        table.add_row(row["character"], f"{row['fps']:g}", ", ".join(row["emotions"]), regions)
    console.print(table)


@app.command()
def models(
    character: Annotated[str | None, typer.Option(help="Only this character's models.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON (a list of versions) for scripts.")] = False,
    root: Annotated[Path, typer.Option(help=ROOT_HELP)] = Path("."),
) -> None:
    """List the registered versions: character, region, version, aliases, key metrics, data digest, date."""
    registry = _registry(root.resolve())
    try:
        rows = registry.list_models(root.resolve(), character)
    except registry.ModelRegistryError as exc:
        _fail(str(exc))
    if character is not None and not rows:
        _fail(f"no registered model of character {character!r}; `a2r train {character}` registers its regions")
    if as_json:
        typer.echo(json.dumps(rows, indent=1))
        return
    metrics = [column for _, column, _ in SHOWN]
    for name in sorted({row["character"] for row in rows}):
        # No vertical rules: the columns fit an 80-column terminal or CI log.
        table = Table(title=f"{name}: registered models", title_justify="left", box=box.SIMPLE_HEAD, pad_edge=False)
        for column in ("region", "version", "aliases", *metrics, "tables", "registered"):
            table.add_column(column, justify="right" if column in ("version", *metrics) else "left")
        for row in (r for r in rows if r["character"] == name):
            shown = ["-" if row["metrics"].get(k) is None else fmt.format(row["metrics"][k]) for k, _, fmt in SHOWN]
            created = row["created"][:10]  # the day (UTC); `--json` has the time
            table.add_row(
                row["region"], str(row["version"]), ", ".join(row["aliases"]), *shown, row["table_digest"][:8], created
            )
        console.print(table)


@app.command()
def promote(
    character: Annotated[str, typer.Argument(help="A character with registered models.")],
    region: Annotated[str, typer.Argument(help="Its region.")],
    version: Annotated[int, typer.Argument(help="The version to make champion.")],
    root: Annotated[Path, typer.Option(help=ROOT_HELP)] = Path("."),
) -> None:
    """Make a version the champion by hand (recorded in its tags; `a2r rollback` undoes it)."""
    registry = _registry(root.resolve())
    try:
        previous = registry.promote(root.resolve(), character, region, version)
    except registry.ModelRegistryError as exc:
        _fail(str(exc))
    was = f"was version {previous}" if previous is not None else "there was none"
    _line(f"{registry.model_name(character, region)}: version {version} is the champion ({was})")


@app.command()
def rollback(
    character: Annotated[str, typer.Argument(help="A character with registered models.")],
    region: Annotated[str, typer.Argument(help="Its region.")],
    root: Annotated[Path, typer.Option(help=ROOT_HELP)] = Path("."),
) -> None:
    """Give the champion alias back to the champion before the current one."""
    registry = _registry(root.resolve())
    try:
        left, back = registry.rollback(root.resolve(), character, region)
    except registry.ModelRegistryError as exc:
        _fail(str(exc))
    _line(f"{registry.model_name(character, region)}: version {back} is the champion again (was version {left})")


EXIT_FAILED = 1  # a region's retraining failed (the others went on)


@app.command()
def retrain(
    character: Annotated[
        list[str] | None, typer.Option(help="Only this character (repeatable; default: every character).")
    ] = None,
    force: Annotated[bool, typer.Option(help="Retrain every region, stale or not.")] = False,
    dry_run: Annotated[bool, typer.Option(help="Say what is stale and why; train nothing.")] = False,
    root: Annotated[Path, typer.Option(help=ROOT_HELP)] = Path("."),
) -> None:
    """Retrain the regions whose tables or training params changed since their champion (or that have none),
    the regions side by side; each is evaluated, registered and promoted by the gate as `a2r train` does.

    Exit code 1 when a region failed (the others are trained all the same).
    """
    from a2r.config import ConfigError
    from a2r.dataset import DataError
    from a2r.env import use_embedded_defaults
    from a2r.experiment import TrainingBusy
    from a2r.retraining import staleness

    root = root.resolve()
    use_embedded_defaults(root)
    try:
        plan = staleness(root, character, force)
    except (KeyError, ConfigError) as exc:
        _fail(str(exc).strip("'\"").splitlines()[0])
    stale = [s for s in plan if s.stale]
    if dry_run or not stale:
        for s in plan:
            _line(f"{s.character} {s.region}: {'stale' if s.stale else 'kept'}: {s.reason}")
        if not stale:
            _line("nothing is stale: every champion was trained on the tables and params there are now")
        return
    from flows.retrain import run_retrain

    with _one_line_for(DataError, TrainingBusy):
        results = run_retrain(root, character, force)
    table = Table(title="retrain", title_justify="left", box=box.SIMPLE_HEAD, pad_edge=False)
    for column in ("character", "region", "outcome", "version", "why"):
        table.add_column(column, justify="right" if column == "version" else "left")
    for r in results:
        version = "-" if r.version is None else str(r.version)
        table.add_row(r.staleness.character, r.staleness.region, r.outcome, version, r.detail)
    console.print(table)
    if any(r.outcome == "failed" for r in results):
        raise typer.Exit(EXIT_FAILED)
