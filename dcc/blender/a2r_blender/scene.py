"""Where a character's controllers live in a Blender scene, and the line's sound strip.

A controller ``node.attr`` is a float custom property ``attr`` of the rig's pose bone ``node``
(``pose.bones["jaw_ctl"]["open"]``), a shape key named ``node.attr`` on the face mesh, or a float
custom property ``attr`` of the object ``node``; in that order when a scene has two of them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import bpy
from a2r_dcc import NameMap, Resolution, resolve

from .fcurves import ApplyError


@dataclass(frozen=True)
class Target:
    """One animatable property: the ID whose action keys it, its data path, and its F-curve's group."""

    owner: bpy.types.ID
    data_path: str
    group: str
    shape_key: bpy.types.ShapeKey | None = None


def _float_properties(holder) -> list[str]:
    # only floats: a key on an integer property would be rounded to whole units
    return [name for name in holder.keys() if isinstance(holder[name], float)]


def _quoted(name: str) -> str:
    return '"' + bpy.utils.escape_identifier(name) + '"'


def scene_targets(
    scene: bpy.types.Scene, rig: bpy.types.Object | None, face: bpy.types.Object | None
) -> dict[str, Target]:
    """Every ``node.attr`` of the scene a controller can key: the rig's pose bones, the face's shape keys,
    the scene's objects."""
    targets: dict[str, Target] = {}
    if rig is not None and rig.pose is not None:
        for bone in rig.pose.bones:
            for name in _float_properties(bone):
                path = f"pose.bones[{_quoted(bone.name)}][{_quoted(name)}]"
                targets.setdefault(f"{bone.name}.{name}", Target(rig, path, bone.name))
    shape_keys = face.data.shape_keys if face is not None and face.type == "MESH" else None
    if shape_keys is not None:
        for block in shape_keys.key_blocks:
            if block != shape_keys.reference_key and "." in block.name:
                path = f"key_blocks[{_quoted(block.name)}].value"
                targets.setdefault(block.name, Target(shape_keys, path, "Shape Keys", block))
    for obj in scene.objects:
        for name in _float_properties(obj):
            targets.setdefault(f"{obj.name}.{name}", Target(obj, f"[{_quoted(name)}]", obj.name))
    return targets


def resolve_targets(controllers, targets: dict[str, Target], name_map: NameMap | None) -> Resolution:
    """The core's name resolution over the scene's nodes; a node that lacks the attribute counts as missing."""
    nodes = sorted({name.partition(".")[0] for name in targets})
    found = resolve(controllers, nodes, name_map)
    kept = {c: t for c, t in found.targets.items() if t in targets}
    return Resolution(kept, found.missing + tuple(c for c in found.targets if c not in kept))


def widen_slider(shape_key: bpy.types.ShapeKey, values) -> None:
    """Let a shape key's slider reach every keyed value: Blender clamps a shape key's value to it."""
    low, high = min(values), max(values)
    if low < shape_key.slider_min:
        shape_key.slider_min = max(low, -10.0)
    if high > shape_key.slider_max:
        shape_key.slider_max = min(high, 10.0)


def strips(scene: bpy.types.Scene):
    """The sequencer's top-level strips and all of them (4.4 renamed ``sequences`` ``strips``; 5.0 dropped the old)."""
    editor = scene.sequence_editor or scene.sequence_editor_create()
    if hasattr(editor, "strips"):
        return editor.strips, editor.strips_all
    return editor.sequences, editor.sequences_all


def _sound_path(strip) -> str | None:
    if strip.type != "SOUND" or strip.sound is None:
        return None
    return str(Path(bpy.path.abspath(strip.sound.filepath)).resolve())


def place_sound(scene: bpy.types.Scene, audio: str, frame: int) -> bpy.types.Strip:
    """The line's sound strip starting at ``frame``: the scene's strip of that file moved there, else a new one."""
    top, every = strips(scene)
    wanted = str(Path(audio).resolve())
    for strip in every:
        if _sound_path(strip) == wanted:
            strip.frame_start = frame
            return strip
    channel = 1 + max((s.channel for s in every), default=0)  # above every other strip: nothing to overlap
    return top.new_sound(name=Path(audio).stem, filepath=audio, channel=channel, frame_start=frame)


def line_strip(scene: bpy.types.Scene):
    """The shot's sound strip: the only one, else the active strip."""
    sounds = [s for s in strips(scene)[1] if _sound_path(s)]
    if len(sounds) == 1:
        return sounds[0]
    if not sounds:
        raise ApplyError("the scene has no sound strip: animate a line, or add its audio in the sequencer")
    active = scene.sequence_editor.active_strip
    if active in sounds:
        return active
    raise ApplyError(f"the scene has {len(sounds)} sound strips: make the line's strip the active one")
