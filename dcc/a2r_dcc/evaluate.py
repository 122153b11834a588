"""A channel's value and slope at any frame, with Maya's semantics, and a key that splits a span.

The same evaluation as ``a2r.curves`` (Hermite on unweighted curves, Bezier with control points a
third of each handle away on weighted ones, step and stepnext spans, every infinity), written for
one frame at a time in plain Python: retakes evaluate a curve at its two edges, not per frame.
"""

from __future__ import annotations

import math

from .keysdoc import Channel, Key

_BISECTIONS = 60  # 2**-60 of a span


def handle_lengths(channel: Channel, i: int) -> tuple[float, float]:
    """Key ``i``'s (in, out) handle lengths in frames: its weight on a weighted fixed side, else its span."""
    keys = channel.keys
    before = keys[i].frame - keys[i - 1].frame if i > 0 else None
    after = keys[i + 1].frame - keys[i].frame if i + 1 < len(keys) else None
    before, after = before or after or 1.0, after or before or 1.0
    key = keys[i]
    if channel.weighted and key.in_type == "fixed" and key.in_weight is not None:
        before = key.in_weight
    if channel.weighted and key.out_type == "fixed" and key.out_weight is not None:
        after = key.out_weight
    return before, after


def _span_kind(left: Key, right: Key) -> str:
    if left.out_type in ("step", "stepnext"):
        return left.out_type
    return "linear" if left.out_type == "linear" and right.in_type == "linear" else "curved"


def _bezier_points(channel: Channel, i: int) -> tuple[tuple[float, float], ...]:
    """The span's four control points (time, value), clamped in time like ``a2r.curves``."""
    left, right = channel.keys[i], channel.keys[i + 1]
    out_len = handle_lengths(channel, i)[1] / 3.0
    in_len = handle_lengths(channel, i + 1)[0] / 3.0
    x1 = min(max(left.frame + out_len, left.frame), right.frame)
    x2 = min(max(right.frame - in_len, left.frame), right.frame)
    return (
        (left.frame, left.value),
        (x1, left.value + left.out_slope * out_len),
        (x2, right.value - right.in_slope * in_len),
        (right.frame, right.value),
    )


def _cubic(p0: float, p1: float, p2: float, p3: float, u: float) -> float:
    w = 1.0 - u
    return w * w * w * p0 + 3 * w * w * u * p1 + 3 * w * u * u * p2 + u * u * u * p3


def _cubic_slope(p0: float, p1: float, p2: float, p3: float, u: float) -> float:
    w = 1.0 - u
    return 3 * w * w * (p1 - p0) + 6 * w * u * (p2 - p1) + 3 * u * u * (p3 - p2)


def _parameter(xs: tuple[float, ...], frame: float) -> float:
    lo, hi = 0.0, 1.0
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        if _cubic(*xs, mid) < frame:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _in_span(channel: Channel, i: int, frame: float) -> tuple[float, float]:
    """(value, slope) at a frame strictly inside span ``i``."""
    left, right = channel.keys[i], channel.keys[i + 1]
    kind = _span_kind(left, right)
    h = right.frame - left.frame
    if kind == "step":
        return left.value, 0.0
    if kind == "stepnext":
        return right.value, 0.0
    if kind == "linear":
        secant = (right.value - left.value) / h
        return left.value + (frame - left.frame) * secant, secant
    if channel.weighted:
        points = _bezier_points(channel, i)
        xs, ys = tuple(p[0] for p in points), tuple(p[1] for p in points)
        u = _parameter(xs, frame)
        dx = _cubic_slope(*xs, u)
        return _cubic(*ys, u), (_cubic_slope(*ys, u) / dx if dx > 0 else 0.0)
    s = (frame - left.frame) / h
    m0, m1 = left.out_slope, right.in_slope
    value = (
        (2 * s**3 - 3 * s**2 + 1) * left.value
        + (s**3 - 2 * s**2 + s) * h * m0
        + (-2 * s**3 + 3 * s**2) * right.value
        + (s**3 - s**2) * h * m1
    )
    slope = (6 * s**2 - 6 * s) * (left.value - right.value) / h + (3 * s**2 - 4 * s + 1) * m0 + (3 * s**2 - 2 * s) * m1
    return value, slope


def _fold(channel: Channel, frame: float) -> tuple[float, float, float | None, float]:
    """Where a frame falls: (frame inside the keys, value offset, slope past the end or None, direction).

    Constant and linear infinities hold or extend the end key (the slope past it is given); the
    cycles fold the frame back into the keys, an oscillation's odd cycles backward (direction -1).
    """
    keys = channel.keys
    first, last = keys[0].frame, keys[-1].frame
    before, after = frame < first, frame > last
    if not (before or after):
        return frame, 0.0, None, 1.0
    infinity = channel.pre_infinity if before else channel.post_infinity
    edge = keys[0] if before else keys[-1]
    if infinity == "constant":
        return edge.frame, 0.0, 0.0, 1.0
    if infinity == "linear":
        slope = edge.in_slope if before else edge.out_slope
        return edge.frame, (frame - edge.frame) * slope, slope, 1.0
    span = last - first
    cycles = math.floor((frame - first) / span)
    phase = (frame - first) - cycles * span
    if infinity == "oscillate" and cycles % 2:
        return last - phase, 0.0, None, -1.0
    offset = cycles * (keys[-1].value - keys[0].value) if infinity == "cycleRelative" else 0.0
    return first + phase, offset, None, 1.0


def _locate(channel: Channel, frame: float) -> int:
    """Index of the key at or before ``frame`` (inside the keys)."""
    lo, hi = 0, len(channel.keys) - 1
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if channel.keys[mid].frame <= frame:
            lo = mid
        else:
            hi = mid - 1
    return lo


def value_at(channel: Channel, frame: float) -> float:
    """The curve's value at ``frame`` (0 for a channel with no keys)."""
    return sample(channel, frame)[0]


def sample(channel: Channel, frame: float) -> tuple[float, float, float]:
    """(value, slope arriving, slope leaving) at ``frame``: the two slopes differ only at a key or past an end."""
    keys = channel.keys
    if not keys:
        return 0.0, 0.0, 0.0
    if len(keys) == 1:
        return keys[0].value, 0.0, 0.0
    inner, offset, past, direction = _fold(channel, frame)
    if past is not None:
        return keys[_locate(channel, inner)].value + offset, past, past
    i = _locate(channel, inner)
    if keys[i].frame != inner:
        value, slope = _in_span(channel, i, inner)
        return value + offset, slope * direction, slope * direction
    key = keys[i]
    arriving = 0.0 if i > 0 and _span_kind(keys[i - 1], key) in ("step", "stepnext") else key.in_slope
    leaving = 0.0 if i + 1 < len(keys) and _span_kind(key, keys[i + 1]) in ("step", "stepnext") else key.out_slope
    if direction < 0:
        arriving, leaving = -leaving, -arriving
    return key.value + offset, arriving, leaving


Side = tuple[float, float]  # a handle as (slope per frame, length in frames)


def split(channel: Channel, frame: float) -> tuple[Key, Side | None, Side | None]:
    """A key at ``frame`` inside a span that leaves the curve as it was, with the neighbours' new handles
    on a weighted curve (the previous key's out side, the next key's in side; else None).

    On an unweighted span the key takes the curve's value and slope: the two Hermite halves are the
    same cubic. On a weighted span de Casteljau's construction splits the Bezier at the frame's
    parameter, which shortens the neighbours' handles. In a step span the key keeps the step.
    """
    i = _locate(channel, frame)
    left, right = channel.keys[i], channel.keys[i + 1]
    kind = _span_kind(left, right)
    value, slope = _in_span(channel, i, frame)
    if kind in ("step", "stepnext"):
        return Key(frame, value, 0.0, 0.0, "fixed", kind), None, None
    if not channel.weighted or kind == "linear":
        return Key(frame, value, slope, slope, "fixed", "fixed"), None, None
    points = _bezier_points(channel, i)
    u = _parameter(tuple(p[0] for p in points), frame)

    def lerp(a: tuple[float, float], b: tuple[float, float]) -> tuple[float, float]:
        return (a[0] + (b[0] - a[0]) * u, a[1] + (b[1] - a[1]) * u)

    def side(start: tuple[float, float], end: tuple[float, float]) -> Side:
        # a handle from the key at ``start`` to its control point ``end``, forward in time
        dx, dy = end[0] - start[0], end[1] - start[1]
        return (dy / dx if dx > 0 else slope), 3 * abs(dx) or 1e-9

    p0, p1, p2, p3 = points
    q0, q1, q2 = lerp(p0, p1), lerp(p1, p2), lerp(p2, p3)
    r0, r1 = lerp(q0, q1), lerp(q1, q2)
    s = lerp(r0, r1)
    (in_slope, in_len), (out_slope, out_len) = side(r0, s), side(s, r1)
    key = Key(frame, s[1], in_slope, out_slope, "fixed", "fixed", in_weight=in_len, out_weight=out_len)
    return key, side(p0, q0), side(q2, p3)
