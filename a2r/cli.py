"""The ``a2r`` command line. Each command is a thin shell over the library; errors in input files
exit with code 2 and one line naming the file, line and problem (no traceback)."""

from __future__ import annotations

import gc
import json
import logging
from collections import Counter
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console
from rich.table import Table

from a2r.curves import Clip
from a2r.formats import ParseError, read_curves, write_curves
from a2r.keyreduce import reduce_clip

if TYPE_CHECKING:  # the CLI imports the pipeline only in the commands that run it
    pass

# Markdown: help paragraphs flow to the terminal's width (in "rich" mode they keep the docstrings' line breaks).
app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    rich_markup_mode="markdown",
    help="Audio2Rig: audio to keys on your rig's own controllers.",
)
console = Console()
EXIT_BAD_INPUT = 2
EXIT_QUARANTINED = 3


def main() -> None:
    """The ``a2r`` console script: the CLI, with less time in Python's garbage collector.

    The pipeline's commands import Prefect, MLflow and torch: some 370,000 objects that the
    collector walks whole again and again. At the default threshold of 700 new objects an
    ``a2r ingest`` here spent 0.9-1.3 s collecting (~840 young and 6 full passes, mostly during the
    imports), at 10,000 0.4 s. Once the command is done the objects are frozen, left to the OS
    instead of walked again while Python tears its modules down (1.1-1.3 s more). Exit handlers
    (Prefect's server stop, the flushing of its logs and events) run as before, after this.
    """
    gc.set_threshold(10_000, *gc.get_threshold()[1:])
    try:
        app(prog_name="a2r")
    finally:
        gc.freeze()


def _fail(message: str) -> None:
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(EXIT_BAD_INPUT)


def _line(text: str) -> None:
    """Print ``text`` as it is: no markup, and never cut at the terminal's width, so a log or a
    grep sees each problem, note or path on one line."""
    console.print(text, markup=False, highlight=False, soft_wrap=True)


@contextmanager
def _one_line_for(*errors: type[Exception]) -> Iterator[None]:
    """Report ``errors`` raised in the block in one line and exit 2.

    A flow that fails logs its exception with the traceback, and a failed task its final state
    ("Finished in state Failed('... DataError: ...')"); for these errors the console leaves those
    records out (the run's logs in the Prefect UI keep them), so the line is all the user sees.
    """
    names = tuple(f"{error.__name__}: " for error in errors)

    def not_these(record: logging.LogRecord) -> bool:
        if record.exc_info:
            return not isinstance(record.exc_info[1], errors)
        return not (record.name.startswith("prefect") and any(name in record.getMessage() for name in names))

    handlers = list(logging.getLogger().handlers)  # Prefect's console handler sits on the root logger
    for handler in handlers:
        handler.addFilter(not_these)
    try:
        yield
    except errors as exc:
        _fail(str(exc))
    finally:
        for handler in handlers:
            handler.removeFilter(not_these)


def _read(path: Path) -> Clip:
    if not path.is_file():
        _fail(f"{path}: no such file")
    try:
        return read_curves(path)
    except ParseError as exc:
        _fail(str(exc))
    raise AssertionError("unreachable")


def curves_summary(clip: Clip) -> dict:
    """The ``a2r curves --json`` document: counts and frame range per controller."""
    controllers = [
        {
            "name": name,
            "keys": len(c.keys),
            "first": c.keys[0].time if c.keys else None,
            "last": c.keys[-1].time if c.keys else None,
        }
        for name, c in clip.curves.items()
    ]
    return {
        "fps": clip.fps,
        "curves": len(clip.curves),
        "keys": sum(len(c.keys) for c in clip.curves.values()),
        "controllers": controllers,
    }


@app.command()
def curves(
    file: Annotated[Path, typer.Argument(help="A .anim, .ma or a2r.keys/1 .json file.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")] = False,
) -> None:
    """List the curves of a file: controllers, key counts, frame range, tangent types."""
    clip = _read(file)
    if as_json:
        typer.echo(json.dumps(curves_summary(clip), indent=1))
        return
    table = Table(title=f"{file.name}: {len(clip.curves)} curves at {clip.fps:g} fps")
    for column in ("controller", "keys", "first", "last", "tangents (in/out)"):
        table.add_column(
            column, justify="right" if column in ("keys", "first", "last") else "left", no_wrap=column == "controller"
        )
    for name, c in clip.curves.items():
        types = Counter(f"{k.in_type.value}/{k.out_type.value}" for k in c.keys)
        table.add_row(
            name,
            str(len(c.keys)),
            f"{c.keys[0].time:g}" if c.keys else "-",
            f"{c.keys[-1].time:g}" if c.keys else "-",
            ", ".join(f"{t} x{n}" if n > 1 else t for t, n in types.most_common()),
        )
    console.print(table)


@app.command()
def convert(
    source: Annotated[Path, typer.Argument(help="Input curves file (.anim, .ma, .json).")],
    target: Annotated[Path, typer.Argument(help="Output file; the format follows the extension.")],
) -> None:
    """Convert curves between Maya .anim, Maya .ma and a2r.keys/1 JSON."""
    clip = _read(source)
    try:
        write_curves(clip, target)
    except ParseError as exc:
        _fail(str(exc))
    typer.echo(f"wrote {target} ({len(clip.curves)} curves)")


@app.command()
def reduce(
    source: Annotated[Path, typer.Argument(help="Input curves file.")],
    target: Annotated[Path, typer.Argument(help="Output file with the reduced keys.")],
    tolerance: Annotated[
        float, typer.Option(help="Largest error allowed at any frame, as a share of each curve's value range.")
    ] = 0.001,
    plot: Annotated[Path | None, typer.Option(help="Also write a PNG of original vs reduced curves.")] = None,
) -> None:
    """Bake every curve per frame and reduce it to the fewest keys within the tolerance."""
    clip = _read(source)
    reduced, rows = reduce_clip(clip, tolerance)
    write_curves(reduced, target)
    table = Table(title=f"key reduction of {source.name} (tolerance {tolerance:g} of range)")
    for column in ("controller", "frames", "keys before", "keys after", "max error"):
        table.add_column(column, justify="left" if column == "controller" else "right", no_wrap=column == "controller")
    for row in rows:
        table.add_row(row.name, str(row.frames), str(row.keys_before), str(row.keys_after), f"{row.max_error:.2e}")
    console.print(table)
    if plot is not None:
        from a2r.plots import plot_reduction

        plot_reduction(clip, reduced, plot)
        typer.echo(f"wrote {plot}")
    typer.echo(f"wrote {target}")


def figures_table(title: str, names: list[str], rows: Iterable[tuple[str, list[str]]], corner: str = "") -> Table:
    """A row per figure and a column per thing measured (character, region): narrow enough to read
    whole in an 80-column terminal or CI log, where a column per figure cut every header short."""
    table = Table(title=title)
    table.add_column(corner)
    for name in names:
        table.add_column(name, justify="right")
    for label, cells in rows:
        table.add_row(label, *cells)
    return table


METRIC_ROWS = (
    ("value_rmse", "value rmse (dense)", "{:.4f}"),
    ("baseline_ridge_rmse", "  baseline: ridge on audio", "{:.4f}"),
    ("baseline_mean_rmse", "  baseline: mean pose", "{:.4f}"),
    ("curve_rmse", "curve rmse (keys)", "{:.4f}"),
    ("key_f1", "key F1 (+-1 frame)", "{:.3f}"),
    ("baseline_reduce_key_f1", "  baseline: key reduction", "{:.3f}"),
    ("key_density_ratio", "key density / animators'", "{:.2f}"),
    ("baseline_reduce_density_ratio", "  baseline: key reduction", "{:.2f}"),
    ("emotion_accuracy", "emotion accuracy", "{:.0%}"),
    ("bilabial_closure", "bilabials closed", "{:.0%}"),
    ("speech_pause_motion_ratio", "motion speech / pauses (keys)", "{:.1f}"),
    ("speech_pause_motion_ratio_animator", "  the animator's", "{:.1f}"),
    ("pause_rmse", "value rmse in pauses", "{:.4f}"),
    ("n_test_frames", "held-out frames", "{:,}"),
    ("train_seconds", "training seconds", "{:.0f}"),
)


def metrics_table(title: str, rows: list[tuple[str, dict]]) -> Table:
    """One column per region: the model's figures with the baselines measured in the same run below them."""
    cells = (
        (label, ["-" if m.get(key) is None else fmt.format(m[key]) for _, m in rows]) for key, label, fmt in METRIC_ROWS
    )
    return figures_table(title, [region for region, _ in rows], cells, corner="metric")


def _character(root: Path, character: str, regions: list[str] | None):
    """The registry entry and the regions asked for, or a clean exit 2 naming what is wrong."""
    from a2r.rig import RegistryError, load_registry

    try:
        registry = load_registry(root / "registry")
    except RegistryError as exc:
        _fail(str(exc))
    if character not in registry:
        _fail(f"unknown character {character!r}; the registry has: {', '.join(sorted(registry)) or 'none'}")
    rig = registry[character]
    unknown = [r for r in regions or [] if r not in rig.regions]
    if unknown:
        _fail(f"{character} has no region {', '.join(map(repr, unknown))}; regions: {', '.join(rig.regions)}")
    return rig, regions or list(rig.regions)


@app.command()
def train(
    character: Annotated[str, typer.Argument(help="A character of the registry.")],
    region: Annotated[
        list[str] | None, typer.Option(help="Only this region (repeatable; default: every region).")
    ] = None,
    root: Annotated[Path, typer.Option(help="Project folder (registry/, params.yaml, data/tables/).")] = Path("."),
) -> None:
    """Train the three nets of each region on the ingested shots, evaluate on held-out shots, log to MLflow,
    register a model version (champion if the promotion gate lets it).

    Writes `metrics/<character>-<region>.json`, `plots/<character>-<region>/` and the model bundle
    in `models/<character>-<region>/`; a rerun after an interruption resumes from the last checkpoint.
    """
    from a2r.config import ConfigError
    from a2r.dataset import DataError, region_tables
    from a2r.env import use_embedded_defaults
    from a2r.experiment import Settings, TrainingBusy, training_lock
    from a2r.layout import ProjectPaths, RunPaths
    from a2r.model_gate import RegistryConfig

    root = root.resolve()
    use_embedded_defaults(root)
    rig, regions = _character(root, character, region)
    try:
        settings = Settings.from_params(root)
        RegistryConfig.from_params(root)  # the promotion gate's tolerances, read before hours of training
    except ConfigError as exc:
        _fail(str(exc).splitlines()[0])
    paths = ProjectPaths.at(root)
    with _one_line_for(DataError, TrainingBusy):  # what the tables and locks can tell, before Prefect starts
        for name in regions:
            region_tables(paths, rig, name, settings.train.val_share)
            with training_lock(RunPaths(root, character, name)):
                pass

    from flows.train import run_training

    with _one_line_for(DataError, TrainingBusy):  # a lock taken meanwhile by a command started at the same moment
        results = run_training(root, character, regions)
    console.print(
        metrics_table(
            f"{character}: held-out shots (values as a share of each controller's range)",
            [(r.region, r.metrics) for r in results],
        )
    )
    for r in results:
        plots = ", ".join(p.relative_to(root).as_posix() for p in r.plots)
        _line(f"{r.region}: metrics/{character}-{r.region}.json, plots {plots}, MLflow run {r.run_id}")
        registered, outcome = r.registered, "champion" if r.registered.champion else "stays challenger"
        _line(f"{r.region}: registered {registered.name} version {registered.version}, {outcome}: {registered.reason}")
        for line in r.versions.done + r.versions.unversioned:
            _line(f"{r.region}: {line}")


@app.command()
def evaluate(
    character: Annotated[str, typer.Argument(help="A character of the registry.")],
    region: Annotated[
        list[str] | None, typer.Option(help="Only this region (repeatable; default: every region).")
    ] = None,
    root: Annotated[Path, typer.Option(help="Project folder.")] = Path("."),
) -> None:
    """Evaluate the trained bundles in models/ on the held-out shots again; log the figures to their MLflow run."""
    from a2r.dataset import DataError
    from a2r.env import use_embedded_defaults
    from a2r.experiment import Settings, TrainingBusy, reevaluate

    root = root.resolve()
    use_embedded_defaults(root)
    rig, regions = _character(root, character, region)
    settings = Settings.from_params(root)
    rows = []
    with _one_line_for(DataError, FileNotFoundError, TrainingBusy):
        for name in regions:
            rows.append((name, reevaluate(root, rig, name, settings)))
    console.print(metrics_table(f"{character}: held-out shots", rows))


@app.command("demo-show")
def demo_show(
    out: Annotated[Path, typer.Option(help="Deliveries folder to write (data/shots of a project).")] = Path(
        "data/shots"
    ),
    size: Annotated[
        str, typer.Option(help="small (about 3,600 frames per character) or paper (about 9,800).")
    ] = "small",
    seed: Annotated[int, typer.Option(help="The same seed gives byte-identical deliveries.")] = 0,
    root: Annotated[Path, typer.Option(help="Project folder holding registry/ (mira and bolt).")] = Path("."),
    pictures: Annotated[Path, typer.Option(help="Where the PNG of each character goes.")] = Path(".a2r/demo-show"),
) -> None:
    """Generate the demo show: dialogue spoken by espeak-ng, animated in the house style, delivered as shots."""
    import time

    from a2r.demo.show import SIZES, generate_show, lines_in_show
    from a2r.progress import progress_bar
    from a2r.rig import RegistryError, load_registry

    if size not in SIZES:
        _fail(f"unknown size {size!r}; expected one of {', '.join(SIZES)}")
    try:
        registry = load_registry(root / "registry")
    except RegistryError as exc:
        _fail(str(exc))
    missing = [name for name in ("mira", "bolt") if name not in registry]
    if missing:
        _fail(f"the registry in {root / 'registry'} has no {', '.join(missing)}: the demo show needs both")
    started = time.perf_counter()
    with progress_bar(lines_in_show(size, seed), "demo show") as advance:
        shows = generate_show(out, registry, size, seed, pictures, on_line=lambda line: advance())
    rows = [
        ("shots", [str(s.shots) for s in shows]),
        ("  held out", [str(s.holdout) for s in shows]),
        ("frames", [f"{s.frames:,}" for s in shows]),
        ("keys/s", [f"{s.stats['keys_per_second_median']:.1f}" for s in shows]),
        ("bilabials closed", [f"{s.stats['bilabial_closed_share']:.0%}" for s in shows]),
        ("lead frames", [f"{s.stats['mean_lead_frames']:.1f}" for s in shows]),
        ("blinks in shots > 4 s", [f"{s.stats['shots_over_4s_with_blinks']:.0%}" for s in shows]),
    ]
    console.print(
        figures_table(
            f"demo show ({size}, seed {seed}) in {time.perf_counter() - started:.1f} s",
            [s.character for s in shows],
            rows,
        )
    )
    console.print("keys/s: median over keyed controllers; lead: frames mouth keys come before vowel onsets")
    for s in shows:
        _line(f"{s.character}: {s.picture}")


# The other commands live in modules of their own, registered on `app` when imported.
from a2r import cli_animate, cli_ingest, cli_models  # noqa: E402,F401
