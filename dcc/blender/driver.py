"""Drive a headless Blender through the add-on, for the tests and the README's picture.

Run in Blender's Python (the bpy venv, ``.venv-blender``): ``python driver.py STEPS.json OUT.json``.

STEPS.json is a list of steps, each ``{"do": NAME, ...}``, run in order: install the extension zip,
build a rig, set the panel, press its buttons, save and reopen the .blend, dump F-curves. OUT.json
gets one result per step. The add-on is used as an animator would, through its operators and
settings; ``apply`` and ``read`` call what its buttons call (keying a keys file, reading curves
back), and ``dump`` reads the scene with the add-on's own target lookup.
"""

from __future__ import annotations

import importlib
import json
import sys

import bpy

EXTENSION = "bl_ext.user_default.audio2rig"


def install(step: dict) -> dict:
    """Install and enable the extension zip into the user repository (a throwaway folder in the tests)."""
    bpy.ops.extensions.package_install_files(filepath=step["zip"], repo="user_default", enable_on_install=True)
    prefs = bpy.context.preferences.addons[EXTENSION].preferences
    prefs.executable, prefs.project = step["executable"], step["project"]
    return {"enabled": EXTENSION in bpy.context.preferences.addons}


def rig(step: dict) -> dict:
    """An armature whose pose bones carry float properties, a face mesh with shape keys, and empties
    with float properties: ``{"bones": {node: {attr: [min, max] or null}}, "shape_keys": [...], "objects": {...}}``."""
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = step.get("fps", 24), 1.0
    armature = bpy.data.objects.new("mira_rig", bpy.data.armatures.new("mira_rig"))
    scene.collection.objects.link(armature)
    bpy.context.view_layer.objects.active = armature
    bpy.ops.object.mode_set(mode="EDIT")
    for i, node in enumerate(step["bones"]):
        bone = armature.data.edit_bones.new(node)
        bone.head, bone.tail = (0.0, 0.0, 0.1 * i), (0.0, 0.1, 0.1 * i)
    bpy.ops.object.mode_set(mode="OBJECT")
    for node, attrs in step["bones"].items():
        for attr, limits in attrs.items():
            armature.pose.bones[node][attr] = 0.0
            if limits:
                armature.pose.bones[node].id_properties_ui(attr).update(min=limits[0], max=limits[1])
    face = bpy.data.objects.new("mira_face", bpy.data.meshes.new("mira_face"))
    face.data.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [(0, 1, 2)])
    scene.collection.objects.link(face)
    face.shape_key_add(name="Basis")
    for name in step["shape_keys"]:
        face.shape_key_add(name=name, from_mix=False)
    for node, attrs in step["objects"].items():
        empty = bpy.data.objects.new(node, None)
        scene.collection.objects.link(empty)
        for attr in attrs:
            empty[attr] = 0.0
    scene.a2r.rig, scene.a2r.face = armature, face
    return {}


def apply(step: dict) -> dict:
    """Key the rig with a keys file as Animate keys what ``a2r animate`` prints (no a2r run)."""
    operators = importlib.import_module(f"{EXTENSION}.operators")
    keysdoc = importlib.import_module("a2r_dcc.keysdoc")  # the core from the extension's wheel
    frames = tuple(step["frames"]) if step.get("frames") else None
    return {"summary": operators.apply_document(bpy.context, keysdoc.load(step["keys"]), frames).summary()}


def read(step: dict) -> dict:
    """The controllers' F-curves read back into a keys file ``out``, as Deliver reads them."""
    operators = importlib.import_module(f"{EXTENSION}.operators")
    keysdoc = importlib.import_module("a2r_dcc.keysdoc")
    row = {"character": step["character"], "regions": {"face": step["controllers"]}}
    with open(step["out"], "w", encoding="utf-8") as out:
        out.write(keysdoc.dumps(operators.face_curves(bpy.context, row)))
    return {}


def settings(step: dict) -> dict:
    """Set the panel's fields (``regions``: the names to leave on)."""
    panel = bpy.context.scene.a2r
    for name, value in step["values"].items():
        if name == "regions":
            for region in panel.regions:
                region.use = region.name in value
        else:
            setattr(panel, name, value)
    return {"regions": {r.name: r.use for r in panel.regions}, "emotions": panel.emotion_names()}


def press(step: dict) -> dict:
    """Run an operator as the panel's button does; its result and the one line it reported."""
    operator = getattr(bpy.ops.a2r, step["operator"])
    try:
        result = sorted(operator())
    except RuntimeError as exc:  # an operator that reports an error raises it when called from Python
        result = ["ERROR", str(exc)]
    return {"result": result, "status": bpy.context.scene.a2r.status}


def save(step: dict) -> dict:
    """Save the .blend, then open it again: what follows reads the file, not the session."""
    bpy.ops.wm.save_as_mainfile(filepath=step["path"])
    bpy.ops.wm.open_mainfile(filepath=step["path"])
    return {}


class _Layout:
    """Stands in for a panel's layout (headless Blender draws no UI): records what the panel draws."""

    def __init__(self, drawn: list) -> None:
        self.drawn, self.enabled = drawn, True

    def _nested(self, *args, **kwargs) -> _Layout:
        return self

    row = box = column = _nested

    def prop(self, data, name: str, **kwargs) -> None:
        known = name in data.bl_rna.properties
        self.drawn.append(["prop", name, kwargs.get("text"), known])

    def operator(self, idname: str, **kwargs) -> None:
        group, name = idname.split(".")
        self.drawn.append(["operator", idname, kwargs.get("text"), hasattr(getattr(bpy.ops, group), name)])

    def label(self, text: str = "", **kwargs) -> None:
        self.drawn.append(["label", text, None, True])


def draw(step: dict) -> dict:
    """What each of the add-on's panels draws: ``[kind, name, text, known]`` rows."""
    panels = {}
    for name in ("A2R_PT_animate", "A2R_PT_deliver"):
        drawn: list = []
        cls = getattr(bpy.types, name)
        cls.draw(type("Panel", (), {"layout": _Layout(drawn)})(), bpy.context)
        panels[name] = {"label": cls.bl_label, "category": cls.bl_category, "drawn": drawn}
    return panels


def open_file(step: dict) -> dict:
    """Open a saved .blend (the add-on stays installed: it lives in the user folder, not the file)."""
    bpy.ops.wm.open_mainfile(filepath=step["path"])
    return {}


def _point(point) -> dict:
    return {
        "co": list(point.co),
        "left": list(point.handle_left),
        "right": list(point.handle_right),
        "types": [point.handle_left_type, point.handle_right_type],
        "interpolation": point.interpolation,
    }


def dump(step: dict) -> dict:
    """Each controller's F-curve: its keyframes and ``fcurve.evaluate`` every ``step`` frames over ``frames``."""
    scene_module = importlib.import_module(f"{EXTENSION}.scene")
    fcurves = importlib.import_module(f"{EXTENSION}.fcurves")
    scene = bpy.context.scene
    targets = scene_module.scene_targets(scene, scene.a2r.rig, scene.a2r.face)
    resolution = scene_module.resolve_targets(step["controllers"], targets, None)
    first, last = step["frames"]
    count = round((last - first) / step["step"])
    frames = [first + i * step["step"] for i in range(count + 1)]
    curves = {}
    for controller, name in resolution.targets.items():
        fcurve = fcurves.find_fcurve(targets[name].owner, targets[name].data_path)
        if fcurve is None:
            continue
        curves[controller] = {
            "data_path": fcurve.data_path,
            "owner": targets[name].owner.name,
            "extrapolation": fcurve.extrapolation,
            "points": [_point(p) for p in fcurve.keyframe_points],
            "values": [fcurve.evaluate(f) for f in frames],
        }
    every = scene_module.strips(scene)[1]
    sounds = [{"file": s.sound.filepath, "frame_start": s.frame_start} for s in every if s.type == "SOUND"]
    undo = "UNDO" in bpy.types.A2R_OT_animate.bl_options
    return {
        "frames": frames,
        "curves": curves,
        "sounds": sounds,
        "undo": undo,
        "missing": resolution.missing,
        "blender": bpy.app.version_string,
    }


STEPS = {
    "install": install,
    "rig": rig,
    "apply": apply,
    "read": read,
    "settings": settings,
    "press": press,
    "save": save,
    "open": open_file,
    "draw": draw,
    "dump": dump,
}


def main() -> None:
    """Run the steps of ``argv[1]``, write their results to ``argv[2]``."""
    steps = json.loads(open(sys.argv[1], encoding="utf-8").read())
    results = [STEPS[step["do"]](step) for step in steps]
    with open(sys.argv[2], "w", encoding="utf-8") as out:
        json.dump(results, out)


if __name__ == "__main__":
    main()
