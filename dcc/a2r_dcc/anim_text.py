"""Maya ``.anim`` (animImportExport ASCII 1.1) curves written from a keys document, in the standard library.

One ``anim attr attr node row 0 index;`` line and ``animData`` block per controller (``node.attr``);
a key line is ``time value inType outType tanLocked weightLocked breakdown``, then ``angle weight``
(degrees, Maya's vector with x in seconds) for each fixed side: what Maya's importer and
``a2r.formats.anim`` read.
"""

from __future__ import annotations

import re
from collections.abc import Mapping

from .keysdoc import Channel, KeysDocument
from .maya_ascii import angle_and_weight, number_text, time_unit

MAYA_VERSION = "2024"  # Maya's importer converts the angles of files from Maya 2.x: name a modern one
_NAME = re.compile(r"[^\s;{}/#]+")


def dumps(curves: Mapping[str, Channel], fps: float) -> str:
    """The ``.anim`` text of curves by controller (``node.attr``)."""
    frames = [k.frame for channel in curves.values() for k in channel.keys]
    if not frames:
        raise ValueError("no keys to write")
    lines = [
        "animVersion 1.1;",
        f"mayaVersion {MAYA_VERSION};",
        f"timeUnit {time_unit(fps)};",
        "linearUnit cm;",
        "angularUnit deg;",
        f"startTime {number_text(min(frames))};",
        f"endTime {number_text(max(frames))};",
    ]
    rows: dict[str, int] = {}
    counts: dict[str, int] = {}
    for controller, channel in curves.items():
        node, dot, attr = controller.partition(".")
        if not (dot and _NAME.fullmatch(node) and _NAME.fullmatch(attr)):
            raise ValueError(f"controller {controller!r} cannot be named in a .anim file: expected node.attr")
        row = rows.setdefault(node, len(rows))
        counts[node] = counts.get(node, 0) + 1
        lines.append(f"anim {attr} {attr} {node} {row} 0 {counts[node] - 1};")
        lines += _curve_lines(controller, channel, fps)
    return "\n".join(lines) + "\n"


def document_text(document: KeysDocument) -> str:
    """The ``.anim`` of a keys document."""
    return dumps(document.controllers, document.fps)


def _curve_lines(controller: str, channel: Channel, fps: float) -> list[str]:
    lines = [
        "animData {",
        "  input time;",
        f"  output {channel.kind};",
        f"  weighted {int(channel.weighted)};",
        f"  preInfinity {channel.pre_infinity};",
        f"  postInfinity {channel.post_infinity};",
        "  keys {",
    ]
    for i, key in enumerate(channel.keys):
        flags = [int(key.tan_locked), int(key.weight_locked), int(key.breakdown)]
        fields = [number_text(key.frame), number_text(key.value), key.in_type, key.out_type, *map(str, flags)]
        for side, kind in (("in", key.in_type), ("out", key.out_type)):
            if kind == "fixed":
                fields += [number_text(x) for x in angle_and_weight(channel, i, side, fps)]
        lines.append(f"    {' '.join(fields)};")
    return [*lines, "  }", "}"]
