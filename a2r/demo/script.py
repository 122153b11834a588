"""The demo show's script: what a character says, line by line, and in which session it was recorded.

A line is one to four phrases (a sentence, or part of one, each spoken on its own) with pauses of
0.2-1.5 s between them, some with a breath, and room tone before and after (the handles of a
recording). Lines last 2-15 s, most 3-9 s. They are sized by an estimate of how long espeak takes
to speak them (:func:`estimate_seconds`), so planning a show synthesises nothing.

Each emotion sequence is recorded in two or three sessions, the pick-ups in sessions of their
own. A session is a day in the booth: one of the actor's voice variants, that day's pitch and
pace, and one booth (:mod:`a2r.demo.recording`). :func:`plan_lines` draws only from the generator
it is given, so a seed fixes the script.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from a2r.demo.recording import Booth, draw_booth
from a2r.demo.sentences import sentences
from a2r.demo.speech import Prosody, prosody_for
from a2r.demo.style import EMOTIONS

__all__ = ["Line", "Session", "estimate_seconds", "plan_lines"]

# How long espeak speaks a phrase at its default rate: a little for the phrase and this much a word.
PHRASE_SECONDS = 0.05
WORD_SECONDS = 0.27

# (share, shortest, longest) seconds of the lines of an emotion sequence: mostly 3-9 s, a few long.
LINE_SECONDS = ((0.10, 2.0, 3.0), (0.75, 3.0, 9.0), (0.15, 10.5, 14.0))
LAST_LINE_S = (3.0, 14.0)  # what an emotion sequence's last line may be stretched or cut to
SHORTEST_LINE_S, LONGEST_LINE_S = 2.4, 13.8  # what a line's estimate is held to, clear of 2-15 s
PICKUP_SECONDS = (2.6, 4.2)  # pick-ups are mostly short fixes...
LONG_PICKUP_SECONDS = (12.0, 13.5)  # ...with a few long speeches among them
LONG_PICKUPS = 2
HANDLE_S = (0.15, 0.6)  # room tone before the first phrase and after the last
PAUSE_S = (0.2, 1.5)
PHRASE_S = (1.6, 3.0)  # a phrase and its pause take about this long
MIN_PHRASE_S = 1.0  # a line too short for its phrases loses some
MAX_PHRASES = 4
MIN_WORDS, MAX_WORDS = 2, 11  # of a phrase (a whole sentence has at least 4)
SPLIT_SHARE = 0.3  # of neighbouring phrases that are one sentence broken by a pause
BREATH_PAUSE_S = 0.45  # pauses this long may hold a breath...
BREATH_SHARE = 0.5  # ...and this share of them do
SESSIONS_PER_SEQUENCE = (2, 3)
PICKUP_SESSIONS = 2
SESSION_PITCH = 8  # a session's base pitch is the default's +- this
SESSION_PACE = 0.10  # and its rate the default's +- this share


@dataclass(frozen=True)
class Session:
    """A day in the booth: the voice variant the actor gave, the day's pitch and pace, the booth."""

    name: str
    voice: str
    pitch: int  # offset from espeak's default base pitch
    pace: float  # ratio to espeak's default rate
    booth: Booth

    def prosody(self, emotion: str) -> Prosody:
        """The prosody of a line of ``emotion`` in this session: the emotion's, from the day's pitch and pace."""
        neutral = Prosody()
        base = Prosody(rate=round(neutral.rate * self.pace), pitch=neutral.pitch + self.pitch)
        return prosody_for({emotion: 1.0}, base=base)


@dataclass(frozen=True)
class Line:
    """One delivered shot: id, text, emotion, whether training may use it, and how it is performed.

    ``index`` is the line's place in its character's script (it picks the line's random streams);
    ``gaps_s`` are the silences around and between the ``phrases`` (lead-in, pauses, tail);
    ``breaths`` says which pauses hold a breath.
    """

    shot_id: str
    text: str
    emotion: str
    holdout: bool
    index: int
    phrases: tuple[str, ...]
    gaps_s: tuple[float, ...]
    breaths: tuple[bool, ...]
    session: Session

    @property
    def pauses_s(self) -> tuple[float, ...]:
        return self.gaps_s[1:-1]

    @property
    def prosody(self) -> Prosody:
        return self.session.prosody(self.emotion)


def _phrase_seconds(words: int, pace: float) -> float:
    return (PHRASE_SECONDS + WORD_SECONDS * words) * pace


def _seconds(phrases: Sequence[str], gaps_s: Sequence[float], pace: float) -> float:
    return sum(gaps_s) + sum(_phrase_seconds(len(p.split()), pace) for p in phrases)


def estimate_seconds(line: Line) -> float:
    """About how long ``line`` lasts as the show speaks it: its silences, and its words at its rate."""
    return _seconds(line.phrases, line.gaps_s, Prosody().rate / line.prosody.rate)


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(rng.uniform(*bounds))


def _draw_seconds(rng: np.random.Generator) -> float:
    shares = np.array([share for share, _, _ in LINE_SECONDS])
    _, lo, hi = LINE_SECONDS[int(rng.choice(len(LINE_SECONDS), p=shares / shares.sum()))]
    return _uniform(rng, (lo, hi))


def _pause(rng: np.random.Generator) -> float:
    """A pause between phrases: mostly short, now and then a long one."""
    lo, hi = PAUSE_S
    return lo + (hi - lo) * float(rng.beta(1.3, 2.2))


def _sentence(rng: np.random.Generator, words: int) -> str:
    """A sentence of about ``words`` words (at least 4, at most MAX_WORDS)."""
    least = max(4, min(words - 1, MAX_WORDS - 1))
    [text] = sentences(rng, 1, min_words=least, max_words=max(least + 1, min(MAX_WORDS, words + 1)))
    return text


def _sentences(rng: np.random.Generator, words: Sequence[int]) -> list[tuple[str, list[str]]]:
    """Sentences for phrases of about these word counts, each with the phrase(s) it is spoken as.

    Now and then two neighbouring phrases are one sentence broken by a pause; the first part ends
    in a comma, so that espeak keeps the melody of an unfinished sentence.
    """
    out = []
    i = 0
    while i < len(words):
        pair = sum(words[i : i + 2]) if i + 1 < len(words) else 0
        if 4 <= pair <= MAX_WORDS and rng.random() < SPLIT_SHARE:
            sentence = _sentence(rng, pair)
            tokens = sentence.split()
            cut = int(np.clip(words[i], 2, len(tokens) - 2))
            first = " ".join(tokens[:cut])
            out.append((sentence, [first if first[-1] in ",;!?." else first + ",", " ".join(tokens[cut:])]))
            i += 2
        else:
            sentence = _sentence(rng, words[i])
            out.append((sentence, [sentence]))
            i += 1
    return out


def _plan_line(
    rng: np.random.Generator,
    shot_id: str,
    emotion: str,
    holdout: bool,
    index: int,
    session: Session,
    seconds: float,
) -> Line:
    """A line of about ``seconds``: handles, phrases to fill it at the session's pace, pauses between."""
    lead, tail = _uniform(rng, HANDLE_S), _uniform(rng, HANDLE_S)
    room = seconds - lead - tail
    count = int(np.clip(round(room / _uniform(rng, PHRASE_S)), 1, MAX_PHRASES))
    pauses = [_pause(rng) for _ in range(count - 1)]
    while count > 1 and room - sum(pauses) < count * MIN_PHRASE_S:
        count -= 1
        pauses.pop()
    pace = Prosody().rate / session.prosody(emotion).rate
    words = (room - sum(pauses)) / pace / WORD_SECONDS - count * PHRASE_SECONDS / WORD_SECONDS
    shares = rng.dirichlet(np.full(count, 8.0))
    counts = [int(np.clip(round(words * share), MIN_WORDS, MAX_WORDS)) for share in shares]
    said = _sentences(rng, counts)
    phrases = [p for _, parts in said for p in parts]
    while len(said) > 1 and _seconds(phrases, [lead, *pauses, tail], pace) > LONGEST_LINE_S:
        _, parts = said.pop()  # a line that came out too long loses its last sentence
        del phrases[-len(parts) :], pauses[-len(parts) :]
    short = SHORTEST_LINE_S - _seconds(phrases, [lead, *pauses, tail], pace)
    if short > 0:  # a line that came out too short gets longer handles
        lead, tail = (min(HANDLE_S[1], handle + short / 2) for handle in (lead, tail))
    breaths = tuple(bool(p >= BREATH_PAUSE_S and rng.random() < BREATH_SHARE) for p in pauses)
    return Line(
        shot_id=shot_id,
        text=" ".join(sentence for sentence, _ in said),
        emotion=emotion,
        holdout=holdout,
        index=index,
        phrases=tuple(phrases),
        gaps_s=(lead, *pauses, tail),
        breaths=breaths,
        session=session,
    )


def plan_lines(rng: np.random.Generator, voices: Sequence[str], seconds_per_emotion: float, pickups: int) -> list[Line]:
    """One character's script: each emotion sequence filled to about ``seconds_per_emotion``, then pick-ups.

    ``voices`` are the espeak variants of the character's actor; sessions take turns among them.
    A sequence's sessions share its time equally: a line belongs to the one in which it starts.
    """
    sessions: list[Session] = []

    def book(count: int) -> list[Session]:
        for _ in range(count):
            voice = str(rng.choice([v for v in voices if not sessions or v != sessions[-1].voice]))
            pitch = int(rng.integers(-SESSION_PITCH, SESSION_PITCH + 1))
            pace = _uniform(rng, (1 - SESSION_PACE, 1 + SESSION_PACE))
            sessions.append(Session(f"s{len(sessions) + 1:02d}", voice, pitch, pace, draw_booth(rng)))
        return sessions[-count:]

    lines: list[Line] = []
    for emotion in EMOTIONS:
        booked = book(int(rng.integers(SESSIONS_PER_SEQUENCE[0], SESSIONS_PER_SEQUENCE[1] + 1)))
        said, number = 0.0, 0
        while not number or seconds_per_emotion - said >= LAST_LINE_S[0] / 2:
            left = seconds_per_emotion - said
            want = _draw_seconds(rng)
            if want > left - LAST_LINE_S[0]:  # the sequence's last line takes what is left
                want = float(np.clip(left, *LAST_LINE_S))
            session = booked[min(len(booked) - 1, int(len(booked) * said / seconds_per_emotion))]
            number += 1
            line = _plan_line(
                rng,
                shot_id=f"{emotion}_{number * 10:03d}",
                emotion=emotion,
                holdout=False,
                index=len(lines),
                session=session,
                seconds=want,
            )
            lines.append(line)
            said += estimate_seconds(line)
    booked = book(PICKUP_SESSIONS)
    long = set(rng.choice(pickups, size=min(LONG_PICKUPS, pickups), replace=False).tolist())
    for i in range(pickups):
        want = _uniform(rng, LONG_PICKUP_SECONDS if i in long else PICKUP_SECONDS)
        session = booked[i * len(booked) // pickups]
        line = _plan_line(
            rng,
            shot_id=f"pickup_{i + 1:02d}",
            emotion=EMOTIONS[i % len(EMOTIONS)],
            holdout=True,
            index=len(lines),
            session=session,
            seconds=want,
        )
        lines.append(line)
    return lines
