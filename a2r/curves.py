"""Animation curves with Maya's key and tangent semantics: exact evaluation and per-frame sampling.

Times are in frames and values in the controller's own units. A tangent is stored, where it is
fixed, as a vector ``(dt, dv)`` in frames and value units pointing forward in time (for both the
in and the out side), so its slope is ``dv / dt`` per frame. On a weighted curve the vector is
also the Bezier handle: the control point sits a third of it away from the key, as in Maya.
Readers convert from the file's units (seconds, angles, weights) to this form.

How each tangent type resolves to a slope (per frame, at key ``i`` with neighbours ``i-1``, ``i+1``):

- ``fixed``: the stored vector's slope.
- ``linear``: in = secant to the previous key, out = secant to the next key (0 at the ends).
- ``flat``: 0.
- ``step``: out side holds the key's value until the next key; in side acts as flat.
- ``stepnext``: out side jumps to the next key's value right after this key; in side flat.
- ``spline``: (v[i+1] - v[i-1]) / (t[i+1] - t[i-1]); at an end, the secant to the one neighbour.
- ``clamped``: spline, but flat when either neighbour's value is within 0.05 of this key's
  (Maya's absolute tolerance); so keys of nearly equal value never overshoot each other.
- ``plateau``: flat at the ends and at local extrema; otherwise spline, made flat when its
  handle would pass a neighbour's value (after matching the gentler side's slope), so the curve
  never overshoots neighbouring keys.
- ``auto``: Maya's auto (legacy "auto span"): flat at the ends; otherwise the spline slope
  limited to 3x each adjacent secant and zero at extrema, so it never overshoots.
- ``slow`` / ``fast``: legacy types Maya no longer documents: the spline slope halved (eases
  into the key) or doubled (leaves it quickly).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, field, replace
from enum import StrEnum

import numpy as np

CLAMPED_TOLERANCE = 0.05


class Tangent(StrEnum):
    """Maya tangent types, by the words the .anim format uses."""

    FIXED = "fixed"
    LINEAR = "linear"
    FLAT = "flat"
    STEP = "step"
    STEPNEXT = "stepnext"
    SPLINE = "spline"
    CLAMPED = "clamped"
    PLATEAU = "plateau"
    AUTO = "auto"
    SLOW = "slow"
    FAST = "fast"


class Infinity(StrEnum):
    """How a curve extends before its first and after its last key."""

    CONSTANT = "constant"
    LINEAR = "linear"
    CYCLE = "cycle"
    CYCLE_RELATIVE = "cycleRelative"
    OSCILLATE = "oscillate"


class CurveKind(StrEnum):
    """What the curve drives (Maya animCurveTL, TA, TU)."""

    LINEAR = "linear"
    ANGULAR = "angular"
    UNITLESS = "unitless"


@dataclass(frozen=True, slots=True)
class Key:
    """One key: time (frames), value, tangent types, optional fixed tangent vectors and flags."""

    time: float
    value: float
    in_type: Tangent = Tangent.AUTO
    out_type: Tangent = Tangent.AUTO
    in_tangent: tuple[float, float] | None = None
    out_tangent: tuple[float, float] | None = None
    tan_locked: bool = True
    weight_locked: bool = False
    breakdown: bool = False


@dataclass(frozen=True, slots=True)
class Curve:
    """A sorted sequence of keys with infinities; evaluates like a Maya animCurve."""

    keys: tuple[Key, ...]
    weighted: bool = False
    pre_infinity: Infinity = Infinity.CONSTANT
    post_infinity: Infinity = Infinity.CONSTANT
    kind: CurveKind = CurveKind.UNITLESS
    _resolved: tuple = field(default=None, init=False, repr=False, compare=False)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        times = [k.time for k in self.keys]
        for i in range(1, len(times)):
            if not times[i] > times[i - 1]:
                raise ValueError(f"key times must increase strictly: key {i} at {times[i]} follows {times[i - 1]}")
        for i, k in enumerate(self.keys):
            if not (math.isfinite(k.time) and math.isfinite(k.value)):
                raise ValueError(f"key {i} has a non-finite time or value ({k.time}, {k.value})")

    @property
    def times(self) -> np.ndarray:
        return np.array([k.time for k in self.keys], dtype=float)

    @property
    def values(self) -> np.ndarray:
        return np.array([k.value for k in self.keys], dtype=float)

    def with_keys(self, keys: tuple[Key, ...] | list[Key]) -> Curve:
        """The same curve settings with other keys."""
        return replace(self, keys=tuple(keys))


@dataclass(frozen=True, slots=True)
class Clip:
    """The curves of one file or shot, by controller (``node.attr``), at a frame rate.

    ``meta`` keeps what a format needs to write the file back faithfully (units, Maya version,
    curve node names) without the engine having to understand it.
    """

    fps: float
    curves: dict[str, Curve]
    meta: dict[str, str] = field(default_factory=dict)

    @property
    def frame_range(self) -> tuple[float, float]:
        """First and last key time over all curves."""
        starts = [c.keys[0].time for c in self.curves.values() if c.keys]
        ends = [c.keys[-1].time for c in self.curves.values() if c.keys]
        if not starts:
            return (0.0, 0.0)
        return (min(starts), max(ends))
