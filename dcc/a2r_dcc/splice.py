"""Retakes that keep the animator's work: new keys inside a frame range, the old curve everywhere else.

Inside ``[first, last]`` the old keys give way to the new ones; on each edge a key takes the old
curve's value and slopes there (a key the old curve already had, or one that splits its span
without changing it), so the curve joins the old one without a jump, and in slope wherever the
old curve was smooth. Keys outside the range are kept; the two next to it, when a key is inserted
beside them, have their tangents frozen at the slopes they had (a spline or auto tangent is
computed from its neighbours, and one neighbour is new), so the old curve keeps its shape.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace

from .evaluate import Side, sample, split
from .keysdoc import Channel, Key

# Tangent types whose slope follows from the neighbouring keys (what freezing has to pin down).
NEIGHBOUR_TYPES = frozenset({"linear", "spline", "clamped", "plateau", "auto", "slow", "fast"})


@dataclass(frozen=True)
class Splice:
    """A retake of one curve: the whole new curve, and what a DCC writes to get it from the old one:
    delete the old keys in ``replace`` (first, last; inclusive; None: every key) and set ``keys``."""

    channel: Channel
    replace: tuple[float, float] | None
    keys: tuple[Key, ...]


_FRAMES = re.compile(r"^\s*(-?\d+(?:\.\d*)?)\s*(?:-|:|\.\.)\s*(-?\d+(?:\.\d*)?)\s*$")


def parse_frames(text: str) -> tuple[float, float]:
    """``A-B`` (or ``A:B``) as an inclusive frame range; frames may be negative (``-10--2``)."""
    match = _FRAMES.match(text)
    if not match:
        raise ValueError(f"frames {text!r}: expected FIRST-LAST, e.g. 1010-1040")
    first, last = float(match[1]), float(match[2])
    if last <= first:
        raise ValueError(f"frames {text!r}: the range must end after it starts")
    return first, last


def _frozen(key: Key) -> Key:
    """The key with its neighbour-dependent sides pinned as fixed at their current slopes."""
    in_type = "fixed" if key.in_type in NEIGHBOUR_TYPES else key.in_type
    out_type = "fixed" if key.out_type in NEIGHBOUR_TYPES else key.out_type
    return replace(key, in_type=in_type, out_type=out_type)


def _pinned(neighbour: Key, side: str, handle: Side | None) -> Key:
    """A kept key beside an inserted one: its tangents pinned, and on a weighted curve the side facing the
    new key given the split's shortened handle."""
    key = _frozen(neighbour)
    if handle is None:
        return key
    slope, weight = handle
    key = replace(key, **{f"{side}_slope": slope, f"{side}_weight": weight, f"{side}_type": "fixed"})
    return replace(key, tan_locked=key.tan_locked and key.in_slope == key.out_slope)


def _edge(old: Channel, frame: float) -> tuple[Key, Side | None, Side | None]:
    """The old curve's key at ``frame``: its own, or one that splits its span (with the neighbours'
    new handle lengths), or one on its infinity past the keys."""
    for key in old.keys:
        if key.frame == frame:
            return _frozen(key), None, None
    if old.keys[0].frame < frame < old.keys[-1].frame:
        return split(old, frame)
    value, arriving, leaving = sample(old, frame)
    return Key(frame, value, arriving, leaving, "fixed", "fixed"), None, None


def _with_weights(keys: list[Key], fill: range) -> list[Key]:
    """On a weighted curve, the fixed sides of ``keys[fill]`` that have no weight get their span's length: the
    handle a third of the way along, which draws what the unweighted keys they came from drew."""
    out = list(keys)
    for i in fill:
        key = keys[i]
        before = key.frame - keys[i - 1].frame if i > 0 else None
        after = keys[i + 1].frame - key.frame if i + 1 < len(keys) else None
        in_weight = key.in_weight if key.in_weight is not None else (before or after or 1.0)
        out_weight = key.out_weight if key.out_weight is not None else (after or before or 1.0)
        out[i] = replace(key, in_weight=in_weight, out_weight=out_weight)
    return out


def splice(old: Channel | None, new: Channel, first: float, last: float) -> Splice:
    """The old curve with ``new``'s keys in ``[first, last]`` and keys on both edges that join them."""
    source = old if old is not None and old.keys else new
    inner = [k for k in new.keys if first < k.frame < last]
    if not source.keys:
        return Splice(new.with_keys(()), (first, last), ())
    start, prev_out, _ = _edge(source, first)
    end, _, next_in = _edge(source, last)
    before = [k for k in source.keys if k.frame < first] if source is old else []
    after = [k for k in source.keys if k.frame > last] if source is old else []
    written = [start, *inner, end]
    low, high = first, last
    if before and all(k.frame != first for k in source.keys):  # a key was inserted beside it
        written.insert(0, _pinned(before.pop(), "out", prev_out))
        low = written[0].frame
    if after and all(k.frame != last for k in source.keys):
        written.append(_pinned(after.pop(0), "in", next_in))
        high = written[-1].frame
    keys = before + written + after
    if source.weighted:
        keys = _with_weights(keys, range(len(before), len(before) + len(written)))
        written = keys[len(before) : len(before) + len(written)]
    return Splice(replace(source, keys=tuple(keys)), (low, high), tuple(written))


def retake(old: Channel | None, new: Channel, frames: tuple[float, float] | None) -> Splice:
    """A retake of a whole curve (``frames`` None: every old key gives way) or of a frame range."""
    if frames is None:
        return Splice(new, None, new.keys)
    return splice(old, new, *frames)
