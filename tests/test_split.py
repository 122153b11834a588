"""The training/validation split by name hash, and a bundle's record of it."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from a2r.split import Split, validation_shots

NAMES = [f"happy_{i:03d}" for i in range(10, 210, 10)]


def test_the_hash_split_puts_every_shot_on_exactly_one_side():
    split = Split.by_hash(NAMES, 0.15)
    assert set(split.train) | set(split.val) == set(NAMES) and not set(split.train) & set(split.val)
    assert len(split.val) == 3 and list(split.train) == sorted(split.train)
    assert Split.by_hash(list(reversed(NAMES)), 0.15) == split  # by name, not by order


def test_a_split_keeps_one_shot_on_each_side_whatever_the_share():
    assert len(validation_shots(NAMES[:2], 0.01)) == 1
    assert len(validation_shots(NAMES[:2], 0.99)) == 1


def test_role_names_the_side_or_none_for_a_shot_delivered_since():
    split = Split(train=("a", "b"), val=("c",))
    assert [split.role(n) for n in ("a", "c", "d")] == ["train", "val", None]


def test_a_split_round_trips_through_json_and_refuses_unknown_keys():
    split = Split(train=("a", "b"), val=("c",))
    assert Split(**split.model_dump(mode="json")) == split
    with pytest.raises(ValidationError):
        Split(train=("a",), val=("c",), test=("d",))
