"""The canonical tables of a character and their pandera schemas.

``data/tables/<character>.parquet`` is long: one row per shot x frame x controller with the
animator's value, whether the frame carries a key, and the key's slopes (null elsewhere).
``data/tables/<character>.shots.parquet`` has one row per accepted shot. Both are validated with
``lazy=True`` so every failing row is reported, not just the first, and written atomically.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import pandera.pandas as pa
from pandera.typing import Series

from a2r.atomic import atomic_path
from a2r.problems import Problem

EMOTION_PREFIX = "emotion_"


class ControllerFrames(pa.DataFrameModel):
    """Long table: the animator's per-frame controller values with key flags and slopes."""

    shot: Series[str]
    frame: Series[np.int64]
    controller: Series[str]
    value: Series[np.float64]
    is_key: Series[bool]
    in_slope: Series[np.float64] = pa.Field(nullable=True)
    out_slope: Series[np.float64] = pa.Field(nullable=True)

    @pa.check("value", name="finite")
    def _finite_value(cls, value: Series[float]) -> Series[bool]:
        return pd.Series(np.isfinite(value.to_numpy()), index=value.index)

    @pa.dataframe_check(name="slopes_only_at_keys")
    def _slopes_at_keys(cls, df: pd.DataFrame) -> Series[bool]:
        has = df["in_slope"].notna() & df["out_slope"].notna()
        finite = np.isfinite(df["in_slope"].fillna(0).to_numpy()) & np.isfinite(df["out_slope"].fillna(0).to_numpy())
        none = df["in_slope"].isna() & df["out_slope"].isna()
        return (df["is_key"] & has & finite) | (~df["is_key"] & none)

    @pa.dataframe_check(name="frames_contiguous")
    def _contiguous(cls, df: pd.DataFrame) -> Series[bool]:
        # Within a shot and controller, frames step by exactly one.
        step = df.groupby(["shot", "controller"], sort=False)["frame"].diff()
        return step.isna() | (step == 1)

    @pa.dataframe_check(name="one_row_per_shot_frame_controller")
    def _unique(cls, df: pd.DataFrame) -> Series[bool]:
        return ~df.duplicated(["shot", "frame", "controller"], keep=False)

    class Config:
        strict = True


class Shots(pa.DataFrameModel):
    """Per-shot table: frame range, emotion weights, the audio it was cut to, content hashes.

    ``audio_path``, ``curves_path`` and ``phones_path`` are relative to the character's delivery
    folder (``data/shots/<character>/``); ``holdout`` marks pick-up lines training never sees.
    """

    shot: Series[str] = pa.Field(unique=True)
    fps: Series[float] = pa.Field(gt=0)
    start_frame: Series[np.int64]
    end_frame: Series[np.int64]
    n_frames: Series[np.int64] = pa.Field(gt=0)
    audio_path: Series[str]
    audio_sha256: Series[str] = pa.Field(str_length={"min_value": 64, "max_value": 64})
    audio_seconds: Series[float] = pa.Field(gt=0)
    audio_sample_rate: Series[np.int64] = pa.Field(gt=0)
    audio_channels: Series[np.int64] = pa.Field(gt=0)
    audio_offset_s: Series[float] = pa.Field(ge=0)
    holdout: Series[bool]
    curves_path: Series[str]
    phones_path: Series[str] = pa.Field(nullable=True)
    n_keys: Series[np.int64] = pa.Field(ge=0)
    content_sha256: Series[str] = pa.Field(str_length={"min_value": 64, "max_value": 64})

    @pa.dataframe_check(name="frame_range")
    def _range(cls, df: pd.DataFrame) -> Series[bool]:
        return df["end_frame"] - df["start_frame"] + 1 == df["n_frames"]

    @pa.dataframe_check(name="emotion_weights")
    def _weights(cls, df: pd.DataFrame) -> Series[bool]:
        weights = df[[c for c in df.columns if c.startswith(EMOTION_PREFIX)]]
        if weights.empty:
            return pd.Series(False, index=df.index)
        return ((weights >= 0) & (weights <= 1)).all(axis=1) & np.isclose(weights.sum(axis=1), 1.0)

    class Config:
        strict = False  # one emotion_<name> column per registry emotion


def validation_problems(frame: pd.DataFrame, schema: type[pa.DataFrameModel], describe_row=None) -> list[Problem]:
    """Every pandera failure of ``frame`` (lazy validation) as Problems naming the row and check."""
    try:
        schema.validate(frame, lazy=True)
    except pa.errors.SchemaErrors as err:
        problems = []
        for case in err.failure_cases.itertuples(index=False):
            row = None if pd.isna(case.index) else int(case.index)
            where = f" ({describe_row(row)})" if describe_row is not None and row is not None else ""
            column = f"{case.column}: " if isinstance(case.column, str) else ""
            problems.append(Problem(check=str(case.check), message=f"{column}{case.failure_case!r} fails {case.check}{where}", row=row))
        return problems
    return []


def write_parquet(frame: pd.DataFrame, path: Path) -> None:
    """Write a table atomically (temp file + rename), without the index.

    Only text columns are dictionary-encoded: on float columns a dictionary costs 8x the write
    time for nothing, since animation values rarely repeat.
    """
    text = [c for c in frame.columns if pd.api.types.is_string_dtype(frame[c]) or frame[c].dtype == object]
    with atomic_path(path) as tmp:
        frame.to_parquet(tmp, index=False, compression="zstd", use_dictionary=text)


def table_digest(frames: pd.DataFrame, shots: pd.DataFrame) -> str:
    """A content digest of a character's tables, stable across runs (what models are tagged with)."""
    h = hashlib.sha256()
    for frame in (frames, shots):
        h.update(pd.util.hash_pandas_object(frame, index=False).to_numpy().tobytes())
        h.update(",".join(frame.columns).encode())
    return h.hexdigest()


def emotion_columns(emotions: Sequence[str]) -> list[str]:
    """The per-shot table's emotion weight columns, in registry order."""
    return [f"{EMOTION_PREFIX}{e}" for e in emotions]
