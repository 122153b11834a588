"""Benchmark of how the nets hold up when a line is recorded otherwise, or spoken by another voice. Prints JSON.

On a trained project (``--root``; by default it builds one in a temporary folder as ``make demo``
does: the ``small`` show, ingest, ``a2r train``), each held-out pick-up of the character is heard
again through fixed recording chains (quieter and louder, white noise and mains hum at two levels,
a room's reverb, a telephone band, a round trip through 8 kHz), and spoken by espeak voices that
the character never trained on, animated by the same demo animator for ground truth. For each
condition it reports each region's held-out ``value_rmse`` (the dense decoder output against the
animator, range-normalised) and its ratio to the clean figure, beside the goal, and for the clean
lines the speech/pause motion ratio of the model and of the animator.

Run: ``python bench/robust.py [--root PROJECT] [--character mira] [--size small] [--seed 0] [--region R]``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent

# name -> (recording chain keywords, goal as a ratio to clean)
CONDITIONS: dict[str, tuple[dict, float]] = {
    "gain_-20dB": ({"gain_db": -20.0}, 1.10),
    "gain_+6dB": ({"gain_db": 6.0}, 1.10),
    "white_-60dBFS": ({"hiss_dbfs": -60.0}, 1.10),
    "white_-45dBFS": ({"hiss_dbfs": -45.0}, 1.20),
    "hum_-60dBFS": ({"hum_dbfs": -60.0, "mains_hz": 50.0}, 1.10),
    "hum_-45dBFS": ({"hum_dbfs": -45.0, "mains_hz": 50.0}, 1.20),
    "reverb_rt60_0.4s": ({"rt60_s": 0.4, "direct_to_reverb_db": 3.0}, 1.25),
    "band_300-3400Hz": ({"band_hz": (300.0, 3400.0)}, 1.25),
    "resampled_8kHz": ({"rate": 8000}, 1.25),
}
UNSEEN_GOAL = 1.2  # every unseen voice, mouth and tongue
REGIONS_WITH_VOICE_GOAL = ("mouth", "tongue")


def build_project(root: Path, character: str, size: str, seed: int, train: bool = True) -> None:
    """The demo's project in ``root``: show, ingest, and (``train``) every region trained and registered."""
    shutil.copytree(REPO / "registry", root / "registry")
    shutil.copy(REPO / "params.yaml", root / "params.yaml")
    a2r = [sys.executable, "-m", "a2r"]
    env = dict(os.environ)
    steps = [["demo-show", "--out", "data/shots", "--size", size, "--seed", str(seed)], ["ingest"]]
    for step in steps + ([["train", character]] if train else []):
        subprocess.run([*a2r, *step], cwd=root, env=env, check=True, stdout=subprocess.DEVNULL)


def heard_through(audio, chain_keywords: dict):
    """Decoded audio as the named chain delivers it (at the audio's own rate: a rate change goes and comes back)."""
    from a2r.audio_io import resample
    from a2r.augment import Chain

    samples, rate = Chain(**chain_keywords).apply(audio.samples, audio.sample_rate)
    if rate != audio.sample_rate:
        samples, rate = resample(samples, rate, audio.sample_rate), audio.sample_rate
    return replace(audio, samples=samples, sample_rate=rate)


def dense_errors(model, shots, audio_of) -> list[np.ndarray]:
    """(T, K) dense prediction minus the animator, per held-out shot, for the audio ``audio_of(shot)`` gives."""
    from a2r.audio import shot_features

    errors = []
    for shot in shots:
        windows = shot_features(
            audio_of(shot),
            model.fps,
            model.features,
            filters=model.mel_filters,
            n_frames=shot.n_frames,
            offset_s=shot.offset_s,
            stats=model.mel_stats,
        )
        errors.append(model.predict(windows, shot.emotion).dense - shot.values)
    return errors


def unseen_voice_shots(data, rig, size: str, seed: int, voice: str | None):
    """The held-out pick-ups spoken by ``voice`` (None: the character's own), animated by the demo
    animator: (ShotData-like records with the rendered audio, their Audio) pairs."""
    from a2r.audio_io import Audio, AudioInfo
    from a2r.demo.show import CAST, render_line, show_lines

    index = [m.character for m in CAST].index(rig.character)
    member = CAST[index]
    lines = {line.shot_id: line for line in show_lines(size, seed, index)}
    out = []
    for shot in data.test:
        rendered = render_line(lines[shot.name], member, rig, seed, voice=voice)
        first, last = rendered.clip.frame_range
        n = round(last - first) + 1
        frames = np.arange(n) + member.start_frame
        values = np.stack([rendered.clip.curves[c].sample(frames) for c in data.controllers], axis=1)
        values = (values - data.ranges[:, 0]) / (data.ranges[:, 1] - data.ranges[:, 0])
        info = AudioInfo(Path(f"<{voice}>"), rendered.sample_rate, 1, len(rendered.samples), rendered.duration_s, "")
        audio = Audio(rendered.samples, rendered.sample_rate, info)
        phones = list(rendered.phones)
        out.append((replace(shot, values=values.astype(np.float32), offset_s=0.0, phones=phones), audio))
    return out


def voice_rmse(model, pairs) -> float:
    """value_rmse of the model on (shot, audio) pairs of rendered lines."""
    from a2r.evaluation import rmse

    audio = {shot.name: decoded for shot, decoded in pairs}
    return rmse(dense_errors(model, [shot for shot, _ in pairs], lambda shot: audio[shot.name]))


def region_report(root: Path, character: str, region: str, size: str, seed: int) -> dict:
    from a2r.audio_io import load_audio
    from a2r.bundle import RegionModel
    from a2r.demo.show import UNSEEN_VOICES
    from a2r.evaluation import pause_frames, rmse, speech_pause_motion_ratio
    from a2r.experiment import data_as_heard_by
    from a2r.layout import RunPaths
    from a2r.rig import load_registry

    rig = load_registry(root / "registry")[character]
    model = RegionModel.load(RunPaths(root, character, region).bundle)
    data = data_as_heard_by(model, root, rig, val_share=0.15)
    decoded = {shot.name: load_audio(shot.audio_path, sample_rate=None) for shot in data.test}
    clean_errors = dense_errors(model, data.test, lambda s: decoded[s.name])
    clean = rmse(clean_errors)
    report: dict = {"clean_value_rmse": clean, "conditions": {}, "unseen_voices": {}}
    for name, (chain, goal) in CONDITIONS.items():
        value = rmse(dense_errors(model, data.test, lambda s, chain=chain: heard_through(decoded[s.name], chain)))
        goal = goal if region == "mouth" else None
        report["conditions"][name] = {"value_rmse": value, "ratio": value / clean, "goal": goal}
    own = unseen_voice_shots(data, rig, size, seed, None)
    own_rmse = voice_rmse(model, own)
    report["own_voice_rendered_value_rmse"] = own_rmse
    for voice in UNSEEN_VOICES:
        value = voice_rmse(model, unseen_voice_shots(data, rig, size, seed, voice))
        goal = UNSEEN_GOAL if region in REGIONS_WITH_VOICE_GOAL else None
        report["unseen_voices"][voice] = {"value_rmse": value, "ratio": value / own_rmse, "goal": goal}
    masks = [pause_frames(s.phones, s.n_frames, model.fps) for s in data.test]
    predicted = [e + s.values for e, s in zip(clean_errors, data.test)]
    report["speech_pause_motion_ratio_dense"] = speech_pause_motion_ratio(predicted, masks)
    report["speech_pause_motion_ratio_animator"] = speech_pause_motion_ratio([s.values for s in data.test], masks)
    return report


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, help="a trained project (default: build one in a temporary folder)")
    parser.add_argument("--character", default="mira")
    parser.add_argument("--size", default="small", help="the demo show's size the project was made with")
    parser.add_argument("--seed", type=int, default=0, help="...and its seed")
    parser.add_argument("--region", action="append", help="only these regions (repeatable; default: all)")
    args = parser.parse_args()
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="a2r-bench-robust-") as scratch:
        root = args.root
        if root is None:
            root = Path(scratch)
            build_project(root, args.character, args.size, args.seed)
        from a2r.env import use_embedded_defaults
        from a2r.rig import load_registry

        use_embedded_defaults(root)
        regions = args.region or list(load_registry(root / "registry")[args.character].regions)
        reports = {r: region_report(root, args.character, r, args.size, args.seed) for r in regions}
    met = all(
        c["ratio"] <= c["goal"]
        for r in reports.values()
        for c in [*r["conditions"].values(), *r["unseen_voices"].values()]
        if c["goal"] is not None
    )
    json.dump(
        {
            "benchmark": "robust",
            "character": args.character,
            "regions": reports,
            "goals_met": met,
            "seconds": time.perf_counter() - started,
        },
        sys.stdout,
        indent=1,
    )
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
