"""Evaluation metrics on hand-made cases where the right answer is known."""

from __future__ import annotations

import numpy as np
import pytest

from a2r.bundle import Prediction
from a2r.dataset import ShotData
from a2r.evaluation import (
    ShotResult,
    closed_share,
    error_breakdown,
    evaluate,
    frame_features,
    key_scores,
    match_keys,
    pause_frames,
    pause_metrics,
    pause_spans,
    ridge_baseline,
    rmse,
)
from tests.test_nets import FEATURES, toy_region

PAUSE_KEYS = {
    "speech_pause_motion_ratio",
    "speech_pause_motion_ratio_dense",
    "speech_pause_motion_ratio_animator",
    "pause_rmse",
    "pause_rmse_delivered",
}


def test_match_keys_pairs_one_to_one_within_a_frame():
    assert match_keys(np.array([1, 5, 9]), np.array([2, 5, 12])) == 2
    assert match_keys(np.array([4, 5]), np.array([5])) == 1  # one animator key, one match
    assert match_keys(np.array([0, 3]), np.array([1, 2])) == 2  # 0-1 and 3-2
    assert match_keys(np.array([], dtype=int), np.array([3])) == 0


def test_key_scores_average_f1_over_keyed_controllers_and_pool_density():
    truth = np.zeros((20, 3), dtype=bool)
    truth[[2, 10], 0] = True
    truth[[5], 1] = True  # controller 2 is never keyed: left out of the F1 mean
    predicted = [[np.array([3, 10]), np.array([15]), np.array([7])]]
    f1, density = key_scores(predicted, [truth])
    assert f1 == pytest.approx((1.0 + 0.0) / 2)
    assert density == pytest.approx(4 / 3)


def test_rmse_over_all_frames_and_controllers():
    assert rmse([np.full((2, 2), 3.0), np.full((1, 2), 0.0)]) == pytest.approx(np.sqrt(9 * 4 / 6))


def test_ridge_recovers_a_linear_map_of_the_window():
    data = toy_region(n_shots=12, n_frames=40)
    weights = np.random.default_rng(1).normal(size=FEATURES.n_mels * FEATURES.window_frames)
    for shot in data.train + data.val + data.test:
        shot.values = (
            (frame_features(shot, FEATURES.mels_per_frame, FEATURES.window_frames) @ weights)[:, None]
            .repeat(2, 1)
            .astype(np.float32)
        )
    [predicted] = ridge_baseline(data)
    truth = data.test[0].values
    assert rmse([predicted - truth]) < 0.05 * truth.std()


def test_frame_features_pool_each_frames_window():
    shot = toy_region(n_frames=10).train[0]
    features = frame_features(shot, FEATURES.mels_per_frame, FEATURES.window_frames)
    assert features.shape == (10, FEATURES.n_mels * FEATURES.window_frames)
    mpf = FEATURES.mels_per_frame
    first_block_of_frame_3 = shot.windows[:, 3 * mpf : 4 * mpf].mean(axis=1)
    np.testing.assert_allclose(features[3].reshape(FEATURES.n_mels, -1)[:, 0], first_block_of_frame_3, rtol=1e-5)


def test_bilabial_closure_counts_phones_with_the_lips_shut():
    n = 24
    closure = np.zeros((n, 1))
    closure[5:7] = 0.9  # shut during the first P
    closure[15] = 0.5  # half shut during the M: not closed
    phones = [(0.2, 0.29, "P"), (0.3, 0.5, "AA1"), (0.6, 0.68, "M"), (0.8, 0.82, "B")]  # B: shorter than a frame
    closure[round(0.81 * 24)] = 0.95
    shot = ShotData(
        "s", 1, np.ones(1), np.zeros((1, 1)), closure, np.zeros((n, 1), bool), closure, closure, phones=phones
    )
    result = ShotResult(shot, Prediction(closure, closure, closure, closure, [np.array([0, n - 1])], []), closure)
    assert closed_share([result], 0, 0.8, 24.0) == pytest.approx(2 / 3)
    assert closed_share([result], 0, 0.4, 24.0) == pytest.approx(1.0)
    shot.phones = [(0.3, 0.5, "AA1")]
    assert closed_share([result], 0, 0.8, 24.0) is None


def test_error_breakdown_names_the_controller_and_shot_the_error_is_in_and_pools_back():
    rng = np.random.default_rng(0)
    results = []
    for name, n, miss in (("calm", 30, 0.01), ("wild", 10, 0.2)):
        truth = rng.uniform(0, 1, (n, 2)).astype(np.float32)
        dense = truth + np.array([miss, 0.0], dtype=np.float32)  # only the first controller is off
        shot = ShotData(name, 1, np.ones(1), np.zeros((1, 1)), truth, np.zeros((n, 2), bool), truth, truth)
        results.append(ShotResult(shot, Prediction(dense, dense, dense, dense, [], []), truth + 0.05))
    breakdown = error_breakdown(["jaw", "lips"], results)
    assert breakdown.shots == ["calm", "wild"] and breakdown.frames_by_shot.tolist() == [30, 10]
    expected_jaw = np.sqrt((30 * 0.01**2 + 10 * 0.2**2) / 40)
    np.testing.assert_allclose(breakdown.dense_by_controller, [expected_jaw, 0.0], atol=1e-6)
    np.testing.assert_allclose(breakdown.dense_by_shot, [0.01 / np.sqrt(2), 0.2 / np.sqrt(2)], rtol=1e-5)
    np.testing.assert_allclose(breakdown.delivered_by_controller, [0.05, 0.05], rtol=1e-5)
    truth = np.concatenate([r.shot.values for r in results])
    np.testing.assert_allclose(breakdown.animator_spread, truth.std(0), rtol=1e-6)
    pooled = rmse([r.prediction.dense - r.shot.values for r in results])  # value_rmse
    assert np.sqrt(np.mean(breakdown.dense_by_controller**2)) == pytest.approx(pooled, rel=1e-5)
    assert np.sqrt(np.average(breakdown.dense_by_shot**2, weights=breakdown.frames_by_shot)) == pytest.approx(
        pooled, rel=1e-5
    )


# 2 s at 10 fps: speech 0.3-0.7, 0.8-1.0, 1.4-1.6; silences 0-0.3, 0.7-0.8 (short), 1.0-1.4, 1.6-2.0
PHONES = [(0.3, 0.5, "HH"), (0.5, 0.7, "AH0"), (0.7, 0.8, "sp"), (0.8, 1.0, "L"), (1.0, 1.4, "SIL"), (1.4, 1.6, "OW1")]
SPEECH = [3, 4, 5, 6, 8, 9, 14, 15]
PAUSE = [0, 1, 2, 10, 11, 12, 13, 16, 17, 18, 19]


def test_pause_frames_split_speech_from_pauses_of_at_least_the_minimum():
    speech, pause = pause_frames(PHONES, 20, 10.0)
    assert np.flatnonzero(speech).tolist() == SPEECH
    assert np.flatnonzero(pause).tolist() == PAUSE  # frame 7: a 0.1 s silence, neither
    assert pause_spans(PHONES, 2.0) == [(0.0, 0.3), (1.0, 1.4), (1.6, 2.0)]
    unlabelled = [p for p in PHONES if p[2] != "SIL"]  # time no phone covers is silence too
    np.testing.assert_array_equal(pause_frames(unlabelled, 20, 10.0)[1], pause)
    _, long_only = pause_frames(PHONES, 20, 10.0, min_pause_s=0.35)
    assert np.flatnonzero(long_only).tolist() == [10, 11, 12, 13, 16, 17, 18, 19]
    speech, pause = pause_frames([], 20, 10.0)
    assert not speech.any() and not pause.any()


def shot_result(values: np.ndarray, phones: list, dense: np.ndarray | None = None, delivered=None) -> ShotResult:
    """A held-out shot whose model output is ``dense`` and ``delivered`` (default: the animator's values)."""
    n, k = values.shape
    dense = values if dense is None else dense
    shot = ShotData("s", 1, np.ones(1), np.zeros((1, 1)), values, np.zeros((n, k), bool), values, values, phones=phones)
    return ShotResult(shot, Prediction(dense, dense, dense, dense, [], []), values if delivered is None else delivered)


def moving(steps: np.ndarray) -> np.ndarray:
    """(T, 2) curves moving ``steps[t]`` from frame t-1 to t, one up and one down."""
    path = np.cumsum(steps)
    return np.stack([0.5 + path, 0.5 - path], axis=1)


def test_speech_pause_motion_ratio_pools_speech_and_pause_motion_over_shots():
    speech, pause = pause_frames(PHONES, 20, 10.0)
    steps = np.where(speech, 0.1, np.where(pause, 0.01, 0.7))  # frame 7's step is in neither
    calm = shot_result(moving(steps), PHONES, dense=moving(steps * 2), delivered=moving(np.where(pause, 0.0, steps)))
    no_phones = shot_result(moving(np.full(20, 0.3)), [])  # left out
    metrics = pause_metrics([calm, no_phones], 10.0)
    assert metrics["speech_pause_motion_ratio_animator"] == pytest.approx(10.0, abs=1e-9)
    assert metrics["speech_pause_motion_ratio_dense"] == pytest.approx(10.0, abs=1e-9)
    assert metrics["speech_pause_motion_ratio"] is None  # perfectly still pauses: no finite ratio

    busy = shot_result(moving(np.where(speech, 0.3, np.where(pause, 0.01, 0.7))), PHONES)
    pooled = pause_metrics([calm, busy], 10.0)["speech_pause_motion_ratio_animator"]
    n_speech, n_pause = len(SPEECH), len(PAUSE) - 1  # frame 0's pause has no step into it
    expected = ((0.1 + 0.3) * n_speech / (2 * n_speech)) / ((0.01 + 0.01) * n_pause / (2 * n_pause))
    assert pooled == pytest.approx(expected, abs=1e-9)  # 20, not a mean of the shots' ratios

    assert pause_metrics([no_phones], 10.0) == dict.fromkeys(PAUSE_KEYS)
    assert pause_metrics([shot_result(moving(steps), [(0.0, 2.0, "AA1")])], 10.0) == dict.fromkeys(PAUSE_KEYS)


def test_pause_rmse_is_the_error_on_pause_frames_only():
    _, pause = pause_frames(PHONES, 20, 10.0)
    truth = np.full((20, 2), 0.5)
    dense = truth + np.where(pause, 0.2, 0.4)[:, None]  # the speech error must not count
    delivered = truth + np.where(pause[:, None], [0.1, 0.3], 0.5)
    metrics = pause_metrics([shot_result(truth, PHONES, dense=dense, delivered=delivered)], 10.0)
    assert metrics["pause_rmse"] == pytest.approx(0.2)
    assert metrics["pause_rmse_delivered"] == pytest.approx(np.sqrt((0.1**2 + 0.3**2) / 2))


def test_write_plots_draws_the_longest_held_out_line_with_its_audio_and_pauses(tmp_path):
    import soundfile as sf
    import torch

    from a2r.experiment import Settings, assemble, write_plots
    from a2r.nets.audionet import AudioNet, AudioNetConfig
    from a2r.nets.cvae import CVAE, CVAEConfig
    from a2r.nets.keynet import KeyNet, KeyNetConfig
    from a2r.rig import Region

    torch.manual_seed(0)
    data = toy_region(n_shots=6, n_frames=30)
    data.test.append(toy_region(n_shots=3, n_frames=48, seed=1).test[0])  # the longest: 2 s at 24 fps
    line = data.test[-1]
    line.name, line.offset_s, line.audio_path = "long", 0.5, tmp_path / "long.wav"
    line.phones = [(0.4, 0.9, "AA1"), (1.5, 1.8, "M")]
    sf.write(line.audio_path, np.sin(np.arange(3 * 8000) * 0.05) * 0.3, 8000)
    region = Region(controllers=["*"])
    nets = (
        CVAE(2, 3, CVAEConfig(latent=3, hidden=8)),
        AudioNet(FEATURES, 3, AudioNetConfig(channels=8, gru=6, hidden=8)),
        KeyNet(FEATURES, 2, KeyNetConfig(channels=8)),
    )
    model = assemble(data, region, Settings(), *nets)
    metrics, results = evaluate(model, data, region, 1e-3, None)
    assert PAUSE_KEYS <= set(metrics) and metrics["pause_rmse"] is not None

    plots = write_plots(model, results, [], tmp_path / "plots")
    assert tmp_path / "plots" / "long-line.png" in plots
    assert (tmp_path / "plots" / "long-line.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    line.audio_path.unlink()  # the audio gone since: the plot still comes, without a waveform
    (tmp_path / "plots" / "long-line.png").unlink()
    write_plots(model, results, [], tmp_path / "plots")
    assert (tmp_path / "plots" / "long-line.png").is_file()
