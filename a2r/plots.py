"""Pictures people look at instead of tables: curves of one version against another."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display on render nodes or CI
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from a2r.atomic import atomic_path  # noqa: E402
from a2r.curves import Clip  # noqa: E402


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
        ax.plot(frames, after.sample(frames), color="tab:orange", lw=1.2, ls="--", label=f"reduced ({len(after.keys)} keys)")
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
        axes[0].axvspan(start, end, color="tab:blue" if phone[0] in "PBM" else "0.9", alpha=0.25 if i % 2 else 0.4, lw=0)
        axes[0].text((start + end) / 2, 0.92, phone, ha="center", va="top", fontsize=6, transform=axes[0].get_xaxis_transform())
    axes[0].set_ylabel("audio", rotation=0, ha="right", fontsize=8)
    axes[0].set_title(title, fontsize=10)
    for ax, name in zip(axes[1:], controllers):
        curve = clip.curves.get(name)
        if curve is None or not curve.keys:
            ax.text(0.5, 0.5, f"{name}: never keyed", transform=ax.transAxes, ha="center", fontsize=8, color="0.5")
        else:
            frames = np.linspace(curve.keys[0].time, curve.keys[-1].time, int((curve.keys[-1].time - curve.keys[0].time) * 4) + 1)
            ax.plot((frames - start_frame) / fps, curve.sample(frames), color="tab:orange", lw=1.3)
            ax.plot((curve.times - start_frame) / fps, curve.values, "o", color="tab:orange", ms=2.5)
        ax.set_ylabel(name, rotation=0, ha="right", fontsize=8)
    axes[-1].set_xlabel("seconds (blue: bilabials; dots: keys)")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
