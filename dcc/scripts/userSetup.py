"""Audio2Rig's start-up in Maya: the shelf, once the UI is up (a module's userSetup.py runs before it is)."""

from maya import cmds


def _a2r_install_shelf():
    # imported here: the module file puts the package on the path before Maya runs this file
    from a2r_dcc.maya import shelf

    shelf.install_in_maya()


if not cmds.about(batch=True):
    cmds.evalDeferred(_a2r_install_shelf, lowestPriority=True)
