"""``a2r animate``: a line of dialogue to keys on a character's rig, from its registered models."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from a2r.cli import _fail, _line, app, console
from a2r.formats import SUFFIXES, write_curves

PREVIEWS = (".png", ".mp4")


@app.command()
def animate(
    audio: Annotated[Path, typer.Argument(help="The line's audio (.wav, .flac or .ogg; any rate, mono or stereo).")],
    character: Annotated[str, typer.Option(help="A character with registered models (see `a2r models`).")],
    emotion: Annotated[
        list[str] | None,
        typer.Option(
            help="NAME=WEIGHT, or NAME=WEIGHT@FRAME to key the mix over the line (repeatable).", show_default=False
        ),
    ] = None,
    smooth: Annotated[
        list[str] | None,
        typer.Option(help="SIGMA (frames) for the regions that smooth (the upper face), or REGION=SIGMA (repeatable)."),
    ] = None,
    rate: Annotated[int, typer.Option(help="Keys on ones (1), twos (2), threes (3)...", min=1, max=8)] = 1,
    start_frame: Annotated[float, typer.Option(help="Scene frame of the line's first frame.")] = 1.0,
    region: Annotated[
        list[str] | None, typer.Option("--region", "--regions", help="Only this region (repeatable; default: all).")
    ] = None,
    keep: Annotated[
        Path | None,
        typer.Option(
            help="A retake: the shot's keys as they are (.anim, .ma, .json); only the regions and frames asked for "
            "are animated again, every other key stays as it was."
        ),
    ] = None,
    frames: Annotated[
        str | None, typer.Option(help="With --keep: retake only these scene frames, FIRST-LAST (e.g. 1010-1040).")
    ] = None,
    out: Annotated[list[Path] | None, typer.Option(help="Write the keys: .anim, .ma or .json (repeatable).")] = None,
    output_format: Annotated[
        str, typer.Option("--format", help="json: print the a2r.keys/1 document on stdout, for tools.")
    ] = "table",
    preview: Annotated[
        list[Path] | None, typer.Option(help="A .png of the curves or an .mp4 of a face with the audio (repeatable).")
    ] = None,
    min_change: Annotated[float, typer.Option(help="Value filter: drop keys changing less (share of range).")] = 0.0,
    flat_below: Annotated[
        float, typer.Option(help="Slope filter: flatten smaller slopes (share of range/frame).")
    ] = 0.0,
    alias: Annotated[str, typer.Option(help="Which registered version to use.")] = "champion",
    bundles: Annotated[
        Path | None,
        typer.Option(help="Use the bundles in this folder (<character>-<region>/) instead of the registry."),
    ] = None,
    root: Annotated[Path, typer.Option(help="Project folder (.a2r/ state, registry/).")] = Path("."),
) -> None:
    """Animate a line: keys with tangents on the rig's own controllers, in the show's style.

    Emotion weights mix the character's emotions (the rest of a mix under 1 is neutral) and can be
    keyed over the line: `--emotion happy=1@1 --emotion sad=0.8@48`. Exit code 2 with one line for
    anything that stops it: an unknown character or emotion, no model, unreadable or silent audio.
    """
    from pydantic import ValidationError

    from a2r.animate import AnimateError, AnimateOptions, EmotionTrack, Session
    from a2r.audio_io import AudioError
    from a2r.keys import Delivery

    if output_format not in ("table", "json"):
        _fail(f"--format {output_format!r}: expected table or json")
    for path in [*(out or []), *(preview or [])]:
        if not path.parent.is_dir():
            _fail(f"{path}: the folder {path.parent} does not exist")
    for path in out or []:
        if path.suffix.lower() not in SUFFIXES:
            _fail(f"{path}: unsupported keys format {path.suffix or '(none)'}; expected one of {', '.join(SUFFIXES)}")
    for path in preview or []:
        if path.suffix.lower() not in PREVIEWS:
            _fail(f"{path}: unsupported preview {path.suffix or '(none)'}; expected one of {', '.join(PREVIEWS)}")
    if not audio.is_file():
        _fail(f"{audio}: no such file")
    if frames is not None and keep is None:
        _fail("--frames retakes part of a shot's keys: give the keys with --keep FILE")
    kept = _kept(keep, frames)

    models = _models(root.resolve(), character, alias, bundles)
    try:
        missing = [r for r in region or [] if r not in models]
        if missing:
            raise AnimateError(f"{character} has no model for region {', '.join(missing)}; it has {', '.join(models)}")
        smoothing = _smoothing(smooth or [], models)
        session = Session({r: m for r, m in models.items() if not region or r in region}, audio)
        options = AnimateOptions(
            emotion=EmotionTrack.parse(emotion or [], next(iter(models.values())).emotions, start_frame),
            smoothing=smoothing,
            start_frame=start_frame,
            delivery=Delivery(rate=rate, min_change=min_change, flat_below=flat_below),
        )
        animation = session.animate(options)
    except (AnimateError, AudioError) as exc:
        _fail(str(exc))
    except ValidationError as exc:
        first = exc.errors()[0]
        _fail(f"--{str(first['loc'][0]).replace('_', '-')}: {first['msg']}")
    animation.meta["audio"] = audio.name
    clip = animation.clip()
    if kept is not None:
        if kept[0].fps != clip.fps:
            _fail(f"{keep}: its keys are at {kept[0].fps:g} fps, {character}'s at {clip.fps:g}")
        clip = _retake(*kept, clip)
    for path in out or []:
        write_curves(clip, path)
    written = [*(out or [])]
    for path in preview or []:
        written.append(_preview(animation, clip, session, audio, path))
    if output_format == "json":
        from a2r.formats import keys_json

        typer.echo(json.dumps(keys_json.to_document(clip), indent=1, allow_nan=False))
        return
    console.print(_summary(animation))
    for path in written:
        _line(f"wrote {path}")


def _models(root: Path, character: str, alias: str, bundles: Path | None) -> dict:
    """Every region's model of the character: registered under ``alias``, or from a bundles folder."""
    from a2r.bundle import RegionModel

    if bundles is not None:
        found = sorted(bundles.glob(f"{character}-*/bundle.json"))
        if not found:
            _fail(f"{bundles}: no bundle of {character!r} (expected {character}-<region>/bundle.json)")
        return {p.parent.name.removeprefix(f"{character}-"): RegionModel.load(p.parent) for p in found}
    from a2r.env import use_embedded_defaults
    from a2r.model_registry import ModelRegistryError, load_character

    use_embedded_defaults(root)
    try:
        return load_character(character, alias=alias, root=root)
    except ModelRegistryError as exc:
        _fail(str(exc))
    raise AssertionError("unreachable")


def _kept(keep: Path | None, frames: str | None):
    """The shot's current keys and the frame range to retake (None: the whole of each animated curve)."""
    if keep is None:
        return None
    from a2r_dcc.splice import parse_frames

    from a2r.formats import ParseError, read_curves

    try:
        clip = read_curves(keep)
    except ParseError as exc:
        _fail(str(exc))
    try:
        return clip, (parse_frames(frames) if frames is not None else None)
    except ValueError as exc:
        _fail(f"--frames: {exc}")
    raise AssertionError("unreachable")


def _retake(kept, frames: tuple[float, float] | None, new):
    """The kept keys with the new ones spliced in: the animated controllers in ``frames`` (or whole), the others
    as they were. The splice is the DCC core's, so the CLI and the DCC tools retake alike."""
    from a2r_dcc import keysdoc
    from a2r_dcc.splice import retake

    from a2r.curves import Clip
    from a2r.formats import keys_json

    old = keysdoc.parse(keys_json.to_document(kept))
    fresh = keysdoc.parse(keys_json.to_document(new))
    for name, channel in fresh.controllers.items():
        old.controllers[name] = retake(old.controllers.get(name), channel, frames).channel
    old.emotions, old.emotion_keys = fresh.emotions, fresh.emotion_keys
    old.meta = {**old.meta, **fresh.meta}
    spliced = keys_json.from_document(keysdoc.to_dict(old), "retake")
    return Clip(spliced.fps, spliced.curves, {**kept.meta, **spliced.meta})


def _smoothing(specs: list[str], models: dict) -> dict[str, float]:
    """``--smooth`` values: a bare sigma for every region that smooths by default, or REGION=SIGMA."""
    from a2r.animate import AnimateError

    out: dict[str, float] = {}
    for spec in specs:
        name, _, value = spec.rpartition("=")
        try:
            sigma = float(value)
        except ValueError:
            raise AnimateError(f"--smooth {spec!r}: expected SIGMA or REGION=SIGMA") from None
        if not 0 <= sigma <= 50:
            raise AnimateError(f"--smooth {spec!r}: sigma must be between 0 and 50 frames")
        if name and name not in models:
            raise AnimateError(f"--smooth {spec!r}: no region {name!r}; regions: {', '.join(models)}")
        for region in [name] if name else [r for r, m in models.items() if m.smooth_sigma > 0]:
            out[region] = sigma
    return out


def _preview(animation, clip, session, audio: Path, path: Path) -> Path:
    """One preview file: the curves over the waveform (.png) or the face with the line's audio (.mp4)."""
    from a2r.progress import progress_bar

    mixes = [", ".join(f"{e} {w:.2f}" for e, w in key.weights.items() if w > 0) for key in animation.emotion.keys]
    if not animation.emotion.constant:
        mixes = [f"{mix} @{key.frame:g}" for mix, key in zip(mixes, animation.emotion.keys)]
    if path.suffix.lower() == ".png":
        from a2r.preview import plot_preview

        return plot_preview(
            clip,
            {name: keys.model.controllers for name, keys in animation.regions.items()},
            session.audio.samples,
            session.audio.sample_rate,
            start_frame=animation.start_frame,
            path=path,
            title=f"{animation.character}: {audio.name} - {' -> '.join(mixes)}",
            ranges=animation.ranges(),
        )
    from a2r.preview import write_face_video

    end = animation.start_frame + animation.n_frames - 1
    with progress_bar(animation.n_frames, f"preview {path.name}") as advance:
        return write_face_video(
            clip,
            animation.ranges(),
            audio,
            start_frame=animation.start_frame,
            end_frame=end,
            path=path,
            progress=advance,
        )


def _summary(animation) -> Table:
    seconds = animation.n_frames / animation.fps
    table = Table(
        title=f"{animation.character}: {animation.n_frames} frames ({seconds:.1f} s at {animation.fps:g} fps)"
    )
    for column in ("region", "controllers", "keys", "keys/s"):
        table.add_column(column, justify="left" if column == "region" else "right")
    for name, keys in animation.regions.items():
        count = sum(len(f) for f in keys.prediction.key_frames)
        table.add_row(name, str(len(keys.model.controllers)), str(count), f"{count / seconds:.1f}")
    return table
