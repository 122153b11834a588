"""Audio features: mel columns aligned to animation frames, windows centred on frames, the cache."""

from __future__ import annotations

import numpy as np
import pytest
import soundfile as sf

from a2r.audio import (
    SILENCE_DB,
    FeatureCache,
    FeatureConfig,
    MelStats,
    frame_windows,
    line_level,
    log_mel,
    mel_filters,
    shot_features,
)
from a2r.audio_io import AudioError, load_audio


@pytest.mark.parametrize("fps", [24.0, 25.0, 30.0, 48.0])
def test_hop_lands_on_frame_boundaries(fps):
    config = FeatureConfig()
    rate, hop = config.rate(fps), config.hop(fps)
    assert abs(rate - config.sample_rate) / config.sample_rate < 0.01  # close to the nominal rate
    assert hop * config.mels_per_frame * fps == rate  # exactly mels_per_frame columns per frame


def click_track(path, rate: int, seconds: float, at_s: float) -> None:
    samples = np.zeros(int(rate * seconds), dtype=np.float32)
    start = int(at_s * rate)
    samples[start : start + 64] = 0.8 * np.sin(np.arange(64) * 0.7)
    sf.write(path, samples, rate, subtype="PCM_16")


@pytest.mark.parametrize("fps, offset_s", [(24.0, 0.0), (30.0, 0.0), (24.0, 0.25), (23.976, 0.0)])
def test_each_frame_window_is_centred_on_its_time(tmp_path, fps, offset_s):
    """A click at the time of frame 70 peaks in the centre column of frame 70's window (NTSC film too)."""
    config = FeatureConfig()
    wav = tmp_path / "click.wav"
    click_track(wav, 22050, 4.0, offset_s + 70 / fps)
    windows = shot_features(wav, fps, config, filters=mel_filters(fps, config), n_frames=80, offset_s=offset_s)
    assert windows.shape == (config.n_mels, 79 * config.mels_per_frame + config.window)
    loudest = int(np.argmax(windows.mean(axis=0)))
    centre_of_frame_70 = 70 * config.mels_per_frame + config.window // 2
    assert abs(loudest - centre_of_frame_70) <= 1


def test_windows_outside_the_audio_are_silence(tmp_path):
    config = FeatureConfig()
    wav = tmp_path / "short.wav"
    click_track(wav, 16000, 0.5, 0.2)
    windows = shot_features(wav, 24.0, config, filters=mel_filters(24.0, config), n_frames=24)
    half = config.window // 2
    assert (windows[:, : half - 2] == config.silence).all()  # before the audio starts
    assert (windows[:, -5:] == config.silence).all()  # a second of frames, half a second of audio
    assert config.silence == -config.floor_db
    assert FeatureConfig(level="absolute").silence == SILENCE_DB


def test_cache_computes_once_and_refuses_changed_audio(tmp_path):
    config = FeatureConfig()
    wav = tmp_path / "a.wav"
    click_track(wav, 16000, 1.0, 0.3)
    sha = load_audio(wav, sample_rate=16000).info.sha256
    cache = FeatureCache(tmp_path / "cache")
    first = cache.spectrogram(wav, sha, 24.0, config, mel_filters(24.0, config))
    [stored] = list((tmp_path / "cache").glob("*.npy"))
    stamp = stored.stat().st_mtime_ns
    again = cache.spectrogram(wav, sha, 24.0, config, mel_filters(24.0, config))
    np.testing.assert_array_equal(first, again)
    assert stored.stat().st_mtime_ns == stamp  # read back, not recomputed
    other = cache.spectrogram(wav, sha, 30.0, config, mel_filters(30.0, config))  # another fps is another spectrogram
    assert other.shape[1] != first.shape[1] and len(list((tmp_path / "cache").glob("*.npy"))) == 2
    click_track(wav, 16000, 1.0, 0.6)
    with pytest.raises(AudioError, match="a.wav: changed since ingest") as refused:
        FeatureCache(tmp_path / "fresh").spectrogram(wav, sha, 24.0, config, mel_filters(24.0, config))
    assert refused.value.check == "audio.changed"


def test_settings_are_checked():
    with pytest.raises(ValueError, match="even"):
        FeatureConfig(window_frames=11)
    with pytest.raises(ValueError, match="Nyquist"):
        FeatureConfig(sample_rate=8000, fmax=7600)


def test_mel_stats_normalise_and_round_trip_through_json():
    rng = np.random.default_rng(0)
    windows = [rng.normal(3.0, 2.0, size=(4, 100)).astype(np.float32) for _ in range(3)]
    stats = MelStats.fit(windows)
    normalised = stats.apply(np.concatenate(windows, axis=1))
    np.testing.assert_allclose(normalised.mean(axis=1), 0, atol=1e-5)
    np.testing.assert_allclose(normalised.std(axis=1), 1, atol=1e-4)
    again = MelStats.from_json(stats.to_json())
    np.testing.assert_allclose(again.apply(windows[0]), stats.apply(windows[0]), rtol=1e-6)


@pytest.mark.parametrize("fps", [24.0, 30.0])
def test_log_mel_is_librosas_melspectrogram_in_decibels(fps):
    """The numpy STFT gives librosa's log-mel (centred, zero-padded, periodic Hann, power 2, Slaney mels)."""
    import librosa

    config = FeatureConfig()
    rate, hop = config.rate(fps), config.hop(fps)
    rng = np.random.default_rng(1)
    samples = (0.3 * np.sin(np.arange(rate * 2) * 0.05) + 0.05 * rng.standard_normal(rate * 2)).astype(np.float32)
    samples[: rate // 4] = 0  # digital silence too
    expected = librosa.power_to_db(
        librosa.feature.melspectrogram(
            y=samples,
            sr=rate,
            n_fft=config.n_fft,
            hop_length=hop,
            n_mels=config.n_mels,
            fmin=config.fmin,
            fmax=config.fmax,
        ),
        ref=1.0,
        amin=10 ** (SILENCE_DB / 10),
        top_db=None,
    )
    ours = log_mel(samples, hop, config, mel_filters(fps, config))
    assert ours.shape == expected.shape
    np.testing.assert_allclose(ours, expected, atol=2e-3)


def test_a_file_and_its_decoded_samples_give_the_same_windows(tmp_path):
    config = FeatureConfig()
    wav = tmp_path / "line.wav"
    click_track(wav, 44100, 1.3, 0.6)
    filters = mel_filters(24.0, config)
    from_file = shot_features(wav, 24.0, config, filters=filters)
    from_samples = shot_features(load_audio(wav, sample_rate=None), 24.0, config, filters=filters)
    cached = shot_features(
        wav,
        24.0,
        config,
        filters=filters,
        n_frames=from_file.shape[1] // 4 - 11,
        cache=FeatureCache(tmp_path / "c"),
        sha256=load_audio(wav, sample_rate=None).info.sha256,
    )
    np.testing.assert_array_equal(from_file, from_samples)
    np.testing.assert_array_equal(from_file, cached)
    assert from_file.shape[1] == (32 - 1) * config.mels_per_frame + config.window  # 1.3 s at 24 fps: frames 0..31
    stats = MelStats.fit([from_file])
    np.testing.assert_array_equal(
        shot_features(wav, 24.0, config, filters=filters, stats=stats), stats.apply(from_file)
    )
    mel = log_mel(load_audio(wav, sample_rate=config.rate(24.0)).samples, config.hop(24.0), config, filters)
    np.testing.assert_array_equal(frame_windows(line_level(mel, config), 24.0, config, n_frames=32), from_file)


def speech_like(rate: int, seconds: float, seed: int = 0) -> np.ndarray:
    """Bursts of harmonic sound with pauses between them, at about -20 dBFS."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(rate * seconds)) / rate
    voiced = sum(np.sin(2 * np.pi * 140 * k * t + rng.uniform(0, 6)) / k for k in range(1, 20))
    envelope = (np.sin(2 * np.pi * 1.5 * t) > -0.2).astype(float)
    return (0.05 * voiced * envelope).astype(np.float32)


def test_line_level_features_do_not_depend_on_the_recording_level():
    """The same words 20 dB quieter or 6 dB louder give the same features; as recorded, they do not."""
    from a2r.augment import gain

    config = FeatureConfig()
    filters = mel_filters(24.0, config)
    samples = speech_like(config.rate(24.0), 3.0)
    hop = config.hop(24.0)

    def features(x: np.ndarray, level: str) -> np.ndarray:
        chosen = FeatureConfig(level=level)
        return line_level(log_mel(x, hop, chosen, filters), chosen)

    for db in (-20.0, 6.0):
        louder = gain(samples, db)
        assert np.abs(features(louder, "line") - features(samples, "line")).max() < 0.05
        recorded, original = features(louder, "absolute"), features(samples, "absolute")
        heard = original > -60  # the speech, above the floor of digital silence
        assert np.median(recorded[heard] - original[heard]) == pytest.approx(db, abs=0.1)
    relative = features(samples, "line")
    assert relative.min() >= -config.floor_db and np.percentile(relative.max(axis=0), 90) < 0


def test_warped_filters_move_every_band_by_the_factor():
    from a2r.audio import warped_filters

    config = FeatureConfig()
    filters = mel_filters(24.0, config)
    for factor in (0.9, 1.1):
        warped = warped_filters(filters, factor)
        assert warped.shape == filters.shape
        peaks, moved = filters.argmax(axis=1), warped.argmax(axis=1)
        inside = factor * peaks < filters.shape[1] - 2
        assert np.all(np.abs(moved[inside] - factor * peaks[inside]) <= 1.5)
    assert np.allclose(warped_filters(filters, 1.0), filters)


def test_cache_keeps_each_recording_chain_apart(tmp_path):
    """A chain is heard once and read back; another chain, or none, is another spectrogram."""
    from a2r.augment import Chain

    config = FeatureConfig()
    wav = tmp_path / "line.wav"
    sf.write(wav, speech_like(22050, 2.0), 22050, subtype="PCM_16")
    sha = load_audio(wav, sample_rate=None).info.sha256
    cache, filters = FeatureCache(tmp_path / "features"), mel_filters(24.0, config)
    drawn = []

    def noisy(audio):
        drawn.append(audio.sample_rate)
        return Chain(hiss_dbfs=-30.0, seed=1)

    heard = cache.spectrogram(wav, sha, 24.0, config, filters, chain=("hiss -30", noisy))
    again = cache.spectrogram(wav, sha, 24.0, config, filters, chain=("hiss -30", noisy))
    clean = cache.spectrogram(wav, sha, 24.0, config, filters)
    assert drawn == [22050]  # drawn once, for the decoded delivery; then read back
    assert np.array_equal(heard, again)
    assert np.abs(heard - clean).mean() > 1.0  # the hiss fills the pauses
    assert len(list((tmp_path / "features").glob("*.npy"))) == 2
