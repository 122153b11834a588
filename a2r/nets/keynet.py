"""KeyNet: mel windows -> per frame and controller, the logit that an animator keys it and its slopes.

A CNN: the shared front end, then frame-rate convolutions that look a few frames either side (a
key is a choice among neighbouring frames), then a 1x1 head with three outputs per controller:
key logit, in slope and out slope (range-normalised value per frame).
"""

from __future__ import annotations

import torch
from pydantic import BaseModel, ConfigDict, Field
from torch import nn

from a2r.audio import FeatureConfig
from a2r.nets.frontend import AudioFrontEnd


class KeyNetConfig(BaseModel):
    """Sizes and loss settings of KeyNet (``keynet`` in params.yaml)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    channels: int = Field(96, gt=0)
    context_frames: int = Field(3, ge=0)  # frames of context each side beyond the audio window
    focal_gamma: float = Field(2.0, ge=0)  # focal loss: keys are rare, easy non-keys are down-weighted
    key_alpha: float = Field(0.75, gt=0, lt=1)  # weight of the key class in the focal loss
    slope_weight: float = Field(100.0, ge=0)  # slopes are small numbers (share of range per frame)


class KeyNet(nn.Module):
    def __init__(self, features: FeatureConfig, n_controllers: int, config: KeyNetConfig) -> None:
        super().__init__()
        self.config = config
        self.n_controllers = n_controllers
        self.front = AudioFrontEnd(features, config.channels)
        width = 2 * config.context_frames + 1
        self.context = nn.Conv1d(config.channels, config.channels, kernel_size=width, padding=config.context_frames)
        self.head = nn.Conv1d(config.channels, 3 * n_controllers, kernel_size=1)

    def forward(self, windows: torch.Tensor) -> torch.Tensor:
        """(B, n_mels, (T - 1) * mpf + W) -> (B, T, K, 3): key logit, in slope, out slope."""
        x = self.front(windows)  # (B, C, T)
        x = nn.functional.gelu(self.context(x)) + x
        out = self.head(x)  # (B, 3K, T)
        return out.transpose(1, 2).reshape(out.shape[0], out.shape[2], self.n_controllers, 3)
