"""The demo show: characters, their dialogue and its animation, delivered like real shots.

Each character speaks six emotion sequences (neutral, happy, sad, angry, surprised, fearful) cut
into lines, like the paper's data set, plus held-out pick-up lines marked ``holdout`` that
training never sees. A line (:mod:`a2r.demo.script`) is one to four phrases, each spoken by
espeak-ng on its own and joined with pauses of 0.2-1.5 s (some with a breath) and room tone
before and after: 2-15 s, most 3-9 s. Lines are recorded in sessions: each is one of the
character's actor's voice variants (``CAST``) with that day's pitch and pace, in one booth whose
room, microphone and recorder every shot of the session goes through (:mod:`a2r.demo.recording`),
delivered at 16, 44.1 or 48 kHz. ``UNSEEN_VOICES`` are espeak voices no character speaks with.

Every line becomes a delivery folder exactly as a wrangler would hand it over: ``audio.wav``,
the animator's curves (``.anim`` for mira, ``.ma`` for bolt), ``shot.yaml`` and ``phones.json``.
Every line has its own random streams, from the seed, the character and the line's place in the
script, so :func:`render_line` gives any one line alone, as delivered or in another voice. The
same seed gives byte-identical deliveries.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import soundfile as sf
import yaml

from a2r.atomic import atomic_path, write_text_atomic
from a2r.augment import Chain, speech_level
from a2r.curves import Clip
from a2r.demo.animator import animate, stats
from a2r.demo.recording import RATES, record, shot_chain
from a2r.demo.script import Line, plan_lines
from a2r.demo.speech import SAMPLE_RATE, Utterance, breath, join, synthesize
from a2r.demo.style import EMOTIONS, AnimatorStyle
from a2r.formats import write_curves
from a2r.phones import PHONES_FORMAT
from a2r.rig import Character

__all__ = [
    "CAST",
    "SIZES",
    "UNSEEN_VOICES",
    "CastMember",
    "CharacterShow",
    "Line",
    "RenderedLine",
    "generate_show",
    "lines_in_show",
    "recording_chain",
    "render_line",
    "show_lines",
]


@dataclass(frozen=True)
class CastMember:
    """How one demo character is delivered: its actor's voice variants, curves format, first frame."""

    character: str
    voices: tuple[str, ...]
    curves_format: str
    start_frame: int
    style: AnimatorStyle = AnimatorStyle()  # its animator's: one pause pose per character, as a house style


CAST = (
    CastMember("mira", voices=("en-us+f1", "en-us+f2", "en-us+f3", "en-us+f4"), curves_format="anim", start_frame=1),
    CastMember(
        "bolt",
        voices=("en+m1", "en+m3", "en+m6", "en+m7"),
        curves_format="ma",
        start_frame=1001,
        style=AnimatorStyle(pause_closed_share=1.0),  # bolt presses his lips together between phrases
    ),
)

#: espeak voices no character trains on (other variants, both genders, other accents): for benches
#: of how the nets hear a voice they never met.
UNSEEN_VOICES = ("en-us+m2", "en-gb-scotland+m4", "en-gb-x-rp+f5", "en-029+steph", "en-us-nyc+m5")

# Seconds of dialogue per emotion sequence and number of held-out pick-up lines, per size.
SIZES: dict[str, tuple[float, int]] = {
    "small": (15.0, 12),  # about 3,600 frames per character at 24 fps; two pick-ups per emotion
    "paper": (60.0, 12),  # about 9,800 frames per character at 24 fps, as in the paper
}

# A line's length in samples at espeak's rate is a multiple of this, so that it is a whole number of
# samples at every delivery rate and its phones end with its audio.
DELIVERY_GRAIN = math.lcm(*(SAMPLE_RATE // math.gcd(SAMPLE_RATE, rate) for rate in RATES))
BREATH_S = (0.2, 0.45)
BREATH_UNDER_SPEECH_DB = (15.0, 25.0)
BREATH_CLEAR_S = (0.03, 0.1)  # a breath ends this long before the phrase it is taken for
# What each of a line's random streams is for: [seed, character, LINE_STREAMS, line index, purpose].
LINE_STREAMS = 2
BREATHS, CHAIN, ANIMATION = range(3)


def show_lines(size: str, seed: int, member_index: int, seconds_per_emotion: float | None = None) -> list[Line]:
    """The script of character ``CAST[member_index]`` in the show of ``size`` and ``seed``, its pick-ups last."""
    if size not in SIZES:
        raise ValueError(f"unknown size {size!r}; expected one of {', '.join(SIZES)}")
    default_seconds, pickups = SIZES[size]
    # One stream per character and purpose, so that one character's script never shifts another's.
    rng = np.random.default_rng([seed, member_index, 0])
    return plan_lines(rng, CAST[member_index].voices, seconds_per_emotion or default_seconds, pickups)


def _line_rng(seed: int, member: CastMember, line: Line, purpose: int) -> np.random.Generator:
    return np.random.default_rng([seed, CAST.index(member), LINE_STREAMS, line.index, purpose])


def recording_chain(line: Line, member: CastMember, seed: int) -> Chain:
    """The recording chain the show delivers ``line`` through: its session's booth, the shot's level and floor."""
    return shot_chain(line.session.booth, _line_rng(seed, member, line, CHAIN))


@dataclass(frozen=True, eq=False)
class RenderedLine:
    """A line as spoken, recorded and animated: the delivered samples, phones ((start, end, phone) in
    seconds) and keys, and the duration the phones and the clip cover."""

    samples: np.ndarray
    sample_rate: int
    phones: tuple[tuple[float, float, str], ...]
    clip: Clip
    duration_s: float


def _breathe(spoken: Utterance, pauses: list[range], breaths: tuple[bool, ...], rng: np.random.Generator) -> np.ndarray:
    """The line's samples with an inhale late in each pause that holds a breath."""
    rate = spoken.sample_rate
    out = np.array(spoken.samples)
    level = speech_level(spoken.samples, rate)
    for pause, breathes in zip(pauses, breaths):
        room = len(pause) / rate - BREATH_CLEAR_S[1]
        if not breathes or room < BREATH_S[0]:
            continue
        n = round(min(float(rng.uniform(*BREATH_S)), room) * rate)
        end = pause.stop - round(float(rng.uniform(*BREATH_CLEAR_S)) * rate)
        out[end - n : end] += breath(n, rate, level - float(rng.uniform(*BREATH_UNDER_SPEECH_DB)), rng)
    return out


def render_line(
    line: Line, member: CastMember, character: Character, seed: int, voice: str | None = None, chain: bool = True
) -> RenderedLine:
    """``line`` spoken, recorded and animated: exactly what the show delivers when ``voice`` is None.

    With an espeak ``voice``, the same performance (phrases, pauses, breaths, prosody, emotion) in
    that voice, animated by the same animator from that voice's phones; ``chain`` False leaves out
    the recording chain (the clean line at espeak's rate, silent around the speech).
    """
    parts = [synthesize(text, voice or line.session.voice, line.prosody) for text in line.phrases]
    spoken, silences = join(parts, line.gaps_s, DELIVERY_GRAIN)
    samples = _breathe(spoken, silences[1:-1], line.breaths, _line_rng(seed, member, line, BREATHS))
    rate = spoken.sample_rate
    if chain:
        samples, rate = record(recording_chain(line, member, seed), samples, rate)
    weights = {e: float(e == line.emotion) for e in EMOTIONS}
    n_frames = max(2, math.ceil(spoken.duration_s * character.fps))
    clip = animate(
        spoken.phones,
        weights,
        character,
        fps=character.fps,
        start_frame=member.start_frame,
        n_frames=n_frames,
        rng=_line_rng(seed, member, line, ANIMATION),
        style=member.style,
    )
    phones = tuple((p.start, p.end, p.phone) for p in spoken.phones)
    return RenderedLine(samples, rate, phones, clip, spoken.duration_s)


def write_delivery(folder: Path, line: Line, rendered: RenderedLine, member: CastMember) -> None:
    """One shot folder: audio, curves, shot.yaml and phones.json, each written atomically."""
    folder.mkdir(parents=True, exist_ok=True)
    with atomic_path(folder / "audio.wav") as tmp:
        sf.write(tmp, rendered.samples, rendered.sample_rate, subtype="PCM_16", format="WAV")
    write_curves(rendered.clip, folder / f"curves.{member.curves_format}")
    spec = {"emotion": line.emotion, "start_frame": member.start_frame, "holdout": line.holdout}
    write_text_atomic(folder / "shot.yaml", yaml.safe_dump(spec, sort_keys=False))
    phones = {
        "format": PHONES_FORMAT,
        "text": line.text,
        "phones": [{"start": start, "end": end, "phone": phone} for start, end, phone in rendered.phones],
    }
    write_text_atomic(folder / "phones.json", json.dumps(phones, indent=1) + "\n")


@dataclass
class CharacterShow:
    """What was generated for one character, with the animation statistics."""

    character: str
    shots: int
    holdout: int
    frames: int
    stats: dict
    picture: Path | None = None


def generate_character(
    out: Path, member: CastMember, character: Character, lines: list[Line], seed: int, on_line=None
) -> tuple[CharacterShow, list[tuple[RenderedLine, Line]]]:
    """Speak, record, animate and deliver every line of one character."""
    made = []
    for line in lines:
        rendered = render_line(line, member, character, seed)
        write_delivery(out / member.character / line.shot_id, line, rendered, member)
        made.append((rendered, line))
        if on_line is not None:
            on_line(line)
    frames = sum(r.clip.frame_range[1] - r.clip.frame_range[0] + 1 for r, _ in made)
    summary = stats_over(made, character)
    show = CharacterShow(member.character, len(lines), sum(line.holdout for line in lines), int(frames), summary)
    return show, made


def stats_over(made: list[tuple[RenderedLine, Line]], character: Character) -> dict:
    """The animator's statistics over all shots of a character (means of the per-shot figures)."""
    per_shot = [stats(r.clip, r.phones, character, character.fps) for r, _ in made]
    keys = [v for s in per_shot for v in s["keys_per_second"].values()]
    long = [s["blinks"] > 0 for (r, _), s in zip(made, per_shot) if r.duration_s > 4]
    return {
        "keys_per_second_median": float(np.median(keys)),
        "keys_per_second_max": float(np.max(keys)),
        "bilabial_closed_share": float(np.mean([s["bilabial_closed_share"] for s in per_shot if s["bilabials"]])),
        "mean_lead_frames": float(
            np.mean([s["mean_lead_frames"] for s in per_shot if not math.isnan(s["mean_lead_frames"])])
        ),
        "shots_over_4s_with_blinks": float(np.mean(long)) if long else 1.0,
    }


PICTURED = ("jaw_open", "lips_close", "smile_L", "tongue_tip_up", "brow_raise_L", "lid_close_L")


def picture(path: Path, member: CastMember, character: Character, rendered: RenderedLine, text: str) -> None:
    """A PNG of one line: waveform, phones, and the keyed curves of the main face channels."""
    from a2r.demo.rigs import RIGS
    from a2r.plots import plot_performance

    rig = RIGS[member.character]
    controllers = [rig[channel].controller for channel in PICTURED if channel in rig]
    title = f"{member.character}: \u201c{text}\u201d ({character.fps:g} fps, {member.curves_format})"
    plot_performance(
        rendered.samples,
        rendered.sample_rate,
        list(rendered.phones),
        rendered.clip,
        controllers=controllers,
        start_frame=member.start_frame,
        path=path,
        title=title,
    )


def generate_show(
    out: Path,
    registry: dict[str, Character],
    size: str = "small",
    seed: int = 0,
    pictures: Path | None = None,
    seconds_per_emotion: float | None = None,
    on_line=None,
) -> list[CharacterShow]:
    """Deliver the whole show under ``out/<character>/<shot>/``; one PNG per character in ``pictures``."""
    shows = []
    for index, member in enumerate(CAST):
        character = registry[member.character]
        lines = show_lines(size, seed, index, seconds_per_emotion)
        show, made = generate_character(out, member, character, lines, seed, on_line)
        if pictures is not None:
            rendered, line = max(made[:8], key=lambda m: m[0].duration_s)
            show.picture = pictures / f"{member.character}.png"
            picture(show.picture, member, character, rendered, line.text)
        shows.append(show)
    return shows


def lines_in_show(size: str, seed: int, seconds_per_emotion: float | None = None) -> int:
    """How many lines (shots) a show will have, for progress bars."""
    return sum(len(show_lines(size, seed, i, seconds_per_emotion)) for i in range(len(CAST)))
