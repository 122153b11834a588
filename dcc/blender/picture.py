"""The README's picture of the add-on's keys in Blender: a keys file keyed onto a rig in headless Blender
through the add-on, sampled there with ``fcurve.evaluate``, plotted here with matplotlib.

A screenshot of the panel needs Blender's UI, which headless Blender cannot draw; what the panel
makes can be shown instead. Run in the project's venv, with Blender's venv made (``make test``)::

    .venv/bin/python dcc/blender/picture.py KEYS.json [--out docs/blender-keys.png] [--frames 1001-1097]

KEYS.json is what ``a2r animate --format json`` prints (``make demo`` leaves ``.a2r/demo/mix.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import matplotlib
from a2r_dcc import parse_frames

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
BLENDER_PYTHON = REPO / ".venv-blender" / "bin" / "python"
CONTROLLERS = ("jaw_ctl.open", "lips_ctl.press", "mouth_corner_L_ctl.smile", "brow_inner_L_ctl.raise")
COLOURS = ("#e8704d", "#6cc24a", "#4f9bff", "#e0c341")  # Blender's graph editor: dark, one hue per curve


def sample_in_blender(keys: Path, controllers: list[str], frames: tuple[float, float], work: Path) -> dict:
    """Key the controllers (pose-bone properties of a rig) with ``keys`` through the add-on, dump their F-curves."""
    built = subprocess.run([sys.executable, HERE / "build.py", "--out", work], capture_output=True, text=True)
    if built.returncode:
        raise SystemExit(built.stderr)
    bones: dict[str, dict] = {}
    for name in controllers:
        node, attr = name.split(".", 1)
        bones.setdefault(node, {})[attr] = None
    steps = [
        {"do": "install", "zip": built.stdout.strip(), "executable": "", "project": ""},
        {"do": "rig", "bones": bones, "shape_keys": [], "objects": {}},
        {"do": "apply", "keys": str(keys)},
        {"do": "dump", "controllers": controllers, "frames": list(frames), "step": 0.25},
    ]
    (work / "steps.json").write_text(json.dumps(steps))
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(work / "blender-user"))
    done = subprocess.run(
        [BLENDER_PYTHON, HERE / "driver.py", work / "steps.json", work / "out.json"], env=env, capture_output=True
    )
    if done.returncode:
        raise SystemExit(done.stdout.decode()[-2000:] + done.stderr.decode()[-2000:])
    return json.loads((work / "out.json").read_text())[-1]


def plot(dump: dict, out: Path) -> None:
    """The evaluated curves with their keys and handles, as Blender's graph editor draws them."""
    fig, ax = plt.subplots(figsize=(8, 3.6), dpi=100)
    fig.patch.set_facecolor("#303030")
    ax.set_facecolor("#3d3d3d")
    first, last = dump["frames"][0], dump["frames"][-1]
    for (name, curve), colour in zip(dump["curves"].items(), COLOURS):
        ax.plot(dump["frames"], curve["values"], color=colour, lw=1.6, label=name)
        for point in curve["points"]:
            if first <= point["co"][0] <= last:
                (x, y), left, right = point["co"], point["left"], point["right"]
                ax.plot([left[0], x, right[0]], [left[1], y, right[1]], color="#b0b0b0", lw=0.7)
                ax.plot([left[0], right[0]], [left[1], right[1]], "o", color="#b0b0b0", ms=2.2)
                ax.plot(x, y, "o", color="white", ms=3.2)
    ax.set_xlim(first, last)
    ax.grid(color="#4a4a4a", lw=0.6)
    ax.tick_params(colors="#c8c8c8", labelsize=8)
    for spine in ax.spines.values():
        spine.set_color("#555555")
    ax.set_xlabel("frame", color="#c8c8c8", fontsize=8)
    ax.legend(loc="upper right", fontsize=7, facecolor="#303030", edgecolor="#555555", labelcolor="#e0e0e0")
    ax.set_title(
        f"a2r animate's keys in Blender {dump['blender']}: FREE Bezier handles, sampled with fcurve.evaluate",
        color="#e0e0e0",
        fontsize=9,
    )
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, facecolor=fig.get_facecolor())
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments, sample in Blender, plot."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("keys", type=Path, help="an a2r.keys/1 file (a2r animate --format json)")
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "blender-keys.png")
    parser.add_argument("--frames", default=None, help="FIRST-LAST to show (default: the first 96 frames)")
    parser.add_argument("--controller", action="append", help=f"a curve to show (default: {', '.join(CONTROLLERS)})")
    args = parser.parse_args(argv)
    if not BLENDER_PYTHON.exists():
        raise SystemExit(f"no Blender venv at {BLENDER_PYTHON}: run `make blender-setup`")
    document = json.loads(args.keys.read_text())
    controllers = [c for c in args.controller or CONTROLLERS if c in document["controllers"]]
    start = min(k["frame"] for c in controllers for k in document["controllers"][c]["keys"])
    first, last = parse_frames(args.frames) if args.frames else (start, start + 96)
    with tempfile.TemporaryDirectory(prefix="a2r-picture-") as work:
        plot(sample_in_blender(args.keys.resolve(), controllers, (first, last), Path(work)), args.out)
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
