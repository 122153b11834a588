"""The Audio2Rig shelf: a button for the animator's window and one for the wrangler's delivery.

Installed at Maya's start by the module's ``userSetup.py`` (or by hand: ``install_in_maya()``);
it adds only the buttons the shelf lacks, so running it again, or at every start, changes nothing.
"""

from __future__ import annotations

from typing import Any

SHELF = "Audio2Rig"
BUTTONS = (  # label, tooltip, Python command, Maya's own icon
    (
        "A2R",
        "Audio2Rig: animate a line on the rig",
        "import a2r_dcc.maya.dialog as a2r; a2r.show()",
        "commandButton.png",
    ),
    (
        "A2R out",
        "Audio2Rig: deliver this shot for a2r ingest",
        "import a2r_dcc.maya.dialog as a2r; a2r.show_export()",
        "pythonFamily.png",
    ),
)


def install(cmds: Any, mel: Any) -> str:
    """Add the Audio2Rig shelf (if Maya has none of that name) and whichever of its buttons it lacks."""
    if cmds.shelfLayout(SHELF, exists=True):
        shelf = SHELF
    else:
        shelf = cmds.shelfLayout(SHELF, parent=mel.eval("$a2rShelfTop = $gShelfTopLevel"))
    children = cmds.shelfLayout(shelf, query=True, childArray=True) or ()
    have = {cmds.shelfButton(b, query=True, label=True) for b in children if cmds.objectTypeUI(b) == "shelfButton"}
    for label, annotation, command, image in BUTTONS:
        if label not in have:
            cmds.shelfButton(
                parent=shelf,
                label=label,
                annotation=annotation,
                command=command,
                sourceType="python",
                image1=image,
                imageOverlayLabel=label,
            )
    return shelf


def install_in_maya() -> str:
    """``install`` with Maya's own modules (what userSetup.py runs once the UI is up)."""
    from maya import cmds, mel

    return install(cmds, mel)
