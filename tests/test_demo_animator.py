"""The demo show's procedural animator keys like an animator: the statistics its shots must have."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from a2r.curves import Clip, Tangent
from a2r.demo.animator import (
    BILABIALS,
    NEVER_KEYED,
    TONGUE_PHONES,
    VOWELS,
    AnimatorStyle,
    TimedPhone,
    animate,
    parse_phone,
    stats,
)
from a2r.demo.rigs import CHANNELS, RIG_MAPS, RIGS, rig_map
from a2r.rig import Character, load_character

REGISTRY = Path(__file__).resolve().parents[1] / "registry"
CHARACTERS = ("mira", "bolt")

CONSONANTS = [
    "P",
    "B",
    "M",
    "F",
    "V",
    "TH",
    "DH",
    "T",
    "D",
    "N",
    "L",
    "S",
    "Z",
    "SH",
    "CH",
    "JH",
    "K",
    "G",
    "NG",
    "HH",
    "W",
    "R",
    "Y",
]
VOWEL_LIST = sorted(VOWELS)


@pytest.fixture(scope="module", params=CHARACTERS)
def character(request) -> Character:
    return load_character(REGISTRY / f"{request.param}.yaml")


def _line(spec: list[tuple[str, float]], start: float = 0.0) -> list[TimedPhone]:
    """Phones back to back from ``start`` seconds; durations in milliseconds."""
    out, t = [], start
    for phone, ms in spec:
        out.append(TimedPhone(round(t, 6), round(t + ms / 1000.0, 6), phone))
        t += ms / 1000.0
    return out


# "SIL M AA1 M AH0 P IY1 T ER0 SIL" ("mama, Peter"), realistic durations
MAMA_PETER = _line(
    [
        ("SIL", 300),
        ("M", 80),
        ("AA1", 180),
        ("M", 70),
        ("AH0", 70),
        ("P", 90),
        ("IY1", 200),
        ("T", 70),
        ("ER0", 140),
        ("SIL", 400),
    ]
)


def random_phones(rng: np.random.Generator, seconds: float, rate: float = 1.0) -> list[TimedPhone]:
    """A random stream of phrases: words of (C)(C)V(C) syllables, pauses between phrases."""
    out: list[TimedPhone] = []
    t = float(rng.uniform(0.2, 0.5))
    out.append(TimedPhone(0.0, t, "SIL"))
    while t < seconds - 0.8:
        for _ in range(int(rng.integers(3, 8))):
            for syllable in range(int(rng.integers(1, 4))):
                stress = 1 if syllable == 0 and rng.random() < 0.7 else int(rng.choice([0, 0, 2]))
                for _ in range(int(rng.choice([0, 1, 1, 1, 2]))):
                    d = rng.uniform(0.045, 0.11) / rate
                    out.append(TimedPhone(t, t + d, str(rng.choice(CONSONANTS))))
                    t += d
                d = rng.uniform(0.08, 0.2 if stress == 1 else 0.12) / rate
                out.append(TimedPhone(t, t + d, f"{rng.choice(VOWEL_LIST)}{stress}"))
                t += d
                if rng.random() < 0.4:
                    d = rng.uniform(0.045, 0.11) / rate
                    out.append(TimedPhone(t, t + d, str(rng.choice(CONSONANTS))))
                    t += d
            if t > seconds - 0.8:
                break
        pause = float(rng.uniform(0.2, 0.7))
        if t < seconds:
            out.append(TimedPhone(t, min(t + pause, seconds), "SIL"))
        t += pause
    return out


def _shot(
    character: Character,
    phones,
    emotion=None,
    seed: int = 0,
    start_frame: int = 1001,
    seconds: float | None = None,
    style: AnimatorStyle | None = None,
) -> tuple[Clip, int]:
    fps = character.fps
    n = int(math.ceil((seconds if seconds is not None else max(p.end for p in phones)) * fps)) + 1
    clip = animate(
        phones, emotion or {"neutral": 1.0}, character, fps, start_frame, n, np.random.default_rng(seed), style
    )
    return clip, n


def _frame(character: Character, start_frame: int, t: float) -> float:
    return start_frame + t * character.fps


def _read(character: Character, clip: Clip, channel: str, frames) -> np.ndarray:
    return rig_map(character).readout(channel, clip, character, frames)


def _stream_shots(character: Character, count: int = 4, seconds: float = 8.0, emotions=None):
    for seed in range(count):
        phones = random_phones(np.random.default_rng(100 + seed), seconds)
        clip, _ = _shot(
            character, phones, emotions[seed % len(emotions)] if emotions else None, seed=seed, seconds=seconds
        )
        yield phones, clip


# --- rig maps -----------------------------------------------------------------------------------


def test_rig_maps_cover_every_face_controller(character: Character) -> None:
    rig = rig_map(character)
    rig.check(character)
    face = {n for region in character.regions for n in character.region_controllers(region)}
    never = set(NEVER_KEYED[character.character])
    assert never, "a few controllers are never keyed, to exercise the pipeline's drop"
    assert never <= face, "NEVER_KEYED names region controllers, not unused ones"
    assert set(rig.controllers()) <= face, "the maps drive face controllers only"
    assert face - never <= set(rig.controllers()), "every other face controller is driven by some channel"
    assert set(rig.channels) <= set(CHANNELS)


def test_rig_maps_scale_channels_into_the_rigs_units() -> None:
    mira, bolt = (load_character(REGISTRY / f"{n}.yaml") for n in CHARACTERS)
    assert set(RIG_MAPS) == set(CHARACTERS)
    assert rig_map(mira).primary("jaw_open").scale == 1.0 and mira.controller("jaw_ctl.open").max == 1.0
    assert rig_map(bolt).primary("jaw_open").scale == 10.0 and bolt.controller("ctrl_jaw.open").max == 10.0
    assert rig_map(bolt).primary("lips_close").controller == "ctrl_lipBand.close"
    # as a mapping, a rig map gives each channel's primary target (the show reads it that way)
    assert RIGS["bolt"]["jaw_open"].controller == "ctrl_jaw.open" and "jaw_forward" not in RIGS["bolt"]
    assert len(rig_map(mira)["lips_wide"].controller) and len(rig_map(mira).channels["lips_wide"]) == 2
    with pytest.raises(KeyError, match="no demo rig map"):
        rig_map("nobody")


# --- the API ------------------------------------------------------------------------------------


def test_clip_covers_the_shot_on_the_rigs_controllers(character: Character) -> None:
    clip, n = _shot(character, MAMA_PETER, start_frame=1001)
    assert isinstance(clip, Clip) and clip.fps == character.fps
    known = {c.name for c in character.controllers}
    assert set(clip.curves) <= known
    for name, curve in clip.curves.items():
        assert curve.keys, name
        assert curve.keys[0].time == 1001 and curve.keys[-1].time == 1001 + n - 1, name
        assert all(float(k.time).is_integer() for k in curve.keys), f"{name}: keys land on whole frames"
    assert clip.frame_range == (1001, 1001 + n - 1)
    assert clip.meta["character"] == character.character and clip.meta["start_frame"] == "1001"


def test_never_keyed_controllers_carry_no_curve(character: Character) -> None:
    for _, clip in _stream_shots(character, count=2, seconds=5.0):
        for name in NEVER_KEYED[character.character]:
            assert name not in clip.curves or not clip.curves[name].keys


def test_values_stay_inside_the_registry_ranges_everywhere(character: Character) -> None:
    emotions = [{"angry": 1.0}, {"surprised": 1.0}, {"happy": 0.5, "fearful": 0.5}]
    for _, clip in _stream_shots(character, count=3, seconds=6.0, emotions=emotions):
        for name, curve in clip.curves.items():
            spec = character.controller(name)
            fine = np.arange(curve.keys[0].time, curve.keys[-1].time + 1e-9, 0.1)
            values = curve.sample(fine)
            assert values.min() >= spec.min - 1e-9 and values.max() <= spec.max + 1e-9, (
                name,
                values.min(),
                values.max(),
            )
    # the strongest emotions push the rig hard: still inside
    clip, _ = _shot(
        character,
        random_phones(np.random.default_rng(7), 6.0),
        {"angry": 1.0},
        seconds=6.0,
        style=AnimatorStyle(jaw_amplitude=1.6, brow_accent_strength=0.8),
    )
    for name, curve in clip.curves.items():
        spec = character.controller(name)
        values = curve.sample(np.arange(curve.keys[0].time, curve.keys[-1].time + 1e-9, 0.1))
        assert values.min() >= spec.min - 1e-9 and values.max() <= spec.max + 1e-9, name


def test_same_seed_same_clip_other_seed_other_clip(character: Character) -> None:
    phones = random_phones(np.random.default_rng(3), 5.0)
    a, _ = _shot(character, phones, {"happy": 0.6, "surprised": 0.4}, seed=11, seconds=5.0)
    b, _ = _shot(character, phones, {"happy": 0.6, "surprised": 0.4}, seed=11, seconds=5.0)
    c, _ = _shot(character, phones, {"happy": 0.6, "surprised": 0.4}, seed=12, seconds=5.0)
    assert a == b
    assert a != c


def test_phones_as_tuples_and_bad_input() -> None:
    mira = load_character(REGISTRY / "mira.yaml")
    tuples = [(p.start, p.end, p.phone) for p in MAMA_PETER]
    a, n = _shot(mira, MAMA_PETER, seed=1)
    assert animate(tuples, {"neutral": 1.0}, mira, 24, 1001, n, np.random.default_rng(1)) == a
    with pytest.raises(ValueError, match="unknown emotion"):
        animate(tuples, {"bored": 1.0}, mira, 24, 0, 48, np.random.default_rng(0))
    with pytest.raises(ValueError, match="not an ARPAbet phone"):
        animate([(0.0, 0.1, "XYZ")], {"neutral": 1.0}, mira, 24, 0, 48, np.random.default_rng(0))
    with pytest.raises(ValueError, match="at least 2 frames"):
        animate(tuples, {"neutral": 1.0}, mira, 24, 0, 1, np.random.default_rng(0))
    assert parse_phone("aa1") == ("AA", 1) and parse_phone("IY") == ("IY", 2) and parse_phone("sil") == ("SIL", None)
    assert parse_phone("EM") == ("M", None) and parse_phone("AX0") == ("AH", 0)


def test_the_animator_has_a_mouth_shape_for_every_arpabet_phone() -> None:
    from a2r.demo.phonetics import VISEMES
    from a2r.phones import ARPABET

    assert set(VISEMES) == ARPABET and len(ARPABET) == 39


def test_a_silent_or_tiny_shot_still_keys_the_range(character: Character) -> None:
    for phones, n in (([], 48), ([], 2), ([TimedPhone(0.0, 0.1, "M"), TimedPhone(0.1, 0.3, "AA1")], 8)):
        clip = animate(phones, {"sad": 1.0}, character, character.fps, 0, n, np.random.default_rng(0))
        for curve in clip.curves.values():
            assert curve.keys[0].time == 0 and curve.keys[-1].time == n - 1


# --- lip sync -----------------------------------------------------------------------------------


def _closed_frames(character: Character, clip: Clip, phone: TimedPhone, start_frame: int) -> np.ndarray:
    """Whole frames inside the phone where the lips-close controller is at its max."""
    target = rig_map(character).primary("lips_close")
    spec = character.controller(target.controller)
    on, off = _frame(character, start_frame, phone.start), _frame(character, start_frame, phone.end)
    frames = np.arange(math.ceil(on), math.floor(off) + 1, dtype=float)
    values = clip.curves[target.controller].sample(frames)
    return frames[values >= spec.max - 1e-9]


def test_lips_close_fully_during_every_bilabial(character: Character) -> None:
    clip, _ = _shot(character, MAMA_PETER, {"happy": 1.0}, start_frame=1001)
    bilabials = [p for p in MAMA_PETER if parse_phone(p.phone)[0] in BILABIALS]
    assert len(bilabials) == 3
    for phone in bilabials:
        closed = _closed_frames(character, clip, phone, 1001)
        assert len(closed), f"lips not closed during {phone}"
        assert _read(character, clip, "jaw_open", closed).min() <= 0.06, "the jaw is nearly shut on a closure"
    assert stats(clip, MAMA_PETER, character, character.fps)["bilabial_closed_share"] == 1.0


def test_short_and_fast_bilabials_close_too(character: Character) -> None:
    for seed, emotion in enumerate(({"neutral": 1.0}, {"angry": 1.0}, {"surprised": 0.5, "sad": 0.5})):
        phones = random_phones(np.random.default_rng(40 + seed), 8.0, rate=1.3)  # fast speech
        clip, _ = _shot(character, phones, emotion, seed=seed, seconds=8.0)
        bilabials = [p for p in phones if parse_phone(p.phone)[0] in BILABIALS]
        assert bilabials
        for phone in bilabials:
            assert len(_closed_frames(character, clip, phone, 1001)), phone
        assert stats(clip, phones, character, character.fps)["bilabial_closed_share"] == 1.0


def test_lips_part_between_two_closures(character: Character) -> None:
    clip, _ = _shot(character, MAMA_PETER)
    m, ah, p = MAMA_PETER[3:6]  # M AH0 P
    target = rig_map(character).primary("lips_close")
    spec = character.controller(target.controller)
    between = np.arange(
        math.floor(_frame(character, 1001, m.start)), math.ceil(_frame(character, 1001, p.end)) + 1, dtype=float
    )
    assert clip.curves[target.controller].sample(between).min() < spec.max * 0.5


def test_keys_are_sparse_like_an_animators(character: Character) -> None:
    rig = rig_map(character)
    jaw = rig.primary("jaw_open").controller
    lip_shapes = {rig.primary(ch).controller for ch in ("lips_pucker", "lips_funnel")}
    for phones, clip in _stream_shots(character, count=4, seconds=8.0):
        s = stats(clip, phones, character, character.fps)
        assert not s["every_frame_keyed"]
        assert 2.0 <= s["keys_per_second"][jaw] <= 12.0
        for name in lip_shapes:
            assert 2.0 <= s["keys_per_second"][name] <= 12.0, name
        assert all(rate <= 12.0 for rate in s["keys_per_second"].values()), s["keys_per_second"]
        assert 2.0 <= s["speech_keys_per_second"]["mean"] <= 12.0
        gaps = np.diff(clip.curves[jaw].times)
        assert 2.0 <= gaps.mean() <= 8.0 and np.median(gaps) >= 2, "jaw keys every 2-6 frames or so"
        assert gaps.min() >= 1


def test_short_phones_merge_into_their_neighbours(character: Character) -> None:
    # the same six vowels, with consonants of under a frame (merged) or of 110 ms (keyed)
    def jaw_keys_in_speech(consonant_ms: float) -> int:
        spec = []
        for vowel in ("AA1", "IY0", "AE1", "OW2", "AH0", "EH1"):
            spec += [(vowel, 150), ("T", consonant_ms), ("S", consonant_ms)]
        phones = _line([("SIL", 400), *spec, ("SIL", 600)])
        clip, _ = _shot(character, phones)
        jaw = clip.curves[rig_map(character).primary("jaw_open").controller]
        first, last = _frame(character, 1001, phones[1].start) - 4, _frame(character, 1001, phones[-2].end)
        return sum(1 for k in jaw.keys if first <= k.time <= last)

    merged = jaw_keys_in_speech(0.9 / character.fps * 1000)
    assert merged <= 6 + 1, "a key per vowel, none for the short consonants"
    assert jaw_keys_in_speech(110) >= merged + 4, "consonants long enough get keys of their own"


def test_mouth_shapes_lead_the_sound(character: Character) -> None:
    rows = [
        stats(clip, phones, character, character.fps) for phones, clip in _stream_shots(character, count=6, seconds=8.0)
    ]
    lead = np.mean([r["lead_frames"] for r in rows])
    jaw, lips = np.mean([r["lead_frames_jaw"] for r in rows]), np.mean([r["lead_frames_lips"] for r in rows])
    assert 1.0 <= lead <= 3.0, lead
    assert 0.5 <= jaw <= 3.0 and 1.0 <= lips <= 3.0, (jaw, lips)
    assert jaw < lips, "the jaw trails the lips"


def test_jaw_and_lips_are_keyed_on_their_own_timing(character: Character) -> None:
    rig = rig_map(character)
    phones = random_phones(np.random.default_rng(5), 8.0)
    clip, _ = _shot(character, phones, seconds=8.0)
    jaw = set(clip.curves[rig.primary("jaw_open").controller].times.tolist())
    lips: set[float] = set()
    for channel in ("lips_close", "lips_pucker", "lips_funnel", "lip_upper_raise", "lip_lower_down"):
        lips |= set(clip.curves[rig.primary(channel).controller].times.tolist())
    assert len(jaw ^ lips) > 0.3 * len(jaw | lips)
    # the jaw is the smoother: keys at least 2 frames apart (3 but around closures), where the
    # lips snap open from a closure in one
    jaw_gaps = np.diff(sorted(jaw))[:-1]  # the shot's last key may follow a closure closely
    assert jaw_gaps.min() >= 2 and np.median(jaw_gaps) >= 3
    assert np.diff(sorted(lips)).min() == 1


def test_long_vowels_hold_then_release(character: Character) -> None:
    phones = _line([("SIL", 300), ("HH", 70), ("AA1", 520), ("L", 80), ("OW1", 160), ("SIL", 500)])
    clip, _ = _shot(character, phones)
    jaw = clip.curves[rig_map(character).primary("jaw_open").controller]
    aa = phones[2]
    on, off = _frame(character, 1001, aa.start), _frame(character, 1001, aa.end)
    inside = [k for k in jaw.keys if on - 4 <= k.time <= off]
    pairs = [
        (a, b)
        for a, b in zip(inside[:-1], inside[1:])
        if b.time - a.time >= 3 and abs(b.value - a.value) <= 0.1 * a.value and a.value > 0
    ]
    assert pairs, [(k.time, k.value) for k in inside]
    a, b = pairs[0]
    assert a.out_type in (Tangent.FLAT, Tangent.CLAMPED) and b.in_type in (Tangent.FLAT, Tangent.CLAMPED), (
        "holds are flat"
    )
    assert stats(clip, phones, character, character.fps)["holds"] >= 1


def _two_phrases(pause_s: float) -> tuple[list[TimedPhone], float, float]:
    """ "mama, Peter" (pause) "mama, Peter", and when the pause starts and ends (seconds)."""
    first = MAMA_PETER[:-1]
    end = first[-1].end
    second = [
        TimedPhone(p.start - first[1].start + end + pause_s, p.end - first[1].start + end + pause_s, p.phone)
        for p in MAMA_PETER[1:]
    ]
    return [*first, TimedPhone(end, end + pause_s, "SIL"), *second], end, end + pause_s


def test_the_mouth_settles_into_a_pause_and_holds_it(character: Character) -> None:
    phones, on, off = _two_phrases(1.0)
    mouth = ("jaw_open", "lips_close", "lips_pucker", "lips_wide", "tongue_tip_up")
    for seed in range(12):
        share = float(seed % 2)  # a house style holds every pause at rest, or every pause closed
        clip, _ = _shot(
            character, phones, seed=seed, style=AnimatorStyle(pause_breath_share=0.0, pause_closed_share=share)
        )
        # settled 2-3 frames after the sound stops, held until the next phrase's lead and anticipation
        frames = np.arange(math.floor(_frame(character, 1001, on)) + 4, math.ceil(_frame(character, 1001, off)) - 6)
        for channel in mouth:
            values = _read(character, clip, channel, frames)
            assert np.ptp(values) < 1e-6, (seed, channel, values)
        lips = float(_read(character, clip, "lips_close", frames[:1])[0])
        assert lips == pytest.approx(1.0, abs=0.02) or lips < 0.3, lips  # lips together, or at rest
        assert (lips > 0.5) == bool(share)
        jaw = clip.curves[rig_map(character).primary("jaw_open").controller]
        # the pause is one span between a key and its hold: same value, flat tangents
        [(settle, hold)] = [
            (a, b) for a, b in zip(jaw.keys, jaw.keys[1:]) if a.time <= frames[0] < frames[-1] <= b.time
        ]
        assert settle.value == hold.value and settle.out_type is Tangent.FLAT and hold.in_type is Tangent.FLAT


def test_a_breath_opens_a_held_pause_only_a_little(character: Character) -> None:
    phones, on, off = _two_phrases(1.0)
    frames = np.arange(math.floor(_frame(character, 1001, on)) + 4, math.ceil(_frame(character, 1001, off)) - 6)
    for seed in range(4):
        clip, _ = _shot(character, phones, seed=seed, style=AnimatorStyle(pause_breath_share=1.0))
        jaw = _read(character, clip, "jaw_open", frames)
        lips = _read(character, clip, "lips_close", frames)
        assert 0.0 < jaw[-1] - jaw[0] <= 0.05 and 0.0 < lips[0] - lips[-1] <= 0.15
        assert np.all(np.diff(jaw) >= -1e-9)  # it opens, slowly, without a bounce


def test_visemes_shape_the_mouth(character: Character) -> None:
    phones = _line(
        [("SIL", 300), ("UW1", 250), ("SIL", 300), ("IY1", 250), ("SIL", 300), ("F", 150), ("AA1", 250), ("SIL", 400)]
    )
    clip, _ = _shot(character, phones)

    def during(channel: str, index: int) -> np.ndarray:
        """The channel over the phone, shifted by the anticipation (shapes lead the sound)."""
        p = phones[index]
        frames = np.arange(
            math.floor(_frame(character, 1001, p.start)) - 3, math.ceil(_frame(character, 1001, p.end)) - 1, dtype=float
        )
        return _read(character, clip, channel, frames)

    assert during("lips_pucker", 1).max() > 0.5 > during("lips_pucker", 3).max()  # UW rounded, IY not
    assert during("jaw_open", 6).max() > 2 * during("jaw_open", 1).max()  # AA open, UW nearly closed
    assert during("lip_lower_down", 5).min() < -0.3  # F: lower lip up to the teeth


def test_tongue_tip_on_alveolars_and_rest_elsewhere(character: Character) -> None:
    phones = _line(
        [
            ("SIL", 300),
            ("AA1", 200),
            ("L", 110),
            ("AA1", 300),
            ("N", 120),
            ("IY1", 250),
            ("SIL", 400),
            ("OW1", 300),
            ("SIL", 500),
        ]
    )
    clip, _ = _shot(character, phones)
    frames = np.arange(1001, 1001 + int(phones[-1].end * character.fps), dtype=float)
    tip = _read(character, clip, "tongue_tip_up", frames)
    for index in (2, 4):  # L, N
        p = phones[index]
        window = (frames >= _frame(character, 1001, p.start) - 3) & (frames <= _frame(character, 1001, p.end))
        assert tip[window].max() >= 0.7, phones[index]
    ow = phones[7]
    rest = (frames >= _frame(character, 1001, ow.start)) & (frames <= _frame(character, 1001, ow.end))
    assert np.abs(tip[rest]).max() <= 0.15
    assert TONGUE_PHONES == {"T", "D", "N", "L", "TH", "DH"}


def test_mixed_tangent_types_like_an_animator(character: Character) -> None:
    totals: dict[str, int] = {}
    for phones, clip in _stream_shots(character, count=3, seconds=8.0):
        for kind, count in stats(clip, phones, character, character.fps)["tangent_types"].items():
            totals[kind] = totals.get(kind, 0) + count
    assert {"flat", "linear"} <= set(totals) and ({"spline", "auto"} & set(totals))
    assert len(totals) >= 4, totals
    assert totals["flat"] < 0.8 * sum(totals.values()), "not everything flat"


# --- emotion, blinks, brows ---------------------------------------------------------------------


def test_emotion_layers_differ_measurably(character: Character) -> None:
    phones = random_phones(np.random.default_rng(21), 8.0)

    def measure(emotion: dict[str, float]) -> dict[str, float]:
        rows = [
            stats(_shot(character, phones, emotion, seed=s, seconds=8.0)[0], phones, character, character.fps)[
                "emotion"
            ]
            for s in range(2)
        ]
        return {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}

    e = {name: measure({name: 1.0}) for name in ("neutral", "happy", "sad", "angry", "surprised", "fearful")}
    assert e["happy"]["smile"] > e["neutral"]["smile"] + 0.2 > e["sad"]["smile"] + 0.4
    assert e["angry"]["brow_furrow"] > e["neutral"]["brow_furrow"] + 0.3
    assert e["surprised"]["lid_openness"] > e["sad"]["lid_openness"] + 0.2
    assert e["surprised"]["brow_raise"] > e["neutral"]["brow_raise"] + 0.3
    assert e["sad"]["brow_inner"] > e["neutral"]["brow_inner"] + 0.3
    assert e["angry"]["jaw_open_p95"] > e["neutral"]["jaw_open_p95"] > e["sad"]["jaw_open_p95"]
    mixed = measure({"happy": 0.5, "sad": 0.5})
    assert e["sad"]["smile"] < mixed["smile"] < e["happy"]["smile"], "mixed emotions blend"


def test_blinks_in_every_shot_longer_than_four_seconds(character: Character) -> None:
    for seed in range(6):
        seconds = 4.2 + seed
        phones = random_phones(np.random.default_rng(60 + seed), seconds)
        emotion = [
            {"neutral": 1.0},
            {"surprised": 1.0},
            {"angry": 1.0},
            {"happy": 1.0},
            {"sad": 1.0},
            {"fearful": 1.0},
        ][seed]
        clip, n = _shot(character, phones, emotion, seed=seed, seconds=seconds)
        s = stats(clip, phones, character, character.fps)
        assert s["blinks"] >= 1, (seed, emotion)
        assert s["blinks"] <= seconds / 1.0
        lid = rig_map(character).primary("lid_close_L").controller
        assert len(clip.curves[lid].keys) < n / 2, "lids are never keyed on every frame"
        frames = np.arange(1001, 1001 + n, dtype=float)
        closed = (_read(character, clip, "lid_close_L", frames) >= 0.8).astype(int)
        runs = np.diff(np.flatnonzero(np.diff(np.concatenate([[0], closed, [0]]))))[::2]
        assert runs.max() <= 6, "a blink is fast"


def test_fear_blinks_more_than_surprise(character: Character) -> None:
    phones = random_phones(np.random.default_rng(8), 30.0)
    counts = {
        e: sum(
            stats(_shot(character, phones, {e: 1.0}, seed=s, seconds=30.0)[0], phones, character, character.fps)[
                "blinks"
            ]
            for s in range(2)
        )
        for e in ("fearful", "surprised")
    }
    assert counts["fearful"] > counts["surprised"]
    assert 2 * 30 / 7.5 <= counts["surprised"]  # every 2-5 s, less often when surprised (rate 0.7: 2.9-7.1 s)


def test_brow_accents_on_stressed_syllables(character: Character) -> None:
    phones = random_phones(np.random.default_rng(9), 8.0)
    rig = rig_map(character)
    brow = rig.primary("brow_raise_L").controller
    plain, _ = _shot(character, phones, seconds=8.0, style=AnimatorStyle(brow_accent_share=0.0))
    accented, _ = _shot(
        character, phones, seconds=8.0, style=AnimatorStyle(brow_accent_share=1.0, brow_accent_strength=0.3)
    )
    assert len(accented.curves[brow].keys) > len(plain.curves[brow].keys)
    stressed = [_frame(character, 1001, p.start) for p in phones if parse_phone(p.phone)[1] == 1]
    peaks = [k for k in accented.curves[brow].keys if _read(character, accented, "brow_raise_L", [k.time])[0] > 0.15]
    assert peaks
    for k in peaks:  # each accent a few frames before a stressed vowel
        assert min(abs(onset - k.time - 2.5) for onset in stressed) <= 1.5


# --- into the pipeline --------------------------------------------------------------------------


def test_clip_round_trips_through_the_curve_formats(character: Character, tmp_path: Path) -> None:
    from a2r.formats import read_curves, write_curves

    clip, n = _shot(character, MAMA_PETER, {"fearful": 1.0})
    frames = np.arange(1001, 1001 + n, dtype=float)
    for suffix in (".anim", ".json", ".ma"):
        path = tmp_path / f"curves{suffix}"
        write_curves(clip, path)
        back = read_curves(path)
        for name, curve in clip.curves.items():
            assert np.allclose(back.curves[name].sample(frames), curve.sample(frames), atol=1e-6), (suffix, name)


def test_clip_extracts_into_a_valid_table_with_never_keyed_at_rest(character: Character) -> None:
    from a2r.extract import shot_rows
    from a2r.tables import ControllerFrames, validation_problems

    clip, n = _shot(character, MAMA_PETER, {"angry": 1.0})
    table = shot_rows(clip, character, "shot_001", 1001, 1001 + n - 1).frames
    assert validation_problems(table, ControllerFrames) == []
    for name in NEVER_KEYED[character.character]:
        rows = table[table["controller"] == name]
        assert not rows["is_key"].any() and rows["value"].nunique() == 1


def test_stats_report_the_figures_the_show_prints(character: Character) -> None:
    phones = random_phones(np.random.default_rng(1), 6.0)
    clip, n = _shot(character, phones, {"happy": 1.0}, seconds=6.0)
    s = stats(clip, phones, character, character.fps)
    for key in (
        "keys_per_second",
        "speech_keys_per_second",
        "bilabial_closed_share",
        "lead_frames",
        "blinks",
        "emotion",
        "tangent_types",
        "holds",
    ):
        assert key in s
    assert s["frames"] == n and math.isclose(s["seconds"], n / character.fps)
    assert set(s["keys_per_second"]) == set(clip.curves)


def test_same_clip_in_another_process() -> None:
    """Reproducible across interpreters (no dependence on string hashing or set order)."""
    script = (
        "import hashlib, numpy as np\n"
        "from pathlib import Path\n"
        "from a2r.demo.animator import TimedPhone, animate\n"
        "from a2r.formats import keys_json\n"
        "from a2r.rig import load_character\n"
        f"ch = load_character(Path({str(REGISTRY)!r}) / 'bolt.yaml')\n"
        f"phones = [TimedPhone(*p) for p in {[(p.start, p.end, p.phone) for p in MAMA_PETER]!r}]\n"
        "clip = animate(phones, {'happy': 0.4, 'fearful': 0.6}, ch, 30, 1001, 45, np.random.default_rng(3))\n"
        "print(hashlib.sha256(keys_json.dumps(clip).encode()).hexdigest())\n"
    )
    root = Path(__file__).resolve().parents[1]
    digests = {
        subprocess.run(
            [sys.executable, "-c", script],
            cwd=root,
            env={**os.environ, "PYTHONHASHSEED": seed},
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        for seed in ("1", "2")
    }
    assert len(digests) == 1
