"""The demo show's speech: espeak-ng synthesis with exact phone timing, emotion prosody, lines."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from a2r.demo.sentences import TEMPLATES, WORDS, sentences, vocabulary
from a2r.demo.speech import (
    EMOTION_PROSODY,
    EMOTIONS,
    SAMPLE_RATE,
    Phone,
    Prosody,
    Utterance,
    breath,
    espeak_info,
    espeak_phonemes,
    join,
    prosody_for,
    synthesize,
    to_arpabet,
)

TEXT = "Maybe the big brown boat will float on the lake tomorrow."
ARPABET = set(
    "AA AE AH AO AW AY EH ER EY IH IY OW OY UH UW B CH D DH F G HH JH K L M N NG P R S SH T TH V W Y Z ZH".split()
)
VOWELS = set("AA AE AH AO AW AY EH ER EY IH IY OW OY UH UW".split())


def _valid_phone(name: str) -> bool:
    if name == "SIL":
        return True
    if name[-1] in "012":
        return name[:-1] in VOWELS
    return name in ARPABET and name not in VOWELS


def mean_f0(u: Utterance, fmin: float = 60.0, fmax: float = 450.0) -> float:
    """Mean f0 (Hz) over voiced frames, by normalised autocorrelation."""
    x = u.samples.astype(np.float64)
    sr = u.sample_rate
    frame, hop = int(0.04 * sr), int(0.01 * sr)
    lo, hi = int(sr / fmax), int(sr / fmin)
    loud = 0.3 * np.sqrt(np.mean(x**2))  # skip pauses and quiet consonants
    f0s = []
    for start in range(0, len(x) - frame, hop):
        seg = x[start : start + frame]
        seg = seg - seg.mean()
        if np.sqrt(np.mean(seg**2)) < loud:
            continue
        ac = np.correlate(seg, seg, mode="full")[frame - 1 :]
        if ac[0] <= 0:
            continue
        ac = ac / ac[0]
        lag = lo + int(np.argmax(ac[lo:hi]))
        if ac[lag] > 0.5:  # voiced: a clear period
            f0s.append(sr / lag)
    assert len(f0s) > 10, "too few voiced frames to estimate pitch"
    return float(np.mean(f0s))


# ---------------------------------------------------------------------------------- the library


def test_library_is_the_wheels_1_52():
    info = espeak_info()
    assert info["version"].startswith("1.52")
    assert info["data_path"].endswith("espeak-ng-data")


# ---------------------------------------------------------------------------------- synthesis


def test_synthesis_gives_float_audio_and_phones_that_tile_it():
    u = synthesize(TEXT)
    assert isinstance(u, Utterance)
    assert u.sample_rate == SAMPLE_RATE == 22050
    assert u.samples.dtype == np.float32 and u.samples.ndim == 1
    assert len(u.samples) > SAMPLE_RATE  # over a second of speech
    assert np.all(np.abs(u.samples) <= 1.0) and np.abs(u.samples).max() > 0.1
    assert u.duration_s == pytest.approx(len(u.samples) / 22050)
    assert u.text == TEXT and u.voice == "en-us"

    phones = u.phones
    assert all(isinstance(p, Phone) for p in phones)
    assert phones[0].start == 0.0
    assert phones[-1].end == pytest.approx(u.duration_s, abs=1e-12)
    starts = np.array([p.start for p in phones])
    assert np.all(np.diff(starts) > 0)  # strictly increasing
    assert np.all((starts >= 0) & (starts < u.duration_s))
    for a, b in zip(phones[:-1], phones[1:]):
        assert a.end == b.start  # contiguous: each ends where the next starts
    assert all(p.end > p.start for p in phones)
    assert all(_valid_phone(p.phone) for p in phones), [p.phone for p in phones]
    # no two pauses in a row, and speech (not silence) is most of the phones
    names = [p.phone for p in phones]
    assert not any(a == b == "SIL" for a, b in zip(names, names[1:]))
    assert sum(n != "SIL" for n in names) > 30


def test_phones_match_the_words():
    names = [p.phone for p in synthesize("mama").phones]
    assert names.count("M") >= 2
    speech = [n for n in names if n != "SIL"]
    assert speech[0] == "M" and speech[1].startswith(("AA", "AH"))
    assert [p.phone for p in synthesize("Think about that.").phones if p.phone != "SIL"][:3] == ["TH", "IH1", "NG"]
    lips = [p.phone for p in synthesize("Bob put the bubble by the map.").phones]
    assert lips.count("B") >= 4 and lips.count("P") >= 2 and "M" in lips


def test_phone_times_are_espeaks_event_samples():
    text = "Please bring the blue pillow."
    events = espeak_phonemes(text)
    u = synthesize(text)
    starts = {round(p.start * u.sample_rate) for p in u.phones}
    # every phoneme event that starts a phone of its own lands exactly on a phone start
    speech_events = [s for s, m in events if to_arpabet(m) not in (["SIL"], []) and 0 < s < len(u.samples)]
    assert speech_events and set(speech_events) <= starts


def test_pauses_become_silence():
    names = [p.phone for p in synthesize("Wait. Stop, please!").phones]
    inner = names[1:-1]
    assert "SIL" in inner  # the sentence and comma pauses
    assert names[-1] == "SIL"


def test_phrases_join_into_a_line_with_silences_that_are_sil_phones():
    parts = [synthesize("Bob bought a boat."), synthesize("Maybe tomorrow, Mama!")]
    line, silences = join(parts, (0.3, 0.8, 0.25), grain=441)
    assert len(line.samples) % 441 == 0 and line.text == "Bob bought a boat. Maybe tomorrow, Mama!"
    phones = line.phones
    assert phones[0].start == 0.0 and phones[-1].end == pytest.approx(line.duration_s, abs=1e-12)
    assert all(a.end == pytest.approx(b.start, abs=1e-12) for a, b in zip(phones[:-1], phones[1:]))
    lead, pause, tail = (p for p in phones if p.phone == "SIL" and p.end - p.start >= 0.2)
    assert lead.end - lead.start == pytest.approx(0.3, abs=1 / SAMPLE_RATE)
    assert pause.end - pause.start == pytest.approx(0.8, abs=1 / SAMPLE_RATE)
    assert 0.25 - 1 / SAMPLE_RATE <= tail.end - tail.start < 0.25 + 441 / SAMPLE_RATE
    assert [(r.start, r.stop) for r in silences] == [
        (round(p.start * SAMPLE_RATE), round(p.end * SAMPLE_RATE)) for p in (lead, pause, tail)
    ]
    assert not line.samples[silences[0].start : silences[0].stop].any()  # digital silence before the speech
    spoken = [p.phone for p in phones if p.phone != "SIL"]
    assert spoken == [p.phone for part in parts for p in part.phones if p.phone != "SIL"]
    with pytest.raises(ValueError, match="need 3 gaps"):
        join(parts, (0.3, 0.3))


def test_a_breath_is_band_passed_noise_that_swells_and_fades():
    n = round(0.3 * SAMPLE_RATE)
    x = breath(n, SAMPLE_RATE, -40.0, np.random.default_rng(0))
    assert x.shape == (n,) and x.dtype == np.float32
    assert 20 * np.log10(np.sqrt(np.mean(x**2))) == pytest.approx(-40.0, abs=0.01)
    edges = np.abs(x[:100]).max(), np.abs(x[-100:]).max()
    assert max(edges) < 0.1 * np.abs(x).max()  # an envelope, not a burst
    power = np.abs(np.fft.rfft(x)) ** 2
    freqs = np.fft.rfftfreq(n, 1 / SAMPLE_RATE)
    assert power[(freqs > 300) & (freqs < 5000)].sum() > 0.8 * power.sum()
    assert np.array_equal(x, breath(n, SAMPLE_RATE, -40.0, np.random.default_rng(0)))


def test_same_inputs_give_identical_samples():
    prosody = prosody_for({"happy": 0.6, "surprised": 0.4})
    a = synthesize(TEXT, "en-us+f3", prosody)
    synthesize("Something else in between.", "en+m3", prosody_for({"sad": 1.0}))
    b = synthesize(TEXT, "en-us+f3", prosody)
    assert np.array_equal(a.samples, b.samples)
    assert a.phones == b.phones


def test_same_samples_in_a_fresh_process():
    code = (
        "import hashlib; from a2r.demo.speech import synthesize, prosody_for; "
        f"u = synthesize({TEXT!r}, 'en-us+f3', prosody_for({{'fearful': 1.0}})); "
        "print(hashlib.sha256(u.samples.tobytes()).hexdigest())"
    )
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, check=True)
    synthesize("Warm the library up with another line first.", "en+m3")
    here = synthesize(TEXT, "en-us+f3", prosody_for({"fearful": 1.0}))
    assert out.stdout.strip() == hashlib.sha256(here.samples.tobytes()).hexdigest()


def test_serialised_across_threads():
    texts = [f"{name} bought the melon." for name in ("Mama", "Papa", "Bob", "Molly")] * 3
    serial = [synthesize(t).samples for t in texts]
    with ThreadPoolExecutor(max_workers=6) as pool:
        parallel = list(pool.map(lambda t: synthesize(t).samples, texts))
    assert all(np.array_equal(a, b) for a, b in zip(serial, parallel))


def test_voices_differ():
    samples = {v: synthesize(TEXT, v).samples for v in ("en-us", "en-us+f3", "en+m3")}
    keys = list(samples)
    for i, a in enumerate(keys):
        for b in keys[i + 1 :]:
            x, y = samples[a], samples[b]
            assert len(x) != len(y) or not np.array_equal(x, y), (a, b)
    # the female variant is higher
    assert mean_f0(synthesize(TEXT, "en-us+f3")) > 1.3 * mean_f0(synthesize(TEXT, "en-us"))


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="voice"):
        synthesize("hello", "no-such-voice-xyz")
    with pytest.raises(ValueError):
        synthesize("   ")
    with pytest.raises(ValueError):
        Prosody(rate=20)
    with pytest.raises(ValueError):
        Prosody(volume=300)
    with pytest.raises(TypeError):
        Prosody(pitch=50.5)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------- ARPAbet


@pytest.mark.parametrize(
    ("mnemonic", "expected"),
    [
        ("'I", ["IH1"]),
        (",a", ["AE2"]),
        ("'0", ["AA1"]),
        ("a#", ["AH0"]),
        ("@", ["AH0"]),
        ("@2", ["AH0"]),
        ("'V", ["AH1"]),
        ("3:", ["ER0"]),
        ("'i:", ["IY1"]),
        ("i", ["IY0"]),
        ("'u:", ["UW1"]),
        ("'A:", ["AA1"]),
        ("'O:", ["AO1"]),
        ("'E", ["EH1"]),
        ("U", ["UH0"]),
        ("I2", ["IH0"]),
        ("'aI", ["AY1"]),
        (",eI", ["EY2"]),
        ("'OI", ["OY1"]),
        ("'aU", ["AW1"]),
        ("oU", ["OW0"]),
        ("'e@", ["EH1", "R"]),
        ("'aI3", ["AY1", "ER0"]),
        ("@L", ["AH0", "L"]),
        ("n-", ["AH0", "N"]),
        ("tS", ["CH"]),
        ("dZ", ["JH"]),
        ("S", ["SH"]),
        ("Z", ["ZH"]),
        ("T", ["TH"]),
        ("D", ["DH"]),
        ("N", ["NG"]),
        ("r", ["R"]),
        ("l", ["L"]),
        ("j", ["Y"]),
        ("w", ["W"]),
        ("h", ["HH"]),
        ("t#", ["T"]),
        ("p", ["P"]),
        ("b", ["B"]),
        ("m", ["M"]),
        ("_:", ["SIL"]),
        ("_", ["SIL"]),
        ("_!", ["SIL"]),
        (";", []),
    ],
)
def test_to_arpabet(mnemonic, expected):
    assert to_arpabet(mnemonic) == expected


def test_unknown_mnemonic_raises_naming_it():
    with pytest.raises(ValueError, match="Q~~"):
        to_arpabet("Q~~")
    with pytest.raises(ValueError):
        to_arpabet("'")


def test_every_mnemonic_espeak_emits_maps():
    rng = np.random.default_rng(7)
    lines = sentences(rng, 50)
    seen: set[str] = set()
    for voice in ("en-us", "en-us+f3", "en+m3"):
        for line in lines if voice == "en-us" else lines[:10]:
            seen.update(m for _, m in espeak_phonemes(line, voice))
    # and every word of the vocabulary, in both accents
    everything = " ".join(sorted(vocabulary()))
    for voice in ("en-us", "en+m3"):
        seen.update(m for _, m in espeak_phonemes(everything, voice))
    assert len(seen) > 60
    unmapped = []
    for m in sorted(seen):
        try:
            phones = to_arpabet(m)
        except ValueError:
            unmapped.append(m)
            continue
        assert all(_valid_phone(p) for p in phones), (m, phones)
    assert not unmapped, f"espeak mnemonics with no ARPAbet mapping: {unmapped}"


# ---------------------------------------------------------------------------------- prosody


def test_emotion_table():
    assert set(EMOTIONS) == {"neutral", "happy", "sad", "angry", "surprised", "fearful"}
    n, e = EMOTION_PROSODY["neutral"], EMOTION_PROSODY
    assert n == Prosody()
    assert e["sad"].rate < n.rate and e["sad"].pitch < n.pitch and e["sad"].range < n.range
    assert e["sad"].volume < n.volume
    assert e["angry"].volume > n.volume and e["angry"].rate > n.rate
    assert e["angry"].pitch < n.pitch and e["angry"].range > n.range
    assert e["happy"].rate > n.rate and e["happy"].pitch > n.pitch and e["happy"].range > n.range
    assert e["surprised"].range > e["happy"].range and e["surprised"].pitch > n.pitch
    assert e["fearful"].rate > n.rate and e["fearful"].pitch > n.pitch
    assert e["fearful"].range < n.range and e["fearful"].volume < n.volume


def test_prosody_for_mixes_and_clips():
    assert prosody_for({"neutral": 1.0}) == Prosody()
    assert prosody_for({}) == Prosody()
    for emotion, p in EMOTION_PROSODY.items():
        assert prosody_for({emotion: 1.0}) == p
    mix = prosody_for({"happy": 0.5, "sad": 0.5})
    assert EMOTION_PROSODY["sad"].pitch < mix.pitch < EMOTION_PROSODY["happy"].pitch
    assert EMOTION_PROSODY["sad"].rate < mix.rate < EMOTION_PROSODY["happy"].rate
    assert all(isinstance(getattr(mix, f), int) for f in ("rate", "pitch", "range", "volume"))
    # applied to another base: the same direction, clipped to espeak's ranges
    loud = prosody_for({"angry": 1.0}, base=Prosody(rate=400, pitch=95, range=95, volume=190))
    assert loud.volume == 200 and loud.rate == 450 and loud.range == 100 and loud.pitch < 95
    quiet = prosody_for({"sad": 1.0}, base=Prosody(rate=90, pitch=5, range=5, volume=10))
    assert quiet.rate == 80 and quiet.pitch == 0 and quiet.range == 0 and quiet.volume == 0
    # weights that do not sum to 1 are normalised
    assert prosody_for({"sad": 2.0}) == EMOTION_PROSODY["sad"]
    with pytest.raises(ValueError, match="bored"):
        prosody_for({"bored": 1.0})
    with pytest.raises(ValueError):
        prosody_for({"sad": -0.5, "happy": 1.5})


def test_sad_is_slower_than_angry():
    sad = synthesize(TEXT, prosody=prosody_for({"sad": 1.0}))
    angry = synthesize(TEXT, prosody=prosody_for({"angry": 1.0}))
    neutral = synthesize(TEXT)
    assert sad.duration_s > neutral.duration_s > angry.duration_s
    assert sad.duration_s > 1.2 * angry.duration_s


def test_fearful_and_surprised_are_higher_than_sad():
    f0 = {
        e: mean_f0(synthesize(TEXT, prosody=prosody_for({e: 1.0}))) for e in ("sad", "fearful", "surprised", "neutral")
    }
    assert f0["fearful"] > 1.1 * f0["sad"], f0
    assert f0["surprised"] > 1.1 * f0["sad"], f0
    assert f0["neutral"] > f0["sad"], f0


def test_angry_is_louder_than_sad():
    def rms(u: Utterance) -> float:
        return float(np.sqrt(np.mean(u.samples.astype(np.float64) ** 2)))

    assert rms(synthesize(TEXT, prosody=prosody_for({"angry": 1.0}))) > 1.5 * rms(
        synthesize(TEXT, prosody=prosody_for({"sad": 1.0}))
    )


# ---------------------------------------------------------------------------------- sentences


def test_sentences_are_deterministic_per_seed_and_vary_across_seeds():
    a = sentences(np.random.default_rng(42), 30)
    b = sentences(np.random.default_rng(42), 30)
    c = sentences(np.random.default_rng(43), 30)
    assert a == b
    assert a != c
    assert len(set(a)) == len(a)  # no repeats in a batch


def test_sentences_respect_the_word_range_and_look_like_dialogue():
    lines = sentences(np.random.default_rng(3), 200, min_words=4, max_words=11)
    assert len(lines) == 200
    assert all(4 <= len(s.split()) <= 11 for s in lines)
    assert all(s[0].isupper() and s[-1] in ".?!" for s in lines)
    assert sum(s.endswith("?") for s in lines) > 20  # questions
    assert sum(s.endswith("!") for s in lines) > 20  # exclamations
    assert sum(s.endswith(".") for s in lines) > 40  # statements
    assert len({s.split()[0] for s in lines}) > 30  # varied openings
    short = sentences(np.random.default_rng(3), 20, min_words=2, max_words=4)
    assert all(2 <= len(s.split()) <= 4 for s in short)
    long = sentences(np.random.default_rng(3), 20, min_words=10, max_words=14)
    assert all(10 <= len(s.split()) <= 14 for s in long)
    assert sentences(np.random.default_rng(0), 0) == []
    with pytest.raises(ValueError):
        sentences(np.random.default_rng(0), 3, min_words=6, max_words=5)
    with pytest.raises(ValueError):
        sentences(np.random.default_rng(0), 3, min_words=40, max_words=50)


def test_vocabulary_is_a_few_hundred_words_by_part_of_speech():
    assert len(vocabulary()) > 400
    for part in ("noun", "adjective", "transitive", "intransitive", "name", "adverb"):
        assert len(WORDS[part]) >= 25, part
        assert len(set(WORDS[part])) == len(WORDS[part]), part
    assert len(TEMPLATES) >= 20


def test_lines_favour_lip_and_tongue_consonants_and_long_vowels():
    counts: dict[str, int] = {}
    for line in sentences(np.random.default_rng(11), 60):
        for p in synthesize(line).phones:
            if p.phone != "SIL":
                base = p.phone.rstrip("012")
                counts[base] = counts.get(base, 0) + 1
    total = sum(counts.values())

    def share(names: str) -> float:
        return sum(counts.get(n, 0) for n in names.split()) / total

    # in ordinary English text about 7% of phones are bilabials and a quarter these tongue ones
    assert share("P B M") > 0.10
    assert share("T D N L TH DH") > 0.25
    assert share("IY UW AA AO EY OW AY ER") > 0.15
    assert all(counts.get(p, 0) > 0 for p in ("P", "B", "M", "T", "D", "N", "L", "TH", "DH", "IY", "UW", "OW"))
