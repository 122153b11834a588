"""The panel's settings (saved with the scene, so a retake starts from the line's own settings) and the
add-on's preferences (the ``a2r`` executable and the project, else ``$A2R_EXECUTABLE`` and ``$A2R_PROJECT``)."""

from __future__ import annotations

import json

import bpy
from a2r_dcc.runner import EMOTION_COUNT
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    EnumProperty,
    FloatProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)


class A2RPreferences(bpy.types.AddonPreferences):
    """Where the ``a2r`` executable and the project (registry, models) are."""

    bl_idname = __package__

    executable: StringProperty(
        name="a2r executable",
        subtype="FILE_PATH",
        description="The a2r command (empty: $A2R_EXECUTABLE, else a2r on the PATH)",
    )
    project: StringProperty(
        name="Project folder",
        subtype="DIR_PATH",
        description="The Audio2Rig project whose registry and models animate (empty: $A2R_PROJECT)",
    )

    def draw(self, context: bpy.types.Context) -> None:
        self.layout.prop(self, "executable")
        self.layout.prop(self, "project")


def preferences(context: bpy.types.Context) -> A2RPreferences:
    """This add-on's preferences."""
    return context.preferences.addons[__package__].preferences


class A2RRegion(bpy.types.PropertyGroup):
    """One face region of the character, and whether the next animation replaces its curves."""

    use: BoolProperty(name="Use", default=True, description="Animate this region (its other curves stay)")


def characters(settings: A2RSettings) -> dict[str, dict]:
    """The characters ``a2r characters`` listed at the last refresh, by name."""
    return {row["character"]: row for row in json.loads(settings.characters_json or "[]")}


def sync_regions(settings: A2RSettings, context: bpy.types.Context | None = None) -> None:
    """One toggle per region of the chosen character (all on for a new character); the update of ``character``."""
    row = characters(settings).get(settings.character)
    names = list(row["regions"]) if row else []
    if [r.name for r in settings.regions] != names:
        settings.regions.clear()
        for name in names:
            settings.regions.add().name = name


def _search_characters(settings: A2RSettings, context: bpy.types.Context, text: str) -> list[str]:
    return [name for name in characters(settings) if text.lower() in name.lower()]


def _emotion(index: int) -> FloatProperty:
    return FloatProperty(name=f"Emotion {index + 1}", min=0.0, max=1.0, subtype="FACTOR")


class A2RSettings(bpy.types.PropertyGroup):
    """What the animator picks in the panel: a line, its character and emotion, and what it replaces."""

    characters_json: StringProperty(options={"HIDDEN"})
    status: StringProperty(name="Status", description="What the last button did, or why it could not")
    character: StringProperty(
        name="Character", search=_search_characters, update=sync_regions, description="The registry's character"
    )
    audio: StringProperty(name="Audio", subtype="FILE_PATH", description="The line's audio (.wav, .flac, .ogg)")
    emotion_0: _emotion(0)
    emotion_1: _emotion(1)
    emotion_2: _emotion(2)
    emotion_3: _emotion(3)
    emotion_4: _emotion(4)
    emotion_5: _emotion(5)
    emotion_keys: StringProperty(
        name="Emotion keys",
        description="An emotion keyed over the line, e.g. happy=1@1001 sad=1@1040 (used instead of the sliders)",
    )
    use_smooth: BoolProperty(name="Smooth upper face", description="Override the model's upper-face smoothing")
    smooth: FloatProperty(name="Sigma", min=0.0, max=50.0, default=1.0, description="Smoothing, in frames")
    rate: EnumProperty(
        name="Rate",
        items=[("1", "Ones", "A key may fall on any frame"), ("2", "Twos", "Every 2nd frame"), ("3", "Threes", "")],
        description="Keys on ones, twos or threes",
    )
    start_frame: IntProperty(name="Start frame", default=1, description="The frame the line's audio starts on")
    regions: CollectionProperty(type=A2RRegion)
    use_frames: BoolProperty(name="Retake frames", description="Replace keys in a frame range only; others stay")
    frame_first: IntProperty(name="First", default=1)
    frame_last: IntProperty(name="Last", default=100)
    name_map: StringProperty(
        name="Name map", subtype="FILE_PATH", description="An a2r.namemap/1 JSON file for a rig named otherwise"
    )
    rig: PointerProperty(
        name="Rig",
        type=bpy.types.Object,
        poll=lambda self, obj: obj.type == "ARMATURE",
        description="The armature whose pose bones carry the controllers (empty: the active object)",
    )
    face: PointerProperty(
        name="Face mesh",
        type=bpy.types.Object,
        poll=lambda self, obj: obj.type == "MESH",
        description="The mesh whose shape keys are named like controllers (jaw_ctl.open)",
    )
    shots_folder: StringProperty(
        name="Shots folder", subtype="DIR_PATH", description="Where deliveries go (empty: the project's data/shots)"
    )
    shot_name: StringProperty(name="Shot", description="The delivered shot's name (letters, digits, _ - .)")

    def emotion_names(self) -> list[str]:
        """The slider labels: the character's emotions, in registry order."""
        row = characters(self).get(self.character)
        names = list(row["emotions"]) if row else []
        return (names + [f"emotion {i + 1}" for i in range(len(names), EMOTION_COUNT)])[:EMOTION_COUNT]

    def emotion_mix(self) -> dict[str, float]:
        """The sliders as weights by emotion name (zeros left out)."""
        weights = {name: getattr(self, f"emotion_{i}") for i, name in enumerate(self.emotion_names())}
        return {name: weight for name, weight in weights.items() if weight > 0}


CLASSES = (A2RPreferences, A2RRegion, A2RSettings)
