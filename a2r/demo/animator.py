"""The demo show's procedural animator: timed phones + emotion -> keys on a character's own rig.

It stands in for a studio's lip-sync animator, so the show has "animated" shots to learn from.
What it makes is judged as training data, so it keys the way a good animator does, in one house
style (``AnimatorStyle``), rather than sampling a formula on every frame:

- **Tracks.** The face is animated as separate tracks, each keyed on its own timing: jaw, lips,
  tongue (all driven by the phones), mouth corners, brows, upper lids (with blinks) and the rest
  of the face (driven by the emotion). A track keys all of its channels together; a rig
  controller fed by channels of several tracks gets the union of their keys.
- **Visemes.** Every ARPAbet phone has a mouth shape (``VISEMES``): jaw open by vowel height,
  lips wide for IY/EH, rounded for UW/OW/W, closed for P/B/M, the lower lip under the teeth for
  F/V, the tongue tip up for T/D/N/L/TH/DH. Unstressed and short vowels open less.
- **Coarticulation.** A consonant shows its own shape only as much as it dominates its track
  (``DOMINANCE``); the rest comes from the neighbouring vowels (mostly the next: lips round
  before the "oo" of "too"), and weak ones (T, K, HH on the lips) get no lip key at all. The jaw
  closes once per consonant cluster. Phones shorter than ``merge_frames`` get no key of their
  own: they blend into the nearest key. Bilabials are the exception: every P/B/M gets a closed
  key (lips fully closed, jaw nearly shut) on a whole frame inside the phone, held to the
  phone's end if it is long, so the lips are closed during every bilabial; a vowel between two
  closures keys however short it is, so the lips part between them.
- **Sparse keys with anticipation.** Keys land on whole frames, at least ``lips_key_gap`` (lips)
  or ``jaw_key_gap`` (jaw, smoother) frames apart, typically every 2-6 frames. Mouth keys lead
  the sound: lips by ``lips_lead_frames`` (1-3), the jaw often a frame less (it trails the lips).
  Where keys compete for a frame, the visually important ones win (bilabials, then lip shapes
  such as F/V/W, then stressed vowels, vowels, other consonants); keys always keep the order
  of their phones.
- **Holds.** Long vowels get two keys of nearly equal value (the shape settles a few percent):
  a hold, then the release into the next shape. Long pauses rest the mouth, then part the lips
  a few frames before the next phrase; a mouth shape far from the next key is held until 3-4
  frames before it instead of drifting. Diphthongs (AY, AW, OY, EY, OW) key their off-glide.
- **Tongue.** The tip goes up for T/D/N/L/TH/DH (and CH/JH), out between the teeth for TH/DH,
  down for K/G/NG, and back to rest on the next phone that does not need it.
- **Tangents**, set the way animators set them: a house default per track (spline / auto /
  clamped for the mouth, auto / spline / plateau for the emotion tracks), flat on holds, on
  extremes (most of them) and at the ends, linear on fast transitions (a big change within
  ``fast_frames``), clamped where neighbouring keys are within Maya's clamped tolerance, linear
  or stepped keys on blinks. A span that would leave the controller's range is made auto, then
  flat (linear where one side already is), so every curve stays inside the registry's min/max everywhere, not only at its keys.
- **Emotion layer.** Weights over neutral, happy, sad, angry, surprised and fearful blend
  linearly: face poses (``EMOTION_POSES``: smile, frown, brows, lids, cheek squint, sneer,
  pupils), jaw amplitude and articulation (bigger for angry and surprised, smaller for sad),
  mouth offsets while talking and at rest, blink rate and what a brow accent does. The pose is
  keyed on "beats" (shot ends, phrase starts and ends, every 0.5-1.2 s in between) with small
  variations in intensity and a slight left/right asymmetry, so a face never holds dead still.
- **Brow accents** on some stressed syllables (primary stress): a quick small raise (a furrow
  when angry, an inner raise when sad) and its release.
- **Blinks** every 2-5 s (more often when fearful), both lids together, closed and open again
  within 3-6 frames, on linear (sometimes stepped) keys.

Every keyed curve has keys at ``start_frame`` and ``start_frame + n_frames - 1`` (the shot's
range), key values on a 1/1000-of-range grid like hand-set values, and keys that merely repeat
their neighbours inside a flat run are deleted (Maya's "delete redundant keys"), so controllers
that rarely move carry few keys. ``NEVER_KEYED`` controllers get no curve at all. The same
``numpy.random.Generator`` state gives the same clip.

Phone times are seconds from the start of the shot: time ``t`` is frame ``start_frame + t * fps``.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from a2r.curves import CLAMPED_TOLERANCE, Clip, Curve, Key, Tangent
from a2r.demo.rigs import CHANNELS, RigMap, rig_map
from a2r.rig import Character

__all__ = [
    "AnimatorStyle",
    "BILABIALS",
    "EMOTIONS",
    "NEVER_KEYED",
    "TONGUE_PHONES",
    "TimedPhone",
    "VOWELS",
    "animate",
    "parse_phone",
    "stats",
]

NEVER_KEYED: dict[str, tuple[str, ...]] = {
    "mira": ("jaw_ctl.side", "tongue_ctl.curl"),
    "bolt": ("ctrl_jaw.slide", "ctrl_tongue.extend"),
}
"""Per character, the rig controllers this animator never keys (they get no curve at all)."""

EMOTIONS = ("neutral", "happy", "sad", "angry", "surprised", "fearful")


# --- phones -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TimedPhone:
    """One phone of the line: start and end in seconds from the shot start, ARPAbet label."""

    start: float
    end: float
    phone: str


VOWELS = frozenset({"AA", "AE", "AH", "AO", "AW", "AY", "EH", "ER", "EY", "IH", "IY", "OW", "OY", "UH", "UW"})
BILABIALS = frozenset({"P", "B", "M"})
TONGUE_PHONES = frozenset({"T", "D", "N", "L", "TH", "DH"})
_TIP_UP = TONGUE_PHONES | {"CH", "JH"}  # the affricates start with the tip on the ridge too
SILENCE_LABELS = frozenset({"SIL", "SP", "SPN", "PAU", "_", ""})
ALIASES = {
    # extended ARPAbet (TIMIT-style) onto the 39 base phones
    "AX": "AH", "AXR": "ER", "IX": "IH", "UX": "UW", "AXH": "AH",
    "DX": "D", "NX": "N", "EL": "L", "EM": "M", "EN": "N", "ENG": "NG", "WH": "W", "H": "HH",
    "Q": "SIL",
}

# Mouth shape of each phone in channel units (absent channels are 0): jaw, lips and tongue.
VISEMES: dict[str, dict[str, float]] = {
    "AA": {"jaw_open": 0.72},
    "AE": {"jaw_open": 0.60, "lips_wide": 0.35, "lip_upper_raise": 0.1},
    "AH": {"jaw_open": 0.50},
    "AO": {"jaw_open": 0.60, "lips_funnel": 0.45},
    "AW": {"jaw_open": 0.62, "lips_wide": 0.1},
    "AY": {"jaw_open": 0.62},
    "EH": {"jaw_open": 0.45, "lips_wide": 0.40},
    "ER": {"jaw_open": 0.28, "lips_funnel": 0.50, "lips_pucker": 0.2, "lip_upper_raise": 0.1},
    "EY": {"jaw_open": 0.40, "lips_wide": 0.35},
    "IH": {"jaw_open": 0.30, "lips_wide": 0.35},
    "IY": {"jaw_open": 0.20, "lips_wide": 0.65},
    "OW": {"jaw_open": 0.45, "lips_funnel": 0.55},
    "OY": {"jaw_open": 0.48, "lips_funnel": 0.50},
    "UH": {"jaw_open": 0.30, "lips_pucker": 0.40, "lips_funnel": 0.2},
    "UW": {"jaw_open": 0.18, "lips_pucker": 0.85},
    "P": {"jaw_open": 0.03, "lips_close": 1.0},
    "B": {"jaw_open": 0.03, "lips_close": 1.0},
    "M": {"jaw_open": 0.03, "lips_close": 1.0},
    "F": {"jaw_open": 0.10, "lip_lower_down": -0.6, "lip_upper_raise": 0.15, "jaw_forward": 0.05},
    "V": {"jaw_open": 0.10, "lip_lower_down": -0.55, "lip_upper_raise": 0.15, "jaw_forward": 0.05},
    "TH": {"jaw_open": 0.14, "tongue_out": 0.45, "tongue_tip_up": 0.5},
    "DH": {"jaw_open": 0.14, "tongue_out": 0.40, "tongue_tip_up": 0.5},
    "T": {"jaw_open": 0.15, "tongue_tip_up": 1.0},
    "D": {"jaw_open": 0.16, "tongue_tip_up": 0.95},
    "N": {"jaw_open": 0.15, "tongue_tip_up": 0.9},
    "L": {"jaw_open": 0.24, "tongue_tip_up": 0.85},
    "S": {"jaw_open": 0.07, "lips_wide": 0.25, "jaw_forward": 0.08},
    "Z": {"jaw_open": 0.07, "lips_wide": 0.25, "jaw_forward": 0.08},
    "SH": {"jaw_open": 0.12, "lips_funnel": 0.6, "lips_pucker": 0.2, "lip_upper_raise": 0.25, "jaw_forward": 0.15},
    "ZH": {"jaw_open": 0.12, "lips_funnel": 0.6, "lips_pucker": 0.2, "lip_upper_raise": 0.25, "jaw_forward": 0.15},
    "CH": {"jaw_open": 0.14, "lips_funnel": 0.55, "lips_pucker": 0.2, "lip_upper_raise": 0.25, "jaw_forward": 0.12, "tongue_tip_up": 0.6},
    "JH": {"jaw_open": 0.14, "lips_funnel": 0.55, "lips_pucker": 0.2, "lip_upper_raise": 0.25, "jaw_forward": 0.12, "tongue_tip_up": 0.6},
    "K": {"jaw_open": 0.25, "tongue_tip_up": -0.35},
    "G": {"jaw_open": 0.25, "tongue_tip_up": -0.35},
    "NG": {"jaw_open": 0.22, "tongue_tip_up": -0.3},
    "HH": {"jaw_open": 0.35},
    "W": {"jaw_open": 0.10, "lips_pucker": 0.9},
    "R": {"jaw_open": 0.16, "lips_funnel": 0.35, "lips_pucker": 0.35},
    "Y": {"jaw_open": 0.15, "lips_wide": 0.35, "tongue_tip_up": -0.1},
}
OFFGLIDES: dict[str, dict[str, float]] = {
    "AW": {"jaw_open": 0.25, "lips_pucker": 0.6},
    "AY": {"jaw_open": 0.25, "lips_wide": 0.5},
    "EY": {"jaw_open": 0.22, "lips_wide": 0.55},
    "OW": {"jaw_open": 0.25, "lips_pucker": 0.65},
    "OY": {"jaw_open": 0.22, "lips_wide": 0.45},
}
# How much a consonant shows its own (jaw, lips) shape; the rest comes from the neighbouring vowels.
DOMINANCE: dict[str, tuple[float, float]] = {
    "P": (1.0, 1.0), "B": (1.0, 1.0), "M": (1.0, 1.0),
    "F": (0.85, 1.0), "V": (0.85, 1.0),
    "TH": (0.7, 0.4), "DH": (0.65, 0.35),
    "T": (0.6, 0.15), "D": (0.6, 0.15), "N": (0.6, 0.15), "L": (0.55, 0.2),
    "S": (0.8, 0.45), "Z": (0.8, 0.45),
    "SH": (0.75, 0.9), "ZH": (0.75, 0.9), "CH": (0.75, 0.9), "JH": (0.75, 0.9),
    "K": (0.45, 0.1), "G": (0.45, 0.1), "NG": (0.4, 0.1),
    "HH": (0.15, 0.0), "W": (0.7, 1.0), "R": (0.6, 0.75), "Y": (0.5, 0.5),
}


def parse_phone(label: str) -> tuple[str, int | None]:
    """ARPAbet label -> (base phone, stress digit or None); pauses give ``("SIL", None)``.

    Extended ARPAbet (AX, DX, EL, EM...) maps onto the base phones; a vowel without a stress digit
    counts as secondary stress (2). ValueError for a label that is no ARPAbet phone.
    """
    text = label.strip().upper()
    stress: int | None = None
    if text[-1:] in ("0", "1", "2"):
        stress, text = int(text[-1]), text[:-1]
    text = ALIASES.get(text, text)
    if text in SILENCE_LABELS:
        return "SIL", None
    if text not in VISEMES:
        raise ValueError(f"{label!r} is not an ARPAbet phone")
    if text in VOWELS:
        return text, 2 if stress is None else stress
    return text, None


# --- style --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class AnimatorStyle:
    """The house style: every knob of how the animator keys, with the show's defaults."""

    lips_lead_frames: tuple[int, ...] = (1, 2, 2, 3)
    """Anticipation: lips keys lead the phone onset by one of these (drawn per phone)."""
    jaw_lag_frames: tuple[int, ...] = (0, 0, 1)
    """The jaw leads by the lips' lead minus one of these (at least 1 frame): it trails the lips."""
    lips_key_gap: int = 2
    """Fewest frames between two lip keys (a bilabial closure may sit 1 frame from a key)."""
    jaw_key_gap: int = 3
    """Fewest frames between two jaw keys: the jaw moves slower and smoother than the lips."""
    tongue_key_gap: int = 2
    merge_frames: float = 2.0
    """Coarticulation: phones shorter than this (frames) get no key of their own (bilabials do,
    and so does a short vowel next to a bilabial: the lips must part between two closures)."""
    tongue_merge_frames: float = 1.5
    """The same for the tongue, whose tip touches are brief but clearly seen."""
    merge_blend: float = 0.3
    """How much of a merged phone's shape goes into the nearest key."""
    hold_seconds: float = 0.2
    """Vowels at least this long get a hold key before their release."""
    hold_until_frames: int = 9
    """Mouth keys this far apart with different shapes: the first is held until 3-4 frames before
    the second (a mouth does not drift for half a second)."""
    hold_settle: tuple[float, float] = (0.03, 0.08)
    """The hold key's value is this share below the shape's key (nearly equal: a moving hold)."""
    jaw_amplitude: float = 1.0
    """Overall jaw scale (multiplies the emotion's jaw amplitude)."""
    value_jitter: float = 0.05
    """Hand-set values vary: each mouth key's shape is scaled by 1 +- this (standard deviation)."""
    tangent_mix: tuple[tuple[str, float], ...] = (("spline", 0.45), ("auto", 0.4), ("clamped", 0.15))
    """House default tangent of the mouth tracks (drawn once per track and shot)."""
    emotion_tangent_mix: tuple[tuple[str, float], ...] = (("auto", 0.5), ("spline", 0.3), ("plateau", 0.2))
    """House default tangent of the emotion tracks (corners, brows, lids, face)."""
    flat_extreme_share: float = 0.6
    """Share of extremes (keys above or below both neighbours) made flat."""
    fast_frames: int = 2
    fast_share: float = 0.3
    """A change of at least this share of the controller's range within ``fast_frames`` is linear."""
    blink_interval_s: tuple[float, float] = (2.0, 5.0)
    blink_frames: tuple[int, int] = (3, 6)
    """A blink closes and opens again within this many frames (inclusive range)."""
    blink_step_share: float = 0.1
    """Share of blinks keyed stepped instead of linear."""
    brow_accent_strength: float = 0.25
    brow_accent_share: float = 0.5
    """Share of primary-stressed syllables that get a brow accent (at most one per spacing)."""
    brow_accent_spacing_s: float = 0.6
    emotion_beat_s: tuple[float, float] = (0.5, 1.2)
    """Interval between emotion keys (beats) inside a phrase or a pause."""
    emotion_variation: float = 0.07
    """Standard deviation of the emotion pose's intensity from beat to beat."""
    asymmetry: float = 0.08
    """Largest left/right difference of the emotion pose (drawn per shot)."""


# --- emotion tables -----------------------------------------------------------------------------

# Face poses in channel units; names without _L/_R apply to both sides.
EMOTION_POSES: dict[str, dict[str, float]] = {
    "neutral": {},
    "happy": {"smile": 0.65, "cheek": 0.5, "lid_lower": 0.35, "lid_close": 0.1, "brow_raise": 0.12, "pupil_size": 0.3},
    "sad": {"frown": 0.55, "brow_inner": 0.7, "brow_raise": -0.25, "brow_furrow": 0.15, "lid_close": 0.35, "pupil_size": 0.2},
    "angry": {"frown": 0.35, "brow_furrow": 0.85, "brow_raise": -0.35, "brow_inner": -0.3, "lid_lower": 0.35,
              "lid_close": 0.12, "nose_sneer": 0.4, "pupil_size": -0.3},
    "surprised": {"brow_raise": 0.85, "brow_inner": 0.35, "lid_close": -0.25, "pupil_size": -0.2},
    "fearful": {"brow_inner": 0.85, "brow_raise": 0.4, "brow_furrow": 0.3, "lid_close": -0.2, "lid_lower": 0.2,
                "frown": 0.25, "pupil_size": -0.45},
}
JAW_AMPLITUDE = {"neutral": 1.0, "happy": 1.05, "sad": 0.7, "angry": 1.3, "surprised": 1.3, "fearful": 0.95}
ARTICULATION = {"neutral": 1.0, "happy": 1.0, "sad": 0.8, "angry": 1.1, "surprised": 1.05, "fearful": 0.9}
SPEECH_OFFSETS: dict[str, dict[str, float]] = {
    "happy": {"lips_wide": 0.12},
    "sad": {"lip_lower_down": 0.05},
    "angry": {"lip_upper_raise": 0.15, "jaw_forward": 0.12},
    "fearful": {"lips_wide": 0.15, "lip_lower_down": 0.1},
}
REST_OFFSETS: dict[str, dict[str, float]] = {
    "happy": {"lips_wide": 0.1},
    "angry": {"lips_close": 0.35, "jaw_forward": 0.1},
    "surprised": {"jaw_open": 0.15},
    "fearful": {"jaw_open": 0.06, "lips_wide": 0.1},
}
BLINK_RATE = {"neutral": 1.0, "happy": 1.1, "sad": 0.9, "angry": 0.8, "surprised": 0.7, "fearful": 1.8}
BROW_ACCENTS: dict[str, dict[str, float]] = {
    "neutral": {"brow_raise": 1.0},
    "happy": {"brow_raise": 1.0},
    "sad": {"brow_inner": 0.8},
    "angry": {"brow_furrow": 0.8, "brow_raise": -0.3},
    "surprised": {"brow_raise": 1.0},
    "fearful": {"brow_inner": 0.7, "brow_raise": 0.5},
}

REST_POSE = {"lips_close": 0.15}  # lips lightly together, jaw shut, tongue down
BREATH_POSE = {"jaw_open": 0.05}  # lips part just before a phrase

JAW_CHANNELS = ("jaw_open", "jaw_forward")
LIP_CHANNELS = ("lips_close", "lips_pucker", "lips_funnel", "lips_wide", "lip_upper_raise", "lip_lower_down")
TONGUE_CHANNELS = ("tongue_tip_up", "tongue_out")
TRACKS: dict[str, tuple[str, ...]] = {
    "jaw": JAW_CHANNELS,
    "lips": LIP_CHANNELS,
    "tongue": TONGUE_CHANNELS,
    "corners": ("smile_L", "smile_R", "frown_L", "frown_R"),
    "brows": ("brow_raise_L", "brow_raise_R", "brow_inner_L", "brow_inner_R", "brow_furrow"),
    "lids": ("lid_close_L", "lid_close_R"),
    "face": ("lid_lower_L", "lid_lower_R", "cheek_L", "cheek_R", "nose_sneer_L", "nose_sneer_R", "pupil_size"),
}
TRACK_OF = {channel: track for track, channels in TRACKS.items() for channel in channels}
_TRACK_PRIORITY = {"jaw": 3, "lips": 3, "tongue": 3, "lids": 2, "brows": 2, "corners": 1, "face": 1}
_MOUTH_TRACKS = ("jaw", "lips", "tongue")
_SIDED = ("smile", "frown", "brow_raise", "brow_inner", "lid_close", "lid_lower", "cheek", "nose_sneer")

assert set(TRACK_OF) == set(CHANNELS), "every channel belongs to exactly one track"


# --- internal records ---------------------------------------------------------------------------


@dataclass
class _Seg:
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
class _TK:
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
class _Cand:
    """A key a track would like: preferred frame, the window it may move in, its priority."""

    pref: int
    lo: int
    hi: int
    priority: float
    values: dict[str, float]
    kind: str
    seg: int | None = None
    holdable: bool = False
    lead: int = 0


@dataclass
class _Shot:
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

    def scale_shape(self, values: Mapping[str, float], factor: float, keep: Iterable[str] = ()) -> dict[str, float]:
        """A mouth shape scaled by ``factor`` around the emotion's offsets (``keep`` untouched)."""
        keep = set(keep)
        out = {}
        for ch, v in values.items():
            off = self.speech_offset.get(ch, 0.0)
            out[ch] = v if ch in keep else off + (v - off) * factor
        return _clip_channels(out)

    def blend(self, table: Mapping[str, float]) -> float:
        return sum(w * table[e] for e, w in self.weights.items())

    def blend_pose(self, table: Mapping[str, Mapping[str, float]]) -> dict[str, float]:
        out: dict[str, float] = {}
        for emotion, weight in self.weights.items():
            for channel, value in table.get(emotion, {}).items():
                out[channel] = out.get(channel, 0.0) + weight * value
        return out


def _emotion_weights(emotion: Mapping[str, float]) -> dict[str, float]:
    unknown = sorted(set(emotion) - set(EMOTIONS))
    if unknown:
        raise ValueError(f"unknown emotion(s) {', '.join(map(repr, unknown))}; expected {', '.join(EMOTIONS)}")
    weights = {e: float(emotion.get(e, 0.0)) for e in EMOTIONS}
    if any(not math.isfinite(w) or w < 0 for w in weights.values()):
        raise ValueError(f"emotion weights must be finite and >= 0, got {dict(emotion)}")
    total = sum(weights.values())
    if total <= 0:
        return {e: float(e == "neutral") for e in EMOTIONS}
    return {e: w / total for e, w in weights.items()}


def _coerce(phones: Iterable[TimedPhone | tuple[float, float, str]]) -> list[TimedPhone]:
    out = []
    for p in phones:
        out.append(p if isinstance(p, TimedPhone) else TimedPhone(float(p[0]), float(p[1]), str(p[2])))
    return out


def _segments(phones: Sequence[TimedPhone], fps: float, start: int, end: int) -> list[_Seg]:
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
            raw.append(_Seg(base, stress, on, off))
    segs: list[_Seg] = []
    cursor = first
    for s in raw:
        s.on = max(s.on, cursor)  # overlapping phones: the later one starts where the earlier ends
        if s.off <= s.on:
            continue
        if s.on - cursor > 0.5:
            segs.append(_Seg("SIL", None, cursor, s.on))
        elif segs:
            segs[-1].off = s.on
        segs.append(s)
        cursor = s.off
    if last - cursor > 0.5 or not segs:
        segs.append(_Seg("SIL", None, cursor, last))
    merged: list[_Seg] = []
    for s in segs:
        if merged and merged[-1].silent and s.silent:
            merged[-1].off = s.off
        else:
            merged.append(s)
    return merged


# --- speech tracks ------------------------------------------------------------------------------


def _clip_channels(values: dict[str, float]) -> dict[str, float]:
    return {ch: float(np.clip(v, *CHANNELS[ch])) for ch, v in values.items()}


def _vowel_pose(seg: _Seg, base: str, shot: _Shot, fps: float) -> dict[str, float]:
    """A vowel's shape with stress, length and emotion applied (before offsets)."""
    pose = dict(VISEMES[base])
    stress_jaw = {1: 1.0, 2: 0.9, 0: 0.75}[seg.stress if seg.stress is not None else 2]
    stress_lips = {1: 1.0, 2: 0.95, 0: 0.85}[seg.stress if seg.stress is not None else 2]
    undershoot = min(1.0, 0.7 + 0.075 * seg.dur)  # short vowels do not reach the full shape
    artic = shot.blend(ARTICULATION)
    out = {}
    for ch, v in pose.items():
        if ch == "jaw_open":
            out[ch] = v * stress_jaw * undershoot * shot.blend(JAW_AMPLITUDE) * shot.style.jaw_amplitude
        else:
            out[ch] = v * stress_lips * undershoot * artic
    return out


def _speech_poses(segs: list[_Seg], shot: _Shot) -> list[dict[str, float]]:
    """Every segment's coarticulated mouth shape (jaw, lips, tongue channels), emotion included."""
    fps = shot.fps
    vowel_pose: dict[int, dict[str, float]] = {i: _vowel_pose(s, s.base, shot, fps) for i, s in enumerate(segs) if s.vowel}
    speech_offset = shot.speech_offset = shot.blend_pose(SPEECH_OFFSETS)
    rest = {**REST_POSE}
    for ch, v in shot.blend_pose(REST_OFFSETS).items():
        rest[ch] = rest.get(ch, 0.0) + v
    jaw_amp = shot.blend(JAW_AMPLITUDE) * shot.style.jaw_amplitude
    artic = shot.blend(ARTICULATION)
    mouth = JAW_CHANNELS + LIP_CHANNELS + TONGUE_CHANNELS
    poses = []
    for i, s in enumerate(segs):
        if s.silent:
            poses.append(_clip_channels({ch: rest.get(ch, 0.0) for ch in mouth}))
            continue
        if s.vowel:
            own = vowel_pose[i]
            pose = {ch: own.get(ch, 0.0) for ch in mouth}
            pose["tongue_tip_up"] = pose.get("tongue_tip_up", 0.0) - 0.05
        else:
            own = VISEMES[s.base]
            context = _context(segs, vowel_pose, i)
            dom_jaw, dom_lips = DOMINANCE[s.base]
            pose = {}
            for ch in mouth:
                mine = own.get(ch, 0.0)
                mine *= jaw_amp if ch == "jaw_open" and s.base not in BILABIALS else (1.0 if ch in TONGUE_CHANNELS or ch == "lips_close" else artic)
                if ch in TONGUE_CHANNELS:
                    pose[ch] = mine  # the tongue does its own thing on every consonant
                    continue
                dom = dom_jaw if ch in JAW_CHANNELS else dom_lips
                if s.base in BILABIALS and ch != "lips_close" and ch not in JAW_CHANNELS:
                    dom = 0.5 if ch != "lips_wide" else 0.7  # closed lips keep some of the vowel's rounding
                pose[ch] = dom * mine + (1.0 - dom) * context.get(ch, 0.0)
        for ch, v in speech_offset.items():
            if s.base in BILABIALS and ch in ("lips_close", "jaw_open"):
                continue
            pose[ch] = pose.get(ch, 0.0) + v
        poses.append(_clip_channels(pose))
    return poses


def _context(segs: list[_Seg], vowel_pose: dict[int, dict[str, float]], i: int) -> dict[str, float]:
    """The vowel shape around consonant ``i``: mostly the next vowel of the phrase, some of the last."""
    nxt = prv = None
    for j in range(i + 1, len(segs)):
        if segs[j].silent:
            break
        if segs[j].vowel:
            nxt = vowel_pose[j]
            break
    for j in range(i - 1, -1, -1):
        if segs[j].silent:
            break
        if segs[j].vowel:
            prv = vowel_pose[j]
            break
    parts = [(p, w) for p, w in ((nxt, 0.7), (prv, 0.3)) if p is not None]
    if not parts:
        return {}
    total = sum(w for _, w in parts)
    channels = {ch for p, _ in parts for ch in p}
    return {ch: sum(p.get(ch, 0.0) * w for p, w in parts) / total for ch in channels}


def _jitter(values: dict[str, float], shot: _Shot) -> dict[str, float]:
    """A hand-set key: the whole shape scaled by 1 +- jitter."""
    return shot.scale_shape(values, 1.0 + float(np.clip(shot.rng.normal(0.0, shot.style.value_jitter), -0.15, 0.15)))


def _inside(seg: _Seg, shot: _Shot) -> tuple[int, int]:
    """Whole frames inside the segment (the nearest one when it spans none), within the shot."""
    lo, hi = math.ceil(seg.on - 1e-9), math.floor(seg.off + 1e-9)
    if lo > hi:
        lo = hi = round(0.5 * (seg.on + seg.off))
    return max(lo, shot.start), min(hi, shot.end)


def _speech_candidates(track: str, segs: list[_Seg], poses: list[dict[str, float]], shot: _Shot) -> list[_Cand]:
    style, channels = shot.style, TRACKS[track]
    leads = shot.lips_leads if track == "lips" else shot.jaw_leads
    gap = {"jaw": style.jaw_key_gap, "lips": style.lips_key_gap, "tongue": style.tongue_key_gap}[track]
    hold_frames = max(5.0, style.hold_seconds * shot.fps)
    long_pause = 0.45 * shot.fps
    cands: list[_Cand] = []
    for i, s in enumerate(segs):
        values = {ch: poses[i][ch] for ch in channels}
        lead = leads[i]
        pref = round(s.on - lead)
        if s.silent:
            if s.on > shot.start and (s.dur >= 3 or s.off >= shot.end):  # the mouth settles after the sound stops
                settle = int(shot.rng.integers(1, 4))
                rest = _Cand(round(s.on + settle), math.floor(s.on), max(math.floor(s.on), math.ceil(s.off) - 1), 55 + min(s.dur, 10), values, "rest", i)
                cands.append(rest)
            if s.dur >= long_pause and s.off < shot.end:  # rest, then part the lips before the phrase
                breath = {**values, **{ch: values[ch] + BREATH_POSE.get(ch, 0.0) for ch in channels}}
                if "lips_close" in breath:
                    breath["lips_close"] = 0.0
                back = int(shot.rng.integers(3, 6))
                cands.append(_Cand(round(s.off - lead - back), math.ceil(s.on) + gap, math.floor(s.off) - 1, 50, _clip_channels(breath), "breath", i))
            if s.dur >= 2.2 * shot.fps:  # a long pause still breathes: a small moving hold
                drift = {ch: v + (0.02 if ch == "jaw_open" else 0.0) for ch, v in values.items()}
                mid = round(0.5 * (s.on + s.off))
                cands.append(_Cand(mid, mid - 6, mid + 6, 30, _clip_channels(drift), "idle", i))
            continue
        if s.base in BILABIALS and track != "tongue":
            lo, hi = _inside(s, shot)
            closed = dict(values)
            cands.append(_Cand(min(max(pref, lo), hi), lo, hi, 1000, closed, "bilabial", i, holdable=True, lead=lead))
            continue
        window = (math.floor(s.on) - 4, max(math.floor(s.on) - 4, math.ceil(s.off) - 1))
        if track == "tongue":
            if s.base in _TIP_UP and s.dur >= style.tongue_merge_frames:
                cands.append(_Cand(pref, *window, 70 + min(s.dur, 8), _jitter(values, shot), "speech", i, lead=lead))
                # and back down on the next phone that does not need the tip up, however short
                j = next((j for j in range(i + 1, len(segs)) if segs[j].base not in _TIP_UP), None)
                if j is not None:
                    down = segs[j]
                    at = round(down.on - leads[j])
                    rest = {ch: poses[j][ch] for ch in channels}
                    cands.append(_Cand(at, math.floor(down.on) - 2, math.ceil(down.off) + 2, 45, rest, "release", j, lead=leads[j]))
            elif s.base in ("K", "G", "NG") and s.dur >= 3:
                cands.append(_Cand(pref, *window, 25, values, "speech", i, lead=lead))
            continue
        if s.dur < style.merge_frames:
            beside_closure = any(0 <= j < len(segs) and segs[j].base in BILABIALS for j in (i - 1, i + 1))
            if s.vowel and beside_closure:  # the lips part between closures however short the vowel
                lo, hi = _inside(s, shot)
                cands.append(_Cand(min(max(pref, lo - 1), hi), lo - 1, hi + 1, 40, _jitter(values, shot), "speech", i, lead=lead))
            continue  # coarticulated: blended into the nearest key afterwards
        if s.vowel:
            priority = 60 + 10 * (s.stress == 1) + min(s.dur, 10)
            diphthong = s.base in OFFGLIDES and s.dur >= 5
            cands.append(_Cand(pref, *window, priority, _jitter(values, shot), "speech", i, holdable=s.dur >= hold_frames and not diphthong, lead=lead))
            if diphthong:
                off_pose = _speech_poses_offglide(s, values, shot, channels)
                at = round(s.on + 0.6 * s.dur - lead)
                cands.append(_Cand(at, at - 1, max(at - 1, math.ceil(s.off) - 1), priority - 15, off_pose, "offglide", i, lead=lead))
            continue
        dom = DOMINANCE[s.base][0 if track == "jaw" else 1]
        if dom < 0.4:
            continue  # a weak consonant on this track: the in-between of its neighbours
        if track == "jaw" and not _strongest_in_cluster(segs, i, style.merge_frames):
            continue  # the jaw closes once per consonant cluster
        priority = (80 if track == "lips" and dom >= 0.9 else 20 + 30 * dom) + min(s.dur, 6)
        cands.append(_Cand(pref, *window, priority, _jitter(values, shot), "speech", i, lead=lead))
    return cands


def _strongest_in_cluster(segs: list[_Seg], i: int, merge: float) -> bool:
    """Whether consonant ``i`` is the one of its cluster (consonants between vowels) that closes
    the jaw most visibly: the most dominant, the longest on a tie, a bilabial always."""
    lo = hi = i
    while lo > 0 and not (segs[lo - 1].vowel or segs[lo - 1].silent):
        lo -= 1
    while hi + 1 < len(segs) and not (segs[hi + 1].vowel or segs[hi + 1].silent):
        hi += 1
    cluster = [j for j in range(lo, hi + 1) if segs[j].dur >= merge or segs[j].base in BILABIALS]
    if any(segs[j].base in BILABIALS for j in cluster):
        return False  # the closure is the cluster's jaw key
    best = max(cluster, key=lambda j: (DOMINANCE[segs[j].base][0], segs[j].dur), default=i)
    return best == i


def _speech_poses_offglide(seg: _Seg, values: dict[str, float], shot: _Shot, channels: tuple[str, ...]) -> dict[str, float]:
    glide = _vowel_pose(seg, seg.base, shot, shot.fps)
    target = {ch: 0.0 for ch in channels}
    for ch, v in OFFGLIDES[seg.base].items():
        if ch in target:
            scale = glide["jaw_open"] / VISEMES[seg.base]["jaw_open"] if ch == "jaw_open" else shot.blend(ARTICULATION)
            target[ch] = v * scale
    half = shot.scale_shape(values, 0.5)
    out = {ch: target[ch] + shot.speech_offset.get(ch, 0.0) if ch in OFFGLIDES[seg.base] else half[ch] for ch in channels}
    for ch in ("lips_close", "lip_upper_raise", "lip_lower_down", "jaw_forward", "tongue_tip_up", "tongue_out"):
        if ch in channels:
            out[ch] = values[ch]
    return _jitter(out, shot)


def _boundary(frame: int, segs: list[_Seg], poses: list[dict[str, float]], channels: tuple[str, ...]) -> _TK:
    """The key on the shot's first or last frame: the shape of whatever is sounding there."""
    index = next((i for i, s in enumerate(segs) if s.on <= frame + 0.5 < s.off), 0 if frame <= segs[0].on else len(segs) - 1)
    return _TK(frame, {ch: poses[index][ch] for ch in channels}, "boundary")


def _search(pref: int, lo: int, hi: int) -> Iterable[int]:
    yield from (f for f in [pref] if lo <= f <= hi)
    for d in range(1, max(hi - lo, 0) + 2):
        for f in (pref + d, pref - d):
            if lo <= f <= hi:
                yield f


def _need(c: _Cand, k: _TK, gap: int, release: int) -> int:
    """Fewest frames between a candidate and a placed key: closures may sit side by side, and a
    closure opens (or is approached) faster than the track's usual spacing."""
    closure = c.kind == "bilabial"
    if closure and k.closure:
        return 1
    return release if closure or k.closure else gap


def _in_order(f: int, c: _Cand, placed: list[tuple[_TK, _Cand | None]]) -> bool:
    """Whether a key at ``f`` keeps the order of the phones (an offglide follows its vowel's key)."""
    if c.seg is None:
        return True
    for k, pc in placed:
        if pc is None or pc.seg is None:
            continue
        before = pc.seg < c.seg or (pc.seg == c.seg and c.kind == "offglide" and pc.kind != "offglide")
        after = pc.seg > c.seg or (pc.seg == c.seg and pc.kind == "offglide" and c.kind != "offglide")
        if (before and k.frame >= f) or (after and k.frame <= f):
            return False
    return True


def _place(cands: list[_Cand], fixed: list[_TK], gap: int, shot: _Shot) -> list[tuple[_TK, _Cand | None]]:
    """Greedy key placement: most important first, each at the free frame nearest its preference."""
    placed: list[tuple[_TK, _Cand | None]] = [(k, None) for k in fixed]
    release = max(1, gap - 1)  # a closure opens fast: the lips in 1 frame, the jaw in 2
    for c in sorted(cands, key=lambda c: (-c.priority, c.pref)):
        lo, hi = max(c.lo, shot.start), min(c.hi, shot.end)
        if lo > hi:
            continue
        closure = c.kind == "bilabial"
        if closure and any(k.closure and lo <= k.frame <= hi for k, _ in placed):
            continue  # one closure held over two bilabials
        frames = (f for f in _search(c.pref, lo, hi) if _in_order(f, c, placed))
        spot = next((f for f in frames if all(abs(f - k.frame) >= _need(c, k, gap, release) for k, _ in placed)), None)
        if spot is None:
            if not closure:
                continue
            # A closure always wins: at its preferred frame, over the keys in its way (the shot's
            # first and last keys stay; one on that very frame becomes the closure).
            spot = c.pref
            on_spot = [k for k, _ in placed if k.frame == spot]
            if on_spot:
                on_spot[0].values, on_spot[0].kind = dict(c.values), "bilabial"
            placed = [(k, pc) for k, pc in placed if k.kind == "boundary" or k.frame == spot or abs(k.frame - spot) >= _need(c, k, gap, release)]
            if on_spot:
                continue
        placed.append((_TK(spot, dict(c.values), c.kind), c))
    placed.sort(key=lambda kc: kc[0].frame)
    return placed


def _speech_track(track: str, segs: list[_Seg], poses: list[dict[str, float]], shot: _Shot) -> list[_TK]:
    style, channels = shot.style, TRACKS[track]
    gap = {"jaw": style.jaw_key_gap, "lips": style.lips_key_gap, "tongue": style.tongue_key_gap}[track]
    fixed = [_boundary(shot.start, segs, poses, channels), _boundary(shot.end, segs, poses, channels)]
    placed = _place(_speech_candidates(track, segs, poses, shot), fixed, gap, shot)
    keys = [k for k, _ in placed]
    frames = [k.frame for k in keys]
    extra: list[_TK] = []
    for index, (key, cand) in enumerate(placed):
        if cand is None or not cand.holdable or cand.seg is None:
            continue
        seg = segs[cand.seg]
        nxt = frames[index + 1] if index + 1 < len(frames) else shot.end + gap
        if key.closure:  # hold the closure to the end of a long bilabial
            h = min(math.floor(seg.off + 1e-9), shot.end - 1, nxt - 1)
            if h - key.frame >= 2:
                key.hold_start = True
                extra.append(_TK(h, dict(key.values), "bilabial", hold_end=True))
            continue
        h = round(seg.off - cand.lead) - int(shot.rng.integers(0, 2))
        h = min(h, nxt - gap, shot.end - 1)
        if h - key.frame >= 3:
            settle = 1.0 - float(shot.rng.uniform(*style.hold_settle))
            key.hold_start = True
            extra.append(_TK(h, shot.scale_shape(key.values, settle, keep=("lips_close",)), "hold", hold_end=True))
    # rest -> breath across a long pause is a hold too
    for a, b in zip(keys[:-1], keys[1:]):
        if a.kind in ("rest", "boundary") and b.kind == "breath":
            a.hold_start, b.hold_end = True, True
    keys = sorted(keys + extra, key=lambda k: k.frame)
    _blend_merged(track, keys, segs, poses, shot)
    return _hold_until_needed(keys, shot)


def _hold_until_needed(keys: list[_TK], shot: _Shot) -> list[_TK]:
    """No slow drifts on the mouth: a shape far from the next one is held until shortly before it
    (3-4 frames; 2-3 before a closure, which the lips make quickly)."""
    out = [keys[0]]
    for a, b in zip(keys[:-1], keys[1:]):
        far = 6 if b.closure else shot.style.hold_until_frames
        if b.frame - a.frame >= far and not a.hold_start and not b.hold_end and not a.closure:
            move = int(shot.rng.integers(2, 4) if b.closure else shot.rng.integers(3, 5))
            if any(abs(b.values[ch] - a.values[ch]) > 0.02 for ch in a.values):
                a.hold_start = True
                out.append(_TK(b.frame - move, dict(a.values), "hold", hold_end=True))
        out.append(b)
    return out


def _blend_merged(track: str, keys: list[_TK], segs: list[_Seg], poses: list[dict[str, float]], shot: _Shot) -> None:
    """Coarticulation of short phones: part of their shape goes into the nearest ordinary key."""
    if track == "tongue":
        return
    frames = np.array([k.frame for k in keys])
    for i, s in enumerate(segs):
        if s.silent or s.base in BILABIALS or s.dur >= shot.style.merge_frames:
            continue
        if not s.vowel and DOMINANCE[s.base][0 if track == "jaw" else 1] < 0.4:
            continue
        centre = 0.5 * (s.on + s.off) - (shot.lips_leads[i] if track == "lips" else shot.jaw_leads[i])
        nearest = int(np.argmin(np.abs(frames - centre)))
        key = keys[nearest]
        if key.closure or key.kind in ("boundary", "rest", "breath") or key.hold_start or key.hold_end or abs(key.frame - centre) > 3:
            continue
        w = shot.style.merge_blend * s.dur / shot.style.merge_frames
        key.values = _clip_channels({ch: (1 - w) * v + w * poses[i][ch] for ch, v in key.values.items()})


# --- emotion tracks -----------------------------------------------------------------------------


def _sided(pose: Mapping[str, float]) -> dict[str, float]:
    out: dict[str, float] = {}
    for name, v in pose.items():
        if name in _SIDED:
            out[f"{name}_L"] = out.get(f"{name}_L", 0.0) + v
            out[f"{name}_R"] = out.get(f"{name}_R", 0.0) + v
        else:
            out[name] = out.get(name, 0.0) + v
    return out


def _beats(segs: list[_Seg], shot: _Shot) -> list[tuple[int, float]]:
    """Frames where the emotion pose is keyed, with the intensity of each.

    The shot's ends, a few frames before each phrase (the face sets up before speaking) and a
    few after it (it relaxes a little), and every ``emotion_beat_s`` in between.
    """
    style, rng, fps = shot.style, shot.rng, shot.fps
    phrases: list[list[float]] = []  # runs of speech; pauses under 0.25 s do not break one
    for s in segs:
        if s.silent:
            continue
        if phrases and s.on - phrases[-1][1] < 0.25 * fps:
            phrases[-1][1] = s.off
        else:
            phrases.append([s.on, s.off])
    marks: list[tuple[int, float]] = []
    for on, off in phrases:
        marks.append((round(on - int(rng.integers(3, 7))), 1.0 + float(rng.normal(0, style.emotion_variation))))
        marks.append((round(off + int(rng.integers(3, 9))), 0.85 + float(rng.normal(0, style.emotion_variation))))
    marks = sorted((f, float(np.clip(v, 0.6, 1.3))) for f, v in marks if shot.start + 4 <= f <= shot.end - 4)
    marks = [(shot.start, 0.9), *marks, (shot.end, 0.9)]
    lo_gap, hi_gap = (max(4, round(x * fps)) for x in style.emotion_beat_s)
    filled: list[tuple[int, float]] = []
    for (fa, va), (fb, vb) in zip(marks[:-1], marks[1:]):
        filled.append((fa, va))
        f = fa + int(rng.integers(lo_gap, hi_gap + 1))
        while f < fb - lo_gap // 2:
            filled.append((f, float(np.clip(0.5 * (va + vb) + rng.normal(0, style.emotion_variation), 0.6, 1.3))))
            f += int(rng.integers(lo_gap, hi_gap + 1))
    beats = [filled[0]]
    for f, v in filled[1:]:  # at least 4 frames apart, and clear of the shot's last frame
        if f - beats[-1][0] >= 4 and shot.end - f >= 4:
            beats.append((f, v))
    beats.append(marks[-1])
    return beats


def _emotion_track(track: str, beats: list[tuple[int, float]], shot: _Shot, asym: dict[str, float]) -> list[_TK]:
    pose = _sided(shot.blend_pose(EMOTION_POSES))
    channels = TRACKS[track]
    idle = 0.03 if track == "brows" else 0.0
    keys = []
    for frame, intensity in beats:
        values = {}
        for ch in channels:
            v = pose.get(ch, 0.0) * intensity * asym.get(ch[-1:], 1.0) if ch.endswith(("_L", "_R")) else pose.get(ch, 0.0) * intensity
            if idle:
                v += float(shot.rng.normal(0.0, idle))
            values[ch] = v
        keys.append(_TK(frame, _clip_channels(values), "boundary" if frame in (shot.start, shot.end) else "beat"))
    return keys


def _base_at(keys: list[_TK], frame: float) -> dict[str, float]:
    frames = [k.frame for k in keys]
    return {ch: float(np.interp(frame, frames, [k.values[ch] for k in keys])) for ch in keys[0].values}


def _insert(keys: list[_TK], new: list[_TK], clearance: int, shot: _Shot) -> list[_TK] | None:
    """Put event keys (an accent, a blink) among beat keys; None if it would crowd the shot's ends."""
    lo, hi = new[0].frame - clearance, new[-1].frame + clearance
    if lo <= shot.start or hi >= shot.end:
        return None
    if any(k.kind not in ("beat",) and lo <= k.frame <= hi for k in keys):
        return None
    kept = [k for k in keys if not (lo <= k.frame <= hi)]
    return sorted(kept + new, key=lambda k: k.frame)


def _brow_accents(keys: list[_TK], segs: list[_Seg], shot: _Shot) -> list[_TK]:
    style, rng = shot.style, shot.rng
    accent = _sided(shot.blend_pose(BROW_ACCENTS))
    last = -math.inf
    for s in segs:
        if not s.vowel or s.stress != 1 or s.dur < style.merge_frames:
            continue
        if s.on - last < style.brow_accent_spacing_s * shot.fps or rng.random() >= style.brow_accent_share:
            continue
        up = round(s.on - rng.integers(2, 4))
        down = up + int(rng.integers(5, 10))
        strength = style.brow_accent_strength * float(rng.uniform(0.6, 1.0))
        base_up, base_down = _base_at(keys, up), _base_at(keys, down)
        peak = {ch: v + strength * accent.get(ch, 0.0) * (1.0 if ch.endswith("_L") else 0.9) for ch, v in base_up.items()}
        new = [_TK(up, _clip_channels(peak), "accent"), _TK(down, base_down, "release")]
        result = _insert(keys, new, 2, shot)
        if result is not None:
            keys, last = result, s.on
    return keys


def _blinks(keys: list[_TK], segs: list[_Seg], shot: _Shot) -> list[_TK]:
    style, rng, fps = shot.style, shot.rng, shot.fps
    rate = max(shot.blend(BLINK_RATE), 0.2)
    lo_s, hi_s = style.blink_interval_s
    t = shot.start + fps * float(rng.uniform(0.3, min(2.0, lo_s)))
    while t < shot.end:
        frame = round(t)
        n = int(rng.integers(style.blink_frames[0], style.blink_frames[1] + 1))
        close = 1 if n <= 4 else 2
        hold = 1 if n >= 5 else 0
        stepped = rng.random() < style.blink_step_share
        a, b, c, d = frame, frame + close, frame + close + hold, frame + n
        base_a, base_d = _base_at(keys, a), _base_at(keys, d)
        shut = {ch: 1.0 for ch in base_a}
        if stepped:
            new = [_TK(a, base_a, "blink", force_out=Tangent.STEP), _TK(b, shut, "blink", force_in=Tangent.FLAT, force_out=Tangent.STEP),
                   _TK(d, base_d, "blink", force_in=Tangent.FLAT)]
        else:
            new = [_TK(a, base_a, "blink", force_out=Tangent.LINEAR),
                   _TK(b, shut, "blink", force_in=Tangent.LINEAR, force_out=Tangent.FLAT if hold else Tangent.LINEAR)]
            if hold:
                new.append(_TK(c, shut, "blink", force_in=Tangent.FLAT, force_out=Tangent.LINEAR))
            new.append(_TK(d, base_d, "blink", force_in=Tangent.LINEAR))
        result = _insert(keys, new, 2, shot)
        if result is not None:
            keys = result
            t = d + fps * float(rng.uniform(lo_s, hi_s)) / rate
        else:
            t += 3  # crowded here: blink a little later
    return keys


# --- curves -------------------------------------------------------------------------------------


def _draw(mix: tuple[tuple[str, float], ...], rng: np.random.Generator) -> Tangent:
    names = [Tangent(n) for n, _ in mix]
    p = np.array([w for _, w in mix], dtype=float)
    return names[int(rng.choice(len(names), p=p / p.sum()))]


_SELF_FLATTENING = (Tangent.AUTO, Tangent.PLATEAU)  # already flat at extremes and at the ends


def _tangents(frames: np.ndarray, values: np.ndarray, keys: list[_TK], defaults: list[Tangent], lo: float, hi: float,
              style: AnimatorStyle, rng: np.random.Generator) -> list[list[Tangent]]:
    """In and out tangent types of every key, by the house rules (later rules win).

    Keys start with their track's default. With a spline or clamped default an animator fixes
    what would overshoot: flat on most extremes, at the range's limits and at the shot's ends,
    clamped between keys of nearly equal value; auto and plateau keys are left alone there,
    since they already flatten. Whatever the default: a big change within ``fast_frames`` is a
    linear span, holds are flat, and blink keys keep the types they were made with.
    """
    n = len(frames)
    span = hi - lo
    types = [[d, d] for d in defaults]
    eps = 1e-9 * span
    fixes = [d not in _SELF_FLATTENING for d in defaults]
    for i in range(1, n - 1):  # extremes: mostly flat
        a, b, c = values[i - 1], values[i], values[i + 1]
        extreme = (b >= a - eps and b >= c - eps) or (b <= a + eps and b <= c + eps)
        if fixes[i] and extreme and rng.random() < style.flat_extreme_share:
            types[i] = [Tangent.FLAT, Tangent.FLAT]
    for i in range(n - 1):  # neighbours close in value: clamped (Maya flattens those)
        if abs(values[i + 1] - values[i]) <= CLAMPED_TOLERANCE:
            for j in (i, i + 1):
                if fixes[j] and Tangent.FLAT not in types[j]:
                    types[j] = [Tangent.CLAMPED, Tangent.CLAMPED]
    for i in range(n - 1):  # fast transitions: linear span
        if frames[i + 1] - frames[i] <= style.fast_frames and abs(values[i + 1] - values[i]) >= style.fast_share * span:
            types[i][1] = Tangent.LINEAR
            types[i + 1][0] = Tangent.LINEAR
    for i, k in enumerate(keys):
        if fixes[i] and (values[i] <= lo + eps or values[i] >= hi - eps or i in (0, n - 1)):
            types[i] = [t if t in (Tangent.LINEAR, Tangent.STEP) else Tangent.FLAT for t in types[i]]
        if k.hold_start:
            types[i][1] = Tangent.FLAT
        if k.hold_end:
            types[i][0] = Tangent.FLAT
        if k.force_in is not None:
            types[i][0] = k.force_in
        if k.force_out is not None:
            types[i][1] = k.force_out
    return types


def _build(frames: np.ndarray, values: np.ndarray, types: list[list[Tangent]], lo: float, hi: float) -> Curve:
    """The curve, with any span that would leave [lo, hi] made linear (if one side already is),
    else auto (Maya's auto never overshoots its neighbours), else flat."""
    keys = [Key(float(f), float(v), t[0], t[1], tan_locked=t[0] is t[1]) for f, v, t in zip(frames, values, types)]
    fine = np.linspace(frames[0], frames[-1], int(8 * (frames[-1] - frames[0])) + 1)
    tol = 1e-9 * (hi - lo)
    for attempt in range(4):
        curve = Curve(tuple(keys))
        sampled = curve.sample(fine)
        bad = (sampled < lo - tol) | (sampled > hi + tol)
        if not bad.any():
            return curve
        spans = np.clip(np.searchsorted(frames, fine[bad], side="right") - 1, 0, len(keys) - 2)
        for i in sorted(set(spans.tolist())):
            a, b = keys[i], keys[i + 1]
            if Tangent.LINEAR in (a.out_type, b.in_type) and attempt < 3:
                side_a = side_b = Tangent.LINEAR
            elif a.out_type is Tangent.AUTO and b.in_type is Tangent.AUTO or attempt >= 2:
                side_a = side_b = Tangent.FLAT
            else:
                side_a = side_b = Tangent.AUTO
            keys[i] = replace(a, out_type=side_a, tan_locked=a.in_type is side_a)
            keys[i + 1] = replace(b, in_type=side_b, tan_locked=side_b is b.out_type)
    return Curve(tuple(replace(k, in_type=Tangent.FLAT, out_type=Tangent.FLAT, tan_locked=True) for k in keys))


def _channel_curve(keys: list[_TK], channel: str, track_default: Tangent, shot: _Shot) -> Curve:
    lo, hi = CHANNELS[channel]
    frames = np.array([k.frame for k in keys], dtype=float)
    values = np.array([k.values[channel] for k in keys])
    types = _tangents(frames, values, keys, [track_default] * len(keys), lo, hi, shot.style, shot.rng)
    return _build(frames, values, types, lo, hi)


def _decimals(span: float) -> int:
    """Hand-set precision: a thousandth of the controller's range."""
    return int(max(0, 3 - math.floor(math.log10(span))))


def _controller_curve(controller: str, rig: RigMap, character: Character, tracks: dict[str, list[_TK]],
                      channel_curves: dict[str, Curve], defaults: dict[str, Tangent], shot: _Shot) -> Curve:
    spec = character.controller(controller)
    lo, hi = spec.min, spec.max
    rest = spec.default if spec.default is not None else 0.0
    feeds = [(ch, scale) for ch, scale in rig.feeds(controller) if ch in channel_curves]
    # Union of the feeding tracks' keys: at a shared frame the more important track's key counts,
    # and a key within two frames of another track's key goes (the more important one stays; the
    # shot's first and last frames always do).
    events: dict[int, tuple[int, str, _TK]] = {}
    for name in sorted({TRACK_OF[ch] for ch, _ in feeds}, key=lambda t: (-_TRACK_PRIORITY[t], t)):
        for k in tracks[name]:
            events.setdefault(k.frame, (_TRACK_PRIORITY[name], name, k))
    kept: list[int] = []
    for f in sorted(events):
        if kept and f - kept[-1] < 3 and events[f][1] != events[kept[-1]][1]:
            prev = kept[-1]
            if f == shot.end and prev != shot.start:
                kept[-1] = f
            elif prev != shot.start and events[f][0] > events[prev][0]:
                kept[-1] = f
            continue
        kept.append(f)
    frames = np.array(kept, dtype=float)
    values = np.full(len(frames), rest)
    for ch, scale in feeds:
        values = values + scale * channel_curves[ch].sample(frames)
    values = np.clip(np.round(values, _decimals(hi - lo)), lo, hi)
    metas = [events[f][2] for f in kept]
    tracks_of_keys = [events[f][1] for f in kept]
    # delete redundant keys: the middle of a run of equal values
    keep = [0] + [i for i in range(1, len(frames) - 1) if not (values[i] == values[i - 1] and values[i] == values[i + 1])] + [len(frames) - 1]
    keep = sorted(set(keep))
    frames, values = frames[keep], values[keep]
    metas = [metas[i] for i in keep]
    key_defaults = [defaults[tracks_of_keys[i]] for i in keep]
    types = _tangents(frames, values, metas, key_defaults, lo, hi, shot.style, shot.rng)
    return _build(frames, values, types, lo, hi)


# --- the animator -------------------------------------------------------------------------------


def animate(
    phones: Sequence[TimedPhone],
    emotion: Mapping[str, float],
    character: Character,
    fps: float,
    start_frame: int,
    n_frames: int,
    rng: np.random.Generator,
    style: AnimatorStyle | None = None,
) -> Clip:
    """Keys on ``character``'s rig for one shot of timed phones (seconds from the shot start).

    ``phones`` may also be ``(start_s, end_s, phone)`` tuples. ``emotion`` weights over
    ``EMOTIONS`` are normalised (missing ones are 0; all zero is neutral). The clip covers
    frames ``start_frame`` to ``start_frame + n_frames - 1``; its meta records the character,
    start frame and emotion weights (for the ``a2r.keys/1`` writer).
    """
    style = style or AnimatorStyle()
    if n_frames < 2:
        raise ValueError(f"a shot needs at least 2 frames, got {n_frames}")
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    rig = rig_map(character)
    rig.check(character)
    weights = _emotion_weights(emotion)
    start = int(start_frame)
    shot = _Shot(style, weights, float(fps), start, start + int(n_frames) - 1, rng)
    segs = _segments(_coerce(phones), shot.fps, shot.start, shot.end)

    defaults = {t: _draw(style.tangent_mix if t in _MOUTH_TRACKS else style.emotion_tangent_mix, rng) for t in TRACKS}
    for _ in segs:
        lead = int(rng.choice(style.lips_lead_frames))
        shot.lips_leads.append(lead)
        shot.jaw_leads.append(max(1, lead - int(rng.choice(style.jaw_lag_frames))))

    poses = _speech_poses(segs, shot)
    tracks: dict[str, list[_TK]] = {t: _speech_track(t, segs, poses, shot) for t in _MOUTH_TRACKS}
    beats = _beats(segs, shot)
    a = float(rng.uniform(-style.asymmetry, style.asymmetry))
    asym = {"L": 1.0 + a, "R": 1.0 - a}
    for t in ("corners", "brows", "lids", "face"):
        tracks[t] = _emotion_track(t, beats, shot, asym)
    tracks["brows"] = _brow_accents(tracks["brows"], segs, shot)
    tracks["lids"] = _blinks(tracks["lids"], segs, shot)

    never = set(NEVER_KEYED.get(character.character, ()))
    wanted = [c.name for c in character.controllers if c.name in set(rig.controllers()) and c.name not in never]
    needed = {ch for c in wanted for ch, _ in rig.feeds(c)}
    channel_curves = {ch: _channel_curve(tracks[TRACK_OF[ch]], ch, defaults[TRACK_OF[ch]], shot) for ch in CHANNELS if ch in needed}
    curves = {c: _controller_curve(c, rig, character, tracks, channel_curves, defaults, shot) for c in wanted}
    meta = {"character": character.character, "start_frame": str(start), "emotions": json.dumps({e: w for e, w in weights.items() if w > 0})}
    return Clip(fps=float(fps), curves=curves, meta=meta)


# --- statistics ---------------------------------------------------------------------------------


def _runs(mask: np.ndarray) -> int:
    """Number of runs of True."""
    m = np.asarray(mask, dtype=np.int8)
    return int(np.count_nonzero(np.diff(np.concatenate([[0], m])) == 1))


def stats(clip: Clip, phones: Sequence[TimedPhone], character: Character, fps: float) -> dict:
    """The figures the show prints and the tests assert, measured on the clip's curves.

    The shot starts at the clip's first key (phone time 0). Keys:

    - ``keys_per_second``: per keyed controller; ``speech_keys_per_second``: the same for the
      controllers the jaw, lips and tongue drive; ``every_frame_keyed``: controllers with a key on
      every frame (an animator never does that);
    - ``bilabials``, ``bilabial_closed_share``: P/B/M phones, and the share with the lips closed
      (lips-close controller at its max) on at least one whole frame inside the phone (the
      nearest frame for a phone shorter than a frame); ``bilabial_jaw_max``: the largest
      jaw-open (channel units) at those closed frames;
    - ``lead_frames`` (``_jaw``, ``_lips``): mean frames by which mouth shape keys come before
      vowel onsets: on the jaw-open and lip-shape controllers, the shape keys are the curve's
      extremes (a hold counts once), and each vowel takes the one nearest its onset, from 5
      frames before to 2 after it. Vowels right after a bilabial are left out (the closure pins
      their key); ``lead_frames_all`` includes them; ``mean_lead_frames`` is ``lead_frames``
      under the show's name. NaN where the shot has no vowel to measure;
    - ``blinks``, ``blinks_per_minute``: runs of frames with both upper lids over 0.8 closed;
    - ``emotion``: per-frame means in channel units: ``smile`` (net corner raise: smile minus
      frown), ``frown``, ``brow_raise``, ``brow_inner``, ``brow_furrow``, ``lid_openness``
      (minus the upper-lid close), ``jaw_open`` and ``jaw_open_p95``;
    - ``tangent_types``: count of each tangent type over both sides of all keys;
    - ``holds``: consecutive jaw keys at least 3 frames apart within 10% of each other while open.
    """
    rig = rig_map(character)
    phones = _coerce(phones)
    first, last = clip.frame_range
    start, end = int(round(first)), int(round(last))
    frames = np.arange(start, end + 1, dtype=float)
    seconds = len(frames) / fps
    keyed = {name: c for name, c in clip.curves.items() if c.keys}
    keys_ps = {name: len(c.keys) / seconds for name, c in keyed.items()}
    speech_ctrls = sorted({t.controller for ch in JAW_CHANNELS + LIP_CHANNELS + TONGUE_CHANNELS for t in rig.channels.get(ch, ())} & set(keyed))

    def read(channel: str) -> np.ndarray:
        out = rig.readout(channel, clip, character, frames)
        return out if out is not None else np.zeros(len(frames))

    # bilabials
    close_target = rig.primary("lips_close")
    close_curve = keyed.get(close_target.controller) if close_target else None
    close_max = character.controller(close_target.controller).max if close_target else 1.0
    jaw = read("jaw_open")
    closed_phones, jaw_at_closure, n_bilabial = 0, 0.0, 0
    for p in phones:
        base, _ = parse_phone(p.phone)
        if base not in BILABIALS:
            continue
        on, off = start + p.start * fps, start + p.end * fps
        if off < start or on > end:
            continue
        n_bilabial += 1
        lo, hi = math.ceil(on - 1e-9), math.floor(off + 1e-9)
        inside = np.arange(lo, hi + 1) if lo <= hi else np.array([round(0.5 * (on + off))])
        inside = inside[(inside >= start) & (inside <= end)].astype(float)
        if close_curve is None or not len(inside):
            continue
        at = close_curve.sample(inside)
        shut = at >= close_max - 1e-6 * (close_max - character.controller(close_target.controller).min)
        if shut.any():
            closed_phones += 1
            jaw_at_closure = max(jaw_at_closure, float(jaw[(inside[shut] - start).astype(int)].max()))

    # anticipation: on each jaw and lip controller, the shape keys are its extremes (a run of
    # nearly equal keys, a hold, counts as one at its first key); each vowel's lead is how far
    # before its onset the nearest shape key lies (from 5 frames before to 2 after the onset)
    def shape_keys(name: str) -> np.ndarray:
        spec = character.controller(name)
        kt, kv = keyed[name].times, keyed[name].values
        tol = 0.02 * (spec.max - spec.min)
        firsts = [0] + [i for i in range(1, len(kv)) if abs(kv[i] - kv[i - 1]) > tol]
        t, v = kt[firsts], kv[firsts]
        extreme = [i for i in range(1, len(v) - 1) if (v[i] - v[i - 1]) * (v[i + 1] - v[i]) < 0]
        return t[extreme]

    groups = {"jaw": ("jaw_open",), "lips": ("lips_close", "lips_pucker", "lips_funnel")}
    shapes = {
        g: [shape_keys(n) for n in sorted({rig.channels[ch][0].controller for ch in chs if ch in rig.channels} & set(keyed))]
        for g, chs in groups.items()
    }
    leads: dict[str, list[float]] = {"jaw": [], "lips": [], "pinned": []}
    previous = "SIL"
    for p in sorted(phones, key=lambda p: p.start):
        base, _ = parse_phone(p.phone)
        after_closure, previous = previous in BILABIALS, base
        if base not in VOWELS:
            continue
        onset = start + p.start * fps
        if not start + 5 <= onset <= end - 2:
            continue
        for group, per_controller in shapes.items():
            for times in per_controller:
                near = times[(times >= onset - 5) & (times <= onset + 2)]
                if len(near):
                    leads["pinned" if after_closure else group].append(float(onset - near[np.argmin(np.abs(near - onset))]))
    free = leads["jaw"] + leads["lips"]
    all_leads = free + leads["pinned"]

    # blinks
    lid_l, lid_r = read("lid_close_L"), read("lid_close_R")
    blinks = _runs((lid_l >= 0.8) & (lid_r >= 0.8))

    # holds on the jaw
    holds = 0
    jaw_target = rig.primary("jaw_open")
    if jaw_target and jaw_target.controller in keyed:
        spec = character.controller(jaw_target.controller)
        kt, kv = keyed[jaw_target.controller].times, keyed[jaw_target.controller].values
        for i in range(len(kt) - 1):
            if kt[i + 1] - kt[i] >= 3 and kv[i] > spec.min + 0.15 * (spec.max - spec.min) and abs(kv[i + 1] - kv[i]) <= 0.1 * abs(kv[i] - spec.min):
                holds += 1

    tangents = Counter(t.value for c in keyed.values() for k in c.keys for t in (k.in_type, k.out_type))
    smile = 0.5 * (read("smile_L") + read("smile_R")) - 0.5 * (read("frown_L") + read("frown_R"))
    emotion = {
        "smile": float(smile.mean()),
        "frown": float((0.5 * (read("frown_L") + read("frown_R"))).mean()),
        "brow_raise": float((0.5 * (read("brow_raise_L") + read("brow_raise_R"))).mean()),
        "brow_inner": float((0.5 * (read("brow_inner_L") + read("brow_inner_R"))).mean()),
        "brow_furrow": float(read("brow_furrow").mean()),
        "lid_openness": float(-(0.5 * (lid_l + lid_r)).mean()),
        "jaw_open": float(jaw.mean()),
        "jaw_open_p95": float(np.percentile(jaw, 95)),
    }
    speech_rates = [keys_ps[c] for c in speech_ctrls]

    def mean(values: list[float]) -> float:
        return float(np.mean(values)) if values else math.nan

    return {
        "frames": len(frames),
        "seconds": seconds,
        "keyed_controllers": len(keyed),
        "keys_per_second": keys_ps,
        "speech_keys_per_second": {
            "min": min(speech_rates, default=0.0),
            "mean": float(np.mean(speech_rates)) if speech_rates else 0.0,
            "max": max(speech_rates, default=0.0),
        },
        "every_frame_keyed": sorted(n for n, c in keyed.items() if len(c.keys) >= len(frames)),
        "bilabials": n_bilabial,
        "bilabial_closed_share": closed_phones / n_bilabial if n_bilabial else 1.0,
        "bilabial_jaw_max": jaw_at_closure,
        "lead_frames": mean(free),
        "mean_lead_frames": mean(free),
        "lead_frames_all": mean(all_leads),
        "lead_frames_jaw": mean(leads["jaw"]),
        "lead_frames_lips": mean(leads["lips"]),
        "blinks": blinks,
        "blinks_per_minute": 60.0 * blinks / seconds,
        "holds": holds,
        "emotion": emotion,
        "tangent_types": dict(sorted(tangents.items())),
    }
