"""How the demo show's lines were recorded: a booth per session, a recording chain per shot.

A studio records a character's lines in sessions, each in one booth: one room, one microphone,
one recorder. The shots of a session therefore share the room's reverb, the microphone's band and
colour, the mains frequency and the delivery rate, and differ only a little in level and noise
floor, as takes do. :func:`draw_booth` draws a session's booth, :func:`shot_chain` a shot's
:class:`a2r.augment.Chain` in it, and :func:`record` runs the chain with a peak limiter after the
preamp's gain, so that a hot take does not clip.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.ndimage import minimum_filter1d, uniform_filter1d

from a2r.augment import Chain, gain, speech_level

__all__ = ["Booth", "FLOOR_DBFS", "LEVEL_DBFS", "PEAK_DBFS", "RATES", "draw_booth", "limit", "record", "shot_chain"]

RATES = (16000, 44100, 48000)  # what recorders deliver dialogue at
LEVEL_DBFS = (-35.0, -10.0)  # a shot's median speech level
FLOOR_DBFS = (-75.0, -45.0)  # a shot's noise floor: room tone, hum and hiss together
FLOOR_UNDER_SPEECH_DB = 25.0  # a take with its floor closer to the speech than this is not kept
SHOT_LEVEL_DB = 1.5  # a shot's level differs from its session's by up to this
SHOT_FLOOR_DB = 2.0  # ...and its floor by up to this
REVERB_SHARE = 0.8  # booths with an audible room; the others are dead
RT60_S = (0.15, 0.45)
HIGH_PASS_HZ = (40.0, 150.0)
LOW_PASS_HZ = (7000.0, 11000.0)
FULL_BAND_SHARE = 0.5  # of 48 kHz booths: a studio microphone into a studio recorder, no band to speak of
COLOUR_DB = (2.0, 6.0)  # boost or cut of each of a microphone's 1-3 peaking filters
PEAK_DBFS = -1.0  # the limiter's ceiling
HEADROOM_DB = 20.0  # the line meets the microphone this far down, so no colour boost clips it before the preamp
LIMITER_S = 0.005  # how fast the limiter takes and gives back gain


@dataclass(frozen=True)
class Booth:
    """Where a session was recorded: room, microphone and recorder, and its usual level and floor."""

    rt60_s: float | None
    direct_to_reverb_db: float
    band_hz: tuple[float, float] | None
    colour: tuple[tuple[float, float, float], ...]  # (centre Hz, gain dB, Q) peaking filters
    mains_hz: float
    rate: int
    level_dbfs: float
    floor_dbfs: float
    noise_shares: tuple[float, float, float]  # room tone, hum and hiss shares of the floor's power


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(rng.uniform(*bounds))


def draw_booth(rng: np.random.Generator) -> Booth:
    """A session's booth: a small room on most, a microphone's band (none on some 48 kHz booths) and colour."""
    rate = int(rng.choice(RATES))
    full_band = rate == 48000 and rng.random() < FULL_BAND_SHARE
    colour = tuple(
        (
            float(np.exp(rng.uniform(np.log(150.0), np.log(8000.0)))),
            float(rng.choice([-1.0, 1.0])) * _uniform(rng, COLOUR_DB),
            _uniform(rng, (0.7, 2.0)),
        )
        for _ in range(int(rng.integers(1, 4)))
    )
    return Booth(
        rt60_s=_uniform(rng, RT60_S) if rng.random() < REVERB_SHARE else None,
        direct_to_reverb_db=_uniform(rng, (4.0, 12.0)),
        band_hz=None if full_band else (_uniform(rng, HIGH_PASS_HZ), _uniform(rng, LOW_PASS_HZ)),
        colour=colour,
        mains_hz=float(rng.choice([50.0, 60.0])),
        rate=rate,
        level_dbfs=_uniform(rng, LEVEL_DBFS),
        floor_dbfs=_uniform(rng, FLOOR_DBFS),
        noise_shares=tuple(float(x) for x in rng.dirichlet((3.0, 1.0, 1.5))),
    )


def shot_chain(booth: Booth, rng: np.random.Generator) -> Chain:
    """One shot's chain in ``booth``: its room and microphone, with the shot's own level and noise floor."""
    level = float(np.clip(booth.level_dbfs + rng.uniform(-SHOT_LEVEL_DB, SHOT_LEVEL_DB), *LEVEL_DBFS))
    floor = float(np.clip(booth.floor_dbfs + rng.uniform(-SHOT_FLOOR_DB, SHOT_FLOOR_DB), *FLOOR_DBFS))
    floor = min(floor, level - FLOOR_UNDER_SPEECH_DB)
    tone, mains, hiss = (floor + 10 * np.log10(share) for share in booth.noise_shares)
    return Chain(
        level_dbfs=level,
        rt60_s=booth.rt60_s,
        direct_to_reverb_db=booth.direct_to_reverb_db,
        band_hz=booth.band_hz,
        colour=booth.colour,
        room_tone_dbfs=float(tone),
        hum_dbfs=float(mains),
        mains_hz=booth.mains_hz,
        hiss_dbfs=float(hiss),
        rate=booth.rate,
        seed=int(rng.integers(2**31)),
    )


def limit(samples: np.ndarray, rate: int, ceiling_dbfs: float) -> np.ndarray:
    """Samples with their peaks held under ``ceiling_dbfs`` by a look-ahead limiter.

    The gain is the lowest the peaks need within ``LIMITER_S`` either side, smoothed over a window no
    wider than that, so it never lets a peak through and never steps.
    """
    ceiling = 10 ** (ceiling_dbfs / 20)
    need = np.minimum(1.0, ceiling / np.maximum(np.abs(samples), 1e-9))
    if need.min() >= 1.0:
        return samples
    width = max(1, round(LIMITER_S * rate))
    gain = uniform_filter1d(minimum_filter1d(need, 2 * width + 1), width)
    return (samples * gain).astype(np.float32)


def record(chain: Chain, samples: np.ndarray, rate: int) -> tuple[np.ndarray, int]:
    """(samples, rate) as ``chain`` delivers the clean ``samples``: room, microphone and recorder
    (its rate), the preamp's gain to the chain's level, a limiter that holds the peaks under
    ``PEAK_DBFS`` (a hot take loses a dB or so of its level there), then the noise."""
    room, rest = np.random.SeedSequence(chain.seed).generate_state(2)  # the room's response, the noise
    heard, rate = Chain(
        rt60_s=chain.rt60_s,
        direct_to_reverb_db=chain.direct_to_reverb_db,
        band_hz=chain.band_hz,
        colour=chain.colour,
        rate=chain.rate,
        seed=int(room),
    ).apply(gain(samples, -HEADROOM_DB), rate)
    if chain.level_dbfs is not None:
        # at the delivery rate, so that no resampling after it lifts a peak over the ceiling
        heard = limit(gain(heard, chain.level_dbfs - speech_level(heard, rate)), rate, PEAK_DBFS)
    noise = replace(chain, level_dbfs=None, rt60_s=None, band_hz=None, colour=(), rate=None, seed=int(rest))
    return noise.apply(heard, rate)
