"""The sidebar panel: View3D > Sidebar > Audio2Rig, with a sub-panel for wranglers' deliveries."""

from __future__ import annotations

import bpy


class _Sidebar:
    """Where both panels live: View3D > Sidebar > Audio2Rig."""

    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Audio2Rig"


class A2R_PT_animate(_Sidebar, bpy.types.Panel):
    """A line of dialogue to keys on the rig's controllers."""

    bl_idname = "A2R_PT_animate"
    bl_label = "Audio2Rig"

    def draw(self, context: bpy.types.Context) -> None:
        settings = context.scene.a2r
        layout = self.layout
        row = layout.row(align=True)
        row.prop(settings, "character")
        row.operator("a2r.refresh_characters", text="", icon="FILE_REFRESH")
        layout.prop(settings, "audio")
        layout.prop(settings, "rig")
        layout.prop(settings, "face")
        box = layout.box()
        box.label(text="Emotion")
        for i, name in enumerate(settings.emotion_names()):
            box.prop(settings, f"emotion_{i}", text=name, slider=True)
        box.prop(settings, "emotion_keys", text="Keys")
        row = layout.row(align=True)
        row.prop(settings, "use_smooth")
        row.prop(settings, "smooth")
        layout.prop(settings, "rate", expand=True)
        layout.prop(settings, "start_frame")
        if settings.regions:
            row = layout.row(align=True)
            for region in settings.regions:
                row.prop(region, "use", text=region.name, toggle=True)
        row = layout.row(align=True)
        row.prop(settings, "use_frames")
        sub = row.row(align=True)
        sub.enabled = settings.use_frames
        sub.prop(settings, "frame_first")
        sub.prop(settings, "frame_last")
        layout.prop(settings, "name_map")
        layout.operator("a2r.animate", icon="SPEAKER")
        if settings.status:
            layout.label(text=settings.status)


class A2R_PT_deliver(_Sidebar, bpy.types.Panel):
    """The shot's face curves and sound strip as a delivery for a2r ingest."""

    bl_idname = "A2R_PT_deliver"
    bl_label = "Deliver"
    bl_parent_id = "A2R_PT_animate"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context: bpy.types.Context) -> None:
        settings = context.scene.a2r
        self.layout.prop(settings, "shots_folder")
        self.layout.prop(settings, "shot_name")
        self.layout.operator("a2r.deliver", icon="EXPORT")


CLASSES = (A2R_PT_animate, A2R_PT_deliver)
