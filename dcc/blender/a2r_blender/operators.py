"""The panel's three buttons: list the characters, animate a line onto the rig, deliver the shot for ingest.

Each reports its errors in one line in Blender's status bar; an unexpected one also prints its
traceback to the system console, for whoever supports the tool.
"""

from __future__ import annotations

import json
import math
import traceback
from pathlib import Path

import bpy
from a2r_dcc import (
    AnimateRequest,
    Channel,
    KeysDocument,
    NameMap,
    Plan,
    RunError,
    list_characters,
    load_name_map,
    make_plan,
    parse_emotion_keys,
    run_animate,
    shot_yaml,
    write_delivery,
)
from a2r_dcc.runner import project_folder

from .fcurves import ApplyError, channel_from_fcurve, check_channel, ensure_fcurve, find_fcurve, write_edit
from .props import characters, preferences, sync_regions
from .scene import Target, line_strip, place_sound, resolve_targets, scene_targets, widen_slider


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _run(operator: bpy.types.Operator, context: bpy.types.Context, work) -> set[str]:
    """``work()`` (which returns the report's level and text) with every error reported in one line, which
    the panel also keeps under its buttons (the status bar forgets it)."""
    try:
        level, text = work()
    except (RunError, ValueError, OSError) as exc:  # the core's and this add-on's errors are ValueErrors
        level, text = "ERROR", _one_line(exc)
    except Exception as exc:  # a bug: still one line for the animator, the traceback for the TD
        traceback.print_exc()
        level, text = "ERROR", f"unexpected {type(exc).__name__}: {_one_line(exc)} (see the system console)"
    context.scene.a2r.status = text
    operator.report({level}, text)
    return {"CANCELLED"} if level == "ERROR" else {"FINISHED"}


def _refresh(context: bpy.types.Context) -> list[dict]:
    settings = context.scene.a2r
    prefs = preferences(context)
    rows = list_characters(prefs.executable or None, bpy.path.abspath(prefs.project) or None)
    settings.characters_json = json.dumps(rows)
    if rows and settings.character not in characters(settings):
        settings.character = rows[0]["character"]
    sync_regions(settings)
    return rows


def _character(context: bpy.types.Context) -> dict:
    """The chosen character's row (listing the characters first when the panel has not yet)."""
    settings = context.scene.a2r
    if settings.character not in characters(settings):
        _refresh(context)
    row = characters(settings).get(settings.character)
    if row is None:
        raise ApplyError(f"no character {settings.character!r} in the project; pick one of the list")
    return row


def _scene_fps(scene: bpy.types.Scene) -> float:
    return scene.render.fps / scene.render.fps_base


def _check_fps(scene: bpy.types.Scene, character: str, fps: float) -> None:
    if not math.isclose(_scene_fps(scene), fps, rel_tol=1e-9):
        raise ApplyError(
            f"the scene runs at {_scene_fps(scene):g} fps and {character} at {fps:g}: set the frame rate to {fps:g}"
        )


def _rig(context: bpy.types.Context) -> bpy.types.Object | None:
    settings = context.scene.a2r
    if settings.rig is not None:
        return settings.rig
    active = context.active_object
    return active if active is not None and active.type == "ARMATURE" else None


def _name_map(settings):
    return load_name_map(bpy.path.abspath(settings.name_map)) if settings.name_map else None


def _request(context: bpy.types.Context, row: dict) -> AnimateRequest:
    settings = context.scene.a2r
    if not settings.audio:
        raise ApplyError("pick the line's audio file")
    chosen = [region.name for region in settings.regions if region.use]
    if not chosen:
        raise ApplyError("pick at least one region to animate")
    return AnimateRequest(
        character=row["character"],
        audio=bpy.path.abspath(settings.audio),
        emotions=settings.emotion_mix(),
        emotion_keys=parse_emotion_keys(settings.emotion_keys),
        smooth=settings.smooth if settings.use_smooth else None,
        rate=int(settings.rate),
        start_frame=float(settings.start_frame),
        regions=() if len(chosen) == len(settings.regions) else tuple(chosen),
    )


def _keyed_channel(target: Target, name: str) -> Channel | None:
    """The target's F-curve as a core channel, or None when it has no keys."""
    fcurve = find_fcurve(target.owner, target.data_path)
    return channel_from_fcurve(fcurve, name) if fcurve is not None and len(fcurve.keyframe_points) else None


def apply_document(
    context: bpy.types.Context,
    document: KeysDocument,
    frames: tuple[float, float] | None = None,
    name_map: NameMap | None = None,
) -> Plan:
    """Key the rig with ``document`` (only in ``frames`` when given); everything is checked before the first change."""
    scene, settings = context.scene, context.scene.a2r
    targets = scene_targets(scene, _rig(context), settings.face)
    resolution = resolve_targets(document.controllers, targets, name_map)
    if not resolution.targets:
        raise ApplyError(f"none of {document.character}'s controllers is in the scene: pick the rig (and face mesh)")
    plan = make_plan(document, resolution, lambda target: _keyed_channel(targets[target], target), frames)
    for edit in plan.edits:
        check_channel(edit.controller, edit.channel)
    for edit in plan.edits:
        target = targets[edit.target]
        write_edit(ensure_fcurve(target.owner, target.data_path, target.group), edit)
        if target.shape_key is not None and edit.keys:
            widen_slider(target.shape_key, [key.value for key in edit.keys])
    scene.frame_set(scene.frame_current)  # the rig shows the new keys at once
    return plan


def animate(context: bpy.types.Context) -> tuple[str, str]:
    """Run ``a2r animate`` for the panel's line, key the rig and place the line's sound strip."""
    scene, settings, prefs = context.scene, context.scene.a2r, preferences(context)
    row = _character(context)
    _check_fps(scene, row["character"], row["fps"])
    frames = None
    if settings.use_frames:
        if settings.frame_last <= settings.frame_first:
            raise ApplyError(
                f"retake frames {settings.frame_first}-{settings.frame_last}: the range must end after it starts"
            )
        frames = (float(settings.frame_first), float(settings.frame_last))
    request = _request(context, row)
    name_map = _name_map(settings)  # read before the run, so a bad file costs no wait
    document = run_animate(request, prefs.executable or None, bpy.path.abspath(prefs.project) or None)
    plan = apply_document(context, document, frames, name_map)
    try:
        place_sound(scene, request.audio, settings.start_frame)
    except RuntimeError as exc:  # a Blender built without audio (bpy wheels before 4.4): the keys still count
        return "WARNING", f"{plan.summary()}; no sound strip: {_one_line(exc).removeprefix('Error: ')}"
    return ("WARNING" if plan.missing else "INFO"), plan.summary()


def face_curves(context: bpy.types.Context, row: dict) -> KeysDocument:
    """The character's controllers keyed in the scene, read back from their F-curves, as a keys document."""
    scene, settings = context.scene, context.scene.a2r
    controllers = [c for names in row["regions"].values() for c in names]
    targets = scene_targets(scene, _rig(context), settings.face)
    resolution = resolve_targets(controllers, targets, _name_map(settings))
    channels = {c: _keyed_channel(targets[name], c) for c, name in resolution.targets.items()}
    channels = {c: channel for c, channel in channels.items() if channel is not None}
    if not channels:
        raise ApplyError(f"none of {row['character']}'s controllers has keys in the scene")
    return KeysDocument(fps=_scene_fps(scene), controllers=channels, character=row["character"])


def deliver(context: bpy.types.Context) -> tuple[str, str]:
    """Write the shot (face curves, the sound strip's file, shot.yaml with the panel's emotion) for ``a2r ingest``."""
    scene, settings, prefs = context.scene, context.scene.a2r, preferences(context)
    row = _character(context)
    _check_fps(scene, row["character"], row["fps"])
    if not settings.shot_name:
        raise ApplyError("name the shot to deliver")
    document = face_curves(context, row)
    strip = line_strip(scene)
    if getattr(strip, "sound_offset", 0.0):  # 4.2 has none; later versions shift a sound in its strip
        raise ApplyError(f"the sound strip {strip.name!r} has a sound offset: set it to 0, move the strip instead")
    first_key = document.frame_range[0]
    start = math.ceil(max(first_key, strip.frame_start) - 1e-6)  # no frame of the shot without its audio
    document.start_frame = float(start)
    document.emotions = settings.emotion_mix()
    text = shot_yaml(
        document.emotions,
        fps=document.fps,
        start_frame=start,
        audio_offset_s=(start - strip.frame_start) / document.fps,
    )
    shots = bpy.path.abspath(settings.shots_folder) or str(
        Path(project_folder(bpy.path.abspath(prefs.project) or None)) / "data" / "shots"
    )
    folder = write_delivery(
        Path(shots) / row["character"] / settings.shot_name,
        bpy.path.abspath(strip.sound.filepath),
        text,
        document,
    )
    return "INFO", f"delivered {len(document.controllers)} curves and {strip.sound.name} to {folder}"


class A2R_OT_refresh_characters(bpy.types.Operator):
    """List the project's characters (a2r characters)"""

    bl_idname = "a2r.refresh_characters"
    bl_label = "Refresh characters"

    def execute(self, context: bpy.types.Context) -> set[str]:
        return _run(self, context, lambda: ("INFO", f"{len(_refresh(context))} characters"))


class A2R_OT_animate(bpy.types.Operator):
    """Animate the line onto the rig's controllers (one undo step)"""

    bl_idname = "a2r.animate"
    bl_label = "Animate"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context: bpy.types.Context) -> set[str]:
        return _run(self, context, lambda: animate(context))


class A2R_OT_deliver(bpy.types.Operator):
    """Write the shot's face curves and sound strip as a delivery folder for a2r ingest"""

    bl_idname = "a2r.deliver"
    bl_label = "Deliver shot"

    def execute(self, context: bpy.types.Context) -> set[str]:
        return _run(self, context, lambda: deliver(context))


CLASSES = (A2R_OT_refresh_characters, A2R_OT_animate, A2R_OT_deliver)
