"""How a line was recorded, simulated: level, room tone and hum, a microphone's band and colour, a room's reverb.

One :class:`Chain` describes a recording: ``apply`` turns clean speech into what that chain would
have delivered. The demo show draws a chain per shot to make its deliveries realistic; training
draws chains from :class:`AugmentConfig` so the nets hear each training line through several
microphones and rooms; ``bench/robust.py`` applies fixed chains to held-out lines. Everything is
numpy and scipy on mono float32 samples, and a chain with the same generator state gives the
same samples. ``scipy.signal`` is imported by the filters themselves: it takes a second to import,
and commands that only read the configs here (``a2r retrain``, ``a2r animate``) should not wait.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from a2r.audio_io import resample

LEVEL_FRAME_S = 0.02  # frames of the level measure: 20 ms, as loudness meters use
LEVEL_GATE_DB = 30.0  # frames this far below the loud ones are pauses, not speech


def _db(power: np.ndarray | float) -> np.ndarray | float:
    return 10.0 * np.log10(np.maximum(power, 1e-12))


def frame_levels(samples: np.ndarray, rate: int) -> np.ndarray:
    """(F,) RMS level of each 20 ms frame in dBFS (a full-scale sine is -3 dBFS)."""
    size = max(1, round(LEVEL_FRAME_S * rate))
    usable = len(samples) // size * size
    if usable == 0:
        return np.array([float(_db(np.mean(np.square(samples, dtype=np.float64))))]) if len(samples) else np.zeros(0)
    frames = samples[:usable].astype(np.float64).reshape(-1, size)
    return _db(np.mean(frames**2, axis=1))


def speech_level(samples: np.ndarray, rate: int) -> float:
    """Median level (dBFS) of the frames that carry speech: those within 30 dB of the loudest 5 %."""
    levels = frame_levels(samples, rate)
    if len(levels) == 0:
        return -120.0
    loud = np.percentile(levels, 95)
    return float(np.median(levels[levels >= loud - LEVEL_GATE_DB]))


def gain(samples: np.ndarray, db: float) -> np.ndarray:
    """Samples scaled by ``db`` decibels."""
    return (samples * np.float32(10 ** (db / 20))).astype(np.float32)


def noise(n: int, rate: int, level_dbfs: float, colour: str, rng: np.random.Generator) -> np.ndarray:
    """(n,) noise at an RMS of ``level_dbfs``: ``white``, ``pink`` (1/f) or ``room`` (1/f^2 above 60 Hz,
    the rumble of air handling and traffic that room tone is)."""
    white = rng.standard_normal(n)
    if colour == "white":
        shaped = white
    else:
        spectrum = np.fft.rfft(white)
        f = np.fft.rfftfreq(n, 1 / rate)
        f[0] = f[1] if n > 1 else 1.0
        exponent = {"pink": 0.5, "room": 1.0}[colour]
        spectrum /= np.maximum(f, 60.0) ** exponent
        shaped = np.fft.irfft(spectrum, n)
    rms = np.sqrt(np.mean(shaped**2)) if n else 1.0
    return (shaped / max(rms, 1e-12) * 10 ** (level_dbfs / 20)).astype(np.float32)


def hum(n: int, rate: int, level_dbfs: float, mains_hz: float, phase: float = 0.0) -> np.ndarray:
    """(n,) mains hum at an RMS of ``level_dbfs``: the mains frequency and its odd harmonics, falling off."""
    t = np.arange(n) / rate
    harmonics = [(k, 1.0 / k) for k in (1, 3, 5, 7) if k * mains_hz < rate / 2]
    wave = sum(a * np.sin(2 * np.pi * k * mains_hz * t + k * phase) for k, a in harmonics)
    rms = np.sqrt(np.mean(wave**2)) if n else 1.0
    return (wave / max(rms, 1e-12) * 10 ** (level_dbfs / 20)).astype(np.float32)


def band_limit(samples: np.ndarray, rate: int, low_hz: float, high_hz: float) -> np.ndarray:
    """Samples through a microphone's (or a phone line's) band: 4th-order Butterworth, zero phase."""
    from scipy import signal

    nyquist = rate / 2
    low, high = max(low_hz, 1.0), min(high_hz, 0.95 * nyquist)
    if low >= high:
        raise ValueError(f"band {low_hz:g}-{high_hz:g} Hz is empty at {rate} Hz")
    sos = signal.butter(4, [low, high], btype="bandpass", fs=rate, output="sos")
    return signal.sosfiltfilt(sos, samples).astype(np.float32)


def peaking(samples: np.ndarray, rate: int, centre_hz: float, gain_db: float, q: float) -> np.ndarray:
    """Samples through one peaking equaliser (the Audio EQ Cookbook's biquad): a microphone's colour."""
    from scipy import signal

    if centre_hz >= rate / 2:
        return samples
    a = 10 ** (gain_db / 40)
    w = 2 * np.pi * centre_hz / rate
    alpha = np.sin(w) / (2 * q)
    b = [1 + alpha * a, -2 * np.cos(w), 1 - alpha * a]
    den = [1 + alpha / a, -2 * np.cos(w), 1 - alpha / a]
    return signal.lfilter(np.array(b) / den[0], np.array(den) / den[0], samples).astype(np.float32)


def room_response(rate: int, rt60_s: float, rng: np.random.Generator, direct_to_reverb_db: float = 6.0) -> np.ndarray:
    """A small room's impulse response: the direct sound, then diffuse noise decaying by 60 dB in ``rt60_s``,
    darker as it decays (walls absorb the highs first)."""
    from scipy import signal

    n = max(2, round(rate * rt60_s * 1.2))
    t = np.arange(n) / rate
    tail = rng.standard_normal(n) * 10 ** (-3 * t / rt60_s)  # -60 dB at rt60
    tail[: round(0.004 * rate)] = 0.0  # the first reflections arrive a few ms after the direct sound
    sos = signal.butter(1, min(4000.0, 0.45 * rate), btype="lowpass", fs=rate, output="sos")
    tail = signal.sosfilt(sos, tail)
    energy = np.sum(tail**2)
    tail *= np.sqrt(10 ** (-direct_to_reverb_db / 10) / max(energy, 1e-12))
    tail[0] = 1.0
    return tail.astype(np.float32)


def reverb(
    samples: np.ndarray, rate: int, rt60_s: float, rng: np.random.Generator, direct_to_reverb_db: float = 6.0
) -> np.ndarray:
    """Samples in a room of reverberation time ``rt60_s``, cut to their own length (the tail past the end is lost)."""
    from scipy import signal

    response = room_response(rate, rt60_s, rng, direct_to_reverb_db)
    return signal.fftconvolve(samples, response)[: len(samples)].astype(np.float32)


@dataclass(frozen=True)
class Chain:
    """One recording: what the room, the microphone and the preamp did to the actor's voice.

    Steps run in a recording's order: room (reverb), microphone (band and colour), level (gain to
    ``level_dbfs``, measured on the speech), then the noise the preamp and room add (room tone,
    hum, white hiss; ``None`` leaves one out), and the delivery's sample rate.
    """

    level_dbfs: float | None = None
    rt60_s: float | None = None
    direct_to_reverb_db: float = 6.0
    band_hz: tuple[float, float] | None = None
    colour: tuple[tuple[float, float, float], ...] = ()  # (centre Hz, gain dB, Q) peaking filters
    room_tone_dbfs: float | None = None
    hum_dbfs: float | None = None
    mains_hz: float = 50.0
    hiss_dbfs: float | None = None
    rate: int | None = None  # the delivery's rate; None keeps the input's
    gain_db: float = 0.0  # a fixed gain after levelling (a bench condition), on top of level_dbfs
    seed: int = 0  # of the room's response and the noise, so a chain is reproducible on its own

    def apply(self, samples: np.ndarray, rate: int) -> tuple[np.ndarray, int]:
        """(samples, rate) as this chain would deliver the clean ``samples`` at ``rate``."""
        rng = np.random.default_rng(self.seed)
        out = np.asarray(samples, dtype=np.float32)
        if self.rt60_s:
            out = reverb(out, rate, self.rt60_s, rng, self.direct_to_reverb_db)
        if self.band_hz is not None:
            out = band_limit(out, rate, *self.band_hz)
        for centre, gain_db, q in self.colour:
            out = peaking(out, rate, centre, gain_db, q)
        if self.level_dbfs is not None:
            out = gain(out, self.level_dbfs - speech_level(out, rate))
        out = gain(out, self.gain_db)
        n = len(out)
        if self.room_tone_dbfs is not None:
            out = out + noise(n, rate, self.room_tone_dbfs, "room", rng)
        if self.hum_dbfs is not None:
            out = out + hum(n, rate, self.hum_dbfs, self.mains_hz, float(rng.uniform(0, 2 * np.pi)))
        if self.hiss_dbfs is not None:
            out = out + noise(n, rate, self.hiss_dbfs, "white", rng)
        if self.rate is not None and self.rate != rate:
            out, rate = resample(out, rate, self.rate), self.rate
        return np.clip(out, -1.0, 1.0).astype(np.float32), rate


class AugmentConfig(BaseModel):
    """Training-time recording chains (``augment`` in params.yaml): each training line is heard
    through ``copies`` chains drawn from these ranges, beside its own recording."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    copies: int = Field(3, ge=0)  # chains per training line (0: no augmentation)
    gain_db: tuple[float, float] = (-25.0, 10.0)  # level change from the delivery's own
    snr_db: tuple[float, float] = (5.0, 50.0)  # speech level over the added noise
    reverb_share: float = Field(0.5, ge=0, le=1)
    rt60_s: tuple[float, float] = (0.15, 0.7)
    band_share: float = Field(0.5, ge=0, le=1)  # share of chains band-limited
    low_hz: tuple[float, float] = (60.0, 400.0)
    high_hz: tuple[float, float] = (3000.0, 8000.0)
    colour_db: float = Field(6.0, ge=0)  # largest boost or cut of a microphone's colour
    warp: tuple[float, float] = (0.88, 1.14)  # voices with formants this many times higher (VTLP)


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(rng.uniform(*bounds))


def draw_chain(rng: np.random.Generator, config: AugmentConfig, level_dbfs: float) -> Chain:
    """A random recording chain for training, for a line whose speech is at ``level_dbfs``.

    The noise is set by its SNR against the line's new level, split between room tone, hum and hiss
    at random, so the nets meet every kind of floor at every depth.
    """
    target = level_dbfs + _uniform(rng, config.gain_db)
    floor = target - _uniform(rng, config.snr_db)
    kinds = rng.dirichlet(np.ones(3))  # shares of the noise power
    tone, mains, hiss = (floor + 10 * np.log10(max(share, 1e-3)) for share in kinds)
    colour = tuple(
        (float(np.exp(rng.uniform(np.log(150), np.log(7000)))), _uniform(rng, (-1, 1)) * config.colour_db, 1.0)
        for _ in range(int(rng.integers(0, 3)))
    )
    band = (_uniform(rng, config.low_hz), _uniform(rng, config.high_hz)) if rng.random() < config.band_share else None
    return Chain(
        level_dbfs=target,
        rt60_s=_uniform(rng, config.rt60_s) if rng.random() < config.reverb_share else None,
        direct_to_reverb_db=_uniform(rng, (0.0, 10.0)),
        band_hz=band,
        colour=colour,
        room_tone_dbfs=float(tone),
        hum_dbfs=float(mains),
        mains_hz=float(rng.choice([50.0, 60.0])),
        hiss_dbfs=float(hiss),
        seed=int(rng.integers(2**31)),
    )
