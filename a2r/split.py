"""Which shots a region's nets train on, which they validate on (early stopping), by name.

Held-out shots (``holdout: true`` in their shot.yaml) are the test split; a split names only the
shots that were not held out when it was made. A training run draws the validation shots by a
hash of their names; its bundle keeps the ``Split`` it used, so a later evaluation measures the
baselines on the shots the model saw.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence

from pydantic import BaseModel, ConfigDict


def validation_shots(names: Sequence[str], share: float) -> set[str]:
    """A pseudo-random but stable validation split: the ``share`` of shots with the lowest name hashes.

    At least one shot, and never all of them: early stopping needs both sides.
    """
    ranked = sorted(names, key=lambda n: hashlib.sha256(n.encode()).hexdigest())
    count = min(max(1, round(share * len(names))), len(names) - 1)
    return set(ranked[:count])


class Split(BaseModel):
    """The names of the training and validation shots (a bundle keeps the one it trained with)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    train: tuple[str, ...]
    val: tuple[str, ...]

    @classmethod
    def by_hash(cls, names: Sequence[str], share: float) -> Split:
        """The split a training run makes of ``names`` (the shots not held out)."""
        val = validation_shots(names, share)
        return cls(train=tuple(sorted(set(names) - val)), val=tuple(sorted(val)))

    def role(self, shot: str) -> str | None:
        """``train``, ``val``, or None for a shot in neither (delivered after the split was made)."""
        return "train" if shot in self.train else "val" if shot in self.val else None
