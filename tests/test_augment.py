"""Simulated recording chains: each step does what it says, measured on the samples, and is reproducible."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from a2r.augment import (
    AugmentConfig,
    Chain,
    band_limit,
    draw_chain,
    frame_levels,
    hum,
    noise,
    room_response,
    speech_level,
)

RATE = 22050


def speech_like(seconds: float = 3.0, seed: int = 0) -> np.ndarray:
    """Harmonic bursts (a voice at 140 Hz) with pauses of digital silence between them."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(RATE * seconds)) / RATE
    voiced = sum(np.sin(2 * np.pi * 140 * k * t + rng.uniform(0, 6)) / k for k in range(1, 30))
    return (0.05 * voiced * (np.sin(2 * np.pi * 1.2 * t) > -0.3)).astype(np.float32)


def band_energy(samples: np.ndarray, rate: int, low: float, high: float) -> float:
    f, power = signal.welch(samples, rate, nperseg=2048)
    return float(power[(f >= low) & (f < high)].sum())


def test_speech_level_is_the_level_of_the_speech_not_of_the_pauses():
    x = speech_like()
    loud = frame_levels(x, RATE)
    assert speech_level(x, RATE) == pytest.approx(np.median(loud[loud > -100]), abs=1.0)
    padded = np.concatenate([np.zeros(RATE * 3, np.float32), x])  # half the line silent
    assert speech_level(padded, RATE) == pytest.approx(speech_level(x, RATE), abs=0.5)


@pytest.mark.parametrize("target", [-35.0, -20.0, -10.0])
def test_chain_sets_the_speech_level(target):
    out, rate = Chain(level_dbfs=target).apply(speech_like(), RATE)
    assert rate == RATE
    assert speech_level(out, rate) == pytest.approx(target, abs=0.05)


@pytest.mark.parametrize("colour", ["white", "pink", "room"])
def test_noise_has_its_level_and_colour(colour):
    n = noise(RATE * 4, RATE, -45.0, colour, np.random.default_rng(0))
    assert 10 * np.log10(np.mean(n.astype(np.float64) ** 2)) == pytest.approx(-45.0, abs=0.01)
    low, high = band_energy(n, RATE, 100, 400), band_energy(n, RATE, 4000, 4300)
    ratio = low / high
    assert {"white": 0.5 < ratio < 2, "pink": 5 < ratio < 30, "room": ratio > 50}[colour]


def test_hum_is_the_mains_and_its_odd_harmonics():
    h = hum(RATE * 2, RATE, -50.0, 60.0)
    assert 10 * np.log10(np.mean(h.astype(np.float64) ** 2)) == pytest.approx(-50.0, abs=0.01)
    assert band_energy(h, RATE, 50, 70) > 100 * band_energy(h, RATE, 110, 130)  # no even harmonic
    assert band_energy(h, RATE, 170, 190) > 100 * band_energy(h, RATE, 230, 250)


def test_band_limit_removes_what_is_outside_the_band():
    x = noise(RATE * 2, RATE, -20.0, "white", np.random.default_rng(1))
    y = band_limit(x, RATE, 300.0, 3400.0)
    assert band_energy(y, RATE, 800, 2500) > 0.8 * band_energy(x, RATE, 800, 2500)
    assert band_energy(y, RATE, 6000, 9000) < 1e-3 * band_energy(x, RATE, 6000, 9000)
    with pytest.raises(ValueError, match="empty"):
        band_limit(x, 8000, 5000.0, 6000.0)


@pytest.mark.parametrize("rt60", [0.2, 0.6])
def test_room_response_decays_by_60_db_in_its_rt60(rt60):
    response = room_response(RATE, rt60, np.random.default_rng(2)).astype(np.float64)
    assert response[0] == 1.0
    energy = np.cumsum(response[1:][::-1] ** 2)[::-1]  # Schroeder's backward integral of the tail
    decay = 10 * np.log10(energy / energy[0])
    t_20 = np.argmax(decay < -20) / RATE  # extrapolated from the first 20 dB, as T20 measures it
    assert 3 * t_20 == pytest.approx(rt60, rel=0.2)


def test_chain_is_reproducible_and_changes_the_rate():
    chain = Chain(rt60_s=0.3, band_hz=(80, 8000), colour=((1000, 4, 1),), hiss_dbfs=-60, hum_dbfs=-70, rate=16000)
    a, rate = chain.apply(speech_like(), RATE)
    b, _ = chain.apply(speech_like(), RATE)
    c, _ = Chain(**{**chain.__dict__, "seed": 7}).apply(speech_like(), RATE)
    assert rate == 16000 and len(a) == round(len(speech_like()) * 16000 / RATE)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_drawn_chains_stay_in_their_ranges():
    config = AugmentConfig()
    rng = np.random.default_rng(3)
    chains = [draw_chain(rng, config, -20.0) for _ in range(200)]
    gains = [c.level_dbfs + 20 for c in chains]
    assert min(gains) >= config.gain_db[0] and max(gains) <= config.gain_db[1]
    for c in chains:
        total = 10 * np.log10(sum(10 ** (x / 10) for x in (c.room_tone_dbfs, c.hum_dbfs, c.hiss_dbfs)))
        assert config.snr_db[0] - 0.05 <= c.level_dbfs - total <= config.snr_db[1] + 0.05
    assert 0.35 < np.mean([c.rt60_s is not None for c in chains]) < 0.65
    assert 0.35 < np.mean([c.band_hz is not None for c in chains]) < 0.65


def test_training_shots_are_heard_through_other_recordings(trainable_project, tmp_path):
    """Each training shot gets its copies (shaped like its windows, unlike them, the same on a second
    load), and validation and held-out shots none: they are scored as delivered."""
    from a2r.audio import FeatureCache, FeatureConfig
    from a2r.dataset import load_region
    from a2r.layout import ProjectPaths
    from a2r.rig import load_registry

    rig = load_registry(trainable_project / "registry")["mira"]

    def load(seed: int):
        cache = FeatureCache(tmp_path / "features")
        config = AugmentConfig(copies=2)
        paths = ProjectPaths.at(trainable_project)
        return load_region(paths, rig, "mouth", FeatureConfig(), 0.2, cache, augment=config, seed=seed)

    data, again, other = load(0), load(0), load(1)
    assert data.train and all(len(s.heard) == 2 for s in data.train)
    assert not any(s.heard for s in data.val + data.test)
    for shot, same, reseeded in zip(data.train, again.train, other.train):
        assert all(h.shape == shot.windows.shape for h in shot.heard)
        assert all(np.abs(h - shot.windows).mean() > 0.05 for h in shot.heard)
        assert all(np.array_equal(a, b) for a, b in zip(shot.heard, same.heard))
        assert not np.array_equal(shot.heard[0], reseeded.heard[0])
