"""One character x region training run, as pure steps: settings, paths, model assembly, reports.

``flows/train.py`` wires these with the loops of ``a2r.training`` into a Prefect flow. Where a
run keeps its things (checkpoints, bundle, plots, metrics) is ``a2r.layout.RunPaths``; the bundle's
folder also holds ``run.json``, naming the MLflow run that holds it.
"""

from __future__ import annotations

import json
from contextlib import AbstractContextManager
from pathlib import Path

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict

from a2r.atomic import exclusive
from a2r.audio import FeatureCache, FeatureConfig
from a2r.audio_io import AudioError, load_audio
from a2r.augment import AugmentConfig
from a2r.bundle import RegionModel
from a2r.checkpoints import Checkpoints, History, fingerprint
from a2r.config import load_params, section
from a2r.dataset import RegionData, ShotData, closure_of, load_region
from a2r.evaluation import ShotResult, error_breakdown, evaluate, match_counts, pause_spans, write_metrics
from a2r.keys import Contact, KeyConfig, calibrate_thresholds, contact_frames
from a2r.layout import ProjectPaths, RunPaths
from a2r.nets.audionet import AudioNet, AudioNetConfig
from a2r.nets.cvae import CVAE, CVAEConfig
from a2r.nets.keynet import KeyNet, KeyNetConfig
from a2r.plots import plot_errors, plot_key_timing, plot_long_line, plot_losses, plot_shot_curves
from a2r.rig import Character, Region
from a2r.tracking import log_metrics
from a2r.training import TrainConfig

SECTIONS = ("features", "augment", "train", "cvae", "audionet", "keynet", "keying")


class Settings(BaseModel):
    """Every number a training run reads from params.yaml (defaults where it is silent)."""

    model_config = ConfigDict(frozen=True)

    features: FeatureConfig = FeatureConfig()
    augment: AugmentConfig = AugmentConfig()
    train: TrainConfig = TrainConfig()
    cvae: CVAEConfig = CVAEConfig()
    audionet: AudioNetConfig = AudioNetConfig()
    keynet: KeyNetConfig = KeyNetConfig()
    keying: KeyConfig = KeyConfig()  # not `keys`: a model with a `keys` attribute looks like a mapping
    reduce_tolerance: float = 1e-3  # curves.reduce_tolerance: the key-reduction baseline

    @classmethod
    def from_params(cls, root: str | Path) -> Settings:
        params = load_params(Path(root) / "params.yaml")
        models = {name: cls.model_fields[name].annotation for name in SECTIONS}
        parts = {name: section(params, name, model) for name, model in models.items()}
        tolerance = float((params.get("curves") or {}).get("reduce_tolerance", 1e-3))
        return cls(**parts, reduce_tolerance=tolerance)

    def flat(self) -> dict[str, object]:
        """``section.key`` -> value, for MLflow params."""
        out: dict[str, object] = {"curves.reduce_tolerance": self.reduce_tolerance}
        for name in SECTIONS:
            out |= {f"{name}.{k}": v for k, v in getattr(self, name).model_dump().items()}
        return out


class TrainingBusy(RuntimeError):
    """Another process is training (or evaluating) the same character x region."""


def training_lock(paths: RunPaths) -> AbstractContextManager[None]:
    """Hold one character x region while it trains or is evaluated; another process that tries
    meanwhile gets TrainingBusy at once (training takes minutes: waiting would only train the same again).

    Two trainings of one region at once would share its checkpoints and could leave a bundle
    whose config comes from one and whose weights from the other.
    """
    message = (
        f"another process is training or evaluating {paths.character} {paths.region} (it holds {paths.lock}); "
        "try again once it is done"
    )
    return exclusive(paths.lock, 0, lambda: TrainingBusy(message))


def feature_cache(root: str | Path) -> FeatureCache:
    return FeatureCache(ProjectPaths.at(root).features)


def net_checkpoints(
    paths: RunPaths, net: str, data: RegionData, settings: Settings, config: BaseModel, *upstream: str
) -> Checkpoints:
    """A net's checkpoint folder, fingerprinted by the data, its settings and what it was trained on."""
    tag = fingerprint(
        net,
        data.table_digest,
        data.controllers,
        settings.features.model_dump(),
        settings.augment.model_dump(),
        settings.train.model_dump(),
        config.model_dump(),
        *upstream,
    )
    return Checkpoints(paths.checkpoints / net, tag)


def key_thresholds(keynet: KeyNet, data: RegionData, keys: KeyConfig) -> np.ndarray:
    """Per-controller key thresholds calibrated on the validation shots (unseen by KeyNet's updates)."""
    with torch.no_grad():
        probabilities = [torch.sigmoid(keynet(torch.from_numpy(s.windows)[None])[0][..., 0]).numpy() for s in data.val]
    return calibrate_thresholds(probabilities, [s.is_key for s in data.val], keys.min_spacing)


def calibrate_contact(model: RegionModel, data: RegionData, closure: tuple[int, float]) -> Contact:
    """The level at which the model's closure curve finds the animator's contacts best on
    validation shots (F1, within a frame), and the value the animator's contacts usually have."""
    index, closed_above = closure
    predicted = [model.decode(model.latent(s.windows), s.emotion)[:, index] for s in data.val]
    animator = [contact_frames(s.values[:, index], closed_above) for s in data.val]
    best_f1, best_level = -1.0, closed_above
    for level in np.round(np.arange(closed_above, 0.2, -0.05), 2):  # strict to lenient: a tie keeps the stricter
        matched, n_found, n_animator = match_counts([contact_frames(p, level) for p in predicted], animator)
        f1 = 2 * matched / max(n_found + n_animator, 1)
        if f1 > best_f1:
            best_f1, best_level = f1, float(level)
    closed = np.concatenate([s.values[contact_frames(s.values[:, index], closed_above), index] for s in data.train])
    return Contact(controller=index, level=best_level, value=float(np.median(closed)) if len(closed) else 1.0)


def assemble(
    data: RegionData, region: Region, settings: Settings, cvae: CVAE, audionet: AudioNet, keynet: KeyNet
) -> RegionModel:
    """The trained nets and everything needed to use them, as one model."""
    thresholds = key_thresholds(keynet, data, settings.keying)
    model = RegionModel(
        character=data.character,
        region=data.region,
        fps=data.fps,
        controllers=data.controllers,
        ranges=data.ranges,
        emotions=data.emotions,
        features=data.features,
        mel_stats=data.mel_stats,
        mel_filters=data.mel_filters,
        smooth_sigma=region.smooth_sigma,
        keys=settings.keying,
        thresholds=thresholds,
        table_digest=data.table_digest,
        cvae=cvae,
        audionet=audionet,
        keynet=keynet,
        split=data.split,
    )
    closure = closure_of(data, region)
    if closure is not None:
        model.contact = calibrate_contact(model, data, closure)
    return model


def data_as_heard_by(model: RegionModel, root: str | Path, rig: Character, val_share: float) -> RegionData:
    """The region's shots as a trained ``model`` hears them: its feature settings, filterbank, mel
    normalisation and split (shots delivered since its training are left out of training's side)."""
    return load_region(
        ProjectPaths.at(root),
        rig,
        model.region,
        model.features,
        val_share,
        feature_cache(root),
        mel_stats=model.mel_stats,
        split=model.split,
        filters=model.mel_filters,
    )


def _waveform_of(shot: ShotData, fps: float) -> tuple[np.ndarray, np.ndarray] | None:
    """(seconds from frame 0, samples) of a shot's audio over its frames; None when it has no
    audio file or the file is gone (a plot is no reason to fail an evaluation)."""
    if shot.audio_path is None:
        return None
    try:
        audio = load_audio(shot.audio_path, sample_rate=None)
    except AudioError:
        return None
    seconds = np.arange(len(audio.samples)) / audio.sample_rate - shot.offset_s
    inside = (seconds >= 0) & (seconds <= shot.n_frames / fps)
    return seconds[inside], audio.samples[inside]


def write_plots(model: RegionModel, results: list[ShotResult], histories: list[History], folder: Path) -> list[Path]:
    """The evaluation's PNGs: curves and key timing on the held-out shot with most keys, where the
    error lies (per controller and per held-out shot), the longest held-out line with its audio and
    pauses, and the losses.

    Without ``histories`` (a re-evaluation) the losses plot of the training is left as it is.
    """
    folder.mkdir(parents=True, exist_ok=True)
    result = max(results, key=lambda r: (int(r.shot.is_key.sum()), r.shot.name))
    shot, prediction = result.shot, result.prediction
    title = f"{model.character} {model.region}: held-out shot {shot.name}"
    curves, timing, errors, long_line, losses = (
        folder / "curves.png",
        folder / "key-timing.png",
        folder / "errors.png",
        folder / "long-line.png",
        folder / "losses.png",
    )
    plot_shot_curves(
        model.controllers,
        shot.values,
        shot.is_key,
        prediction.dense,
        result.delivered,
        prediction.key_frames,
        shot.start_frame,
        curves,
        title,
    )
    plot_key_timing(
        model.controllers,
        prediction.key_probability,
        shot.is_key,
        prediction.key_frames,
        model.thresholds,
        shot.start_frame,
        timing,
        title,
    )
    plot_errors(
        error_breakdown(model.controllers, results),
        errors,
        f"{model.character} {model.region}: error on the {len(results)} held-out shots",
    )
    longest = max(results, key=lambda r: (r.shot.n_frames, r.shot.name))
    line, seconds = longest.shot, longest.shot.n_frames / model.fps
    plot_long_line(
        controllers=model.controllers,
        animator=line.values,
        animator_keys=line.is_key,
        dense=longest.prediction.dense,
        delivered=longest.delivered,
        pauses=pause_spans(line.phones, seconds),
        fps=model.fps,
        waveform=_waveform_of(line, model.fps),
        path=long_line,
        title=f"{model.character} {model.region}: longest held-out line {line.name} ({seconds:.1f} s)",
    )
    plots = [curves, timing, errors, long_line]
    if not histories:
        return plots
    plot_losses({h.net: h.epochs for h in histories}, losses)
    return [*plots, losses]


def reevaluate(root: Path, rig: Character, region: str, settings: Settings) -> dict:
    """Score a region's saved bundle on today's held-out shots: metrics file, plots, and its MLflow run.

    The baselines are measured on the shots the bundle trained on, not on shots delivered since.

    FileNotFoundError when the region has no bundle, TrainingBusy while another process trains or
    scores it; the training time is kept from the last metrics file.
    """
    paths = RunPaths(root, rig.character, region)
    with training_lock(paths):  # the bundle is not rewritten while it is scored
        if not (paths.bundle / "bundle.json").is_file():
            raise FileNotFoundError(
                f"{paths.bundle}: no trained model; run `a2r train {rig.character} --region {region}`"
            )
        model = RegionModel.load(paths.bundle)
        data = data_as_heard_by(model, root, rig, settings.train.val_share)
        trained = (
            json.loads(paths.metrics.read_text(encoding="utf-8")).get("train_seconds")
            if paths.metrics.is_file()
            else None
        )
        metrics, results = evaluate(model, data, rig.regions[region], settings.reduce_tolerance, trained)
        write_metrics(paths.metrics, metrics)
        write_plots(model, results, [], paths.plots)
        run_file = paths.bundle / "run.json"
        if run_file.is_file():
            log_metrics(root, json.loads(run_file.read_text(encoding="utf-8"))["run_id"], metrics)
    return metrics
