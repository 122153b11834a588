"""Audio features for the nets: a log-mel spectrogram whose columns are aligned to animation frames.

The mel hop is chosen so that exactly ``mels_per_frame`` columns fall in one animation frame at
the character's fps: the audio is resampled to ``hop * fps * mels_per_frame`` Hz, near
``sample_rate``. A shot's features are one array of its frames' windows laid end to end with
their overlap shared: frame ``i`` of the shot sees columns ``[i * mpf, i * mpf + window)``, the
window centred on the frame's time. Nets run on whole shots (or chunks) of this array, so the
STFT runs once per shot, never per window. Levels are relative to the line's own speech level, so
the nets hear the words, not how loud the microphone was set. Spectrograms are cached by the
audio's sha256, the settings and (training's augmented copies) the recording chain, as ``.npy``
files read without pickle.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from a2r.atomic import atomic_path
from a2r.audio_io import Audio, AudioError, load_audio, resample
from a2r.augment import Chain

SILENCE_DB = -100.0  # log-mel value of digital silence (the floor of ``power_to_db`` below)


class FeatureConfig(BaseModel):
    """Settings of the log-mel features (``features`` in params.yaml)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    sample_rate: int = Field(16000, gt=0)  # nominal rate; the real one is aligned to the fps
    n_mels: int = Field(40, gt=0)
    n_fft: int = Field(512, gt=0)
    mels_per_frame: int = Field(4, gt=0)  # mel columns per animation frame
    window_frames: int = Field(12, ge=2)  # animation frames one window spans (0.5 s at 24 fps)
    fmin: float = Field(60.0, ge=0)
    fmax: float = Field(7600.0, gt=0)
    # "line": levels relative to the line's own speech level, so a quiet or loud recording of the
    # same words looks the same; "absolute": dB as recorded.
    level: Literal["line", "absolute"] = "line"
    floor_db: float = Field(60.0, gt=0)  # "line": how far below the speech level anything is kept

    @model_validator(mode="after")
    def _check(self) -> FeatureConfig:
        if self.window_frames % 2:
            raise ValueError("window_frames must be even (the window is centred on its frame)")
        if self.fmax > self.sample_rate / 2:
            raise ValueError(f"fmax {self.fmax:g} is above the Nyquist frequency of {self.sample_rate} Hz")
        return self

    @property
    def silence(self) -> float:
        """What a column of digital silence (or audio outside the line) holds."""
        return -self.floor_db if self.level == "line" else SILENCE_DB

    @property
    def window(self) -> int:
        """Mel columns in one frame's window (odd, so it has a centre column)."""
        return self.window_frames * self.mels_per_frame + 1

    def hop(self, fps: float) -> int:
        """Samples per mel column at ``fps``."""
        return max(1, round(self.sample_rate / (fps * self.mels_per_frame)))

    def rate(self, fps: float) -> int:
        """The sample rate the audio is resampled to, so the hop lands on frame boundaries."""
        return round(self.hop(fps) * fps * self.mels_per_frame)

    def digest(self, fps: float) -> str:
        """Names a cached spectrogram: every setting that changes it."""
        return hashlib.sha256(
            json.dumps([self.model_dump(), self.rate(fps), self.hop(fps)], sort_keys=True).encode()
        ).hexdigest()[:16]


def mel_filters(fps: float, config: FeatureConfig) -> np.ndarray:
    """(n_mels, n_fft // 2 + 1) librosa's Slaney mel filterbank at the features' rate for ``fps``.

    A bundle keeps the filterbank it was trained with, so animation needs no librosa (whose import
    and numba compilation cost seconds in a new process).
    """
    import librosa

    rate = config.rate(fps)
    filters = librosa.filters.mel(sr=rate, n_fft=config.n_fft, n_mels=config.n_mels, fmin=config.fmin, fmax=config.fmax)
    return filters.astype(np.float32)


def log_mel(samples: np.ndarray, hop: int, config: FeatureConfig, filters: np.ndarray) -> np.ndarray:
    """(n_mels, M) log-mel power in dB; column j is centred on sample ``j * hop``.

    librosa's melspectrogram (centred frames, zero padding, periodic Hann window, power 2) in numpy.
    """
    n_fft = config.n_fft
    padded = np.pad(np.asarray(samples, dtype=np.float32), n_fft // 2)
    if len(padded) < n_fft:
        padded = np.pad(padded, (0, n_fft - len(padded)))
    frames = np.lib.stride_tricks.sliding_window_view(padded, n_fft)[::hop]  # (M, n_fft), views
    window = (0.5 - 0.5 * np.cos(2 * np.pi * np.arange(n_fft) / n_fft)).astype(np.float32)  # periodic Hann
    import torch  # its FFT is several times numpy's on these frames, and the nets have loaded it anyway

    spectrum = torch.fft.rfft(torch.from_numpy(frames * window), dim=1)  # (M, n_fft // 2 + 1)
    power = (spectrum.real**2 + spectrum.imag**2).numpy()
    mel = filters @ power.T  # (n_mels, M)
    return (10.0 * np.log10(np.maximum(mel, 10 ** (SILENCE_DB / 10)))).astype(np.float32)


LEVEL_PERCENTILE = 90  # of the columns' loudness: the level of the line's speech, whatever share pauses take


def line_level(mel: np.ndarray, config: FeatureConfig) -> np.ndarray:
    """(n_mels, M) a line's log-mel as ``config.level`` asks: relative to the line's speech level
    (the 90th percentile of its columns' loudness), floored ``floor_db`` below it; or as it is."""
    if config.level == "absolute" or mel.shape[1] == 0:
        return mel
    loudness = 10.0 * np.log10(np.sum(10.0 ** (mel.astype(np.float64) / 10.0), axis=0))  # (M,) dB
    reference = np.percentile(loudness, LEVEL_PERCENTILE)
    return np.maximum(mel - np.float32(reference), np.float32(-config.floor_db)).astype(np.float32)


def spectrogram(audio: Audio, fps: float, config: FeatureConfig, filters: np.ndarray) -> np.ndarray:
    """(n_mels, M) log-mel of decoded audio at the level ``config`` asks, resampled first to the
    features' rate for ``fps``."""
    rate = config.rate(fps)
    samples = audio.samples if audio.sample_rate == rate else resample(audio.samples, audio.sample_rate, rate)
    return line_level(log_mel(samples, config.hop(fps), config, filters), config)


def frame_windows(
    mel: np.ndarray,
    fps: float,
    config: FeatureConfig,
    *,
    n_frames: int,
    offset_s: float = 0.0,
    stats: MelStats | None = None,
) -> np.ndarray:
    """(n_mels, (n_frames - 1) * mpf + window): the shot's windows, frame i centred at column i * mpf + W // 2,
    normalised by ``stats`` when given.

    Frame ``i`` is at audio time ``offset_s + i / fps``; columns before the audio or after its
    end are silence, so a window at a shot's edge sees what the microphone heard: nothing.
    """
    times = column_times(n_frames, fps, offset_s, config)
    index = np.rint(times * config.rate(fps) / config.hop(fps)).astype(np.int64)
    inside = (index >= 0) & (index < mel.shape[1])
    out = np.full((mel.shape[0], len(times)), config.silence, dtype=np.float32)
    out[:, inside] = mel[:, index[inside]]
    return out if stats is None else stats.apply(out)


def frames_of(duration_s: float, fps: float) -> int:
    """How many animation frames a line of ``duration_s`` seconds spans (frame 0 at its start)."""
    return int(np.floor(duration_s * fps + 1e-9)) + 1


def shot_features(
    audio: str | Path | Audio,
    fps: float,
    config: FeatureConfig,
    *,
    filters: np.ndarray,
    n_frames: int | None = None,
    offset_s: float = 0.0,
    stats: MelStats | None = None,
    cache: FeatureCache | None = None,
    sha256: str | None = None,
) -> np.ndarray:
    """A line's windows for the nets: the one feature path of training, evaluation and animation.

    ``audio`` is a file or decoded samples; a file whose ``sha256`` is known goes through ``cache``
    when given (training's shots). Frames default to those the audio spans; ``stats`` normalises
    (training fits them first, on the raw windows of its shots).
    """
    if cache is not None and sha256 is not None and n_frames is not None and not isinstance(audio, Audio):
        mel = cache.spectrogram(Path(audio), sha256, fps, config, filters)
    else:
        decoded = audio if isinstance(audio, Audio) else load_audio(audio, sample_rate=None)
        mel = spectrogram(decoded, fps, config, filters)
        n_frames = n_frames if n_frames is not None else frames_of(decoded.duration_s, fps)
    return frame_windows(mel, fps, config, n_frames=n_frames, offset_s=offset_s, stats=stats)


def column_times(n_frames: int, fps: float, offset_s: float, config: FeatureConfig) -> np.ndarray:
    """((n_frames - 1) * mpf + window,) the audio time (s) each column of a shot's windows array
    stands for: frame ``i`` at ``offset_s + i / fps`` is the centre of columns ``[i * mpf, i * mpf + window)``."""
    mpf = config.mels_per_frame
    columns = np.arange((n_frames - 1) * mpf + config.window) - config.window // 2  # relative to frame 0's centre
    return offset_s + columns / (fps * mpf)


@dataclass(frozen=True)
class FeatureCache:
    """Spectrograms on disk, one ``.npy`` per audio sha256, settings, filterbank and recording chain."""

    folder: Path

    def spectrogram(
        self,
        audio_path: Path,
        audio_sha256: str,
        fps: float,
        config: FeatureConfig,
        filters: np.ndarray,
        chain: tuple[str, Callable[[Audio], Chain]] | None = None,
    ) -> np.ndarray:
        """The (n_mels, M) log-mel of an audio file at ``fps``, computed once and then read back;
        AudioError when the file is no longer the one whose sha256 the caller knows.

        ``chain`` (a name that determines it, and how to draw it for the decoded audio) hears the
        file through a simulated recording chain first: training's augmented copies.
        """
        digest = hashlib.sha256(filters.tobytes()).hexdigest()[:8]
        heard = f"-{hashlib.sha256(chain[0].encode()).hexdigest()[:12]}" if chain else ""
        path = self.folder / f"{audio_sha256}-{config.digest(fps)}-{digest}{heard}.npy"
        if path.is_file():
            return np.load(path, allow_pickle=False)
        audio = load_audio(audio_path, sample_rate=None)
        if audio.info.sha256 != audio_sha256:
            raise AudioError(
                audio_path,
                f"changed since ingest (sha256 {audio.info.sha256[:12]}, the tables say {audio_sha256[:12]})",
                "audio.changed",
            )
        if chain:
            samples, rate = chain[1](audio).apply(audio.samples, audio.sample_rate)
            audio = replace(audio, samples=samples, sample_rate=rate)
        mel = spectrogram(audio, fps, config, filters)
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as handle:
                np.save(handle, mel, allow_pickle=False)
        return mel


def warped_filters(filters: np.ndarray, factor: float) -> np.ndarray:
    """(n_mels, n_bins) a filterbank whose bands sit ``factor`` times higher: it hears a voice whose
    formants and pitch are ``factor`` times higher as ``filters`` hears the original (VTLP)."""
    bins = np.arange(filters.shape[1], dtype=np.float64)
    return np.stack([np.interp(bins / factor, bins, row) for row in filters]).astype(np.float32)


@dataclass(frozen=True)
class MelStats:
    """Per-mel-bin mean and standard deviation, measured on training shots only."""

    mean: np.ndarray  # (n_mels,)
    std: np.ndarray  # (n_mels,)

    @classmethod
    def fit(cls, windows: list[np.ndarray]) -> MelStats:
        stacked = np.concatenate(windows, axis=1)  # (n_mels, total columns)
        return cls(stacked.mean(axis=1), np.maximum(stacked.std(axis=1), 1e-3))

    def apply(self, windows: np.ndarray) -> np.ndarray:
        return ((windows - self.mean[:, None]) / self.std[:, None]).astype(np.float32)

    def to_json(self) -> dict:
        return {"mean": self.mean.tolist(), "std": self.std.tolist()}

    @classmethod
    def from_json(cls, data: dict) -> MelStats:
        return cls(np.asarray(data["mean"], dtype=np.float32), np.asarray(data["std"], dtype=np.float32))
