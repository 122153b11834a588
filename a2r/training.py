"""Training of a region's three nets: one plain epoch loop, early stopping, resumable checkpoints.

``fit`` is the only loop. Each epoch it runs the net's loss over shuffled batches, measures the
validation loss of a running mean of the weights, keeps the best, and writes a checkpoint
(weights, their running mean, optimizer moments, random states, history) atomically, so a
killed run restarted with the same data and settings continues from its last finished epoch and
ends with the same weights as an unbroken run. Randomness comes from a numpy generator (batch
order) and a torch generator (VAE noise, augmentation, dropout) owned by the run, never from
global state, so nets trained on parallel threads do not disturb each other.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field

from a2r.checkpoints import Checkpoints, History
from a2r.dataset import RegionData, ShotData
from a2r.env import usable_cores
from a2r.nets.audionet import AudioNet, AudioNetConfig
from a2r.nets.cvae import CVAE, CVAEConfig
from a2r.nets.keynet import KeyNet, KeyNetConfig
from a2r.progress import progress_bar

Model = TypeVar("Model", bound=torch.nn.Module)


class TrainConfig(BaseModel):
    """Settings shared by the three training loops (``train`` in params.yaml)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    seed: int = 0
    val_share: float = Field(0.15, gt=0, lt=1)  # share of training shots kept for early stopping
    max_epochs: int = Field(200, gt=0)
    patience: int = Field(40, gt=0)  # epochs without a better validation loss before stopping
    lr_patience: int = Field(10, gt=0)  # ...and before halving the learning rate on the way there
    lr: float = Field(2e-3, gt=0)
    weight_decay: float = Field(1e-4, ge=0)
    frames_per_batch: int = Field(256, gt=0)  # C-VAE batches, in frames
    chunk_frames: int = Field(96, gt=1)  # AudioNet and KeyNet see shots cut into chunks this long
    chunks_per_batch: int = Field(8, gt=0)
    # Per-step decay of the running mean of the weights that is validated and kept (0: off).
    weight_average: float = Field(0.98, ge=0, lt=1)
    mel_noise: float = Field(0.0, ge=0)  # std of noise added to normalised mels in training
    mel_mask_bins: int = Field(0, ge=0)  # widest band of mel bins masked per training chunk (0: none)


def share_cores(parallel: int) -> None:
    """Give each of ``parallel`` concurrent trainings its share of the cores (torch's pool is per process)."""
    torch.set_num_threads(max(1, usable_cores() // parallel))


# ---------------------------------------------------------------------------------------------
# The loop


def _copy(model: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in model.state_dict().items()}


def fit(
    net: str,
    region: str,
    model: torch.nn.Module,
    batches: Callable[[np.random.Generator], Iterator[dict[str, torch.Tensor]]],
    loss: Callable[[dict[str, torch.Tensor], torch.Generator], torch.Tensor],
    val_batches: list[dict[str, torch.Tensor]],
    config: TrainConfig,
    checkpoints: Checkpoints | None,
) -> History:
    """Train ``model`` until the validation loss stops improving; leave it holding its best weights."""
    started = time.perf_counter()
    rng = np.random.default_rng(config.seed)
    generator = torch.Generator().manual_seed(config.seed)
    optimizer = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    history = History(net)
    bad_epochs, best = 0, _copy(model)
    # A running mean of the weights over the last few steps generalises better than the last
    # step's weights on a small data set; it is what is validated and kept.
    average = _copy(model)
    resumed = checkpoints.resume(model, average, optimizer, rng, generator, history) if checkpoints else None
    if resumed is not None:
        bad_epochs, best = resumed
    first = history.epochs[-1]["epoch"] + 1 if history.epochs else 0

    with progress_bar(config.max_epochs, f"train {region} {net}") as advance:
        for _ in range(first):
            advance()
        for epoch in range(first, config.max_epochs):
            if bad_epochs >= config.patience:
                break
            model.train()
            total, count = 0.0, 0
            for batch in batches(rng):
                optimizer.zero_grad(set_to_none=True)
                value = loss(batch, generator)
                value.backward()
                torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0)  # one bad chunk must not wreck the weights
                optimizer.step()
                with torch.no_grad():
                    for key, now in model.state_dict().items():
                        if now.is_floating_point():
                            average[key].lerp_(now, 1.0 - config.weight_average)
                        else:
                            average[key].copy_(now)
                total, count = total + value.item(), count + 1
            model.eval()
            current = _copy(model)
            model.load_state_dict(average)
            with torch.no_grad():
                # A fixed generator: the validation loss of the VAE must not depend on the epoch's luck.
                val = float(np.mean([float(loss(b, torch.Generator().manual_seed(0))) for b in val_batches]))
            model.load_state_dict(current)
            history.epochs.append({"epoch": epoch, "train_loss": total / max(count, 1), "val_loss": val})
            if val < history.best_val:
                history.best_val, history.best_epoch, bad_epochs = val, epoch, 0
                best = {k: v.clone() for k, v in average.items()}
            else:
                bad_epochs += 1
                if bad_epochs % config.lr_patience == 0:  # a plateau: take smaller steps
                    for group in optimizer.param_groups:
                        group["lr"] *= 0.5
            if checkpoints:
                checkpoints.save(model, average, optimizer, rng, generator, history, bad_epochs, best)
            advance(f"loss {total / max(count, 1):.4f} val {val:.4f}")
    model.load_state_dict(best)
    model.eval()
    history.seconds = time.perf_counter() - started
    return history


# ---------------------------------------------------------------------------------------------
# Batches


def frame_batches(
    shots: list[ShotData], size: int
) -> Callable[[np.random.Generator], Iterator[dict[str, torch.Tensor]]]:
    """Shuffled batches of single frames (values and emotion), for the C-VAE."""
    values = torch.from_numpy(np.concatenate([s.values for s in shots]))  # (N, K)
    emotion = torch.from_numpy(np.concatenate([np.repeat(s.emotion[None], s.n_frames, 0) for s in shots]))  # (N, E)

    def batches(rng: np.random.Generator) -> Iterator[dict[str, torch.Tensor]]:
        order = torch.from_numpy(rng.permutation(len(values)))
        for start in range(0, len(order), size):
            pick = order[start : start + size]
            yield {"values": values[pick], "emotion": emotion[pick]}

    return batches


@dataclass(frozen=True)
class Chunk:
    shot: int
    start: int
    stop: int


def chunks(shots: list[ShotData], length: int, rng: np.random.Generator | None) -> list[Chunk]:
    """Cut shots into chunks of at most ``length`` frames; a random phase per epoch varies the cuts."""
    out = []
    for index, shot in enumerate(shots):
        phase = int(rng.integers(length)) if rng is not None and shot.n_frames > length else 0
        bounds = [0, *range(phase or length, shot.n_frames, length), shot.n_frames]
        out += [Chunk(index, a, b) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
    return out


def slope_targets(shot: ShotData) -> np.ndarray:
    """(T, K, 2) in and out slopes to learn: the animator's at keys, the curve's derivative elsewhere.

    A key placed a frame away from the animator's still gets a sensible tangent this way.
    """
    derivative = np.gradient(shot.values, axis=0) if shot.n_frames > 1 else np.zeros_like(shot.values)
    return np.stack(
        [np.where(shot.is_key, shot.in_slope, derivative), np.where(shot.is_key, shot.out_slope, derivative)], axis=-1
    )


def collate(
    shots: list[ShotData],
    picked: list[Chunk],
    mpf: int,
    window: int,
    silence: np.ndarray,
    slopes: list[np.ndarray],
    latents: list[np.ndarray] | None = None,
    heard: list[np.ndarray] | None = None,
) -> dict[str, torch.Tensor]:
    """Pad chunks to the longest: windows with silence, targets with zeros under a (B, T) mask.

    ``slopes`` and ``latents`` are per shot, as ``slope_targets`` and ``latents`` give them;
    ``heard`` is per chunk, the windows it is heard through (default: its shot's own).
    """
    longest = max(c.stop - c.start for c in picked)
    n_ctl = shots[0].values.shape[1]
    columns = (longest - 1) * mpf + window
    windows = np.repeat(np.repeat(silence[None, :, None], len(picked), 0), columns, 2)  # (B, n_mels, cols)
    mask = np.zeros((len(picked), longest), dtype=bool)
    values = np.zeros((len(picked), longest, n_ctl), dtype=np.float32)
    is_key = np.zeros((len(picked), longest, n_ctl), dtype=bool)
    slope_batch = np.zeros((len(picked), longest, n_ctl, 2), dtype=np.float32)
    z = np.zeros((len(picked), longest, latents[0].shape[1] if latents else 0), dtype=np.float32)
    emotion = np.stack([shots[c.shot].emotion for c in picked])
    for row, c in enumerate(picked):
        shot, n = shots[c.shot], c.stop - c.start
        source = heard[row] if heard is not None else shot.windows
        windows[row, :, : (n - 1) * mpf + window] = source[:, c.start * mpf : (c.stop - 1) * mpf + window]
        mask[row, :n] = True
        values[row, :n] = shot.values[c.start : c.stop]
        is_key[row, :n] = shot.is_key[c.start : c.stop]
        slope_batch[row, :n] = slopes[c.shot][c.start : c.stop]
        if latents:
            z[row, :n] = latents[c.shot][c.start : c.stop]
    arrays = {
        "windows": windows,
        "mask": mask,
        "values": values,
        "is_key": is_key,
        "slopes": slope_batch,
        "z": z,
        "emotion": emotion,
    }
    out = {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in arrays.items()}
    out["lengths"] = torch.from_numpy(mask.sum(1))
    return out


def silence_column(data: RegionData) -> np.ndarray:
    """(n_mels,) what digital silence looks like after normalisation: the padding of chunks."""
    return data.mel_stats.apply(np.full((len(data.mel_stats.mean), 1), data.features.silence, dtype=np.float32))[:, 0]


def chunk_batches(
    data: RegionData, shots: list[ShotData], config: TrainConfig, latents: list[np.ndarray] | None = None
) -> Callable[[np.random.Generator], Iterator[dict[str, torch.Tensor]]]:
    """Shuffled batches of shot chunks, for AudioNet and KeyNet; each chunk heard as delivered or
    through one of its shot's augmented recordings, at random."""
    mpf, window, silence = data.features.mels_per_frame, data.features.window, silence_column(data)
    slopes = [slope_targets(s) for s in shots]  # once, not per chunk and epoch

    def batches(rng: np.random.Generator) -> Iterator[dict[str, torch.Tensor]]:
        cut = chunks(shots, config.chunk_frames, rng)
        order = rng.permutation(len(cut))
        for start in range(0, len(order), config.chunks_per_batch):
            picked = [cut[i] for i in order[start : start + config.chunks_per_batch]]
            sources = [[shots[c.shot].windows, *shots[c.shot].heard] for c in picked]
            heard = [options[int(rng.integers(len(options)))] for options in sources]
            yield collate(shots, picked, mpf, window, silence, slopes, latents=latents, heard=heard)

    return batches


def fixed_batches(
    batches: Callable[[np.random.Generator], Iterator[dict[str, torch.Tensor]]],
) -> list[dict[str, torch.Tensor]]:
    """The validation set: the same batches every epoch."""
    return list(batches(np.random.default_rng(0)))


# ---------------------------------------------------------------------------------------------
# The three nets

_init_lock = threading.Lock()


def seeded(build: Callable[[], Model], seed: int) -> Model:
    """Build a net with its initial weights drawn from ``seed``, even with nets built on other threads."""
    with _init_lock:  # torch draws initial weights from its global generator
        torch.manual_seed(seed)
        return build()


def augment(windows: torch.Tensor, generator: torch.Generator, config: TrainConfig) -> torch.Tensor:
    """Training-time mel jitter: noise, a level shift, and a band of mel bins masked, per chunk.

    The mask (SpecAugment's frequency masking) keeps the nets from leaning on one band of a
    voice they have heard for two minutes.
    """
    out = windows
    if config.mel_noise > 0:
        level = torch.randn((windows.shape[0], 1, 1), generator=generator) * config.mel_noise
        out = out + config.mel_noise * torch.randn(windows.shape, generator=generator) + level
    if config.mel_mask_bins > 0:
        width = torch.randint(0, config.mel_mask_bins + 1, (windows.shape[0], 1, 1), generator=generator)
        start = (torch.rand((windows.shape[0], 1, 1), generator=generator) * (windows.shape[1] - width + 1)).floor()
        bins = torch.arange(windows.shape[1])[None, :, None]
        out = out.masked_fill((bins >= start) & (bins < start + width), 0.0)  # 0: the training mean
    return out


def _masked_mean(error: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean of (B, T, …) ``error`` over frames, each weighted by (B, T) ``mask`` (0 leaves it out)."""
    per_frame = error.reshape(*error.shape[:2], -1).mean(-1)  # (B, T)
    return (per_frame * mask).sum() / mask.sum().clamp(min=1)


def train_cvae(
    data: RegionData, config: CVAEConfig, train: TrainConfig, checkpoints: Checkpoints | None = None
) -> tuple[CVAE, History]:
    """Fit the C-VAE on the training shots' frames."""
    model = seeded(lambda: CVAE(data.n_controllers, len(data.emotions), config), train.seed)
    history = fit(
        "cvae",
        data.region,
        model,
        frame_batches(data.train, train.frames_per_batch),
        lambda b, g: model.loss(b["values"], b["emotion"], g),
        fixed_batches(frame_batches(data.val, 4096)),
        train,
        checkpoints,
    )
    return model, history


def latents(cvae: CVAE, shots: list[ShotData]) -> list[np.ndarray]:
    """Each shot's (T, latent) encoder means: AudioNet's targets."""
    with torch.no_grad():
        return [
            cvae.encode(torch.from_numpy(s.values), torch.from_numpy(np.repeat(s.emotion[None], s.n_frames, 0)))[
                0
            ].numpy()
            for s in shots
        ]


def closure_weights(
    values: torch.Tensor, mask: torch.Tensor, closure: tuple[int, float] | None, weight: float
) -> torch.Tensor:
    """(B, T) weights of each frame's decoded error: the (B, T) mask, times 1 + ``weight`` on frames
    where the (B, T, K) ``values`` have the lips shut (``closure``: controller index, closed_above)."""
    if closure is None:
        return mask
    index, closed_above = closure
    return mask * (1.0 + weight * (values[..., index] >= closed_above).float())


def train_audionet(
    data: RegionData,
    cvae: CVAE,
    config: AudioNetConfig,
    train: TrainConfig,
    checkpoints: Checkpoints | None = None,
    closure: tuple[int, float] | None = None,
) -> tuple[AudioNet, History]:
    """Fit AudioNet to the frozen C-VAE's latents, plus the decoded controller error.

    ``closure`` (controller index, closed_above) weights up the frames where the animator's lips
    are shut by ``config.closure_weight``: they are brief and few, and missing one shows.
    """
    model = seeded(lambda: AudioNet(data.features, cvae.config.latent, config), train.seed)
    for p in cvae.parameters():
        p.requires_grad_(False)

    def loss(batch: dict[str, torch.Tensor], generator: torch.Generator) -> torch.Tensor:
        windows = augment(batch["windows"], generator, train) if model.training else batch["windows"]
        z = model(windows, batch["lengths"], generator)  # (B, T, latent)
        emotion = batch["emotion"][:, None, :].expand(-1, z.shape[1], -1)  # (B, T, E)
        decoded = cvae.decode(z, emotion)  # (B, T, K)
        latent_error = _masked_mean((z - batch["z"]).pow(2), batch["mask"])
        weight = closure_weights(batch["values"], batch["mask"], closure, config.closure_weight)  # (B, T)
        return latent_error + config.decoded_weight * _masked_mean((decoded - batch["values"]).pow(2), weight)

    train_set = chunk_batches(data, data.train, train, latents(cvae, data.train))
    val_set = fixed_batches(chunk_batches(data, data.val, train, latents(cvae, data.val)))
    return model, fit("audionet", data.region, model, train_set, loss, val_set, train, checkpoints)


def keynet_loss(model: KeyNet, batch: dict[str, torch.Tensor], windows: torch.Tensor) -> torch.Tensor:
    """Focal loss on key logits (keys are a few percent of frames) + slope error, on (possibly
    augmented) ``windows``."""
    out = model(windows)  # (B, T, K, 3)
    config, mask = model.config, batch["mask"][..., None]  # (B, T, 1)
    target = batch["is_key"].float()
    p = torch.sigmoid(out[..., 0])
    bce = torch.nn.functional.binary_cross_entropy_with_logits(out[..., 0], target, reduction="none")
    p_true = p * target + (1 - p) * (1 - target)
    alpha = config.key_alpha * target + (1 - config.key_alpha) * (1 - target)
    focal = (alpha * (1 - p_true).pow(config.focal_gamma) * bce * mask).sum() / mask.sum().clamp(min=1)
    # Slopes are learnt at every frame (see slope_targets), the animator's keys counting double.
    weight = (1.0 + batch["is_key"].float()) * mask  # (B, T, K)
    slope_error = (out[..., 1:] - batch["slopes"]).pow(2).sum(-1)  # (B, T, K)
    slopes = (slope_error * weight).sum() / weight.sum().clamp(min=1)
    return 10.0 * focal + config.slope_weight * slopes  # x10: the focal term is small by design


def train_keynet(
    data: RegionData, config: KeyNetConfig, train: TrainConfig, checkpoints: Checkpoints | None = None
) -> tuple[KeyNet, History]:
    """Fit KeyNet to the animator's key frames and slopes."""
    model = seeded(lambda: KeyNet(data.features, data.n_controllers, config), train.seed)
    history = fit(
        "keynet",
        data.region,
        model,
        chunk_batches(data, data.train, train),
        lambda b, g: keynet_loss(model, b, augment(b["windows"], g, train) if model.training else b["windows"]),
        fixed_batches(chunk_batches(data, data.val, train)),
        train,
        checkpoints,
    )
    return model, history
