"""Benchmark of the demo-show generator at the paper's size. Prints JSON.

Generates the ``paper`` show (about 9,800 frames per character in six emotion sequences, as in
the Audio2Rig paper, for both characters) into a temporary folder and reports the wall time
(goal: under 2 minutes on a 2-core machine), the shots and frames made, the seconds of audio (all
and held out), the spread of line lengths, the delivery rates and the animation statistics.

Run: ``python bench/demo_show.py [--size paper] [--seed 0]``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np
import soundfile as sf

from a2r.demo.show import generate_show
from a2r.rig import load_registry

HERE = Path(__file__).resolve().parent


def audio_figures(deliveries: Path) -> dict:
    """Seconds of audio of one character's deliveries, the spread of its line lengths and its delivery rates."""
    infos = {shot.name: sf.info(shot / "audio.wav") for shot in sorted(deliveries.iterdir())}
    lengths = np.array([info.duration for info in infos.values()])
    held_out = sum(info.duration for name, info in infos.items() if name.startswith("pickup_"))
    rates = Counter(info.samplerate for info in infos.values())
    return {
        "audio_seconds": float(lengths.sum()),
        "held_out_audio_seconds": float(held_out),
        "line_seconds": {
            "min": float(lengths.min()),
            "median": float(np.median(lengths)),
            "max": float(lengths.max()),
            "share_3_to_9": float(np.mean((lengths >= 3) & (lengths <= 9))),
            "over_10": int(np.sum(lengths > 10)),
        },
        "delivery_rates": {str(rate): count for rate, count in sorted(rates.items())},
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="paper")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    registry = load_registry(HERE.parent / "registry")
    out = Path(tempfile.mkdtemp(prefix="a2r-bench-show-"))
    try:
        started = time.perf_counter()
        shows = generate_show(out / "shots", registry, args.size, args.seed, pictures=out / "pictures")
        seconds = time.perf_counter() - started
        report = {
            "benchmark": "demo_show",
            "size": args.size,
            "seconds": seconds,
            "goal_seconds": 120,
            "characters": {
                s.character: {
                    "shots": s.shots,
                    "held_out": s.holdout,
                    "frames": s.frames,
                    **audio_figures(out / "shots" / s.character),
                    "stats": s.stats,
                }
                for s in shows
            },
            "bytes_delivered": sum(p.stat().st_size for p in (out / "shots").rglob("*") if p.is_file()),
        }
    finally:
        shutil.rmtree(out, ignore_errors=True)
    json.dump(report, sys.stdout, indent=1)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
