"""The demo animator's working records: the shot being keyed, its phones in frames, track keys.

``segments`` turns timed phones into ``Segment`` records in frames (sorted, clipped to the shot,
gaps and edges filled with silence); a track is a list of ``TrackKey``; ``Shot`` carries the
style, the emotion weights, the random generator, the per-phone mouth leads and the pauses that end
in a breath through one ``animate`` call. ``clip_channels`` keeps channel values inside their ranges.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from a2r.curves import Tangent
from a2r.demo.phonetics import VOWELS, TimedPhone, parse_phone
from a2r.demo.rigs import CHANNELS
from a2r.demo.style import AnimatorStyle

__all__ = ["Segment", "Shot", "TrackKey", "clip_channels", "segments"]


@dataclass
class Segment:
    """A phone (or pause) in frames."""

    base: str
    stress: int | None
    on: float
    off: float

    @property
    def dur(self) -> float:
        return self.off - self.on

    @property
    def silent(self) -> bool:
        return self.base == "SIL"

    @property
    def vowel(self) -> bool:
        return self.base in VOWELS


@dataclass
class TrackKey:
    """A key of a track: its frame, the values of the track's channels, and how it was made."""

    frame: int
    values: dict[str, float]
    kind: str
    hold_start: bool = False
    hold_end: bool = False
    force_in: Tangent | None = None
    force_out: Tangent | None = None

    @property
    def closure(self) -> bool:
        return self.kind == "bilabial"


@dataclass
class Shot:
    """One shot being keyed: the style, emotion weights, frame range and random generator, and
    what the mouth tracks share (per-phone leads, the emotion's mouth offsets while talking)."""

    style: AnimatorStyle
    weights: dict[str, float]
    fps: float
    start: int
    end: int
    rng: np.random.Generator
    lips_leads: list[int] = field(default_factory=list)
    jaw_leads: list[int] = field(default_factory=list)
    speech_offset: dict[str, float] = field(default_factory=dict)
    """The emotion's constant mouth offsets while talking (not scaled by jitter or settling)."""
    breaths: set[int] = field(default_factory=set)
    """Segments (pauses) whose held pose ends a little open: every mouth track keys the same ones."""

    def scale_shape(self, values: Mapping[str, float], factor: float, keep: Iterable[str] = ()) -> dict[str, float]:
        """A mouth shape scaled by ``factor`` around the emotion's offsets (``keep`` untouched)."""
        keep = set(keep)
        out = {}
        for ch, v in values.items():
            off = self.speech_offset.get(ch, 0.0)
            out[ch] = v if ch in keep else off + (v - off) * factor
        return clip_channels(out)

    def blend(self, table: Mapping[str, float]) -> float:
        return sum(w * table[e] for e, w in self.weights.items())

    def blend_pose(self, table: Mapping[str, Mapping[str, float]]) -> dict[str, float]:
        out: dict[str, float] = {}
        for emotion, weight in self.weights.items():
            for channel, value in table.get(emotion, {}).items():
                out[channel] = out.get(channel, 0.0) + weight * value
        return out


def segments(phones: Sequence[TimedPhone], fps: float, start: int, end: int) -> list[Segment]:
    """Phones in frames, sorted, clipped to the shot, gaps and edges filled with silence."""
    first, last = float(start), float(end + 1)
    raw = []
    for p in sorted(phones, key=lambda p: (p.start, p.end)):
        if not (math.isfinite(p.start) and math.isfinite(p.end)) or p.end < p.start:
            raise ValueError(f"phone {p.phone!r} has a bad time span ({p.start}, {p.end})")
        base, stress = parse_phone(p.phone)
        on, off = start + p.start * fps, start + p.end * fps
        on, off = max(on, first), min(off, last)
        if off > on:
            raw.append(Segment(base, stress, on, off))
    segs: list[Segment] = []
    cursor = first
    for s in raw:
        s.on = max(s.on, cursor)  # overlapping phones: the later one starts where the earlier ends
        if s.off <= s.on:
            continue
        if s.on - cursor > 0.5:
            segs.append(Segment("SIL", None, cursor, s.on))
        elif segs:
            segs[-1].off = s.on
        segs.append(s)
        cursor = s.off
    if last - cursor > 0.5 or not segs:
        segs.append(Segment("SIL", None, cursor, last))
    merged: list[Segment] = []
    for s in segs:
        if merged and merged[-1].silent and s.silent:
            merged[-1].off = s.off
        else:
            merged.append(s)
    return merged


def clip_channels(values: dict[str, float]) -> dict[str, float]:
    return {ch: float(np.clip(v, *CHANNELS[ch])) for ch, v in values.items()}
