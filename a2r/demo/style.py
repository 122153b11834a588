"""The demo animator's house style: its knobs (``AnimatorStyle``), the emotion tables and the tracks.

Emotion weights over ``EMOTIONS`` blend the tables linearly: face poses (``EMOTION_POSES``), jaw
amplitude and articulation, mouth offsets while talking and at rest, blink rate and what a brow
accent does. ``TRACKS`` groups the rig-independent channels (``a2r.demo.rigs.CHANNELS``) into the
tracks the animator keys, each on its own timing; every channel belongs to exactly one track.
"""

from __future__ import annotations

from dataclasses import dataclass

from a2r.demo.rigs import CHANNELS

__all__ = [
    "ARTICULATION",
    "AnimatorStyle",
    "BLINK_RATE",
    "BREATH_POSE",
    "BROW_ACCENTS",
    "CLOSED_POSE",
    "EMOTIONS",
    "EMOTION_POSES",
    "JAW_AMPLITUDE",
    "JAW_CHANNELS",
    "LIP_CHANNELS",
    "MOUTH_TRACKS",
    "REST_OFFSETS",
    "REST_POSE",
    "SIDED",
    "SPEECH_OFFSETS",
    "TONGUE_CHANNELS",
    "TRACKS",
    "TRACK_OF",
    "TRACK_PRIORITY",
]

EMOTIONS = ("neutral", "happy", "sad", "angry", "surprised", "fearful")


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
    pause_s: float = 0.2
    """A silence at least this long is a pause: the mouth settles into a pose and holds it."""
    pause_settle_frames: tuple[int, int] = (2, 3)
    """The mouth reaches its pause pose this many frames (inclusive range) after the sound stops."""
    pause_anticipation_frames: tuple[int, int] = (2, 3)
    """The held pose is let go this many frames (inclusive range) before the next phrase's first key."""
    pause_closed_share: float = 0.0
    """Share of pauses held with the lips together (``CLOSED_POSE``) rather than at rest: a house
    style sets it to 0 or 1, since a net cannot hear which of the two a pause would get."""
    pause_breath_s: float = 0.45
    pause_breath_share: float = 0.15
    """Share of pauses of at least ``pause_breath_s`` whose hold ends a little open (``BREATH_POSE``)."""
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
    "sad": {
        "frown": 0.55,
        "brow_inner": 0.7,
        "brow_raise": -0.25,
        "brow_furrow": 0.15,
        "lid_close": 0.35,
        "pupil_size": 0.2,
    },
    "angry": {
        "frown": 0.35,
        "brow_furrow": 0.85,
        "brow_raise": -0.35,
        "brow_inner": -0.3,
        "lid_lower": 0.35,
        "lid_close": 0.12,
        "nose_sneer": 0.4,
        "pupil_size": -0.3,
    },
    "surprised": {"brow_raise": 0.85, "brow_inner": 0.35, "lid_close": -0.25, "pupil_size": -0.2},
    "fearful": {
        "brow_inner": 0.85,
        "brow_raise": 0.4,
        "brow_furrow": 0.3,
        "lid_close": -0.2,
        "lid_lower": 0.2,
        "frown": 0.25,
        "pupil_size": -0.45,
    },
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
CLOSED_POSE = {"lips_close": 1.0, "jaw_open": 0.0}  # a pause held with the lips pressed together
BREATH_POSE = {"jaw_open": 0.04, "lips_close": -0.12}  # added to a pause's pose: the lips part a little


# --- tracks -------------------------------------------------------------------------------------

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
TRACK_PRIORITY = {"jaw": 3, "lips": 3, "tongue": 3, "lids": 2, "brows": 2, "corners": 1, "face": 1}
MOUTH_TRACKS = ("jaw", "lips", "tongue")
SIDED = ("smile", "frown", "brow_raise", "brow_inner", "lid_close", "lid_lower", "cheek", "nose_sneer")

assert set(TRACK_OF) == set(CHANNELS), "every channel belongs to exactly one track"
