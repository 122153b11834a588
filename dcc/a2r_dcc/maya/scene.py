"""What the Maya tool reads from a scene: its frame rate, the rig's attributes, their curves and the line's sound.

Curves are read through ``keyframe`` and ``keyTangent`` queries into the core's :class:`Channel`,
with every key's slopes resolved (Maya answers the angle of any tangent type) so a retake can
pin the keys beside its range. A tangent type the core does not know (Maya 2024's ``autoease``
and the like) is read as fixed at the slope Maya reports: the curve the animator sees.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from typing import Any

from ..keysdoc import INFINITIES, TANGENTS, Channel, Key
from ..maya_ascii import CURVE_NODES, fps_of_unit, slope_and_length
from ..names import NameMap, Resolution, resolve, short_name

_KIND_OF_NODE = {node: kind for kind, node in CURVE_NODES.items()}


class SceneError(RuntimeError):
    """The scene cannot take or give what was asked; the message is one line for the UI."""


def scene_fps(cmds: Any) -> float:
    """The scene's frame rate, from its time unit."""
    unit = cmds.currentUnit(query=True, time=True)
    try:
        return fps_of_unit(unit)
    except ValueError:
        raise SceneError(f"the scene's time unit {unit!r} has no frame rate the tool knows") from None


def resolve_in_scene(cmds: Any, controllers: Iterable[str], name_map: NameMap | None = None) -> Resolution:
    """Each controller's attribute in the scene (namespaces found, the name map applied); a controller
    whose node or attribute the scene lacks is in ``missing``."""
    controllers = list(controllers)
    name_map = name_map or NameMap()
    wanted = sorted({short_name(name_map.mapped(c)[0]) for c in controllers})
    # ls -recursive finds a name in every namespace, so only the rig's own nodes are listed
    nodes = (cmds.ls(wanted, recursive=True) or []) if wanted else []
    found = resolve(controllers, nodes, name_map)
    targets = {c: t for c, t in found.targets.items() if cmds.objExists(t)}
    missing = [c for c in controllers if c not in targets]
    return Resolution(targets, tuple(missing))


def read_channel(cmds: Any, target: str, fps: float) -> Channel | None:
    """The curve keying ``target`` (``node.attr``) as a core channel, or None when it has no keys."""
    times = cmds.keyframe(target, query=True, timeChange=True)
    if not times:
        return None
    values = cmds.keyframe(target, query=True, valueChange=True)

    def tangents(**flag: bool) -> list:
        return cmds.keyTangent(target, query=True, **flag)

    weighted = bool(tangents(weightedTangents=True)[0])
    in_types, out_types = tangents(inTangentType=True), tangents(outTangentType=True)
    in_angles, out_angles = tangents(inAngle=True), tangents(outAngle=True)
    in_weights, out_weights = tangents(inWeight=True), tangents(outWeight=True)
    locks, weight_locks = tangents(lock=True), tangents(weightLock=True)
    breakdowns = set(cmds.keyframe(target, query=True, breakdown=True) or ())
    keys = []
    for i, frame in enumerate(times):
        sides = []
        for kind, angle, weight in (
            (in_types[i], in_angles[i], in_weights[i]),
            (out_types[i], out_angles[i], out_weights[i]),
        ):
            kind = kind if kind in TANGENTS else "fixed"
            slope, length = slope_and_length(angle, weight if weighted else 1.0, fps)
            sides.append((kind, slope, length if weighted and kind == "fixed" else None))
        (in_type, in_slope, in_weight), (out_type, out_slope, out_weight) = sides
        keys.append(
            Key(
                frame=float(frame),
                value=float(values[i]),
                in_slope=in_slope,
                out_slope=out_slope,
                in_type=in_type,
                out_type=out_type,
                in_weight=in_weight,
                out_weight=out_weight,
                tan_locked=bool(locks[i]),
                weight_locked=bool(weight_locks[i]),
                breakdown=frame in breakdowns,
            )
        )
    curve = cmds.keyframe(target, query=True, name=True)[0]
    pre = cmds.setInfinity(target, query=True, preInfinite=True)[0]
    post = cmds.setInfinity(target, query=True, postInfinite=True)[0]
    return Channel(
        keys=tuple(keys),
        weighted=weighted,
        pre_infinity=pre if pre in INFINITIES else "constant",
        post_infinity=post if post in INFINITIES else "constant",
        kind=_KIND_OF_NODE.get(cmds.nodeType(curve), "unitless"),
    )


def curve_reader(cmds: Any, fps: float) -> Callable[[str], Channel | None]:
    """``read_channel`` on this scene, as :func:`a2r_dcc.plan.make_plan` asks for the curves of a retake."""
    return lambda target: read_channel(cmds, target, fps)


def audio_nodes(cmds: Any) -> dict[str, str]:
    """The scene's sound nodes and the file each plays."""
    return {node: cmds.getAttr(f"{node}.filename") for node in cmds.ls(type="audio") or ()}


def same_file(a: str, b: str) -> bool:
    """Two paths naming one file (Maya keeps paths as typed, with either slash)."""
    return os.path.normcase(os.path.normpath(a)) == os.path.normcase(os.path.normpath(b))


def timeline_sound(cmds: Any, slider: str | None = None) -> tuple[str, str, float]:
    """The line's sound: (node, file, start frame), the one on the time slider, else the scene's only one."""
    nodes = audio_nodes(cmds)
    node = cmds.timeControl(slider, query=True, sound=True) if slider else ""
    if not node:
        if len(nodes) != 1:
            found = "no sound node" if not nodes else f"{len(nodes)} sound nodes ({', '.join(sorted(nodes))})"
            raise SceneError(f"the scene has {found}: put the line's sound on the time slider")
        [node] = nodes
    return node, nodes.get(node) or cmds.getAttr(f"{node}.filename"), float(cmds.getAttr(f"{node}.offset"))
