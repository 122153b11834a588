"""The Blender add-on in real Blender: the extension zip installed into a throwaway user folder, a rig keyed
from a line animated by a trained test model, retakes, and a delivery that the real ingest accepts.

Blender runs as the ``bpy`` module in its own venv (``.venv-blender``, made by ``make test``: bpy
pins numpy < 2), driven by dcc/blender/driver.py through JSON files; the checks run here, against
the engine's own curves (``a2r.curves``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import soundfile as sf
import yaml

from a2r.formats import read_curves
from a2r.layout import ProjectPaths
from tests.deliveries import REPO

pytestmark = pytest.mark.integration

BLENDER_PYTHON = REPO / ".venv-blender" / "bin" / "python"
DRIVER = REPO / "dcc" / "blender" / "driver.py"
BUILD = REPO / "dcc" / "blender" / "build.py"
A2R = Path(sys.executable).with_name("a2r")
START = 1001
MISSING = "nose_R_ctl.sneer"  # a controller the test rig lacks: reported, the others keyed
SHAPE_KEY = "lips_ctl.press"  # on the face mesh's shape keys
OBJECT_NODE = "tongue_ctl"  # custom properties of an empty; the rest are pose-bone properties
SHOT = "bl_pickup"

needs_blender = pytest.mark.skipif(
    not BLENDER_PYTHON.exists(), reason=f"no Blender venv at {BLENDER_PYTHON.relative_to(REPO)}: `make test` makes it"
)


def test_the_build_is_deterministic_and_the_wheel_records_its_files(tmp_path):
    import base64
    import hashlib

    zips = []
    for name in ("a", "b"):
        out = subprocess.run([sys.executable, BUILD, "--out", tmp_path / name], capture_output=True, text=True)
        assert out.returncode == 0, out.stderr
        zips.append(Path(out.stdout.strip()))
    assert zips[0].read_bytes() == zips[1].read_bytes()
    with zipfile.ZipFile(zips[0]) as extension:
        names = extension.namelist()
        manifest = extension.read("blender_manifest.toml").decode()
        wheel_name = next(n for n in names if n.startswith("wheels/"))
        wheel_path = tmp_path / "core.whl"
        wheel_path.write_bytes(extension.read(wheel_name))
    assert "__init__.py" in names and f'"./{wheel_name}"' in manifest
    with zipfile.ZipFile(wheel_path) as wheel:
        record = wheel.read(next(n for n in wheel.namelist() if n.endswith("/RECORD"))).decode().splitlines()
        for line in record:
            name, digest, size = line.rsplit(",", 2)
            if digest:
                data = wheel.read(name)
                expected = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
                assert digest == f"sha256={expected}" and int(size) == len(data), name
        assert {n for n in wheel.namelist() if n.startswith("a2r_dcc/")} == {
            f"a2r_dcc/{p.name}" for p in (REPO / "dcc" / "a2r_dcc").glob("*.py")
        }


# --- in Blender ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def mira():
    from a2r.rig import load_character

    return load_character(REPO / "registry" / "mira.yaml")


def rig_step(mira, namespace: str = "") -> dict:
    """Mira's rig for the driver: pose bones, one shape key, one empty's properties, one controller left out;
    every node in ``namespace`` (``mira:``) when given."""
    bones, objects = {}, {}
    for controller in mira.controllers:
        node, attr = controller.name.split(".")
        if controller.name not in (MISSING, SHAPE_KEY):
            limits = [controller.min, controller.max]
            (objects if node == OBJECT_NODE else bones).setdefault(namespace + node, {})[attr] = limits
    return {"do": "rig", "bones": bones, "objects": objects, "shape_keys": [namespace + SHAPE_KEY]}


def blender(steps: list[dict], work: Path, uri: str) -> list[dict]:
    """Run the steps in Blender's Python with a throwaway user folder; one result per step."""
    work.mkdir(parents=True, exist_ok=True)
    (work / "steps.json").write_text(json.dumps(steps))
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(work / "blender-user"), MLFLOW_TRACKING_URI=uri)
    done = subprocess.run(
        [BLENDER_PYTHON, DRIVER, work / "steps.json", work / "out.json"],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return json.loads((work / "out.json").read_text())


@pytest.fixture(scope="module")
def line(animatable_project) -> Path:
    """The longest held-out pick-up line of the test show, by ingest's table of its shots."""
    root, _ = animatable_project
    shots = pd.read_parquet(ProjectPaths.at(root).shots_table("mira"))
    longest = shots[shots.holdout].sort_values("audio_seconds").iloc[-1]
    return root / "data" / "shots" / "mira" / longest.audio_path


@pytest.fixture(scope="module")
def dump_step(mira, line) -> dict:
    """Dump every controller's F-curve, evaluated every quarter frame from before the line to after it."""
    frames = [START - 4, START + round(mira.fps * sf.info(line).duration) + 4]
    return {"do": "dump", "controllers": [c.name for c in mira.controllers], "frames": frames, "step": 0.25}


@pytest.fixture(scope="module")
def extension(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("extension")
    done = subprocess.run([sys.executable, BUILD, "--out", out], capture_output=True, text=True, check=True)
    return Path(done.stdout.strip())


@pytest.fixture(scope="module")
def keyed(animatable_project, mira, line, extension, dump_step, tmp_path_factory) -> dict:
    """A rig keyed by the Animate button (happy), saved and reopened, dumped; then delivered as a shot."""
    root, uri = animatable_project
    work = tmp_path_factory.mktemp("blender-keyed")
    shots = work / "delivery" / "data" / "shots"
    install = {"do": "install", "zip": str(extension), "executable": str(A2R), "project": str(root)}
    steps = [
        install,
        rig_step(mira),
        {"do": "press", "operator": "refresh_characters"},
        {"do": "settings", "values": {"character": "mira", "audio": str(line), "start_frame": START, "emotion_1": 1.0}},
        {"do": "press", "operator": "animate"},
        {"do": "save", "path": str(work / "keyed.blend")},
        dump_step,
        {"do": "settings", "values": {"shot_name": SHOT, "shots_folder": str(shots)}},
        {"do": "press", "operator": "deliver"},
        {"do": "draw"},
    ]
    results = blender(steps, work, uri)
    command = [A2R, "animate", line, "--character", "mira", "--start-frame", str(START), "--emotion", "happy=1"]
    done = subprocess.run(
        [*command, "--root", root, "--out", work / "reference.json"],
        capture_output=True,
        text=True,
        env=dict(os.environ, MLFLOW_TRACKING_URI=uri),
    )
    assert done.returncode == 0, done.stderr[-3000:]
    clip = read_curves(work / "reference.json")  # what the operator got: a2r animate is deterministic
    return {"results": results, "clip": clip, "work": work, "shots": shots, "install": install}


def handle_spans(times: np.ndarray) -> list[tuple[float, float]]:
    """Each key's (before, after) span: an end key takes its one neighbour's."""
    gaps = np.diff(times)
    return [(gaps[i - 1] if i else gaps[0], gaps[i] if i < len(gaps) else gaps[-1]) for i in range(len(times))]


@needs_blender
def test_blenders_own_extension_validator_passes_the_zip(extension):
    find = "import bpy, os; print(os.path.join(bpy.utils.system_resource('SCRIPTS'), 'addons_core', 'bl_pkg', 'cli'))"
    cli = subprocess.run([BLENDER_PYTHON, "-c", find], capture_output=True, text=True, check=True).stdout.split()[-1]
    done = subprocess.run(
        [BLENDER_PYTHON, Path(cli) / "blender_ext.py", "validate", extension], capture_output=True, text=True
    )
    assert done.returncode == 0 and "Success" in done.stdout, done.stdout + done.stderr


@needs_blender
def test_the_operator_keys_the_rig_as_a2r_animate_does_through_a_saved_blend(keyed, mira, line):
    results, clip = keyed["results"], keyed["clip"]
    dump = results[6]
    assert results[0] == {"enabled": True}
    assert results[3]["emotions"] == list(mira.emotions)
    animated = results[4]
    assert animated["result"] == ["FINISHED"], animated
    assert animated["status"].startswith(f"keyed {len(clip.curves) - 1} controllers"), animated
    assert animated["status"].endswith(f"not in the scene: {MISSING}") and dump["missing"] == [MISSING]
    assert dump["undo"]
    assert [(Path(s["file"]).name, s["frame_start"]) for s in dump["sounds"]] == [(line.name, START)]
    assert set(dump["curves"]) == set(clip.curves) - {MISSING}
    assert dump["curves"][SHAPE_KEY]["data_path"] == f'key_blocks["{SHAPE_KEY}"].value'
    assert dump["curves"]["tongue_ctl.tip_up"]["owner"] == OBJECT_NODE
    assert dump["curves"]["jaw_ctl.open"]["data_path"] == 'pose.bones["jaw_ctl"]["open"]'
    frames = np.array(dump["frames"])
    for name, curve in dump["curves"].items():
        expected = clip.curves[name]
        in_slopes, out_slopes = expected.slopes()
        assert len(curve["points"]) == expected.n_keys, name
        for i, (point, (before, after)) in enumerate(zip(curve["points"], handle_spans(expected.times))):
            (x, y), (lx, ly), (rx, ry) = point["co"], point["left"], point["right"]
            assert (x, point["types"], point["interpolation"]) == (expected.times[i], ["FREE", "FREE"], "BEZIER")
            assert y == pytest.approx(expected.values[i], abs=1e-7), name
            # handles a third of the span away (32-bit floats: 6e-5 frames near frame 1000), along the slopes
            assert (x - lx, rx - x) == (pytest.approx(before / 3, abs=1e-4), pytest.approx(after / 3, abs=1e-4))
            assert (y - ly) / (x - lx) == pytest.approx(in_slopes[i], rel=2e-4, abs=1e-6), (name, x)
            assert (ry - y) / (rx - x) == pytest.approx(out_slopes[i], rel=2e-4, abs=1e-6), (name, x)
        error = np.abs(np.array(curve["values"]) - expected.sample(frames)).max()
        controller = mira.controller(name)
        assert error < 1e-4 * (controller.max - controller.min), (name, error)


def slopes(point: dict) -> tuple[float, float]:
    """A keyframe's (in, out) slopes from its handles."""
    (x, y), (lx, ly), (rx, ry) = point["co"], point["left"], point["right"]
    return (y - ly) / (x - lx), (ry - y) / (rx - x)


@needs_blender
def test_the_panel_draws_the_characters_emotions_regions_and_buttons(keyed, mira):
    panels = keyed["results"][9]
    animate, deliver = panels["A2R_PT_animate"], panels["A2R_PT_deliver"]
    assert animate["category"] == deliver["category"] == "Audio2Rig"
    drawn = animate["drawn"] + deliver["drawn"]
    assert all(known for *_, known in drawn), [row for row in drawn if not row[3]]
    props = [name for kind, name, _, _ in drawn if kind == "prop"]
    for name in ("character", "audio", "rig", "face", "emotion_keys", "smooth", "rate", "start_frame", "name_map"):
        assert name in props, name
    sliders = [
        text for kind, name, text, _ in drawn if kind == "prop" and name.startswith("emotion_") and text != "Keys"
    ]
    assert sliders == list(mira.emotions)  # six sliders labelled by the character's emotions
    assert [text for kind, name, text, _ in drawn if name == "use"] == list(mira.regions)
    assert {name for kind, name, *_ in drawn if kind == "operator"} == {
        "a2r.refresh_characters",
        "a2r.animate",
        "a2r.deliver",
    }
    assert ["label", keyed["results"][8]["status"], None, True] in drawn  # the last button's one line stays


@needs_blender
def test_a_retake_of_the_mouth_and_then_of_a_frame_range_leaves_every_other_key_as_it_was(
    keyed, mira, dump_step, animatable_project
):
    _, uri = animatable_project
    first, last = START + 20, START + 45
    steps = [
        keyed["install"],
        {"do": "open", "path": str(keyed["work"] / "keyed.blend")},
        {"do": "settings", "values": {"emotion_1": 0.0, "emotion_2": 1.0, "regions": ["mouth"]}},
        {"do": "press", "operator": "animate"},
        dump_step,
        {"do": "settings", "values": {"emotion_2": 0.0, "emotion_3": 1.0, "use_frames": True}},
        {"do": "settings", "values": {"frame_first": first, "frame_last": last}},
        {"do": "press", "operator": "animate"},
        dump_step,
    ]
    results = blender(steps, keyed["work"] / "retake", uri)
    before, mouth, ranged = keyed["results"][6]["curves"], results[4]["curves"], results[8]["curves"]
    assert results[3]["result"] == results[7]["result"] == ["FINISHED"], results
    mouth_names = set(mira.region_controllers("mouth")) & set(before)
    others = set(before) - mouth_names
    assert len(mouth_names) >= 8 and len(others) >= 10
    for name in others:  # the upper face and the tongue: bit for bit, keyframes and handles
        assert mouth[name]["points"] == before[name]["points"] == ranged[name]["points"], name
    assert any(mouth[name]["values"] != before[name]["values"] for name in mouth_names)  # sad, not happy
    frames = np.array(results[8]["frames"])
    outside, inside = (frames < first) | (frames > last), (frames > first) & (frames < last)
    for name in mouth_names:
        old, new = mouth[name], ranged[name]
        now = {p["co"][0]: p for p in new["points"]}
        left = [p for p in old["points"] if p["co"][0] < first]
        right = [p for p in old["points"] if p["co"][0] > last]
        for point in left[:-1] + right[1:]:  # every key outside the range, bit for bit
            assert now[point["co"][0]] == point, (name, point)
        for point in left[-1:] + right[:1]:  # the two beside it: in place, the same slopes (a shorter handle inward)
            assert now[point["co"][0]]["co"] == point["co"], (name, point)
            assert slopes(now[point["co"][0]]) == pytest.approx(slopes(point), rel=1e-4, abs=1e-6), (name, point)
        controller = mira.controller(name)
        tolerance = 1e-5 * (controller.max - controller.min)
        old_values, new_values = np.array(old["values"]), np.array(new["values"])
        assert np.abs(new_values[outside] - old_values[outside]).max() < tolerance, name  # the same curve there
        for edge in (first, last):  # a key on each edge, where the old curve was: no jump
            assert edge in now, (name, edge)
            assert now[edge]["co"][1] == pytest.approx(old_values[frames == edge][0], abs=tolerance)
    assert any(np.abs(np.array(ranged[n]["values"]) - mouth[n]["values"])[inside].max() > 1e-3 for n in mouth_names)


@needs_blender
def test_the_delivered_shot_is_what_a_real_ingest_accepts_with_the_curves_blender_has(keyed, mira, prefect_harness):
    from flows.ingest import ingest

    delivered = keyed["results"][8]
    assert delivered["result"] == ["FINISHED"] and SHOT in delivered["status"], delivered
    root = keyed["shots"].parents[1]
    shutil.copytree(REPO / "registry", root / "registry")
    folder = keyed["shots"] / "mira" / SHOT
    assert sorted(p.name for p in folder.iterdir()) == ["audio.wav", "curves.json", "shot.yaml"]
    shot = yaml.safe_load((folder / "shot.yaml").read_text())
    assert shot == {"emotion": {"happy": 1.0}, "fps": 24, "start_frame": START}
    [summary] = ingest(root=str(root), character="mira", record_versions=False)
    assert summary.accepted == [SHOT] and not summary.quarantined, summary
    table = pd.read_parquet(ProjectPaths.at(root).frames_table("mira"))
    clip = keyed["clip"]
    for name, rows in table.groupby("controller"):
        controller = mira.controller(name)
        expected = clip.curves[name].sample(rows.frame.to_numpy(dtype=float))
        assert np.abs(rows.value.to_numpy() - expected).max() < 1e-4 * (controller.max - controller.min), name
    assert set(table.controller) == set(clip.curves) - {MISSING}


def hand_made_keys(path: Path) -> Path:
    """Keys that a2r animate does not make but a keys file may hold: weights, step and linear spans,
    linear infinities, a breakdown."""
    from a2r_dcc import Channel, Key, KeysDocument
    from a2r_dcc.keysdoc import dumps

    weighted = Channel(
        (
            Key(1.0, 0.1, 0.0, 0.05, out_weight=2.0),
            Key(5.0, 0.6, 0.2, 0.1, in_weight=3.5, out_weight=6.0),
            Key(12.0, 0.3, -0.05, -0.02, in_weight=1.5, out_weight=7.5, breakdown=True),
            Key(20.0, 0.9, 0.0, 0.0, in_weight=8.0),
        ),
        weighted=True,
    )
    stepped = Channel(
        (
            Key(1.0, 0.2, 0.0, 0.0, "fixed", "step"),
            Key(6.0, 0.7, 0.1, -0.05, "fixed", "linear"),  # slopes resolved, as in every keys file
            Key(10.0, 0.5, -0.05, 0.0, "linear", "fixed"),
            Key(16.0, 0.8, 0.3, 0.3),
        )
    )
    sloped = Channel(
        (Key(3.0, -0.2, -0.1, 0.05), Key(9.0, 0.4, 0.08, 0.02)), pre_infinity="linear", post_infinity="linear"
    )
    channels = {"jaw_ctl.open": weighted, "lips_ctl.pucker": stepped, "brow_L_ctl.raise": sloped}
    path.write_text(dumps(KeysDocument(fps=24.0, controllers=channels, character="mira")))
    return path


@needs_blender
def test_weights_steps_linear_spans_and_infinities_key_and_read_back_as_the_engine_evaluates_them(
    mira, extension, tmp_path
):
    keys = hand_made_keys(tmp_path / "keys.json")
    names = ["jaw_ctl.open", "lips_ctl.pucker", "brow_L_ctl.raise"]
    nowhere = tmp_path / "no-a2r"
    steps = [
        {"do": "install", "zip": str(extension), "executable": str(nowhere), "project": ""},
        rig_step(mira, namespace="mira:"),  # a rig under a namespace: found with no name map
        {"do": "press", "operator": "animate"},
        {"do": "apply", "keys": str(keys)},
        {"do": "save", "path": str(tmp_path / "keys.blend")},
        {"do": "dump", "controllers": names, "frames": [-3, 24], "step": 0.125},
        {"do": "read", "character": "mira", "controllers": names, "out": str(tmp_path / "back.json")},
    ]
    results = blender(steps, tmp_path, "")
    failed = results[2]
    assert (
        failed["result"][0] == "ERROR"
        and failed["status"] == f"a2r executable {str(nowhere)!r} is not an executable file"
    )
    assert results[3]["summary"] == "keyed 3 controllers (10 keys)"
    dump, original, back = results[5], read_curves(keys), read_curves(tmp_path / "back.json")
    assert dump["curves"]["jaw_ctl.open"]["data_path"] == 'pose.bones["mira:jaw_ctl"]["open"]'
    frames = np.array(dump["frames"])
    stepped = [p["interpolation"] for p in dump["curves"]["lips_ctl.pucker"]["points"]]
    assert (
        stepped[:3] == ["CONSTANT", "LINEAR", "BEZIER"]
        and dump["curves"]["brow_L_ctl.raise"]["extrapolation"] == "LINEAR"
    )
    assert back.curves["jaw_ctl.open"].weighted and not back.curves["lips_ctl.pucker"].weighted
    for name in names:
        controller = mira.controller(name)
        blender_values = np.array(dump["curves"][name]["values"])
        expected = original.curves[name].sample(frames)
        assert np.abs(blender_values - expected).max() < 1e-4 * (controller.max - controller.min), name
        assert np.abs(back.curves[name].sample(frames) - expected).max() < 1e-5 * (controller.max - controller.min), (
            name
        )
