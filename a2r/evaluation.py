"""Evaluation of a trained region on its held-out shots: the metrics of the design's section 7.

Every value is range-normalised (a controller's registry range is 1), so regions and rigs
compare. The baselines are measured in the same call on the same split: the training mean
pose, a ridge regression from the same audio window, and key reduction of the model's own dense
curve as the baseline for key placement.

- ``value_rmse``: dense decoder output vs the animator's per-frame values;
- ``curve_rmse``: the delivered keyed curve (keys at KeyNet's frames, values from the dense
  curve, KeyNet's slopes, evaluated as Maya evaluates fixed tangents) vs the animator's;
- ``key_f1``: key frames against the animator's within +-1 frame (one-to-one matches), per
  controller over all held-out shots, averaged over the controllers the animators key;
- ``key_density_ratio``: keys delivered / keys the animators set, over the held-out shots;
- ``emotion_accuracy`` (regions with emotion content): each held-out shot decoded with each
  emotion in turn; the share of (shot, emotion) pairs whose mean pose lies nearest the animators'
  mean pose for that emotion (training shots, by their strongest emotion);
- ``bilabial_closure`` (regions with a ``closure`` controller, shots with phones): the share of
  P, B, M phones during which the delivered closure curve is above its ``closed_above`` level;
- ``speech_pause_motion_ratio`` (shots with phones): mean frame-to-frame motion of the delivered
  curve during speech over that during pauses (silences of at least 0.2 s: SIL phones and time no
  phone covers), pooled over the shots; beside it ``speech_pause_motion_ratio_dense`` (the dense
  curve) and ``speech_pause_motion_ratio_animator`` (the animator's: how still a pause should be);
  None without pause frames, or when the pauses hold perfectly still;
- ``pause_rmse`` and ``pause_rmse_delivered`` (shots with phones): ``value_rmse`` and
  ``curve_rmse`` on the pause frames only (None without any).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from a2r.atomic import write_text_atomic
from a2r.bundle import Prediction, RegionModel
from a2r.dataset import RegionData, ShotData, closure_of
from a2r.keyreduce import ReduceConfig, reduce_values
from a2r.phones import BILABIALS, parse_phone
from a2r.rig import Region

RIDGE_LAMBDAS = (0.1, 1.0, 10.0, 100.0, 1000.0, 10000.0)
MIN_PAUSE_S = 0.2  # a silence shorter than this is a breath between words, not a pause


@dataclass(frozen=True)
class ShotResult:
    """One held-out shot: the model's prediction and its delivered keyed curves (T, K)."""

    shot: ShotData
    prediction: Prediction
    delivered: np.ndarray


def rmse(errors: list[np.ndarray]) -> float:
    """Root mean square over every frame and controller of a list of (T, K) errors."""
    flat = np.concatenate([e.ravel() for e in errors])
    return float(np.sqrt(np.mean(flat**2)))


@dataclass(frozen=True)
class ErrorBreakdown:
    """Where the held-out error lies: RMSE per controller and per shot, of the dense model and of
    the delivered keys, beside each controller's spread in the animator's held-out values."""

    controllers: list[str]
    dense_by_controller: np.ndarray  # (K,)
    delivered_by_controller: np.ndarray  # (K,)
    animator_spread: np.ndarray  # (K,) standard deviation: how far each controller moves
    shots: list[str]
    dense_by_shot: np.ndarray  # (S,)
    frames_by_shot: np.ndarray  # (S,)


def error_breakdown(controllers: list[str], results: list[ShotResult]) -> ErrorBreakdown:
    """Per-controller and per-shot RMSE on the held-out shots; they pool back to ``value_rmse``."""
    truth = np.concatenate([r.shot.values for r in results])  # (N, K)
    dense = np.concatenate([r.prediction.dense for r in results]) - truth
    delivered = np.concatenate([r.delivered for r in results]) - truth
    return ErrorBreakdown(
        controllers=list(controllers),
        dense_by_controller=np.sqrt((dense**2).mean(0)),
        delivered_by_controller=np.sqrt((delivered**2).mean(0)),
        animator_spread=truth.std(0),
        shots=[r.shot.name for r in results],
        dense_by_shot=np.array([rmse([r.prediction.dense - r.shot.values]) for r in results]),
        frames_by_shot=np.array([r.shot.n_frames for r in results]),
    )


def match_keys(predicted: np.ndarray, animator: np.ndarray, tolerance: int = 1) -> int:
    """How many predicted key frames pair one-to-one with an animator key within ``tolerance`` frames."""
    i = j = matched = 0
    while i < len(predicted) and j < len(animator):
        if abs(int(predicted[i]) - int(animator[j])) <= tolerance:
            matched, i, j = matched + 1, i + 1, j + 1
        elif predicted[i] < animator[j]:
            i += 1
        else:
            j += 1
    return matched


def match_counts(predicted: list[np.ndarray], animator: list[np.ndarray]) -> tuple[int, int, int]:
    """(matched, predicted, animator) frame counts over shots, pairing frames within one frame."""
    matched = sum(match_keys(p, a) for p, a in zip(predicted, animator))
    return matched, sum(map(len, predicted)), sum(map(len, animator))


def key_scores(predicted: list[list[np.ndarray]], animator: list[np.ndarray]) -> tuple[float, float]:
    """(mean F1 over keyed controllers, density ratio); ``predicted[s][k]`` are frames, ``animator[s]`` (T, K) flags."""
    n_ctl = animator[0].shape[1]
    f1s, n_pred_total, n_true_total = [], 0, 0
    for k in range(n_ctl):
        matched, n_pred, n_true = match_counts(
            [frames[k] for frames in predicted], [np.flatnonzero(keys[:, k]) for keys in animator]
        )
        n_pred_total, n_true_total = n_pred_total + n_pred, n_true_total + n_true
        if n_true:
            f1s.append(2 * matched / (n_pred + n_true))
    return float(np.mean(f1s)) if f1s else float("nan"), n_pred_total / max(n_true_total, 1)


def frame_features(shot: ShotData, mels_per_frame: int, window_frames: int) -> np.ndarray:
    """(T, n_mels * window_frames): each frame's window, averaged per animation frame (ridge input)."""
    n_mels = shot.windows.shape[0]
    blocks = shot.n_frames - 1 + window_frames
    # (n_mels, blocks)
    pooled = shot.windows[:, : blocks * mels_per_frame].reshape(n_mels, blocks, mels_per_frame).mean(-1)
    index = np.arange(shot.n_frames)[:, None] + np.arange(window_frames)[None, :]  # (T, wf)
    return pooled[:, index].transpose(1, 0, 2).reshape(shot.n_frames, -1)


def ridge_baseline(data: RegionData) -> list[np.ndarray]:
    """Per test shot (T, K): ridge regression from the audio window, its strength chosen on validation."""
    mpf, wf = data.features.mels_per_frame, data.features.window_frames

    def design(shots: list[ShotData]) -> tuple[np.ndarray, np.ndarray]:
        x = np.concatenate([frame_features(s, mpf, wf) for s in shots])
        return np.hstack([x, np.ones((len(x), 1))]), np.concatenate([s.values for s in shots])

    x, y = design(data.train)
    x_val, y_val = design(data.val)
    gram, moment = x.T @ x, x.T @ y
    best, best_error = None, np.inf
    for lam in RIDGE_LAMBDAS:
        w = np.linalg.solve(gram + lam * np.eye(len(gram)), moment)
        error = float(np.mean((x_val @ w - y_val) ** 2))
        if error < best_error:
            best, best_error = w, error
    return [design([s])[0] @ best for s in data.test]


def _is_bilabial(label: str) -> bool:
    """P, B or M (ARPAbet, stress digits and extended labels such as EM allowed); other labels are not."""
    try:
        return parse_phone(label)[0] in BILABIALS
    except ValueError:
        return False


def closed_share(results: list[ShotResult], index: int, closed_above: float, fps: float) -> float | None:
    """Share of P/B/M phones during which the delivered closure curve is closed (None: no phones)."""
    closed = total = 0
    for result in results:
        curve = result.delivered[:, index]
        for start, end, phone in result.shot.phones:
            if not _is_bilabial(phone):
                continue
            first, last = int(np.ceil(start * fps - 1e-9)), int(np.floor(end * fps + 1e-9))
            frames = np.arange(first, last + 1) if first <= last else np.array([int(round(0.5 * (start + end) * fps))])
            frames = frames[(frames >= 0) & (frames < len(curve))]
            if not len(frames):
                continue
            total += 1
            closed += bool((curve[frames] >= closed_above).any())
    return closed / total if total else None


def speech_spans(phones: list[tuple[float, float, str]]) -> list[tuple[float, float]]:
    """The (start, end) seconds of speech: non-pause phones, overlapping or touching ones merged."""
    spans: list[tuple[float, float]] = []
    for start, end, phone in sorted(phones):
        if parse_phone(phone)[0] == "SIL" or end <= start:
            continue
        if spans and start <= spans[-1][1]:
            spans[-1] = (spans[-1][0], max(spans[-1][1], end))
        else:
            spans.append((start, end))
    return spans


def pause_spans(
    phones: list[tuple[float, float, str]], duration_s: float, min_pause_s: float = MIN_PAUSE_S
) -> list[tuple[float, float]]:
    """The (start, end) seconds of the pauses within ``[0, duration_s]``: silences of at least
    ``min_pause_s`` (SIL phones, time no phone covers, before the first and after the last phone).

    Empty without phones: nothing says where such a shot's speech is.
    """
    if not phones:
        return []
    edges = [0.0, *(t for span in speech_spans(phones) for t in span), duration_s]
    gaps = [(max(start, 0.0), min(end, duration_s)) for start, end in zip(edges[::2], edges[1::2])]
    return [(start, end) for start, end in gaps if end - start >= min_pause_s - 1e-9]


def pause_frames(
    phones: list[tuple[float, float, str]], n_frames: int, fps: float, min_pause_s: float = MIN_PAUSE_S
) -> tuple[np.ndarray, np.ndarray]:
    """(speech, pause) (T,) bool masks: frames (frame ``i`` at ``i / fps`` s) inside a speech phone,
    and inside a pause of at least ``min_pause_s``; a short silence is in neither."""
    times = np.arange(n_frames) / fps

    def inside(spans: list[tuple[float, float]]) -> np.ndarray:
        mask = np.zeros(n_frames, dtype=bool)
        for start, end in spans:
            mask |= (times >= start - 1e-9) & (times < end - 1e-9)
        return mask

    return inside(speech_spans(phones)), inside(pause_spans(phones, n_frames / fps, min_pause_s))


def speech_pause_motion_ratio(curves: list[np.ndarray], masks: list[tuple[np.ndarray, np.ndarray]]) -> float | None:
    """Mean frame-to-frame motion of (T, K) ``curves`` in speech over that in pauses, pooled over
    shots (the step t-1 -> t counts where frame t lies); None without speech or pause frames, or
    when the pauses are perfectly still (no finite ratio)."""
    totals, counts = np.zeros(2), np.zeros(2)
    for curve, (speech, pause) in zip(curves, masks):
        motion = np.abs(np.diff(curve.astype(np.float64), axis=0)).mean(1)  # (T - 1,) into frames 1..T-1
        for i, mask in enumerate((speech[1:], pause[1:])):
            totals[i] += motion[mask].sum()
            counts[i] += mask.sum()
    if not counts.all() or totals[1] == 0:
        return None
    return float((totals[0] / counts[0]) / (totals[1] / counts[1]))


def pause_metrics(results: list[ShotResult], fps: float) -> dict[str, float | None]:
    """How the model moves in pauses, beside the animator, on the held-out shots with phones."""
    phoned = [r for r in results if r.shot.phones]
    masks = [pause_frames(r.shot.phones, r.shot.n_frames, fps) for r in phoned]
    has_pauses = any(pause.any() for _, pause in masks)

    def pause_rmse(curves: list[np.ndarray]) -> float | None:
        errors = [(c - r.shot.values)[pause] for c, r, (_, pause) in zip(curves, phoned, masks)]
        return rmse(errors) if has_pauses else None

    dense, delivered = [r.prediction.dense for r in phoned], [r.delivered for r in phoned]
    return {
        "speech_pause_motion_ratio": speech_pause_motion_ratio(delivered, masks),
        "speech_pause_motion_ratio_dense": speech_pause_motion_ratio(dense, masks),
        "speech_pause_motion_ratio_animator": speech_pause_motion_ratio([r.shot.values for r in phoned], masks),
        "pause_rmse": pause_rmse(dense),
        "pause_rmse_delivered": pause_rmse(delivered),
    }


def emotion_accuracy_of(model: RegionModel, data: RegionData) -> float:
    """Decode each held-out shot with each emotion; share landing nearest that emotion's animator centroid."""
    n_emotions = len(data.emotions)
    poses = {e: [s.values.mean(0) for s in data.train if int(np.argmax(s.emotion)) == e] for e in range(n_emotions)}
    present = [e for e in range(n_emotions) if poses[e]]
    centroids = np.stack([np.mean(poses[e], axis=0) for e in present])  # (E', K)
    correct = total = 0
    for shot in data.test:
        z = model.latent(shot.windows)
        for row, e in enumerate(present):
            pose = model.decode(z, np.eye(n_emotions, dtype=np.float32)[e]).mean(0)
            correct += int(np.argmin(((centroids - pose) ** 2).sum(1)) == row)
            total += 1
    return correct / total


def evaluate(
    model: RegionModel, data: RegionData, region: Region, reduce_tolerance: float, train_seconds: float | None
) -> tuple[dict, list[ShotResult]]:
    """Every metric on the held-out shots, with the baselines; also the per-shot results for plots.

    ``train_seconds`` is reported as given (None when re-evaluating a model of unknown training).
    """
    results = []
    for shot in data.test:
        prediction = model.predict(shot.windows, shot.emotion)
        results.append(ShotResult(shot, prediction, prediction.delivered()))
    truth = [r.shot.values for r in results]
    animator_keys = [r.shot.is_key for r in results]
    key_f1, density = key_scores([r.prediction.key_frames for r in results], animator_keys)

    reduce = ReduceConfig(tolerance=reduce_tolerance)
    reduced = [
        [
            reduce_values(r.prediction.dense[:, k], 0.0, reduce).curve.times.astype(np.int64)
            for k in range(data.n_controllers)
        ]
        for r in results
    ]
    reduce_f1, reduce_density = key_scores(reduced, animator_keys)
    mean_pose = np.concatenate([s.values for s in data.train]).mean(0)

    metrics: dict[str, float | int | None] = {
        "value_rmse": rmse([r.prediction.dense - t for r, t in zip(results, truth)]),
        "curve_rmse": rmse([r.delivered - t for r, t in zip(results, truth)]),
        "key_f1": key_f1,
        "key_density_ratio": density,
        "baseline_mean_rmse": rmse([t - mean_pose for t in truth]),
        "baseline_ridge_rmse": rmse([p - t for p, t in zip(ridge_baseline(data), truth)]),
        "baseline_reduce_key_f1": reduce_f1,
        "baseline_reduce_density_ratio": reduce_density,
        "emotion_accuracy": emotion_accuracy_of(model, data) if region.emotion_content else None,
        "bilabial_closure": None,
        **pause_metrics(results, data.fps),
        "n_train_frames": int(sum(s.n_frames for s in data.train)),
        "n_val_frames": int(sum(s.n_frames for s in data.val)),
        "n_test_frames": int(sum(s.n_frames for s in data.test)),
        "n_test_shots": len(data.test),
        "train_seconds": None if train_seconds is None else float(train_seconds),
    }
    closure = closure_of(data, region)
    if closure is not None:
        metrics["bilabial_closure"] = closed_share(results, *closure, data.fps)
    return metrics, results


def write_metrics(path: str | Path, metrics: dict) -> None:
    """``metrics/<character>-<region>.json`` (DVC metrics): keys sorted, nulls for what does not apply."""
    write_text_atomic(path, json.dumps(metrics, indent=1, sort_keys=True) + "\n")
