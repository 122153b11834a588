"""Benchmark of ``a2r retrain``: all regions of one character trained side by side against one after another.

Builds the demo show's project (``small`` by default) in a temporary folder, ingests it, then
retrains every region of the character twice through the real retrain flow with ``--force``:
once on a task runner of one worker (the regions one after another) and once on the flow's own
runner (all regions at once), each from nothing (checkpoints and cached spectrograms removed
first, else the second run would resume the first's), and reports both wall times and their
ratio on this machine. The
Dask runner's overhead is not measured yet: the flow has no Dask runner. Prints JSON.

Run: ``python bench/retrain.py [--character mira] [--size small] [--seed 0]``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

from robust import build_project


def timed_retrain(root: Path, character: str, regions: list[str], workers: int) -> tuple[float, list[str]]:
    """Seconds of a forced retrain of every region on a thread pool of ``workers``, from nothing (no checkpoint
    to resume from, no cached spectrogram), and each region's outcome."""
    from prefect.task_runners import ThreadPoolTaskRunner

    from a2r.layout import ProjectPaths, RunPaths
    from a2r.training import share_cores
    from flows.retrain import retrain

    shutil.rmtree(ProjectPaths.at(root).features, ignore_errors=True)
    for region in regions:
        shutil.rmtree(RunPaths(root, character, region).checkpoints, ignore_errors=True)

    share_cores(2 * workers)
    flow = retrain.with_options(task_runner=ThreadPoolTaskRunner(max_workers=workers))
    started = time.perf_counter()
    results = flow(str(root), [character], force=True)
    return time.perf_counter() - started, [f"{r.staleness.region} {r.outcome}" for r in results]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--character", default="mira")
    parser.add_argument("--size", default="small", help="the demo show's size")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="a2r-bench-retrain-") as scratch:
        root = Path(scratch)
        os.environ.setdefault("MLFLOW_TRACKING_URI", f"sqlite:///{(root / 'mlflow.db').as_posix()}")
        build_project(root, args.character, args.size, args.seed, train=False)
        from a2r.env import use_embedded_defaults
        from a2r.rig import load_registry

        use_embedded_defaults(root)
        regions = list(load_registry(root / "registry")[args.character].regions)
        sequential, first = timed_retrain(root, args.character, regions, 1)
        parallel, second = timed_retrain(root, args.character, regions, len(regions))
    print(
        json.dumps(
            {
                "character": args.character,
                "size": args.size,
                "regions": regions,
                "cores": os.cpu_count(),
                "one_after_another_s": round(sequential, 1),
                "side_by_side_s": round(parallel, 1),
                "speedup": round(sequential / parallel, 2),
                "outcomes": {"one_after_another": first, "side_by_side": second},
                "dask_overhead": None,
            },
            indent=1,
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
