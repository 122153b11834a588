"""A region's training data: per shot, aligned mel windows and the animator's curves, normalised.

Built from the ingest tables (``data/tables/<character>*.parquet``) and the shots' audio. Values
are normalised by each controller's registry range to [0, 1] (the unit every metric is in), slopes
likewise per frame. Shots marked ``holdout`` are the test split, never seen in training; a fixed
share of the others, chosen by a hash of their name, is the validation split for early stopping.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from a2r.audio import FeatureCache, FeatureConfig, MelStats, frame_windows, mel_filters, shot_features, warped_filters
from a2r.audio_io import Audio, AudioError
from a2r.augment import AugmentConfig, Chain, draw_chain, speech_level
from a2r.config import ConfigError, IngestConfig, load_params, section
from a2r.layout import ProjectPaths
from a2r.phones import PhonesError, read_phones
from a2r.progress import track
from a2r.rig import Character, Region
from a2r.split import Split
from a2r.tables import emotion_columns


class DataError(ValueError):
    """The tables cannot feed a region's training (no shots, no controllers, no held-out shot...)."""


@dataclass
class ShotData:
    """One shot of one region: features and targets, frame ``i`` being ``start_frame + i``."""

    name: str
    start_frame: int
    emotion: np.ndarray  # (E,) emotion weights
    windows: np.ndarray  # (n_mels, (T - 1) * mpf + W) log-mel, normalised once stats are known
    values: np.ndarray  # (T, K) range-normalised controller values
    is_key: np.ndarray  # (T, K) bool
    in_slope: np.ndarray  # (T, K) range-normalised per frame, NaN off keys
    out_slope: np.ndarray  # (T, K)
    phones: list[tuple[float, float, str]] = field(default_factory=list)  # seconds from frame 0
    offset_s: float = 0.0
    audio_path: Path | None = None  # the delivery, frame 0 at ``offset_s`` (plots read its waveform)
    heard: list[np.ndarray] = field(default_factory=list)  # training's: windows as other recordings would give them

    @property
    def n_frames(self) -> int:
        return len(self.values)


@dataclass
class RegionData:
    """Everything one character x region trains and evaluates on."""

    character: str
    region: str
    fps: float
    controllers: list[str]
    ranges: np.ndarray  # (K, 2) registry min and max
    emotions: list[str]
    features: FeatureConfig
    train: list[ShotData]
    val: list[ShotData]
    test: list[ShotData]
    mel_stats: MelStats
    mel_filters: np.ndarray  # (n_mels, n_fft // 2 + 1) the filterbank the windows were made with
    table_digest: str
    split: Split  # how the shots were placed: by hash when training, a trained model's own when re-evaluating

    @property
    def n_controllers(self) -> int:
        return len(self.controllers)

    def denormalise(self, values: np.ndarray) -> np.ndarray:
        """Range-normalised values (…, K) back to rig units."""
        low, high = self.ranges[:, 0], self.ranges[:, 1]
        return low + values * (high - low)


def closure_of(data: RegionData, region: Region) -> tuple[int, float] | None:
    """(controller index, closed_above) of the region's lip closure, when it has one and the data keeps it."""
    if region.closure is None or region.closure.controller not in data.controllers:
        return None
    return data.controllers.index(region.closure.controller), region.closure.closed_above


def _pivot(rows: pd.DataFrame, column: str, n_controllers: int, n_frames: int) -> np.ndarray:
    """(T, K) of one column of a shot's long rows, sorted by controller then frame: one block per controller."""
    return rows[column].to_numpy().reshape(n_controllers, n_frames).T


def _role(split: Split, shot: str, holdout: bool) -> str | None:
    # A shot the split names keeps its side even if marked held out since: a model is never
    # scored on a shot it trained on.
    return split.role(shot) or ("test" if holdout else None)


@dataclass(frozen=True)
class RegionTables:
    """A region's part of the character's tables, checked for training."""

    frames: pd.DataFrame  # the long table's rows of the region's controllers
    shots: pd.DataFrame  # the per-shot table, by shot name
    controllers: list[str]  # the region's keyed controllers, in rig order
    split: Split
    table_digest: str  # from the tables' report


def region_tables(
    paths: ProjectPaths, character: Character, region: str, val_share: float, split: Split | None = None
) -> RegionTables:
    """The region's rows of the character's tables, its keyed controllers and the split, read from
    the tables alone (no audio): raises DataError for anything that would stop training, so the
    CLI can say so before it starts a flow.

    The shots not held out are split as ``split`` says, else by their names' hash and ``val_share``.
    """
    name = character.character
    frames_path, shots_path = paths.frames_table(name), paths.shots_table(name)
    for table in (frames_path, shots_path, paths.report(name)):
        if not table.is_file():
            raise DataError(f"{table}: no table for {name!r}; run `a2r ingest` first")
    report = json.loads(paths.report(name).read_text(encoding="utf-8"))
    if report.get("rig_sha256") != character.digest():
        # Its controllers, regions or fps are not those the tables were checked against.
        raise DataError(
            f"{paths.registry}: the registry entry of {name!r} changed since the last ingest; run `a2r ingest` first"
        )
    params = paths.root / "params.yaml"
    try:
        config = section(load_params(params), "ingest", IngestConfig)  # the acceptance settings now
    except ConfigError as exc:
        raise DataError(str(exc)) from None
    if report.get("checks_sha256") != config.checks_digest(character):
        # A stricter silence threshold, say, would now quarantine shots the tables hold.
        raise DataError(
            f"{params}: the ingest checks ({IngestConfig.checks_named()}) changed since the last ingest; run `a2r "
            "ingest` first"
        )
    wanted = character.region_controllers(region)
    frames = pd.read_parquet(frames_path, filters=[("controller", "in", wanted)])
    shots = pd.read_parquet(shots_path).sort_values("shot").reset_index(drop=True)
    controllers = [c for c in wanted if c in set(frames["controller"].unique())]
    if not controllers:
        raise DataError(f"{name} {region}: none of the region's controllers is keyed in any shot")
    if not shots["holdout"].any():
        raise DataError(
            f"{name}: no shot is marked `holdout: true` in its shot.yaml; evaluation needs whole held-out shots"
        )
    split = split or Split.by_hash(shots.loc[~shots["holdout"], "shot"].tolist(), val_share)
    roles = [_role(split, shot, holdout) for shot, holdout in zip(shots["shot"], shots["holdout"])]
    if "train" not in roles or "val" not in roles:
        raise DataError(
            f"{name}: {roles.count('train')} training and {roles.count('val')} validation shots; need at least one of "
            "each"
        )
    return RegionTables(frames, shots, controllers, split, report["table_digest"])


def load_region(
    paths: ProjectPaths,
    character: Character,
    region: str,
    features: FeatureConfig,
    val_share: float,
    cache: FeatureCache,
    mel_stats: MelStats | None = None,
    split: Split | None = None,
    filters: np.ndarray | None = None,
    augment: AugmentConfig | None = None,
    seed: int = 0,
) -> RegionData:
    """Read a character's tables and the region's shots; compute (or reuse) their features.

    The shots not held out are split as ``split`` says (a trained model's own: shots delivered
    since are left out), else by ``val_share``. Mels are normalised with ``mel_stats`` when given
    (a trained model's own), else with statistics measured on the training shots; ``filters`` is
    the mel filterbank (a trained model's own, else librosa's for these settings). With ``augment``,
    training shots are also heard through its random recording chains (drawn from ``seed``).
    """
    name = character.character
    tables = region_tables(paths, character, region, val_share, split)
    frames, shots, controllers, split = tables.frames, tables.shots, tables.controllers, tables.split
    ranges = np.array([(character.controller(c).min, character.controller(c).max) for c in controllers])
    span = ranges[:, 1] - ranges[:, 0]
    emotions = emotion_columns(character.emotions)
    order = {c: i for i, c in enumerate(controllers)}
    frames = frames.assign(k=frames["controller"].map(order)).sort_values(["shot", "k", "frame"], kind="stable")
    by_shot = dict(tuple(frames.groupby("shot", sort=False)))
    filters = filters if filters is not None else mel_filters(character.fps, features)

    data: dict[str, list[ShotData]] = {"train": [], "val": [], "test": []}
    for shot in track(shots.itertuples(index=False), len(shots), f"features {name} {region}"):
        role = _role(split, shot.shot, shot.holdout)
        if role is None:
            continue
        rows = by_shot[shot.shot]
        n = int(shot.n_frames)
        audio = paths.shots / name / shot.audio_path
        try:
            windows = shot_features(
                audio,
                character.fps,
                features,
                filters=filters,
                n_frames=n,
                offset_s=float(shot.audio_offset_s),
                cache=cache,
                sha256=shot.audio_sha256,
            )
            phones = (
                read_phones(paths.shots / name / shot.phones_path, float(shot.audio_offset_s))
                if isinstance(shot.phones_path, str)
                else []
            )
        except AudioError as exc:  # gone or changed since the ingest that listed it
            raise DataError(f"{audio}: {exc.message}; run `a2r ingest`") from None
        except PhonesError as exc:
            raise DataError(f"{exc}; run `a2r ingest`") from None
        values = (_pivot(rows, "value", len(controllers), n) - ranges[:, 0]) / span
        item = ShotData(
            name=shot.shot,
            start_frame=int(shot.start_frame),
            emotion=np.array([getattr(shot, e) for e in emotions], dtype=np.float32),
            windows=windows,
            values=values.astype(np.float32),
            is_key=_pivot(rows, "is_key", len(controllers), n).astype(bool),
            in_slope=(_pivot(rows, "in_slope", len(controllers), n) / span).astype(np.float32),
            out_slope=(_pivot(rows, "out_slope", len(controllers), n) / span).astype(np.float32),
            phones=phones,
            offset_s=float(shot.audio_offset_s),
            audio_path=audio,
        )
        if role == "train" and augment is not None:
            item.heard = heard_copies(
                cache,
                audio,
                shot.audio_sha256,
                item,
                fps=character.fps,
                features=features,
                filters=filters,
                augment=augment,
                seed=seed,
            )
        data[role].append(item)

    stats = mel_stats or MelStats.fit([s.windows for s in data["train"]])
    for shot in data["train"] + data["val"] + data["test"]:
        shot.windows = stats.apply(shot.windows)
        shot.heard = [stats.apply(w) for w in shot.heard]
    return RegionData(
        character=name,
        region=region,
        fps=character.fps,
        controllers=controllers,
        ranges=ranges,
        emotions=list(character.emotions),
        features=features,
        train=data["train"],
        val=data["val"],
        test=data["test"],
        mel_stats=stats,
        mel_filters=filters,
        table_digest=tables.table_digest,
        split=split,
    )


def heard_copies(
    cache: FeatureCache,
    audio: Path,
    sha256: str,
    shot: ShotData,
    *,
    fps: float,
    features: FeatureConfig,
    filters: np.ndarray,
    augment: AugmentConfig,
    seed: int,
) -> list[np.ndarray]:
    """A training shot's windows as ``augment.copies`` other recordings of other voices would give them:
    each copy a random recording chain and a warped filterbank, fixed by the audio and ``seed``."""
    key = int(sha256[:12], 16)
    copies = []
    for copy in range(augment.copies):
        warp = float(np.random.default_rng([seed, copy, key, 1]).uniform(*augment.warp))

        def draw(decoded: Audio, copy: int = copy) -> Chain:
            level = speech_level(decoded.samples, decoded.sample_rate)
            return draw_chain(np.random.default_rng([seed, copy, key, 0]), augment, level)

        name = json.dumps([augment.model_dump(mode="json"), seed, copy])
        mel = cache.spectrogram(audio, sha256, fps, features, warped_filters(filters, warp), chain=(name, draw))
        copies.append(frame_windows(mel, fps, features, n_frames=shot.n_frames, offset_s=shot.offset_s))
    return copies
