"""Pictures people look at instead of tables: curves of one version against another."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")  # files only: no display on render nodes or CI
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from a2r.atomic import atomic_path  # noqa: E402
from a2r.curves import Clip  # noqa: E402

if TYPE_CHECKING:  # `a2r reduce --plot` must not import the nets
    from a2r.evaluation import ErrorBreakdown


def plot_reduction(original: Clip, reduced: Clip, path: str | Path, max_curves: int = 6) -> None:
    """Original (solid) vs reduced (dashed, dots at keys) for the busiest moving curves, as a PNG."""

    def busy(name: str) -> tuple[bool, int]:
        curve = original.curves[name]
        return (len(curve.keys) > 1 and float(np.ptp(curve.values)) > 0, len(curve.keys))

    names = sorted((n for n in original.curves if original.curves[n].keys), key=busy, reverse=True)[:max_curves]
    fig, axes = plt.subplots(len(names), 1, figsize=(10, 1.8 * len(names) + 0.6), sharex=True, squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        before, after = original.curves[name], reduced.curves[name]
        first, last = before.keys[0].time, before.keys[-1].time
        frames = np.linspace(first, last, max(2, int((last - first) * 4) + 1))
        ax.plot(frames, before.sample(frames), color="0.2", lw=1.4, label=f"original ({len(before.keys)} keys)")
        ax.plot(
            frames, after.sample(frames), color="tab:orange", lw=1.2, ls="--", label=f"reduced ({len(after.keys)} keys)"
        )
        ax.plot(after.times, after.values, "o", color="tab:orange", ms=3)
        ax.set_ylabel(name, rotation=0, ha="right", fontsize=8)
        ax.legend(loc="upper right", fontsize=7, frameon=False)
    axes[-1, 0].set_xlabel(f"frame ({original.fps:g} fps)")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def plot_performance(
    samples: np.ndarray,
    sample_rate: int,
    phones: list[tuple[float, float, str]],
    clip: Clip,
    controllers: list[str],
    start_frame: float,
    path: str | Path,
    title: str,
) -> None:
    """Waveform with its phones on top, then the keyed curves of a few controllers (dots at keys)."""
    fps = clip.fps
    fig, axes = plt.subplots(len(controllers) + 1, 1, figsize=(11, 1.5 * len(controllers) + 2.2), sharex=True)
    seconds = np.arange(len(samples)) / sample_rate
    axes[0].plot(seconds, samples, color="0.35", lw=0.5)
    for i, (start, end, phone) in enumerate(phones):
        if phone == "SIL":
            continue
        axes[0].axvspan(
            start, end, color="tab:blue" if phone[0] in "PBM" else "0.9", alpha=0.25 if i % 2 else 0.4, lw=0
        )
        axes[0].text(
            (start + end) / 2, 0.92, phone, ha="center", va="top", fontsize=6, transform=axes[0].get_xaxis_transform()
        )
    axes[0].set_ylabel("audio", rotation=0, ha="right", fontsize=8)
    axes[0].set_title(title, fontsize=10)
    for ax, name in zip(axes[1:], controllers):
        curve = clip.curves.get(name)
        if curve is None or not curve.keys:
            ax.text(0.5, 0.5, f"{name}: never keyed", transform=ax.transAxes, ha="center", fontsize=8, color="0.5")
        else:
            frames = np.linspace(
                curve.keys[0].time, curve.keys[-1].time, int((curve.keys[-1].time - curve.keys[0].time) * 4) + 1
            )
            ax.plot((frames - start_frame) / fps, curve.sample(frames), color="tab:orange", lw=1.3)
            ax.plot((curve.times - start_frame) / fps, curve.values, "o", color="tab:orange", ms=2.5)
        ax.set_ylabel(name, rotation=0, ha="right", fontsize=8)
    axes[-1].set_xlabel("seconds (blue: bilabials; dots: keys)")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)


def _save(fig: plt.Figure, path: str | Path, dpi: int = 100) -> None:
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    plt.close(fig)


def _busiest(is_key: np.ndarray, values: np.ndarray, count: int) -> list[int]:
    """The controllers most worth looking at: most keys, then most motion."""
    return sorted(
        range(values.shape[1]), key=lambda k: (int(is_key[:, k].sum()), float(np.ptp(values[:, k]))), reverse=True
    )[:count]


def plot_shot_curves(
    controllers: list[str],
    animator: np.ndarray,
    animator_keys: np.ndarray,
    dense: np.ndarray,
    delivered: np.ndarray,
    key_frames: list[np.ndarray],
    start_frame: int,
    path: str | Path,
    title: str,
    max_curves: int = 6,
) -> None:
    """Animator vs model on one held-out shot: animator (black, ticks at keys), dense model (blue),
    delivered keys (orange)."""
    picked = _busiest(animator_keys, animator, max_curves)
    fig, axes = plt.subplots(len(picked), 1, figsize=(10, 1.7 * len(picked) + 0.8), sharex=True, squeeze=False)
    frames = start_frame + np.arange(len(animator))
    for ax, k in zip(axes[:, 0], picked):
        ax.plot(frames, animator[:, k], color="0.15", lw=1.5, label="animator")
        ax.plot(frames[animator_keys[:, k]], animator[animator_keys[:, k], k], "|", color="0.15", ms=8)
        ax.plot(frames, dense[:, k], color="tab:blue", lw=1.0, ls="--", label="model (dense)")
        ax.plot(frames, delivered[:, k], color="tab:orange", lw=1.2, label="model (keys)")
        ax.plot(frames[key_frames[k]], delivered[key_frames[k], k], "o", color="tab:orange", ms=3)
        ax.set_ylabel(controllers[k], rotation=0, ha="right", fontsize=8)
        ax.set_ylim(-0.05, 1.05)
    axes[0, 0].legend(loc="upper right", fontsize=7, frameon=False, ncol=3)
    axes[0, 0].set_title(title, fontsize=10)
    axes[-1, 0].set_xlabel("frame (values as a share of each controller's range)")
    _save(fig, path)


def plot_key_timing(
    controllers: list[str],
    probability: np.ndarray,
    animator_keys: np.ndarray,
    key_frames: list[np.ndarray],
    thresholds: np.ndarray,
    start_frame: int,
    path: str | Path,
    title: str,
    max_curves: int = 4,
) -> None:
    """KeyNet's key probability per frame, the threshold, the animator's keys (grey bars) and the chosen keys (dots)."""
    picked = _busiest(animator_keys, probability, max_curves)
    fig, axes = plt.subplots(len(picked), 1, figsize=(10, 1.6 * len(picked) + 0.8), sharex=True, squeeze=False)
    frames = start_frame + np.arange(len(probability))
    for ax, k in zip(axes[:, 0], picked):
        for f in frames[animator_keys[:, k]]:
            ax.axvspan(f - 0.5, f + 0.5, color="0.8", lw=0)
        ax.plot(frames, probability[:, k], color="tab:purple", lw=1.2)
        if np.isfinite(thresholds[k]):
            ax.axhline(thresholds[k], color="tab:purple", lw=0.6, ls=":")
        ax.plot(frames[key_frames[k]], probability[key_frames[k], k], "o", color="tab:orange", ms=3.5)
        ax.set_ylabel(controllers[k], rotation=0, ha="right", fontsize=8)
        ax.set_ylim(0, 1.02)
    axes[0, 0].set_title(title, fontsize=10)
    axes[-1, 0].set_xlabel("frame (grey: animator keys; line: key probability; dots: keys placed)")
    _save(fig, path)


def plot_long_line(
    controllers: list[str],
    animator: np.ndarray,
    animator_keys: np.ndarray,
    dense: np.ndarray,
    delivered: np.ndarray,
    pauses: list[tuple[float, float]],
    fps: float,
    waveform: tuple[np.ndarray, np.ndarray] | None,
    path: str | Path,
    title: str,
    max_curves: int = 4,
) -> None:
    """A long held-out line: its waveform (``(seconds, samples)`` from frame 0, None: no audio) and
    the busiest controllers, animator (black), model keys (orange) and dense (light blue), with the
    pauses shaded, so what the model does while nobody speaks shows."""
    picked = _busiest(animator_keys, animator, max_curves)
    fig, axes = plt.subplots(len(picked) + 1, 1, figsize=(12, 1.5 * len(picked) + 2.2), sharex=True, squeeze=False)
    axes = axes[:, 0]
    seconds = np.arange(len(animator)) / fps
    if waveform is None:
        axes[0].text(0.5, 0.5, "audio not found", transform=axes[0].transAxes, ha="center", fontsize=8, color="0.5")
    else:
        axes[0].plot(*waveform, color="0.35", lw=0.4)
    axes[0].set_ylabel("audio", rotation=0, ha="right", fontsize=8)
    axes[0].set_title(title, fontsize=10)
    for ax, k in zip(axes[1:], picked):
        ax.plot(seconds, animator[:, k], color="0.15", lw=1.5, label="animator")
        ax.plot(seconds, dense[:, k], color="tab:blue", lw=0.9, alpha=0.45, label="model (dense)")
        ax.plot(seconds, delivered[:, k], color="tab:orange", lw=1.2, label="model (keys)")
        ax.set_ylabel(controllers[k], rotation=0, ha="right", fontsize=8)
        ax.set_ylim(-0.05, 1.05)
    for ax in axes:
        for start, end in pauses:
            ax.axvspan(start, end, color="tab:green", alpha=0.12, lw=0)
    axes[1].legend(loc="upper right", fontsize=7, frameon=False, ncol=3)
    axes[-1].set_xlim(0, len(animator) / fps)
    axes[-1].set_xlabel(
        "seconds (green: pauses; values as a share of each controller's range)"
        if pauses
        else "seconds (no pause found: no phones, or none long enough)"
    )
    _save(fig, path)


def plot_errors(breakdown: ErrorBreakdown, path: str | Path, title: str) -> None:
    """Where the held-out error lies: per controller (model dense and keyed, beside how far the
    animator moves it) and per held-out shot (the dashed line is the pooled ``value_rmse``)."""
    n_ctl, n_shots = len(breakdown.controllers), len(breakdown.shots)
    fig, (by_ctl, by_shot) = plt.subplots(1, 2, figsize=(11, 0.28 * max(n_ctl, n_shots) + 1.6))
    rows = np.arange(n_ctl)
    by_ctl.barh(rows - 0.27, breakdown.animator_spread, 0.27, color="0.8", label="animator's spread (std)")
    by_ctl.barh(rows, breakdown.dense_by_controller, 0.27, color="tab:blue", label="model (dense)")
    by_ctl.barh(rows + 0.27, breakdown.delivered_by_controller, 0.27, color="tab:orange", label="model (keys)")
    by_ctl.set_yticks(rows, breakdown.controllers, fontsize=7)
    by_ctl.invert_yaxis()
    by_ctl.set_xlabel("RMSE over the held-out frames (share of range)")
    by_ctl.legend(fontsize=7, frameon=False, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=3)
    pooled = float(np.sqrt(np.average(breakdown.dense_by_shot**2, weights=breakdown.frames_by_shot)))
    shots = np.arange(n_shots)
    by_shot.barh(shots, breakdown.dense_by_shot, color="tab:blue")
    by_shot.axvline(pooled, color="0.2", lw=0.8, ls="--")
    by_shot.set_yticks(
        shots, [f"{name} ({n} fr)" for name, n in zip(breakdown.shots, breakdown.frames_by_shot)], fontsize=7
    )
    by_shot.invert_yaxis()
    by_shot.set_xlabel(f"dense model RMSE per held-out shot (pooled {pooled:.3f})")
    fig.suptitle(title, fontsize=10)
    _save(fig, path)


def plot_losses(histories: dict[str, list[dict]], path: str | Path) -> None:
    """Training and validation loss per epoch of each net, log scale."""
    fig, axes = plt.subplots(1, len(histories), figsize=(4 * len(histories), 3), squeeze=False)
    for ax, (name, epochs) in zip(axes[0], histories.items()):
        x = [e["epoch"] for e in epochs]
        ax.plot(x, [e["train_loss"] for e in epochs], label="train")
        ax.plot(x, [e["val_loss"] for e in epochs], label="validation")
        ax.set_yscale("log")
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("epoch")
    axes[0, 0].legend(fontsize=8, frameon=False)
    _save(fig, path)
