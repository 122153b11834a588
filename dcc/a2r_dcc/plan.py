"""Keys to DCC-neutral edits: which scene attribute gets which keys, and which old keys give way.

Each DCC applies a :class:`Plan` the same way: for every edit, delete the attribute's keys in
``replace`` (every key when it is None), then set ``keys`` with their tangents; attributes with no
edit are not touched. Controllers the scene lacks are in ``missing``: reported, the others keyed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from .keysdoc import Channel, Key, KeysDocument
from .names import Resolution
from .splice import retake


@dataclass(frozen=True)
class CurveEdit:
    """One attribute's new keys: delete the old ones in ``replace`` (None: all), then set ``keys``."""

    controller: str
    target: str  # the scene's node.attr
    channel: Channel  # the whole curve after the edit (settings: weighted, infinities, kind)
    replace: tuple[float, float] | None
    keys: tuple[Key, ...]


@dataclass(frozen=True)
class Plan:
    """Everything a DCC does for one line: its edits, what it could not key, and the line's timing."""

    edits: tuple[CurveEdit, ...]
    missing: tuple[str, ...]
    fps: float
    frame_range: tuple[float, float] | None

    def summary(self) -> str:
        """One line for the DCC's status bar."""
        keys = sum(len(e.keys) for e in self.edits)
        text = f"keyed {len(self.edits)} controllers ({keys} keys)"
        if self.missing:
            text += f"; not in the scene: {', '.join(self.missing)}"
        return text


def make_plan(
    document: KeysDocument,
    resolution: Resolution,
    existing: Callable[[str], Channel | None],
    frames: tuple[float, float] | None = None,
) -> Plan:
    """The edits that put ``document``'s keys on the scene, in ``frames`` only when given.

    ``existing(target)`` reads the attribute's current curve from the scene (None when it has none);
    it is asked only for a retake of a frame range, where the old keys outside the range stay.
    """
    edits = []
    for controller, channel in document.controllers.items():
        target = resolution.targets.get(controller)
        if target is None:
            continue
        old = existing(target) if frames is not None else None
        result = retake(old, channel, frames)
        edits.append(CurveEdit(controller, target, result.channel, result.replace, result.keys))
    return Plan(tuple(edits), resolution.missing, document.fps, frames or document.frame_range)
