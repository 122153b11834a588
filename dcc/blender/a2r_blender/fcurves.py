"""Core channels onto Blender F-curves and back: Bezier keys with FREE handles whose slopes are the keys' slopes.

A span of a Maya-style curve is a cubic with control points a third of each handle away (the span
itself on an unweighted curve, the weight on a weighted one): exactly a Bezier span whose handles
sit there, which Blender evaluates as it is. Step spans become CONSTANT interpolation, spans linear
at both ends LINEAR. Blender 4.4
and newer keep F-curves in an action's layered channelbags (5.0 removed ``Action.fcurves``); 4.2
and 4.3 keep them on the action itself.
"""

from __future__ import annotations

import math

import bpy
from a2r_dcc import Channel, CurveEdit, Key
from a2r_dcc.evaluate import handle_lengths

# Blender 4.4 brought slotted (layered) actions.
LAYERED = "layers" in bpy.types.Action.bl_rna.properties
# How far a handle may sit from a third of its span and still count as unweighted: keyframes are
# 32-bit floats, whose step near frame 1000 is 6e-5 frames.
_THIRD_TOLERANCE = 1e-6
_INTERPOLATIONS = {"BEZIER", "CONSTANT", "LINEAR"}


class ApplyError(ValueError):
    """Keys that this Blender cannot hold, or an F-curve that a2r cannot read; one line."""


def _channelbag(owner: bpy.types.ID, create: bool):
    """The collection holding ``owner``'s F-curves (its action's channelbag for its slot; on 4.2/4.3 the
    action itself), made on the way when ``create``; None when it has none and ``create`` is false."""
    anim = owner.animation_data
    if anim is None:
        if not create:
            return None
        anim = owner.animation_data_create()
    if anim.action is None:
        if not create:
            return None
        anim.action = bpy.data.actions.new(f"{owner.name}Action")
    action = anim.action
    if not LAYERED:
        return action
    if anim.action_slot is None:
        if not create:
            return None
        anim.action_slot = action.slots.new(id_type=owner.id_type, name=owner.name)
    for layer in action.layers:
        for strip in layer.strips:
            bag = strip.channelbag(anim.action_slot)
            if bag is not None:
                return bag
    if not create:
        return None
    layer = action.layers[0] if len(action.layers) else action.layers.new("Layer")
    strip = layer.strips[0] if len(layer.strips) else layer.strips.new(type="KEYFRAME")
    return strip.channelbag(anim.action_slot, ensure=True)


def find_fcurve(owner: bpy.types.ID, data_path: str) -> bpy.types.FCurve | None:
    """The F-curve animating ``data_path`` of ``owner``, or None."""
    bag = _channelbag(owner, create=False)
    return bag.fcurves.find(data_path, index=0) if bag is not None else None


def ensure_fcurve(owner: bpy.types.ID, data_path: str, group: str) -> bpy.types.FCurve:
    """The F-curve animating ``data_path`` of ``owner``, made (in the channel group ``group``) if missing."""
    bag = _channelbag(owner, create=True)
    fcurve = bag.fcurves.find(data_path, index=0)
    if fcurve is None:
        # grouped afterwards: fcurves.new takes a group only on 4.2/4.3 and from 5.0 on, under two names
        fcurve = bag.fcurves.new(data_path, index=0)
        fcurve.group = bag.groups.get(group) or bag.groups.new(group)
    return fcurve


def check_channel(controller: str, channel: Channel) -> None:
    """Raise :class:`ApplyError` for what an F-curve cannot hold: stepnext spans, cycles, two infinities, and a
    linear extrapolation before a first span that is not Bezier along another slope than Blender would take."""
    keys = channel.keys
    if any(key.out_type == "stepnext" for key in keys[:-1]):
        raise ApplyError(f"{controller}: a stepnext tangent has no Blender interpolation")
    if channel.pre_infinity != channel.post_infinity or channel.pre_infinity not in ("constant", "linear"):
        raise ApplyError(
            f"{controller}: infinities {channel.pre_infinity}/{channel.post_infinity}: Blender extrapolates"
            " both ends alike, constant or linear"
        )
    if channel.pre_infinity == "linear" and len(keys) > 1 and _interpolation(channel, 0) != "BEZIER":
        along = _slope(keys[0].frame, keys[0].value, keys[1].frame, keys[1].value)
        if not math.isclose(keys[0].in_slope, along if _interpolation(channel, 0) == "LINEAR" else 0.0, abs_tol=1e-12):
            raise ApplyError(f"{controller}: Blender extrapolates a first key that is not Bezier along its first span")


def _interpolation(channel: Channel, i: int) -> str:
    """How the span after key ``i`` runs: a step holds, a span linear at both ends is a line, the rest Bezier
    (the last key too: Blender extrapolates past it along its handle only when it is Bezier)."""
    if i + 1 == len(channel.keys):
        return "BEZIER"
    key, following = channel.keys[i], channel.keys[i + 1]
    if key.out_type == "step":
        return "CONSTANT"
    return "LINEAR" if key.out_type == "linear" and following.in_type == "linear" else "BEZIER"


def write_edit(fcurve: bpy.types.FCurve, edit: CurveEdit) -> None:
    """Delete the F-curve's keys in the edit's ``replace`` range (all when None), then set its keys."""
    points = fcurve.keyframe_points
    if edit.replace is None:
        points.clear()
    else:
        first, last = edit.replace
        # by index, from the end: removing a point moves the others, so no reference is kept across a removal
        for i in reversed(range(len(points))):
            if first <= points[i].co[0] <= last:
                points.remove(points[i], fast=True)
    channel = edit.channel
    index = {key.frame: i for i, key in enumerate(channel.keys)}
    start = len(points)
    points.add(len(edit.keys))
    for j, key in enumerate(edit.keys):
        i = index[key.frame]
        before, after = handle_lengths(channel, i)
        point = points[start + j]
        point.handle_left_type = point.handle_right_type = "FREE"
        point.interpolation = _interpolation(channel, i)
        point.type = "BREAKDOWN" if key.breakdown else "KEYFRAME"
        point.co = (key.frame, key.value)
        point.handle_left = (key.frame - before / 3, key.value - key.in_slope * before / 3)
        point.handle_right = (key.frame + after / 3, key.value + key.out_slope * after / 3)
    points.sort()  # the new points were appended; sorting leaves every handle where it is
    fcurve.extrapolation = "LINEAR" if channel.post_infinity == "linear" else "CONSTANT"


def _near_third(length: float, span: float, frame: float) -> bool:
    return abs(length - span / 3) <= _THIRD_TOLERANCE * max(1.0, abs(frame) + span)


def _slope(x0: float, y0: float, x1: float, y1: float) -> float:
    return (y1 - y0) / (x1 - x0) if x1 != x0 else 0.0


def channel_from_fcurve(fcurve: bpy.types.FCurve, controller: str) -> Channel:
    """The F-curve as a core channel that evaluates as Blender evaluates it: fixed slopes from the handles,
    weighted unless every handle that shapes a Bezier span sits a third of that span away.

    Raises :class:`ApplyError` for easings and modifiers, which a keys file cannot hold.
    """
    if any(not modifier.mute for modifier in fcurve.modifiers):
        raise ApplyError(f"{controller}: its F-curve has modifiers, which a2r keys cannot hold")
    points = list(fcurve.keyframe_points)
    for point in points:
        if point.interpolation not in _INTERPOLATIONS:
            raise ApplyError(
                f"{controller}: the key at frame {point.co[0]:g} eases with {point.interpolation}, which a2r keys"
                " cannot hold; set it to Bezier, linear or constant"
            )
    co = [tuple(p.co) for p in points]
    left, right = [tuple(p.handle_left) for p in points], [tuple(p.handle_right) for p in points]
    modes = [p.interpolation for p in points]
    n = len(points)
    in_len: list[float | None] = [None] * n  # the handle lengths that shape a Bezier span
    out_len: list[float | None] = [None] * n
    weighted = False
    for i in range(n - 1):
        if modes[i] == "BEZIER":
            span, a, b = co[i + 1][0] - co[i][0], right[i][0] - co[i][0], co[i + 1][0] - left[i + 1][0]
            scale = span / (a + b) if a + b > span else 1.0  # Blender shortens two overlapping handles alike
            out_len[i], in_len[i + 1] = a * scale, b * scale
            weighted |= not (_near_third(out_len[i], span, co[i][0]) and _near_third(in_len[i + 1], span, co[i][0]))
    keys = []
    for i, ((x, y), mode) in enumerate(zip(co, modes)):
        in_slope, out_slope = _slope(*left[i], x, y), _slope(x, y, *right[i])
        in_type = "linear" if i > 0 and modes[i - 1] == "LINEAR" else "fixed"
        out_type = {"CONSTANT": "step", "LINEAR": "linear"}.get(mode, "fixed") if i + 1 < n else "fixed"
        if in_type == "linear":
            in_slope = _slope(*co[i - 1], x, y)
        if out_type == "linear":
            out_slope = _slope(x, y, *co[i + 1])
        # an end key's own interpolation decides how Blender extrapolates past it: along its handle, its
        # span's line, or flat
        if n > 1 and i == 0 and mode != "BEZIER":
            in_slope = _slope(x, y, *co[1]) if mode == "LINEAR" else 0.0
        if n > 1 and i == n - 1 and mode != "BEZIER":
            out_slope = _slope(*co[i - 1], x, y) if mode == "LINEAR" else 0.0
        keys.append(
            Key(
                frame=x,
                value=y,
                in_slope=in_slope,
                out_slope=out_slope,
                in_type=in_type,
                out_type=out_type,
                in_weight=3 * in_len[i] if weighted and in_len[i] else None,
                out_weight=3 * out_len[i] if weighted and out_len[i] else None,
                tan_locked=in_slope == out_slope,
                breakdown=points[i].type == "BREAKDOWN",
            )
        )
    infinity = "linear" if fcurve.extrapolation == "LINEAR" else "constant"
    return Channel(tuple(keys), weighted=weighted, pre_infinity=infinity, post_infinity=infinity)
