"""Test deliveries written like a wrangler would: real curves files (the project's writers),
real WAV audio, a shot.yaml, for a tiny rig."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import chdir, contextmanager
from pathlib import Path

import numpy as np
import soundfile as sf
import yaml

from a2r.curves import Clip, Curve, Key, Tangent
from a2r.formats import write_curves

TOY_RIG = {
    "character": "toy",
    "fps": 24,
    "emotions": ["neutral", "happy", "sad"],
    "controllers": [
        {"name": "jaw_ctl.open", "min": 0.0, "max": 1.0, "default": 0.0},
        {"name": "lips_ctl.pucker", "min": -1.0, "max": 1.0},
        {"name": "lips_ctl.close", "min": 0.0, "max": 1.0},
        {"name": "tongue_ctl.up", "min": 0.0, "max": 1.0},
        {"name": "brow_ctl.raise", "min": -1.0, "max": 1.0},
        {"name": "lid_ctl.blink", "min": 0.0, "max": 1.0},
        {"name": "ear_ctl.wiggle", "min": -1.0, "max": 1.0},
        {"name": "head_ctl.turn", "min": -45.0, "max": 45.0},
    ],
    "regions": {
        "mouth": {"controllers": ["jaw_ctl.*", "lips_ctl.*"]},
        "tongue": {"controllers": ["tongue_ctl.*"]},
        "upper": {
            "controllers": ["brow_ctl.*", "lid_ctl.*", "ear_ctl.*"],
            "emotion_content": True,
            "smooth_sigma": 1.0,
        },
    },
    "unused": ["head_ctl.*"],
}
REPO = Path(__file__).resolve().parents[1]
# ear_ctl.wiggle is never keyed, lid_ctl.blink is keyed but never moves: both must be dropped.
KEYED = ["jaw_ctl.open", "lips_ctl.pucker", "lips_ctl.close", "tongue_ctl.up", "brow_ctl.raise"]


def write_project(root: Path, rig: dict = TOY_RIG) -> Path:
    """A project folder with a registry holding ``rig``; returns the root."""
    (root / "registry").mkdir(parents=True, exist_ok=True)
    (root / "registry" / f"{rig['character']}.yaml").write_text(yaml.safe_dump(rig, sort_keys=False))
    (root / "data" / "shots" / rig["character"]).mkdir(parents=True, exist_ok=True)
    return root


def toy_clip(n_frames: int, seed: int, fps: float = 24.0, start: int = 1) -> Clip:
    """Sparse keys (every 3-6 frames) with mixed tangents on the keyed controllers."""
    rng = np.random.default_rng(seed)
    curves = {}
    for i, name in enumerate(KEYED):
        frames = [start]
        while frames[-1] < start + n_frames - 1:
            frames.append(min(frames[-1] + int(rng.integers(3, 7)), start + n_frames - 1))
        kinds = [Tangent.AUTO, Tangent.SPLINE, Tangent.FLAT, Tangent.LINEAR]
        keys = tuple(
            Key(float(f), float(rng.uniform(0, 1)), kinds[(i + j) % 4], kinds[(i + j) % 4])
            for j, f in enumerate(frames)
        )
        curves[name] = Curve(keys)
    curves["lid_ctl.blink"] = Curve(
        (
            Key(float(start), 0.0, Tangent.FLAT, Tangent.FLAT),
            Key(float(start + n_frames - 1), 0.0, Tangent.FLAT, Tangent.FLAT),
        )
    )
    return Clip(fps, curves)


def write_audio(
    path: Path, seconds: float, sample_rate: int = 16000, channels: int = 1, amplitude: float = 0.3, seed: int = 0
) -> None:
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * sample_rate)) / sample_rate
    voice = amplitude * np.sin(2 * np.pi * 180 * t) * (
        0.6 + 0.4 * np.sin(2 * np.pi * 3 * t)
    ) + 0.01 * rng.standard_normal(len(t))
    data = np.stack([voice] * channels, axis=1) if channels > 1 else voice
    sf.write(path, data, sample_rate, subtype="PCM_16")


def write_shot(
    root: Path,
    shot_id: str,
    n_frames: int = 48,
    seed: int = 0,
    fmt: str = "anim",
    emotion: object = "happy",
    character: str = "toy",
    fps: float = 24.0,
) -> Path:
    """One delivery folder: curves.<fmt>, audio.wav covering the frames, shot.yaml."""
    folder = root / "data" / "shots" / character / shot_id
    folder.mkdir(parents=True, exist_ok=True)
    write_curves(toy_clip(n_frames, seed, fps), folder / f"curves.{fmt}")
    write_audio(folder / "audio.wav", n_frames / fps + 0.1, seed=seed)
    (folder / "shot.yaml").write_text(yaml.safe_dump({"emotion": emotion}))
    return folder


def settle(folder: Path, seconds_ago: float = 3600.0) -> None:
    """Date every file under ``folder`` back, like deliveries that have sat on disk a while."""
    then = time.time_ns() - int(seconds_ago * 1e9)
    for path in folder.rglob("*"):
        if path.is_file():
            os.utime(path, ns=(then, then))


def edit_keeping_stats(path: Path) -> None:
    """Change one byte of ``path`` in place and put its mtime back: the same size, inode and mtime
    with other bytes, which only hashing sees (near the end: the last audio sample of a WAV)."""
    info = path.stat()
    with open(path, "r+b") as handle:
        handle.seek(-2, os.SEEK_END)
        byte = handle.read(1)[0]
        handle.seek(-2, os.SEEK_END)
        handle.write(bytes([byte ^ 1]))
    os.utime(path, ns=(info.st_atime_ns, info.st_mtime_ns))


def run(*cmd: str, cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    """Run a command; fail the test with its output if it fails."""
    result = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=300, env=env)
    assert result.returncode == 0, f"{' '.join(cmd)}\n{result.stdout}\n{result.stderr}"
    return result


def dvc_project(root: Path) -> Path:
    """A git + DVC project laid out like this repository, with the toy rig and the real code."""
    write_project(root)
    for name in ("dvc.yaml", "params.yaml"):
        shutil.copy(REPO / name, root / name)
    for package in ("a2r", "flows", "dcc/a2r_dcc"):
        shutil.copytree(REPO / package, root / package, ignore=shutil.ignore_patterns("__pycache__"))
    run("git", "init", "-q", cwd=root)
    run(sys.executable, "-m", "dvc", "init", "-q", cwd=root)
    return root


def dvc_status(root: Path) -> dict:
    """DVC's status of what ingest records (the train stages have not run here)."""
    from dvc.repo import Repo

    with chdir(root), Repo(str(root)) as repo:  # DVC resolves targets against the working directory
        return repo.status(targets=["ingest", "data/shots.dvc"])


def extract_or_die(paths, delivery, character, config, doomed: str):
    """``extract_and_store``, except that the process doing it dies on the shot ``doomed``, as one
    whose decoder crashes would (module level, so worker processes can unpickle it)."""
    from a2r.ingest import extract_and_store

    if delivery.shot_id == doomed:
        os.kill(os.getpid(), signal.SIGKILL)
    return extract_and_store(paths, delivery, character, config)


_HOLD_LOCK = "import sys, time; from filelock import FileLock; lock = FileLock(sys.argv[1]); lock.acquire(); print('held', flush=True); time.sleep(600)"


@contextmanager
def lock_held_elsewhere(path: Path) -> Iterator[None]:
    """The file lock ``path`` held by another process for the block, as a concurrent ingest or training holds it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    holder = subprocess.Popen([sys.executable, "-c", _HOLD_LOCK, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        yield
    finally:
        holder.kill()
        holder.wait()
