"""Audio2Rig for Blender: a line of dialogue to keys on a character's face-rig controllers.

The sidebar panel (View3D > Sidebar > Audio2Rig) runs ``a2r animate`` through the DCC core
(``a2r_dcc``, shipped in this extension as a wheel) and keys the rig's pose-bone and object custom
properties and shape keys in one undo step; its Deliver sub-panel writes the shot for ``a2r ingest``.
"""

from __future__ import annotations

import bpy

from . import operators, panel, props

_CLASSES = (*props.CLASSES, *operators.CLASSES, *panel.CLASSES)


def register() -> None:
    """Register the classes and the scene's settings."""
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.a2r = bpy.props.PointerProperty(type=props.A2RSettings)


def unregister() -> None:
    """Remove what :func:`register` added, in reverse."""
    del bpy.types.Scene.a2r
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
