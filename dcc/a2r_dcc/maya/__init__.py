"""The Audio2Rig tool for Maya: keys from ``a2r animate`` on a rig's controllers, and deliveries back out.

Every function here takes ``cmds`` (``maya.cmds`` in Maya, a recorder of the calls in tests), so
the whole package imports without Maya; only :mod:`.dialog`'s windows and :mod:`.shelf`'s
button need Maya's UI. :func:`~.apply.apply_plan` puts a core plan on the scene in one undo
chunk, :mod:`.scene` reads the scene's curves back, :mod:`.export` writes a delivery.
"""
