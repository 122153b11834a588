"""A trained character x region: its three nets plus everything needed to use them, saved without pickle.

On disk a bundle is ``bundle.json`` (format version, character, region, ordered controllers and
their ranges, emotions, fps, feature settings and mel normalisation, net sizes, key thresholds,
lip contacts, data digest, the names of the shots it trained and validated on) and
``weights.safetensors`` (the tensors of the three nets, prefixed ``cvae.``, ``audionet.``,
``keynet.``, and the mel filterbank its features were made with). Loading builds the nets from
the JSON and fills them from the safetensors file; nothing is unpickled.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from a2r.atomic import atomic_path, write_text_atomic
from a2r.audio import FeatureConfig, MelStats, mel_filters
from a2r.keys import (
    Contact,
    Delivery,
    KeyConfig,
    bound_all,
    drop_small_changes,
    fit_all,
    keyed_curve,
    make_contacts,
    on_rate,
    place_all,
    snap_all,
    with_keys_at,
)
from a2r.nets.audionet import AudioNet, AudioNetConfig
from a2r.nets.cvae import CVAE, CVAEConfig
from a2r.nets.keynet import KeyNet, KeyNetConfig
from a2r.split import Split

FORMAT = "a2r.bundle/2"  # 2: features relative to the line's level (FeatureConfig.level)
GRU_PIECE, GRU_CONTEXT = 192, 48  # frames of a long line's pieces through AudioNet, and of context each side
MEL_FILTERS = "features.mel_filters"  # the tensor of weights.safetensors that holds the mel filterbank


def smooth_frames(values: np.ndarray, sigma: float) -> np.ndarray:
    """(T, K) values smoothed along frames by a Gaussian of ``sigma`` frames, the ends held
    (``scipy.ndimage.gaussian_filter1d`` with mode "nearest", through torch, which is loaded anyway)."""
    radius = int(4.0 * sigma + 0.5)
    offsets = np.arange(-radius, radius + 1)
    kernel = np.exp(-0.5 * (offsets / sigma) ** 2)
    kernel = torch.from_numpy((kernel / kernel.sum()).astype(values.dtype))
    columns = torch.from_numpy(np.ascontiguousarray(values.T))[:, None]  # (K, 1, T)
    padded = torch.cat([columns[..., :1].expand(-1, -1, radius), columns, columns[..., -1:].expand(-1, -1, radius)], -1)
    return torch.nn.functional.conv1d(padded, kernel[None, None]).squeeze(1).T.numpy()


@dataclass(frozen=True)
class Heard:
    """What a region's nets heard in one line, before any emotion or key setting is applied."""

    z: torch.Tensor  # (T, latent) AudioNet's latents
    keynet: np.ndarray  # (T, K, 3) KeyNet's key logit, in slope and out slope per frame


@dataclass(frozen=True)
class Prediction:
    """A shot as the model animates it, range-normalised, per frame (T) and controller (K)."""

    dense: np.ndarray  # (T, K) decoder output (smoothed where the region asks, lip contacts raised)
    key_probability: np.ndarray  # (T, K)
    in_slope: np.ndarray  # (T, K) KeyNet's slopes per frame
    out_slope: np.ndarray  # (T, K)
    key_frames: list[np.ndarray]  # per controller, sorted frame indices
    key_slopes: list[tuple[np.ndarray, np.ndarray]]  # per controller, (in, out) slope of each key

    def delivered(self) -> np.ndarray:
        """(T, K) the keyed curves as the animator receives them."""
        return np.stack(
            [keyed_curve(self.dense[:, k], f, *s) for k, (f, s) in enumerate(zip(self.key_frames, self.key_slopes))],
            axis=1,
        )


@dataclass(kw_only=True)
class RegionModel:
    """A trained character x region: its three nets and what using them needs (normalisation, thresholds)."""

    character: str
    region: str
    fps: float
    controllers: list[str]
    ranges: np.ndarray  # (K, 2)
    emotions: list[str]
    features: FeatureConfig
    mel_stats: MelStats
    mel_filters: np.ndarray  # (n_mels, n_fft // 2 + 1) the filterbank its features were made with
    smooth_sigma: float
    keys: KeyConfig
    thresholds: np.ndarray  # (K,) key probability thresholds, calibrated on validation shots
    table_digest: str
    cvae: CVAE
    audionet: AudioNet
    keynet: KeyNet
    contact: Contact | None = None  # regions with a lip closure controller
    split: Split | None = None  # the shots the nets trained and validated on (None in bundles from before it was kept)

    def latent(self, windows: np.ndarray) -> torch.Tensor:
        """(n_mels, cols) normalised windows of one shot -> (T, latent) AudioNet latents.

        A long line goes through the GRU as a batch of overlapping pieces rather than one frame at a
        time from start to end: the GRU steps are what cost, and with ``GRU_CONTEXT`` frames on
        each side a piece's latents are the whole line's (it trained on chunks of a few seconds).
        """
        mpf, width = self.features.mels_per_frame, self.features.window
        n = (windows.shape[1] - width) // mpf + 1
        if n <= GRU_PIECE + 2 * GRU_CONTEXT:
            with torch.no_grad():
                return self.audionet(torch.from_numpy(windows)[None])[0]
        cores = [(start, min(n, start + GRU_PIECE)) for start in range(0, n, GRU_PIECE)]
        pieces = [(max(0, a - GRU_CONTEXT), min(n, b + GRU_CONTEXT)) for a, b in cores]
        longest = max(b - a for a, b in pieces)
        batch = torch.zeros(len(pieces), windows.shape[0], (longest - 1) * mpf + width)  # (B, n_mels, cols)
        for row, (a, b) in enumerate(pieces):
            part = windows[:, a * mpf : (b - 1) * mpf + width]
            batch[row, :, : part.shape[1]] = torch.from_numpy(part)
        with torch.no_grad():
            out = self.audionet(batch, torch.tensor([b - a for a, b in pieces]))  # (B, longest, latent)
        return torch.cat([out[row, a - p : b - p] for row, ((a, b), (p, _)) in enumerate(zip(cores, pieces))])

    def decode(self, z: torch.Tensor, emotion: np.ndarray, sigma: float | None = None) -> np.ndarray:
        """(T, latent) latents and (E,) or per-frame (T, E) emotion weights -> (T, K) dense values,
        smoothed by ``sigma`` frames (default: the region's)."""
        sigma = self.smooth_sigma if sigma is None else sigma
        with torch.no_grad():
            condition = torch.from_numpy(np.asarray(emotion, dtype=np.float32)).expand(len(z), -1)  # (T, E)
            dense = self.cvae.decode(z, condition).numpy()
        return smooth_frames(dense, sigma) if sigma > 0 else dense

    def hear(self, windows: np.ndarray) -> Heard:
        """Run AudioNet and KeyNet on one line's (n_mels, cols) normalised windows: the costly part,
        kept by an animation session while emotions, smoothing and key settings change."""
        with torch.no_grad():
            return Heard(self.latent(windows), self.keynet(torch.from_numpy(windows)[None])[0].numpy())

    def predict(self, windows: np.ndarray, emotion: np.ndarray) -> Prediction:
        """Animate one shot: dense curves, key probabilities and slopes, and the chosen key frames."""
        return self.place(self.hear(windows), emotion)

    def place(
        self, heard: Heard, emotion: np.ndarray, sigma: float | None = None, delivery: Delivery = Delivery()
    ) -> Prediction:
        """Decode what the nets heard with ``emotion`` ((E,) or per frame (T, E)) and place the keys.

        Values stay inside each controller's range at the keys and between them; ``sigma``
        overrides the region's smoothing; ``delivery`` sets the animation rate and the filters.
        """
        dense = np.clip(self.decode(heard.z, emotion, sigma), 0.0, 1.0)  # (T, K), the registry's range is [0, 1]
        contacts = make_contacts(dense, self.contact) if self.contact is not None else None
        out = heard.keynet  # (T, K, 3): key logit, in slope, out slope
        probability = 1.0 / (1.0 + np.exp(-out[..., 0]))
        spacing = self.keys.min_spacing
        frames = snap_all(place_all(probability, self.thresholds, spacing), dense, self.keys.snap_frames, spacing)
        if contacts is not None:
            frames[self.contact.controller] = with_keys_at(frames[self.contact.controller], contacts, spacing)
        in_prior, out_prior = out[..., 1], out[..., 2]
        if delivery.rate > 1:
            frames = [on_rate(f, delivery.rate, len(dense)) for f in frames]
            pad = ((0, frames[0][-1] + 1 - len(dense)), (0, 0))  # the grid's last key may lie past the line
            dense, probability = np.pad(dense, pad, mode="edge"), np.pad(probability, pad, mode="edge")
            in_prior, out_prior = np.pad(in_prior, pad, mode="edge"), np.pad(out_prior, pad, mode="edge")
        frames = [drop_small_changes(f, dense[f, k], delivery.min_change) for k, f in enumerate(frames)]
        slopes = fit_all(dense, frames, in_prior, out_prior, self.keys.slope_prior)
        if delivery.flat_below > 0:
            slopes = [tuple(np.where(np.abs(s) < delivery.flat_below, 0.0, s) for s in pair) for pair in slopes]
        slopes = bound_all([dense[f, k] for k, f in enumerate(frames)], frames, slopes, 0.0, 1.0)
        return Prediction(dense, probability, in_prior, out_prior, frames, slopes)

    def config(self) -> dict:
        return {
            "format": FORMAT,
            "character": self.character,
            "region": self.region,
            "fps": self.fps,
            "controllers": self.controllers,
            "ranges": self.ranges.tolist(),
            "emotions": self.emotions,
            "features": self.features.model_dump(),
            "mel_stats": self.mel_stats.to_json(),
            "smooth_sigma": self.smooth_sigma,
            "keys": self.keys.model_dump(),
            "thresholds": [float(t) if np.isfinite(t) else None for t in self.thresholds],
            "table_digest": self.table_digest,
            "contact": self.contact.model_dump() if self.contact is not None else None,
            "split": self.split.model_dump(mode="json") if self.split is not None else None,
            "nets": {
                "cvae": self.cvae.config.model_dump(),
                "audionet": self.audionet.config.model_dump(),
                "keynet": self.keynet.config.model_dump(),
            },
        }

    def save(self, folder: str | Path) -> tuple[Path, Path]:
        """Write ``bundle.json`` and ``weights.safetensors`` atomically; returns their paths."""
        folder = Path(folder)
        tensors = {
            f"{name}.{k}": v.detach().contiguous()
            for name in ("cvae", "audionet", "keynet")
            for k, v in getattr(self, name).state_dict().items()
        }
        tensors[MEL_FILTERS] = torch.from_numpy(np.ascontiguousarray(self.mel_filters, dtype=np.float32))
        weights, config = folder / "weights.safetensors", folder / "bundle.json"
        with atomic_path(weights) as tmp:
            save_file(tensors, str(tmp))
        write_text_atomic(config, json.dumps(self.config(), indent=1) + "\n")
        return config, weights

    @classmethod
    def load(cls, folder: str | Path) -> RegionModel:
        folder = Path(folder)
        meta = json.loads((folder / "bundle.json").read_text(encoding="utf-8"))
        if meta.get("format") != FORMAT:
            raise ValueError(f"{folder / 'bundle.json'}: format {meta.get('format')!r}, expected {FORMAT!r}")
        features = FeatureConfig(**meta["features"])
        nets = meta["nets"]
        n_ctl, n_emo = len(meta["controllers"]), len(meta["emotions"])
        cvae = CVAE(n_ctl, n_emo, CVAEConfig(**nets["cvae"]))
        audionet = AudioNet(features, cvae.config.latent, AudioNetConfig(**nets["audionet"]))
        keynet = KeyNet(features, n_ctl, KeyNetConfig(**nets["keynet"]))
        tensors = load_file(str(folder / "weights.safetensors"))
        for name, net in (("cvae", cvae), ("audionet", audionet), ("keynet", keynet)):
            net.load_state_dict({k[len(name) + 1 :]: v for k, v in tensors.items() if k.startswith(f"{name}.")})
            net.eval()
        thresholds = np.array([np.inf if t is None else t for t in meta["thresholds"]])
        # Bundles from before the filterbank was kept were trained with librosa's for their settings.
        filters = tensors[MEL_FILTERS].numpy() if MEL_FILTERS in tensors else mel_filters(meta["fps"], features)
        return cls(
            character=meta["character"],
            region=meta["region"],
            fps=meta["fps"],
            controllers=meta["controllers"],
            ranges=np.array(meta["ranges"]),
            emotions=meta["emotions"],
            features=features,
            mel_stats=MelStats.from_json(meta["mel_stats"]),
            mel_filters=filters,
            smooth_sigma=meta["smooth_sigma"],
            keys=KeyConfig(**meta["keys"]),
            thresholds=thresholds,
            table_digest=meta["table_digest"],
            cvae=cvae,
            audionet=audionet,
            keynet=keynet,
            contact=Contact(**meta["contact"]) if meta.get("contact") else None,
            split=Split(**meta["split"]) if meta.get("split") else None,
        )
