"""Synthetic dialogue for the demo show: espeak-ng audio with exact, timed ARPAbet phones.

espeak-ng (driven through ``ctypes`` by :mod:`a2r.demo.espeak`) hands back, with the samples of
an utterance, one phoneme event per phoneme carrying the index of the sample where that phoneme
starts. The phone timing is therefore exact, not forced-aligned.

Rate, pitch, pitch range and volume are set per utterance (:class:`Prosody`); emotions move them
the way actors do (:data:`EMOTION_PROSODY`, :func:`prosody_for`). espeak's English phoneme
mnemonics (``'I``, ``,aI``, ``a#``, ``@L``, ``n-``, ``_:`` ...) become ARPAbet with a stress digit on
vowels (:func:`to_arpabet`); a mnemonic without a mapping raises :class:`ValueError` naming it.

Each utterance is synthesised by a freshly loaded, seeded instance of the library (see
:mod:`a2r.demo.espeak`), so the same text, voice and prosody always give identical samples.
A line of several phrases is spoken phrase by phrase and joined with the pauses between them
(:func:`join`); :func:`breath` is the inhale an actor takes in a pause.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np
from scipy import signal

from a2r.demo import espeak
from a2r.demo.espeak import SAMPLE_RATE, espeak_info
from a2r.demo.phonetics import VOWELS, TimedPhone

__all__ = [
    "EMOTION_PROSODY",
    "EMOTIONS",
    "Phone",
    "Prosody",
    "SAMPLE_RATE",
    "Utterance",
    "breath",
    "espeak_info",
    "espeak_phonemes",
    "join",
    "prosody_for",
    "synthesize",
    "to_arpabet",
]

#: Limits espeak accepts for each parameter (rate in words per minute).
_LIMITS = {"rate": (80, 450), "pitch": (0, 100), "range": (0, 100), "volume": (0, 200)}


# --------------------------------------------------------------------------------------------
# Prosody and emotion
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Prosody:
    """espeak's per-utterance speech parameters.

    ``rate`` in words per minute (80-450), ``pitch`` base pitch (0-100), ``range`` pitch range
    (0-100, 0 is monotone), ``volume`` amplitude (0-200, 100 is normal).
    """

    rate: int = 170
    pitch: int = 50
    range: int = 50
    volume: int = 100

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise TypeError(f"Prosody.{f.name} must be an int, got {value!r}")
            lo, hi = _LIMITS[f.name]
            if not lo <= value <= hi:
                raise ValueError(f"Prosody.{f.name}={value} is outside espeak's range {lo}-{hi}")
            object.__setattr__(self, f.name, int(value))


#: How each emotion moves the neutral prosody, the way actors play it. Each entry is the prosody
#: of that emotion played fully from the neutral default; :func:`prosody_for` applies the
#: difference to any base (rate as a ratio, the others as offsets).
EMOTION_PROSODY: dict[str, Prosody] = {
    # the default delivery
    "neutral": Prosody(rate=170, pitch=50, range=50, volume=100),
    # a bit faster and higher, livelier melody, a touch louder
    "happy": Prosody(rate=185, pitch=62, range=72, volume=110),
    # slower and lower, flat (narrow range), softer
    "sad": Prosody(rate=128, pitch=34, range=22, volume=72),
    # louder and faster, lower pitch, wide range
    "angry": Prosody(rate=198, pitch=38, range=78, volume=150),
    # much wider range and higher, a little louder
    "surprised": Prosody(rate=178, pitch=72, range=96, volume=118),
    # faster, higher, narrow (tense) range, softer
    "fearful": Prosody(rate=205, pitch=68, range=28, volume=80),
}

#: The emotion labels the demo show knows, in a stable order.
EMOTIONS: tuple[str, ...] = tuple(EMOTION_PROSODY)


def prosody_for(weights: dict[str, float], base: Prosody = Prosody()) -> Prosody:
    """The prosody for a weighted mix of emotions (``{"happy": 0.7, "surprised": 0.3}``).

    Each emotion's change from neutral is mixed by its weight and applied to ``base``: the rate as
    a ratio (so a sad line is slower by the same proportion at any base rate), pitch, range and
    volume as offsets. Weights should sum to 1; positive weights that do not are normalised. An
    empty mix (or all weights zero) returns ``base``. Results are rounded and clipped to espeak's
    ranges. Unknown emotions and negative or non-finite weights raise :class:`ValueError`.
    """
    unknown = sorted(set(weights) - set(EMOTION_PROSODY))
    if unknown:
        raise ValueError(f"unknown emotion(s) {unknown}; known: {list(EMOTIONS)}")
    w = {k: float(v) for k, v in weights.items()}
    bad = {k: v for k, v in w.items() if not np.isfinite(v) or v < 0}
    if bad:
        raise ValueError(f"emotion weights must be finite and >= 0, got {bad}")
    total = sum(w.values())
    if total <= 0:
        return base
    neutral = EMOTION_PROSODY["neutral"]
    log_ratio = 0.0
    offsets = {"pitch": 0.0, "range": 0.0, "volume": 0.0}
    for emotion, weight in w.items():
        share = weight / total
        target = EMOTION_PROSODY[emotion]
        log_ratio += share * float(np.log(target.rate / neutral.rate))
        for name in offsets:
            offsets[name] += share * (getattr(target, name) - getattr(neutral, name))

    def clip(name: str, value: float) -> int:
        lo, hi = _LIMITS[name]
        return int(min(hi, max(lo, round(value))))

    return Prosody(
        rate=clip("rate", base.rate * float(np.exp(log_ratio))),
        pitch=clip("pitch", base.pitch + offsets["pitch"]),
        range=clip("range", base.range + offsets["range"]),
        volume=clip("volume", base.volume + offsets["volume"]),
    )


# --------------------------------------------------------------------------------------------
# espeak phoneme mnemonics -> ARPAbet
# --------------------------------------------------------------------------------------------

#: espeak English vowels (tables en, en-us and the other English accents, plus the base table's
#: syllabic consonants) -> ARPAbet. The first vowel takes the stress digit, later ones 0.
_VOWELS: dict[str, tuple[str, ...]] = {
    # schwa and strut
    "@": ("AH",),
    "@#": ("AH",),
    "@-": ("AH",),
    "@2": ("AH",),
    "@5": ("AH",),
    "a#": ("AH",),
    "a#2": ("AH",),
    "V": ("AH",),
    # r-coloured schwa / nurse
    "3": ("ER",),
    "3:": ("ER",),
    "IR": ("ER",),
    "VR": ("ER",),
    # trap / bath
    "a": ("AE",),
    "a2": ("AE",),
    "a/": ("AE",),
    "aa": ("AE",),
    # lot / palm / thought
    "A:": ("AA",),
    "A#": ("AA",),
    "A~": ("AA",),
    "0": ("AA",),
    "0#": ("AA",),
    "02": ("AA",),
    "O": ("AO",),
    "O:": ("AO",),
    "O2": ("AO",),
    "O~": ("AO",),
    # dress
    "E": ("EH",),
    "E#": ("EH",),
    "E2": ("EH",),
    "e": ("EH",),
    "e#": ("EH",),
    # kit / fleece (``i`` is the happY vowel)
    "I": ("IH",),
    "I#": ("IH",),
    "I2": ("IH",),
    "I2#": ("IH",),
    "i": ("IY",),
    "i:": ("IY",),
    # foot / goose
    "U": ("UH",),
    "u": ("UW",),
    "u:": ("UW",),
    # diphthongs and long monophthongs of the Scottish and Welsh accents
    "eI": ("EY",),
    "e:": ("EY",),
    "aI": ("AY",),
    "aI2": ("AY",),
    "OI": ("OY",),
    "aU": ("AW",),
    "oU": ("OW",),
    "oU#": ("OW",),
    "o": ("OW",),
    "o:": ("OW",),
    # centring and r-coloured diphthongs
    "A@": ("AA", "R"),
    "e@": ("EH", "R"),
    "i@3": ("IH", "R"),
    "i@": ("IY", "AH"),
    "O@": ("AO", "R"),
    "o@": ("AO", "R"),
    "U@": ("UH", "R"),
    "aI@": ("AY", "ER"),
    "aI3": ("AY", "ER"),
    "aU@": ("AW", "ER"),
    # syllabic consonants: bottle, button, rhythm
    "@L": ("AH", "L"),
    "l-": ("AH", "L"),
    "n-": ("AH", "N"),
    "m-": ("AH", "M"),
    "N-": ("AH", "NG"),
    "r-": ("R",),  # in the English tables a linking r, not a syllabic one
}

_CONSONANTS: dict[str, str] = {
    "p": "P",
    "b": "B",
    "t": "T",
    "t#": "T",
    "t2": "T",
    "t[": "T",
    "?": "T",
    "d": "D",
    "d#": "D",
    "d[": "D",
    "k": "K",
    "c": "K",
    "q": "K",
    "x": "K",
    "g": "G",
    "f": "F",
    "v": "V",
    "v#": "V",
    "T": "TH",
    "D": "DH",
    "s": "S",
    "z": "Z",
    "z#": "Z",
    "z/2": "Z",
    "S": "SH",
    "Z": "ZH",
    "h": "HH",
    "C": "HH",
    "X": "HH",
    "tS": "CH",
    "dZ": "JH",
    "m": "M",
    "n": "N",
    "N": "NG",
    "l": "L",
    "l/": "L",
    "l/2": "L",
    "l/3": "L",
    "l#": "L",
    "L": "L",
    "r": "R",
    "r/": "R",
    "R": "R",
    "R2": "R",
    "R3": "R",
    "w": "W",
    "w#": "W",
    "j": "Y",
}

#: Pause mnemonics (the base table's).
_PAUSES = frozenset({"_", "_:", "_!", "_|", "_::", "_;_", "_^_", "_X1", "||"})

#: Mnemonics with no ARPAbet phone of their own: ``;`` is the palatal on-glide espeak puts in a
#: hiatus (``piano`` = ``p i ; 'a n oU``, ``Leon``, ``Theo``), which CMU-style ARPAbet does not
#: write (P IY0 AE1 N OW0). It maps to no phone and its few milliseconds join the phone before.
_SILENT = frozenset({";"})

_STRESS_MARKS = {"'": "1", ",": "2", "%": "0", "=": "0"}


def to_arpabet(mnemonic: str) -> list[str]:
    """ARPAbet phone(s) for one espeak English phoneme mnemonic, as espeak's events name them.

    A leading ``'`` (primary stress) gives vowels the digit 1, ``,`` (secondary) 2, and an
    unmarked vowel 0: ``'I`` -> ``["IH1"]``, ``,aI`` -> ``["AY2"]``, ``a#`` -> ``["AH0"]``,
    ``'e@`` -> ``["EH1", "R"]``, ``@L`` -> ``["AH0", "L"]``, ``n-`` -> ``["AH0", "N"]``. Consonants are plain (``T`` ->
    ``["TH"]``, ``tS`` -> ``["CH"]``); pauses (``_:``, ``_``, ``_!``, ``||`` ...) are ``["SIL"]``.
    The hiatus glide ``;`` (``piano``: ``p i ; 'a n oU``) is a transition, not a pause: it gives
    ``[]`` and its time goes to the phone before it. Raises :class:`ValueError` naming any mnemonic without a mapping.
    """
    core = mnemonic.strip().rstrip("\x00")
    stress = "0"
    while core and core[0] in _STRESS_MARKS:
        mark = _STRESS_MARKS[core[0]]
        if mark == "1" or (mark == "2" and stress == "0"):
            stress = mark
        core = core[1:]
    if not core:
        raise ValueError(f"no ARPAbet mapping for espeak phoneme mnemonic {mnemonic!r}")
    if core in _PAUSES or core.startswith("_"):
        return ["SIL"]
    if core in _SILENT:
        return []
    if core in _VOWELS:
        out, first = [], True
        for phone in _VOWELS[core]:
            if phone in VOWELS:
                out.append(phone + (stress if first else "0"))
                first = False
            else:
                out.append(phone)
        return out
    if core in _CONSONANTS:
        return [_CONSONANTS[core]]
    raise ValueError(f"no ARPAbet mapping for espeak phoneme mnemonic {mnemonic!r}")


# --------------------------------------------------------------------------------------------
# Synthesis (the espeak-ng binding is a2r.demo.espeak)
# --------------------------------------------------------------------------------------------


def _synth_raw(text: str, voice: str, prosody: Prosody) -> tuple[np.ndarray, list[tuple[int, str]]]:
    """int16 samples and (sample index, mnemonic) phoneme events for one utterance."""
    return espeak.synth(
        text, voice, rate=prosody.rate, pitch=prosody.pitch, pitch_range=prosody.range, volume=prosody.volume
    )


def espeak_phonemes(text: str, voice: str = "en-us", prosody: Prosody = Prosody()) -> list[tuple[int, str]]:
    """espeak's raw phoneme events for ``text``: (start sample, mnemonic) pairs, in order."""
    return _synth_raw(text, voice, prosody)[1]


# --------------------------------------------------------------------------------------------
# Utterances
# --------------------------------------------------------------------------------------------


Phone = TimedPhone  # one timed phone: start/end in seconds, ARPAbet (vowels with stress) or SIL


@dataclass(frozen=True, eq=False)
class Utterance:
    """A synthesised line: mono float32 samples in [-1, 1] and phones that tile its duration."""

    samples: np.ndarray
    sample_rate: int
    phones: tuple[Phone, ...]
    text: str
    voice: str

    @property
    def duration_s(self) -> float:
        return len(self.samples) / self.sample_rate


def _timed_phones(events: list[tuple[int, str]], n_samples: int) -> list[tuple[int, int, str]]:
    """(start sample, end sample, ARPAbet) spans tiling [0, n_samples)."""
    spans: list[tuple[int, int, str]] = []
    events = sorted(events, key=lambda e: e[0])  # stable: keeps espeak's order at equal samples
    for i, (start, mnemonic) in enumerate(events):
        parts = to_arpabet(mnemonic)
        start = min(max(start, 0), n_samples)
        end = events[i + 1][0] if i + 1 < len(events) else n_samples
        end = min(max(end, start), n_samples)
        # a mnemonic that expands to several phones shares its span evenly
        bounds = np.linspace(start, end, len(parts) + 1).round().astype(int)
        spans.extend((int(a), int(b), p) for a, b, p in zip(bounds[:-1], bounds[1:], parts))
    if not spans:
        return [(0, n_samples, "SIL")] if n_samples else []
    if spans[0][0] > 0:
        spans.insert(0, (0, spans[0][0], "SIL"))
    merged: list[tuple[int, int, str]] = []
    for start, end, phone in spans:
        if end <= start:
            continue  # zero-length: inaudible (e.g. the final pause event at the very end)
        if merged and merged[-1][2] == phone and phone in ("SIL", "R"):
            # runs of pauses, and "here I" where espeak's r-coloured vowel is followed by a
            # linking r: one phone
            merged[-1] = (merged[-1][0], end, phone)
        else:
            merged.append((start, end, phone))
    # make the tiling exact: each phone ends where the next starts, the last at the audio's end
    tiled = [(s, merged[i + 1][0] if i + 1 < len(merged) else n_samples, p) for i, (s, _, p) in enumerate(merged)]
    return tiled


def synthesize(text: str, voice: str = "en-us", prosody: Prosody = Prosody()) -> Utterance:
    """Speak ``text`` with an espeak-ng voice and prosody; return the audio and its timed phones.

    ``voice`` is an espeak voice file name, optionally with a variant: ``en-us``, ``en-us+f3``,
    ``en+m3``. The phones come from espeak's own phoneme events, so their starts are exact to
    the sample; each phone ends where the next starts, the last at the end of the audio, and
    audio before the first phoneme is SIL. Deterministic: the same arguments give identical
    samples. Raises :class:`ValueError` for empty text, an unknown voice or an unmapped phoneme.
    """
    if not isinstance(prosody, Prosody):
        raise TypeError(f"prosody must be a Prosody, got {type(prosody).__name__}")
    raw, events = _synth_raw(text, voice, prosody)
    samples = (raw.astype(np.float32) / np.float32(32768.0)).astype(np.float32)
    samples.setflags(write=False)
    sr = SAMPLE_RATE
    phones = tuple(Phone(start=s / sr, end=e / sr, phone=p) for s, e, p in _timed_phones(events, len(raw)))
    return Utterance(samples=samples, sample_rate=sr, phones=phones, text=text, voice=voice)


def join(parts: Sequence[Utterance], gaps_s: Sequence[float], grain: int = 1) -> tuple[Utterance, list[range]]:
    """Phrases spoken one after the other with silence around them, as one line.

    ``gaps_s`` has one more entry than ``parts``: the silence before the first phrase, those
    between phrases, and the one after the last. Each phrase is cut to its speech (its first to its
    last phone that is not SIL); whatever sound outlasts its last phone decays into the silence
    after it. The silences are SIL phones, so the phones still tile the line; the last one is
    lengthened so that the line's length is a multiple of ``grain`` samples. Returns the line and
    each silence's samples.
    """
    if len(gaps_s) != len(parts) + 1 or not parts:
        raise ValueError(f"{len(parts)} phrase(s) need {len(parts) + 1} gaps, got {len(gaps_s)}")
    rate = parts[0].sample_rate
    cuts = []
    for part in parts:
        spoken = [p for p in part.phones if p.phone != "SIL"]
        if not spoken:
            raise ValueError(f"nothing spoken in {part.text!r}")
        cuts.append((round(spoken[0].start * rate), round(spoken[-1].end * rate)))
    gaps = [round(g * rate) for g in gaps_s]
    spoken_samples = sum(end - start for start, end in cuts)
    gaps[-1] += -(sum(gaps) + spoken_samples) % grain
    samples = np.zeros(sum(gaps) + spoken_samples, dtype=np.float32)
    phones: list[Phone] = []
    silences: list[range] = []
    at = 0
    for part, (start, end), gap in zip(parts, cuts, gaps):
        silences.append(range(at, at + gap))
        if gap:
            phones.append(Phone(at / rate, (at + gap) / rate, "SIL"))
        at += gap
        sound = part.samples[start : start + len(samples) - at]
        samples[at : at + len(sound)] += sound
        for p in part.phones:  # in samples, so that each phone ends exactly where the next starts
            lo, hi = max(round(p.start * rate), start), min(round(p.end * rate), end)
            if hi > lo:
                phones.append(Phone((at + lo - start) / rate, (at + hi - start) / rate, p.phone))
        at += end - start
    silences.append(range(at, len(samples)))
    phones.append(Phone(at / rate, len(samples) / rate, "SIL"))
    samples.setflags(write=False)
    line = Utterance(samples, rate, tuple(phones), " ".join(p.text for p in parts), parts[0].voice)
    return line, silences


def breath(n: int, rate: int, level_dbfs: float, rng: np.random.Generator) -> np.ndarray:
    """(n,) an inhale at an RMS of ``level_dbfs``: noise in the band a breath hisses in, swelling and
    fading away (a sine-squared rise to a peak somewhere in its first half, a longer fall)."""
    low, high = rng.uniform(300.0, 700.0), min(rng.uniform(2500.0, 5000.0), 0.45 * rate)
    sos = signal.butter(2, [low, high], btype="bandpass", fs=rate, output="sos")
    hiss = signal.sosfilt(sos, rng.standard_normal(n))
    t, peak = np.linspace(0.0, 1.0, n), rng.uniform(0.25, 0.5)
    envelope = np.sin(0.5 * np.pi * np.where(t < peak, t / peak, (1.0 - t) / (1.0 - peak))) ** 2
    shaped = hiss * envelope
    rms = np.sqrt(np.mean(shaped**2)) if n else 1.0
    return (shaped / max(rms, 1e-12) * 10 ** (level_dbfs / 20)).astype(np.float32)
