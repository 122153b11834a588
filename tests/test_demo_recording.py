"""The demo show's recording chains: booths shared by a session, a chain per shot, a limiter for hot takes."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from a2r.augment import frame_levels, speech_level
from a2r.demo.recording import FLOOR_DBFS, LEVEL_DBFS, PEAK_DBFS, RATES, draw_booth, limit, record, shot_chain
from a2r.demo.speech import SAMPLE_RATE, synthesize


def _floor(chain) -> float:
    """The chain's noise floor: room tone, hum and hiss together."""
    return float(10 * np.log10(sum(10 ** (db / 10) for db in (chain.room_tone_dbfs, chain.hum_dbfs, chain.hiss_dbfs))))


def test_shots_of_a_booth_share_its_room_and_microphone_and_differ_in_level_and_floor():
    rng = np.random.default_rng(0)
    booths = [draw_booth(rng) for _ in range(60)]
    assert {b.rate for b in booths} == set(RATES)
    assert any(b.rt60_s is None for b in booths) and any(b.band_hz is None for b in booths)
    assert all(b.band_hz is not None or b.rate == 48000 for b in booths)
    for booth in booths[:10]:
        chains = [shot_chain(booth, rng) for _ in range(5)]
        for chain in chains:
            assert (chain.rt60_s, chain.band_hz, chain.colour, chain.rate) == (
                booth.rt60_s,
                booth.band_hz,
                booth.colour,
                booth.rate,
            )
            assert LEVEL_DBFS[0] <= chain.level_dbfs <= LEVEL_DBFS[1]
            assert FLOOR_DBFS[0] - 1e-9 <= _floor(chain) <= min(FLOOR_DBFS[1], chain.level_dbfs - 25.0) + 1e-6
            assert 1 <= len(chain.colour) <= 3 and all(2.0 <= abs(db) <= 6.0 for _, db, _ in chain.colour)
        assert max(c.level_dbfs for c in chains) - min(c.level_dbfs for c in chains) <= 3.0
        assert len({c.seed for c in chains}) == 5


def test_the_limiter_holds_peaks_and_leaves_quiet_samples_alone():
    x = synthesize("Bob bought a big blue boat.").samples
    assert limit(x, SAMPLE_RATE, 0.0) is x
    held = limit(x, SAMPLE_RATE, -20.0)
    assert np.abs(held).max() <= 10 ** (-20 / 20) + 1e-6
    quiet = np.abs(x) < 0.01  # far from any peak, most of these keep their value
    assert np.mean(np.isclose(held[quiet], x[quiet], atol=1e-4)) > 0.5


@pytest.mark.parametrize("seed", range(4))
def test_a_recorded_line_has_the_chains_level_and_floor_and_never_clips(seed):
    clean = synthesize("Maybe the big brown boat will float on the lake tomorrow.").samples
    line = np.concatenate([np.zeros(SAMPLE_RATE // 2, np.float32), clean, np.zeros(SAMPLE_RATE // 2, np.float32)])
    rng = np.random.default_rng(seed)
    chain = shot_chain(draw_booth(rng), rng)
    if seed % 2:
        chain = replace(chain, level_dbfs=-10.0)  # a hot take: the limiter's work
    out, rate = record(chain, line, SAMPLE_RATE)
    assert rate == chain.rate and len(out) == round(len(line) * rate / SAMPLE_RATE)
    assert speech_level(out, rate) == pytest.approx(chain.level_dbfs, abs=2.0)
    assert np.abs(out).max() <= 10 ** (PEAK_DBFS / 20) + 0.01
    lead = frame_levels(out[: rate // 2 - rate // 20], rate)  # room tone before the speech
    assert 10 * np.log10(np.mean(10 ** (lead / 10))) == pytest.approx(_floor(chain), abs=1.5)
    again, _ = record(chain, line, SAMPLE_RATE)
    assert np.array_equal(out, again)
