"""Maya time units: the names .anim and .ma files use for frame rates."""

from __future__ import annotations

import re

FPS_BY_UNIT: dict[str, float] = {
    "game": 15.0,
    "film": 24.0,
    "pal": 25.0,
    "ntsc": 30.0,
    "show": 48.0,
    "palf": 50.0,
    "ntscf": 60.0,
}
_UNIT_BY_FPS = {fps: unit for unit, fps in FPS_BY_UNIT.items()}
_NFPS = re.compile(r"^(\d+(?:\.\d+)?)fps$")


def fps_from_unit(unit: str) -> float:
    """Frames per second of a Maya time unit (``film``, ``ntsc``, ``23.976fps``...); KeyError if unknown."""
    if unit in FPS_BY_UNIT:
        return FPS_BY_UNIT[unit]
    match = _NFPS.match(unit)
    if match:
        return float(match.group(1))
    raise KeyError(unit)


def unit_from_fps(fps: float) -> str:
    """The Maya time unit name for a frame rate (named units first, else ``Nfps``)."""
    if fps in _UNIT_BY_FPS:
        return _UNIT_BY_FPS[fps]
    return f"{fps:g}fps"
