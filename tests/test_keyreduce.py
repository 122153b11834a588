"""Key reduction keeps every frame within the tolerance with far fewer keys than frames."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from a2r.curves import Clip, Curve, Key, Tangent
from a2r.keyreduce import ReduceConfig, reduce_clip, reduce_curve, reduce_values


def animator_curve(n_keys: int = 30, spacing: int = 5, seed: int = 0) -> Curve:
    rng = np.random.default_rng(seed)
    kinds = [Tangent.AUTO, Tangent.SPLINE, Tangent.FLAT, Tangent.CLAMPED]
    keys = tuple(Key(float(i * spacing), float(rng.uniform(-1, 1)), kinds[i % 4], kinds[i % 4]) for i in range(n_keys))
    return Curve(keys)


def test_reduction_of_a_keyed_curve_finds_about_as_many_keys_as_the_animator_set():
    curve = animator_curve()
    frames = np.arange(0, curve.keys[-1].time + 1)
    dense = curve.sample(frames)
    result = reduce_values(dense, config=ReduceConfig(tolerance=1e-3))
    assert result.max_error <= 1e-3
    assert np.abs(result.curve.sample(frames) - dense).max() <= 1e-3 + 1e-12
    assert result.keys <= len(curve.keys) * 1.3
    assert result.keys < len(frames) / 3


def test_noisy_motion_is_reduced_within_the_tolerance():
    rng = np.random.default_rng(3)
    t = np.arange(600)
    dense = np.sin(t / 11.0) + 0.4 * np.sin(t / 4.3) + 0.005 * rng.standard_normal(len(t))
    result = reduce_values(dense, start_frame=100.0, config=ReduceConfig(tolerance=0.02))
    assert result.curve.keys[0].time == 100.0 and result.curve.keys[-1].time == 699.0
    assert np.abs(result.curve.sample(t + 100.0) - dense).max() <= 0.02 + 1e-12
    assert result.keys < len(t) / 4


def test_tighter_tolerance_costs_more_keys():
    dense = animator_curve(seed=5).sample(np.arange(0, 146.0))
    loose = reduce_values(dense, config=ReduceConfig(tolerance=0.05)).keys
    tight = reduce_values(dense, config=ReduceConfig(tolerance=1e-4)).keys
    assert loose < tight


def test_tangents_are_unified_where_the_motion_allows_and_broken_at_a_corner():
    # A triangle wave has real corners: keys there need broken tangents, the others do not.
    t = np.arange(0, 41.0)
    dense = np.abs(((t / 10.0) % 2) - 1)
    result = reduce_values(dense, config=ReduceConfig(tolerance=1e-6))
    by_frame = {k.time: k for k in result.curve.keys}
    assert by_frame[10.0].tan_locked is False
    assert by_frame[10.0].in_tangent[1] == pytest.approx(-0.1) and by_frame[10.0].out_tangent[1] == pytest.approx(0.1)
    assert result.keys == 5


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-10, 10, allow_nan=False), min_size=1, max_size=120), st.floats(1e-4, 1.0))
def test_any_samples_reduce_within_the_tolerance(samples, tolerance):
    dense = np.array(samples)
    result = reduce_values(dense, config=ReduceConfig(tolerance=tolerance, max_gap=24))
    frames = np.arange(len(dense), dtype=float)
    assert np.abs(result.curve.sample(frames) - dense).max() <= tolerance + 1e-9
    assert result.curve.keys[0].time == 0.0 and result.curve.keys[-1].time == len(dense) - 1


def test_reduce_clip_uses_a_share_of_each_curves_range():
    big = Curve(tuple(Key(float(f), 100.0 * np.sin(f / 6.0), Tangent.SPLINE, Tangent.SPLINE) for f in range(0, 60, 3)))
    small = Curve(tuple(Key(k.time, k.value / 100.0, Tangent.SPLINE, Tangent.SPLINE) for k in big.keys))
    reduced, rows = reduce_clip(Clip(24.0, {"a.big": big, "a.small": small}), 1e-3)
    assert [r.keys_after for r in rows][0] == [r.keys_after for r in rows][1]
    assert all(r.max_error <= 1e-3 for r in rows)
    assert reduce_curve(big).curve.kind is big.kind


def test_bad_samples_are_refused():
    with pytest.raises(ValueError, match="non-finite"):
        reduce_values(np.array([0.0, np.nan]))
    with pytest.raises(ValueError, match="non-empty"):
        reduce_values(np.array([]))
