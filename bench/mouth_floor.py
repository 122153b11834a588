"""How close any model could come to the demo animator on held-out lines. Prints JSON.

The demo show's animator (``a2r.demo``) keys each line from its timed phones. This measures, on
the held-out pick-up lines of one character x region of a generated show, in the metrics' unit
(share of each controller's range, RMSE over frames and controllers):

- ``baseline_mean_rmse`` and issue 5's target for ``value_rmse`` (0.4 of it), with the mean pose
  of the training lines, the validation split left out, as the evaluation takes it;
- ``animator_take_rmse``: how much the animator's own choices vary between takes of one line (the
  same phones, other random draws): the error of a model that knew each line's phones exactly;
- ``timing_jitter_rmse``: how far the animator's curves move when each phone boundary is off by
  a few milliseconds (normal, standard deviation in ms), the same draws otherwise. Keys land on
  whole frames (42 ms at 24 fps) and compete for them, so a small shift moves keys a frame or
  changes which phone gets one: a model that hears phone boundaries only this precisely pays
  about this much.

Run: ``python bench/mouth_floor.py [--character mira] [--region mouth] [--shots DIR]``; without
``--shots`` it generates the ``small`` show (seed 0) into a temporary folder first.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from a2r.curves import Clip
from a2r.dataset import read_phones
from a2r.demo.animator import animate
from a2r.demo.show import generate_show
from a2r.evaluation import rmse
from a2r.experiment import Settings
from a2r.extract import controller_frames, face_controllers, frame_range
from a2r.formats import read_curves
from a2r.ingest import unkeyed_controllers
from a2r.rig import Character, load_registry
from a2r.shots import ShotSpec, load_shot_spec
from a2r.split import Split
from a2r.tables import ShotRows

HERE = Path(__file__).resolve().parent
TARGET_SHARE = 0.4  # issue 5: value_rmse at most 0.4 x baseline_mean_rmse on the mouth
TAKES = 8
JITTER_MS = (5, 10, 20, 40)


@dataclass(frozen=True)
class Line:
    """One delivered line: what the animator keyed it from, and its curves over its frames."""

    name: str
    spec: ShotSpec
    phones: list[tuple[float, float, str]]
    start: int
    n_frames: int
    values: np.ndarray  # (T, every face controller) in rig units
    stats: pd.DataFrame  # per controller, as ingest keeps them to drop unkeyed controllers


def face_rows(clip: Clip, character: Character, start: int, end: int) -> pd.DataFrame:
    """The long table's rows of a line, as ingest evaluates them (frame-major, every face controller)."""
    return controller_frames(clip, character, "line", start, end)


def face_values(rows: pd.DataFrame, n_frames: int) -> np.ndarray:
    """(T, every face controller) values of a line's rows."""
    return rows["value"].to_numpy().reshape(n_frames, -1)


def read_line(folder: Path, character: Character) -> Line:
    """A delivered line as a generated show wrote it (shot.yaml, curves, phones.json)."""
    spec = load_shot_spec(folder / "shot.yaml")
    [curves] = [p for p in folder.iterdir() if p.name.startswith("curves.")]
    clip = read_curves(curves)
    start, end = frame_range(clip, spec)
    rows = face_rows(clip, character, start, end)
    return Line(folder.name, spec, read_phones(folder / "phones.json"), start, end - start + 1, face_values(rows, end - start + 1), ShotRows.of(rows).stats)


def take(line: Line, character: Character, phones: list[tuple[float, float, str]], rng: np.random.Generator) -> np.ndarray:
    """The animator's curves of ``line`` keyed anew from ``phones``."""
    clip = animate(phones, line.spec.emotion_weights(character.emotions), character, character.fps, line.start, line.n_frames, rng)
    return face_values(face_rows(clip, character, line.start, line.start + line.n_frames - 1), line.n_frames)


def jittered(phones: list[tuple[float, float, str]], sd_s: float, rng: np.random.Generator) -> list[tuple[float, float, str]]:
    """The phones with every inner boundary moved by normal noise (order kept; the ends stay)."""
    bounds = np.array([phones[0][0], *(end for _, end, _ in phones)])
    bounds[1:-1] += rng.normal(0.0, sd_s, len(bounds) - 2)
    bounds = np.minimum(np.maximum.accumulate(bounds), bounds[-1])
    return [(float(bounds[i]), float(bounds[i + 1]), phone) for i, (_, _, phone) in enumerate(phones)]


def measure(shots: Path, character: Character, region: str) -> dict:
    """The figures of the module docstring for ``character`` x ``region`` of the show under ``shots``."""
    lines = [read_line(folder, character) for folder in sorted((shots / character.character).iterdir())]
    names = face_controllers(character)
    wanted = set(character.region_controllers(region))
    dropped = unkeyed_controllers([line.stats for line in lines])  # as ingest drops them from the tables
    columns = [i for i, name in enumerate(names) if name in wanted and name not in dropped]
    ranges = np.array([(character.controller(names[i]).min, character.controller(names[i]).max) for i in columns])

    def normalised(values: np.ndarray) -> np.ndarray:
        return (values[:, columns] - ranges[:, 0]) / (ranges[:, 1] - ranges[:, 0])

    held_out = [line for line in lines if line.spec.holdout]
    # The evaluation's mean pose: over the training lines of the split a training run makes.
    split = Split.by_hash([line.name for line in lines if not line.spec.holdout], Settings.from_params(HERE.parent).train.val_share)
    mean_pose = np.concatenate([normalised(line.values) for line in lines if line.name in split.train]).mean(0)
    baseline = rmse([normalised(line.values) - mean_pose for line in held_out])

    take_pairs, jitter = [], {ms: [] for ms in JITTER_MS}
    for index, line in enumerate(held_out):
        takes = [normalised(take(line, character, line.phones, np.random.default_rng([index, t]))) for t in range(TAKES)]
        take_pairs += [a - b for a, b in itertools.combinations(takes, 2)]
        for ms in JITTER_MS:
            for t in range(TAKES):  # the same animator draws as takes[t], only the timing moved
                phones = jittered(line.phones, ms / 1000.0, np.random.default_rng([index, t, ms]))
                jitter[ms].append(normalised(take(line, character, phones, np.random.default_rng([index, t]))) - takes[t])
    return {
        "held_out_lines": len(held_out),
        "held_out_frames": sum(line.n_frames for line in held_out),
        "controllers": [names[i] for i in columns],
        "baseline_mean_rmse": baseline,
        "target_value_rmse": TARGET_SHARE * baseline,
        # A pair of takes differs by two draws' worth of variation; one take against the ideal by one.
        "animator_take_rmse": rmse(take_pairs) / np.sqrt(2.0),
        "timing_jitter_rmse": {f"{ms}ms": rmse(diffs) for ms, diffs in jitter.items()},
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--character", default="mira")
    parser.add_argument("--region", default="mouth")
    parser.add_argument("--shots", type=Path, default=None, help="a generated show's delivery folder (default: generate the small show)")
    args = parser.parse_args()
    registry = load_registry(HERE.parent / "registry")
    with tempfile.TemporaryDirectory(prefix="a2r-bench-floor-") as scratch:
        shots = args.shots
        if shots is None:
            shots = Path(scratch) / "shots"
            generate_show(shots, registry, "small", 0)
        report = {"benchmark": "mouth_floor", "character": args.character, "region": args.region, **measure(shots, registry[args.character], args.region)}
    json.dump(report, sys.stdout, indent=1)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
