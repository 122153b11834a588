"""A core :class:`Plan` onto a Maya scene with ``maya.cmds``, in one undo chunk, and the line's sound on the timeline.

Per edit: the attribute's old keys in the edit's range give way (``cutKey -clear``), the new keys
are set (``setKeyframe``), then their tangents (``keyTangent``): fixed sides by angle (degrees,
of Maya's vector with x in seconds, so ``atan(slope * fps)`` on an unweighted curve) and, on a
weighted curve, weight; every other type by its Maya name, for Maya to resolve as the engine
does. Tangents are unlocked while they are set, since Maya turns a locked key's out side with
its in side. Attributes without an edit are never touched; controllers the scene lacks are
reported and the others keyed.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..keysdoc import Channel, Key, KeysDocument
from ..maya_ascii import angle_and_weight
from ..names import NameMap
from ..plan import CurveEdit, Plan, make_plan
from ..runner import AnimateRequest, run_animate
from .scene import SceneError, audio_nodes, curve_reader, resolve_in_scene, same_file, scene_fps

CHUNK_NAME = "Audio2Rig"
TIMELINE_AUDIO = (".wav", ".aif", ".aiff")  # what Maya's sound node plays


@dataclass(frozen=True)
class Applied:
    """What a line did to the scene: the attributes keyed, the controllers it lacks, the sound node."""

    plan: Plan
    sound: str | None

    @property
    def keyed(self) -> tuple[str, ...]:
        return tuple(edit.target for edit in self.plan.edits)

    @property
    def missing(self) -> tuple[str, ...]:
        return self.plan.missing

    def summary(self) -> str:
        """One line for the dialog's status."""
        return self.plan.summary() + (f"; sound {self.sound}" if self.sound else "")


def tangent_flags(channel: Channel, i: int, fps: float) -> dict[str, Any]:
    """``keyTangent`` edit flags giving key ``i`` of ``channel`` its tangent types, angles and weights."""
    key = channel.keys[i]
    flags: dict[str, Any] = {"inTangentType": key.in_type, "outTangentType": key.out_type}
    for side, kind in (("in", key.in_type), ("out", key.out_type)):
        if kind == "fixed":
            angle, weight = angle_and_weight(channel, i, side, fps)
            flags[f"{side}Angle"] = angle
            if channel.weighted:
                flags[f"{side}Weight"] = weight
    return flags


def _locked(key: Key) -> bool:
    # Maya keeps a locked key's two sides in line: fixed sides of two slopes are a broken tangent there.
    broken = key.in_type == key.out_type == "fixed" and key.in_slope != key.out_slope
    return key.tan_locked and not broken


def write_curve(cmds: Any, edit: CurveEdit, fps: float) -> None:
    """One edit: delete the old keys it replaces, set its keys, their tangents and the curve's settings."""
    target, channel = edit.target, edit.channel
    if edit.replace is None:
        cmds.cutKey(target, clear=True)
    else:
        cmds.cutKey(target, time=edit.replace, clear=True)
    if not edit.keys:
        return
    for key in edit.keys:
        cmds.setKeyframe(target, time=key.frame, value=key.value, breakdown=key.breakdown)
    # Weighted first: weights can only be given on a weighted curve, and a curve Maya made anew is not.
    cmds.keyTangent(target, edit=True, weightedTangents=channel.weighted)
    index = {key.frame: i for i, key in enumerate(channel.keys)}
    weights = channel.weighted
    for key in edit.keys:
        at = (key.frame, key.frame)
        cmds.keyTangent(target, edit=True, time=at, lock=False, **({"weightLock": False} if weights else {}))
        cmds.keyTangent(target, edit=True, time=at, **tangent_flags(channel, index[key.frame], fps))
        locks = {"lock": _locked(key)} | ({"weightLock": key.weight_locked} if weights else {})
        cmds.keyTangent(target, edit=True, time=at, **locks)
    cmds.setInfinity(target, preInfinite=channel.pre_infinity, postInfinite=channel.post_infinity)


def bring_audio(cmds: Any, audio: str, start_frame: float, slider: str | None = None) -> str | None:
    """The line's sound node, starting at ``start_frame`` (the scene's node for that file if it has one),
    shown on the time slider ``slider`` (``$gPlayBackSlider``; None in a batch session). None, with a
    warning, for a file Maya's sound node cannot play (a2r reads .flac and .ogg too)."""
    if Path(audio).suffix.lower() not in TIMELINE_AUDIO:
        cmds.warning(f"Audio2Rig: Maya's timeline plays {', '.join(TIMELINE_AUDIO)} files, not {Path(audio).name}")
        return None
    for node, path in audio_nodes(cmds).items():
        if same_file(path, audio):
            cmds.setAttr(f"{node}.offset", start_frame)
            break
    else:
        name = re.sub(r"[^A-Za-z0-9_]", "_", Path(audio).stem)
        node = cmds.sound(file=audio, offset=start_frame, name=f"a2r_{name}")
    if slider:
        cmds.timeControl(slider, edit=True, sound=node, displaySound=True)
    return node


def apply_plan(
    plan: Plan,
    cmds: Any,
    *,
    audio: str | None = None,
    start_frame: float | None = None,
    slider: str | None = None,
    chunk_name: str = CHUNK_NAME,
) -> Applied:
    """Every edit of ``plan`` (and the sound, when ``audio`` is given) as one undo step.

    The chunk is closed whatever happens inside it, so an error leaves Maya's undo queue whole and
    one undo takes back what was done before it.
    """
    fps = scene_fps(cmds)
    if not math.isclose(fps, plan.fps):
        raise SceneError(f"the scene runs at {fps:g} fps and the keys at {plan.fps:g} fps: set the scene's time unit")
    if audio is not None and start_frame is None:
        raise ValueError("the line's sound needs the frame it starts at (the document's start_frame)")
    sound = None
    cmds.undoInfo(openChunk=True, chunkName=chunk_name)
    try:
        for edit in plan.edits:
            write_curve(cmds, edit, fps)
        if audio is not None:
            sound = bring_audio(cmds, audio, start_frame, slider)
    finally:
        cmds.undoInfo(closeChunk=True)
    if plan.missing:
        cmds.warning(f"Audio2Rig: not in the scene, not keyed: {', '.join(plan.missing)}")
    return Applied(plan, sound)


def key_document(
    cmds: Any,
    document: KeysDocument,
    *,
    name_map: NameMap | None = None,
    frames: tuple[float, float] | None = None,
    audio: str | None = None,
    slider: str | None = None,
) -> Applied:
    """A keys document onto the scene's rig: whole curves, or a retake of ``frames`` keeping the keys outside."""
    resolution = resolve_in_scene(cmds, document.controllers, name_map)
    plan = make_plan(document, resolution, curve_reader(cmds, scene_fps(cmds)), frames)
    return apply_plan(plan, cmds, audio=audio, start_frame=document.start_frame, slider=slider)


def animate_line(
    cmds: Any,
    request: AnimateRequest,
    *,
    name_map: NameMap | None = None,
    frames: tuple[float, float] | None = None,
    executable: str | None = None,
    project: str | None = None,
    slider: str | None = None,
) -> Applied:
    """What the dialog's button does: ``a2r animate`` the request, key the rig and put the line on the timeline."""
    document = run_animate(request, executable, project)
    if document.start_frame is None:
        document.start_frame = request.start_frame
    return key_document(cmds, document, name_map=name_map, frames=frames, audio=request.audio, slider=slider)
