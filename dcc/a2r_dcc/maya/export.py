"""A finished shot out of Maya, for wranglers: the face curves and the line's sound as a delivery for ``a2r ingest``.

The character's face controllers (its regions', from ``a2r characters``) are found in the scene as
the animator's tool finds them (namespaces, a name map) and read into a keys document under the
registry's names, which is what ingest checks the curves against. The delivery holds them as
``curves.ma`` (or ``.anim``, ``.json``), the sound node's file copied, and ``shot.yaml`` with the
emotion and the timing: the first key's frame, and the seconds of audio before it.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .. import anim_text, maya_ascii
from ..delivery import DeliveryError, shot_yaml, write_delivery
from ..keysdoc import KeysDocument
from ..names import NameMap
from .scene import SceneError, read_channel, resolve_in_scene, scene_fps, timeline_sound

CURVES_FORMATS = ("ma", "anim", "json")
_WEIGHT = re.compile(r"^([A-Za-z_][\w-]*)=([0-9]*\.?[0-9]+)$")


@dataclass(frozen=True)
class Exported:
    """A delivery written: its folder, the controllers it holds, those the scene lacks."""

    folder: Path
    controllers: tuple[str, ...]
    missing: tuple[str, ...]

    def summary(self) -> str:
        text = f"delivered {self.folder.name}: {len(self.controllers)} curves"
        return text + (f"; not in the scene: {', '.join(self.missing)}" if self.missing else "")


def parse_emotion(text: str) -> str | dict[str, float]:
    """``happy`` or ``happy=0.7 sad=0.3`` (spaces or commas between) as shot.yaml's emotion."""
    items = [item for item in re.split(r"[\s,]+", text.strip()) if item]
    if len(items) == 1 and "=" not in items[0]:
        return items[0]
    weights = {}
    for item in items:
        match = _WEIGHT.match(item)
        if not match or float(match[2]) > 1:
            raise DeliveryError(f"emotion {item!r}: expected a label, or NAME=WEIGHT with weights in [0, 1]")
        weights[match[1]] = float(match[2])
    if not weights:
        raise DeliveryError("the shot needs an emotion: a label (happy) or weights (happy=0.7 sad=0.3)")
    return weights


def face_controllers(character: Mapping[str, Any]) -> list[str]:
    """Every controller of the character's regions, in the registry's order (``a2r characters --json``)."""
    return list(dict.fromkeys(c for region in character["regions"].values() for c in region))


def scene_document(
    cmds: Any, character: Mapping[str, Any], name_map: NameMap | None = None
) -> tuple[KeysDocument, tuple[str, ...]]:
    """The scene's curves of the character's face controllers, by registry name, and the controllers it lacks."""
    fps = scene_fps(cmds)
    resolution = resolve_in_scene(cmds, face_controllers(character), name_map)
    curves = {}
    for controller, target in resolution.targets.items():
        channel = read_channel(cmds, target, fps)
        if channel is not None:
            curves[controller] = channel
    if not curves:
        raise SceneError(f"no keys on {character['character']}'s face controllers in this scene")
    return KeysDocument(fps=fps, controllers=curves, character=character["character"]), resolution.missing


def export_shot(
    cmds: Any,
    character: Mapping[str, Any],
    shots: str | Path,
    shot: str,
    emotion: str | Mapping[str, float],
    *,
    curves_format: str = "ma",
    name_map: NameMap | None = None,
    slider: str | None = None,
) -> Exported:
    """Write ``<shots>/<character>/<shot>/`` from the scene: its face curves, its line's sound and shot.yaml."""
    if curves_format not in CURVES_FORMATS:
        raise DeliveryError(f"curves format {curves_format!r}: expected one of {', '.join(CURVES_FORMATS)}")
    document, missing = scene_document(cmds, character, name_map)
    fps = document.fps
    if not math.isclose(fps, float(character["fps"])):
        raise DeliveryError(f"the scene runs at {fps:g} fps, {character['character']} at {character['fps']:g} fps")
    _, audio, audio_start = timeline_sound(cmds, slider)
    start = math.floor(document.frame_range[0] + 1e-6)
    offset_s = (start - audio_start) / fps
    if offset_s < -1e-9:
        raise DeliveryError(
            f"the keys start at frame {start}, before the sound (frame {audio_start:g}): move the sound"
        )
    spec = shot_yaml(emotion, fps=fps, start_frame=start, audio_offset_s=max(offset_s, 0.0))
    if curves_format == "json":
        curves: KeysDocument | tuple[str, str] = document
    elif curves_format == "ma":
        curves = ("curves.ma", maya_ascii.document_text(document))
    else:
        curves = ("curves.anim", anim_text.document_text(document))
    folder = write_delivery(Path(shots) / str(character["character"]) / shot, audio, shot=spec, curves=curves)
    return Exported(folder, tuple(document.controllers), missing)
