"""Maya's units for keys, and Maya ASCII (``.ma``) curves written from a plan or a keys document.

Maya holds a fixed tangent as a vector with x in seconds and y in value units: its angle is
``atan2(y, x)`` and its weight ``|(x, y)|`` (the ``keyTangent`` flags and the ``.anim`` fields),
and ``.kix/.kiy/.kox/.koy`` store it as it is. On a weighted curve the vector is the whole Bezier
handle (its control point a third of the way along, like the core's handle length in frames);
on an unweighted one only its direction counts. The ``.ma`` written here holds one animCurve
node per curve, connected to its attribute, in the grammar ``a2r.formats.ma`` reads; standard
library only, like the rest of the core.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Mapping

from .evaluate import handle_lengths
from .keysdoc import Channel, KeysDocument
from .plan import Plan

# Maya's named time units (``currentUnit -t``); any other rate is written ``<fps>fps``.
TIME_UNITS = {"game": 15.0, "film": 24.0, "pal": 25.0, "ntsc": 30.0, "show": 48.0, "palf": 50.0, "ntscf": 60.0}
TANGENT_CODES = {
    "fixed": 1,
    "linear": 2,
    "flat": 3,
    "step": 5,
    "slow": 6,
    "fast": 7,
    "spline": 9,
    "clamped": 10,
    "plateau": 16,
    "stepnext": 17,
    "auto": 18,
}
INFINITY_CODES = {"constant": 0, "linear": 1, "cycle": 3, "cycleRelative": 4, "oscillate": 5}
CURVE_NODES = {"linear": "animCurveTL", "angular": "animCurveTA", "unitless": "animCurveTU"}
_PER_LINE = 8  # values per line of a long setAttr, as Maya writes them
_NFPS = re.compile(r"^(\d+(?:\.\d+)?)fps$")


def time_unit(fps: float) -> str:
    """Maya's name for a frame rate (``film`` for 24, ``12fps`` for 12)."""
    named = {rate: unit for unit, rate in TIME_UNITS.items()}
    return named.get(float(fps), f"{float(fps):g}fps")


def fps_of_unit(unit: str) -> float:
    """Frames per second of a Maya time unit (``film``, ``ntsc``, ``23.976fps``); ValueError if unknown."""
    if unit in TIME_UNITS:
        return TIME_UNITS[unit]
    match = _NFPS.match(unit)
    if not match:
        raise ValueError(f"unknown Maya time unit {unit!r}")
    return float(match[1])


def tangent_vector(channel: Channel, i: int, side: str, fps: float) -> tuple[float, float]:
    """Key ``i``'s ``side`` (``in`` or ``out``) tangent as Maya's vector: (seconds, value).

    Weighted: the handle itself (its length in frames is the key's weight, else its span's).
    Unweighted: one frame along the slope; only the direction counts there.
    """
    key = channel.keys[i]
    slope = key.in_slope if side == "in" else key.out_slope
    length = handle_lengths(channel, i)[0 if side == "in" else 1] if channel.weighted else 1.0
    return length / fps, slope * length


def angle_and_weight(channel: Channel, i: int, side: str, fps: float) -> tuple[float, float]:
    """Key ``i``'s ``side`` tangent as ``keyTangent`` takes it: angle in degrees, weight."""
    x, y = tangent_vector(channel, i, side, fps)
    return math.degrees(math.atan2(y, x)), math.hypot(x, y)


def slope_and_length(angle: float, weight: float, fps: float) -> tuple[float, float]:
    """A Maya tangent (angle in degrees, weight) as the core's (slope per frame, handle length in frames)."""
    x = weight * math.cos(math.radians(angle))
    y = weight * math.sin(math.radians(angle))
    frames = x * fps
    return (y / frames if frames > 0 else 0.0), frames


# --- writing ------------------------------------------------------------------------------------


def dumps(curves: Mapping[str, Channel], fps: float, name: str = "curves.ma") -> str:
    """A Maya ASCII scene fragment: an animCurve node per ``node.attr`` plug, connected to it."""
    lines = [
        "//Maya ASCII 2016 scene",
        f"//Name: {name}",
        "//Codeset: UTF-8",
        'requires maya "2016";',
        f"currentUnit -l centimeter -a degree -t {time_unit(fps)};",
    ]
    nodes = _node_names(curves)
    for plug, channel in curves.items():
        lines.extend(_curve_lines(nodes[plug], channel, fps))
    lines += [f"connectAttr {_quote(nodes[plug] + '.o')} {_quote(plug)};" for plug in curves]
    return "\n".join([*lines, "// End"]) + "\n"


def document_text(document: KeysDocument, name: str = "curves.ma") -> str:
    """The ``.ma`` of a keys document, connected to its controllers' names."""
    return dumps(document.controllers, document.fps, name)


def plan_text(plan: Plan, name: str = "curves.ma") -> str:
    """The ``.ma`` of what a plan leaves in the scene: each edited curve whole, on its scene attribute."""
    return dumps({edit.target: edit.channel for edit in plan.edits}, plan.fps, name)


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _node_names(curves: Mapping[str, Channel]) -> dict[str, str]:
    """A unique, valid Maya node name per plug (``mira:jaw_ctl.open`` -> ``mira_jaw_ctl_open``)."""
    used: set[str] = set()
    names = {}
    for plug in curves:
        wanted = re.sub(r"[^A-Za-z0-9_]", "_", plug)
        wanted = wanted if wanted and not wanted[0].isdigit() else f"_{wanted}"
        name, i = wanted, 1
        while name in used:
            name, i = f"{wanted}{i}", i + 1
        used.add(name)
        names[plug] = name
    return names


def _curve_lines(name: str, channel: Channel, fps: float) -> list[str]:
    keys = channel.keys
    n = len(keys)
    types = Counter([k.in_type for k in keys] + [k.out_type for k in keys])
    lines = [
        f"createNode {CURVE_NODES[channel.kind]} -n {_quote(name)};",
        f'\tsetAttr ".tan" {TANGENT_CODES[types.most_common(1)[0][0] if types else "auto"]};',
        f'\tsetAttr ".wgt" {"yes" if channel.weighted else "no"};',
    ]
    if n:
        lines.append(_array("ktv", n, 0, [number_text(x) for k in keys for x in (k.frame, k.value)], per=2))
        lines.append(_array("kit", n, 0, [str(TANGENT_CODES[k.in_type]) for k in keys]))
        lines.append(_array("kot", n, 0, [str(TANGENT_CODES[k.out_type]) for k in keys]))
        # Maya's defaults when the attribute is absent: tangents and weights locked, no breakdown.
        for attr, flags, default in (
            ("ktl", [k.tan_locked for k in keys], True),
            ("kwl", [k.weight_locked for k in keys], True),
            ("kbd", [k.breakdown for k in keys], False),
        ):
            if any(flag != default for flag in flags):
                lines.append(_array(attr, n, 0, ["yes" if flag else "no" for flag in flags]))
        for x_attr, y_attr, side in (("kix", "kiy", "in"), ("kox", "koy", "out")):
            for start, vectors in _fixed_runs(channel, side, fps):
                lines.append(_array(x_attr, n, start, [number_text(x) for x, _ in vectors]))
                lines.append(_array(y_attr, n, start, [number_text(y) for _, y in vectors]))
    lines.append(f'\tsetAttr ".pre" {INFINITY_CODES[channel.pre_infinity]};')
    lines.append(f'\tsetAttr ".pst" {INFINITY_CODES[channel.post_infinity]};')
    return lines


def _fixed_runs(channel: Channel, side: str, fps: float) -> list[tuple[int, list[tuple[float, float]]]]:
    """Runs of consecutive keys whose ``side`` is fixed, with their vectors (unit length when unweighted)."""
    runs: list[tuple[int, list[tuple[float, float]]]] = []
    for i, key in enumerate(channel.keys):
        if (key.in_type if side == "in" else key.out_type) != "fixed":
            continue
        if not (runs and runs[-1][0] + len(runs[-1][1]) == i):
            runs.append((i, []))
        x, y = tangent_vector(channel, i, side, fps)
        length = 1.0 if channel.weighted else math.hypot(x, y)
        runs[-1][1].append((x / length, y / length))
    return runs


def _array(attr: str, n: int, start: int, tokens: list[str], per: int = 1) -> str:
    """``setAttr -s n ".attr[start:stop]" values``, wrapped over lines as Maya writes it."""
    stop = start + len(tokens) // per - 1
    step = _PER_LINE * per
    chunks = [" ".join(tokens[i : i + step]) for i in range(0, len(tokens), step)]
    return f'\tsetAttr -s {n} ".{attr}[{start}:{stop}]" ' + "\n\t\t".join(chunks) + ";"


def number_text(x: float) -> str:
    """The shortest text that reads back as the same float, whole numbers without ``.0`` as Maya writes them."""
    if not math.isfinite(x):
        raise ValueError(f"cannot write the non-finite number {x}")
    text = repr(float(x))
    return text[:-2] if text.endswith(".0") else text
