"""Dialogue-like lines for the demo show: sentence templates filled from the vocabulary of :mod:`a2r.demo.lexicon`.

Templates give statements (subject, verb, object), questions, requests and exclamations; optional
parts (in square brackets) vary the length.

:func:`sentences` draws only from the generator it is given, so a seed fixes the lines.
"""

from __future__ import annotations

import re

import numpy as np

from a2r.demo.lexicon import WORDS

__all__ = ["TEMPLATES", "WORDS", "sentences", "vocabulary"]

_SLOT = re.compile(r"\{(\w+)\}")
_OPTIONAL = re.compile(r"\[([^\[\]]*)\]")
_VOWEL_START = re.compile(r"^[aeiouAEIOU]")

#: Sentence templates. ``{slot}`` is filled from :data:`WORDS` (see ``_fill``); ``[...]`` is an
#: optional part, kept half the time. A capitalised slot is capitalised in the sentence.
TEMPLATES: tuple[str, ...] = (
    "{subject} {past} {np}[ {place}][ {time}].",
    "{name} {past} {np}[ {place}].",
    "Did {subject} {verb} {np}[ {place}]?",
    "Where did {subject} {verb} {np}?",
    "Why would {name} {verb} {np}[ {time}]?",
    "{interjection}, {defnp} is so {adjective}!",
    "{interjection}! {name} {past} {np}!",
    "Please {verb} {np}[ {place}][ {time}].",
    "{name}, {verb} {np}[ {adverb}]!",
    "I think we should {verb} {np}[ {time}].",
    "We {modal} {verb} {np}[ {place}] {time}.",
    "{Defnp} {ipast}[ {adverb}][ {place}].",
    "Is {defnp} really {adjective}?",
    "How did {name} {verb} {np} so {adverb}?",
    "{name} and {name2} {ipast}[ {place}][ {time}].",
    "Tell {name} {defnp} is {adjective}[ {time}].",
    "Maybe {defnp} {modal} {iverb}[ {adverb}].",
    "{interjection}, {subject} {past} {np} and {past2} {np2}!",
    "Don't {verb} {np}[ {place}], {name}!",
    "When {subject} {past} {np}, {subject2} {ipast}[ {adverb}].",
    "{interjection}, {name}!",
    "Not {time}, {name}!",
    "{name}, come here!",
    "Look at {defnp}!",
    "Have you seen {defnp}[ {place}]?",
    "{plural_subject} never {verb} {np}[ {place}].",
    "It was {anp}, and {subject} {past} it[ {time}].",
    "Who left {np} {place}?",
    "Thank you for {defnp}, {name}.",
    "{name} {past} {object_pronoun} {np}[ {time}].",
    "{interjection}, I can't believe {name} {past} {defnp}!",
    "Could you {verb} {defnp} for me[ {time}]?",
    "{name} {modal} never {verb} {defnp}.",
    "I told {object_pronoun} {defnp} was {adjective}.",
    "Are you sure {defnp} is {adjective}?",
    "Bring me {defnp}[ {place}], {name}.",
    "What a {adjective} {noun}!",
    "{subject} {ipast} {adverb} while {name} {past} {np}.",
)


def vocabulary() -> frozenset[str]:
    """Every word the generator can produce (lower case), templates included."""
    words: set[str] = set()
    for entries in WORDS.values():
        for entry in entries:
            for text in entry if isinstance(entry, tuple) else (entry,):
                words.update(text.lower().split())
    for template in TEMPLATES:
        plain = _OPTIONAL.sub(r"\1", _SLOT.sub(" ", template))
        words.update(w.strip(",.!?").lower() for w in plain.split() if w.strip(",.!?"))
    return frozenset(words)


def _pick(rng: np.random.Generator, options: tuple):
    return options[int(rng.integers(len(options)))]


def _noun_phrase(rng: np.random.Generator, determiners: tuple[str, ...]) -> str:
    det = _pick(rng, determiners)
    words = [_pick(rng, WORDS["noun"])]
    if rng.random() < 0.45:
        words.insert(0, _pick(rng, WORDS["adjective"]))
    if det == "a" and _VOWEL_START.match(words[0]):
        det = "an"
    return " ".join([det, *words])


def _fill(slot: str, rng: np.random.Generator, used: dict[str, str]) -> str:
    key = slot.lower()
    if key in ("np", "np2"):
        return _noun_phrase(rng, WORDS["article"])
    if key == "defnp":
        return _noun_phrase(rng, WORDS["definite"])
    if key == "anp":
        return _noun_phrase(rng, ("a",))
    if key in ("verb", "past", "past2"):
        base, past = _pick(rng, WORDS["transitive"])
        return base if key == "verb" else past
    if key in ("iverb", "ipast"):
        base, past = _pick(rng, WORDS["intransitive"])
        return base if key == "iverb" else past
    if key in ("name", "name2"):
        other = used.get("name2" if key == "name" else "name")
        while True:  # two different people in one line
            name = _pick(rng, WORDS["name"])
            if name != other:
                return name
    if key in ("subject", "subject2"):
        return _pick(rng, WORDS["subject"])
    return _pick(rng, WORDS[key])


def _render(template: str, rng: np.random.Generator) -> str:
    text = _OPTIONAL.sub(lambda m: m.group(1) if rng.random() < 0.5 else "", template)
    used: dict[str, str] = {}

    def replace(match: re.Match) -> str:
        slot = match.group(1)
        value = _fill(slot, rng, used)
        used[slot.lower()] = value
        return value[0].upper() + value[1:] if slot[0].isupper() else value

    text = _SLOT.sub(replace, text)
    text = re.sub(r"\s+", " ", text).strip()
    return text[0].upper() + text[1:]


def sentences(rng: np.random.Generator, count: int, min_words: int = 4, max_words: int = 11) -> list[str]:
    """``count`` dialogue lines of ``min_words`` to ``max_words`` words, drawn with ``rng``.

    Lines are statements, questions, requests and exclamations built from :data:`TEMPLATES`;
    a line repeats only when the range is too narrow to give ``count`` different ones. The same
    generator state gives the same lines. Raises :class:`ValueError` for a negative count or a
    word range no template can meet.
    """
    if count < 0:
        raise ValueError(f"count must be >= 0, got {count}")
    if min_words < 1 or max_words < min_words:
        raise ValueError(f"need 1 <= min_words <= max_words, got {min_words}..{max_words}")
    out: list[str] = []
    seen: set[str] = set()
    for _ in range(count):
        line = None
        for attempt in range(2000):
            candidate = _render(_pick(rng, TEMPLATES), rng)
            if not min_words <= len(candidate.split()) <= max_words:
                continue
            line = candidate
            if candidate not in seen or attempt >= 200:
                break
        if line is None:
            raise ValueError(f"no template gives a line of {min_words} to {max_words} words")
        seen.add(line)
        out.append(line)
    return out
