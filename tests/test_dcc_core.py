"""The DCC core (``a2r_dcc``): standard library only, and the same curves as the engine.

Curves go between the engine and the core through the ``a2r.keys/1`` document both read and write;
the engine's ``a2r.curves`` is the reference every evaluation, split and splice is held against.
"""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import a2r_dcc
import numpy as np
import pytest
from a2r_dcc import keysdoc
from a2r_dcc.evaluate import sample, value_at
from a2r_dcc.names import MappingError, NameMap, load_name_map, resolve
from a2r_dcc.runner import AnimateRequest, RunError, parse_emotion_keys, run_animate
from a2r_dcc.splice import parse_frames, retake, splice
from hypothesis import given, settings
from hypothesis import strategies as st

from a2r.curves import Clip, Curve, Infinity, Key, Tangent
from a2r.formats import keys_json
from tests.test_curves import curves

CORE = Path(a2r_dcc.__file__).parent


def to_core(curve: Curve, fps: float = 24.0) -> keysdoc.Channel:
    return keysdoc.parse(keys_json.to_document(Clip(fps, {"c.v": curve}))).controllers["c.v"]


def to_engine(channel: keysdoc.Channel, fps: float = 24.0) -> Curve:
    doc = keysdoc.KeysDocument(fps=fps, controllers={"c.v": channel})
    return keys_json.from_document(keysdoc.to_dict(doc)).curves["c.v"]


def value_range(curve: Curve) -> float:
    return max(1.0, float(np.ptp(curve.values)))


# --- standard library only --------------------------------------------------------------------


def test_the_core_imports_in_an_isolated_python_with_nothing_installed():
    modules = sorted(p.stem for p in CORE.glob("*.py") if p.stem != "__init__")
    script = (
        "import importlib, importlib.util, sys\n"
        f"sys.path.insert(0, {str(CORE.parent)!r})\n"
        "assert importlib.util.find_spec('numpy') is None, 'site-packages leaked in'\n"
        f"for name in {modules!r}: importlib.import_module('a2r_dcc.' + name)\n"
        "import a2r_dcc\n"
        "third = sorted(m for m in sys.modules if m.split('.')[0] not in sys.stdlib_module_names"
        " and m.split('.')[0] not in ('a2r_dcc', '__main__'))\n"
        "print(third)\n"
    )
    done = subprocess.run([sys.executable, "-I", "-S", "-c", script], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


# --- the document -----------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(curves(), st.sampled_from(list(Infinity)), st.sampled_from(list(Infinity)))
def test_a_document_the_engine_writes_reads_and_writes_back_to_the_same_curve(curve, pre, post):
    curve = Curve(curve.keys, weighted=curve.weighted, pre_infinity=pre, post_infinity=post)
    again = to_engine(to_core(curve))
    frames = np.linspace(curve.times[0] - 30, curve.times[-1] + 30, 400)
    np.testing.assert_allclose(again.sample(frames), curve.sample(frames), atol=1e-9 * value_range(curve))


@pytest.mark.parametrize(
    ("doc", "where"),
    [
        ({"format": "a2r.keys/2", "fps": 24, "controllers": {}}, "format"),
        ({"format": "a2r.keys/1", "fps": 0, "controllers": {}}, "fps"),
        ({"format": "a2r.keys/1", "fps": 24, "controllers": {"a.b": {"keys": [{"frame": 1}]}}}, "controllers.a.b"),
        (
            {
                "format": "a2r.keys/1",
                "fps": 24,
                "controllers": {
                    "a.b": {
                        "keys": [
                            {"frame": 2, "value": 0, "in_slope": 0, "out_slope": 0, "in_type": "fixed", "out_type": "x"}
                        ]
                    }
                },
            },
            "controllers.a.b.keys[0].out_type",
        ),
        ({"format": "a2r.keys/1", "fps": 24, "emotions": {"happy": 2}, "controllers": {}}, "emotions.happy"),
    ],
)
def test_a_bad_document_is_refused_naming_where(doc, where):
    with pytest.raises(keysdoc.KeysError) as caught:
        keysdoc.parse(doc, "line.json")
    assert caught.value.where.startswith(where) and str(caught.value).startswith("line.json: ")


def test_json_errors_name_the_line_and_non_finite_numbers_are_refused():
    with pytest.raises(keysdoc.KeysError, match="line 2"):
        keysdoc.loads('{"format": "a2r.keys/1",\n "fps": }', "x.json")
    with pytest.raises(keysdoc.KeysError, match="NaN"):
        keysdoc.loads('{"format": "a2r.keys/1", "fps": NaN, "controllers": {}}', "x.json")


# --- evaluation -------------------------------------------------------------------------------


@settings(max_examples=120, deadline=None)
@given(curves(), st.sampled_from(list(Infinity)), st.sampled_from(list(Infinity)))
def test_the_core_evaluates_every_tangent_weighting_and_infinity_like_the_engine(curve, pre, post):
    curve = Curve(curve.keys, weighted=curve.weighted, pre_infinity=pre, post_infinity=post)
    channel = to_core(curve)
    frames = np.concatenate([np.linspace(curve.times[0] - 40, curve.times[-1] + 40, 300), curve.times])
    ours = np.array([value_at(channel, float(f)) for f in frames])
    np.testing.assert_allclose(ours, curve.sample(frames), atol=1e-9 * value_range(curve))


@settings(max_examples=80, deadline=None)
@given(curves(weighted=st.just(False)), st.floats(0.05, 0.95))
def test_slopes_inside_a_span_are_the_curves_derivative(curve, where):
    i = len(curve.keys) // 2 - 1
    frame = float(curve.times[i] + where * (curve.times[i + 1] - curve.times[i]))
    _, arriving, leaving = sample(to_core(curve), frame)
    eps = 1e-5
    numeric = (curve.sample(np.array([frame + eps]))[0] - curve.sample(np.array([frame - eps]))[0]) / (2 * eps)
    assert arriving == leaving
    assert arriving == pytest.approx(numeric, rel=1e-4, abs=1e-5 * value_range(curve))


# --- retakes ----------------------------------------------------------------------------------


def one_sided(curve: Curve, frame: float, side: int, eps: float = 1e-5) -> float:
    """The engine's slope just before (side -1) or just after (side 1) a frame."""
    at, near = curve.sample(np.array([frame, frame + side * eps]))
    return float((near - at) / (side * eps))


@settings(max_examples=150, deadline=None)
@given(curves(), curves(weighted=st.just(False)), st.floats(0.0, 1.0), st.floats(0.05, 0.9))
def test_a_retake_keeps_the_old_curve_outside_its_frames_and_joins_it_at_both_edges(old, new, start, length):
    first_key, last_key = float(old.times[0]), float(old.times[-1])
    first = first_key + start * 0.6 * (last_key - first_key)
    last = first + max(0.5, length * (last_key - first))
    assume_new = Curve(tuple(replace(k, time=first + (k.time - new.times[0])) for k in new.keys))
    result = splice(to_core(old), to_core(assume_new), first, last)
    spliced = to_engine(result.channel)
    scale = value_range(old) + value_range(assume_new)

    # every key outside [first, last] stays; the two beside an inserted edge key keep value and far side
    outside = [k for k in to_core(old).keys if not first <= k.frame <= last]
    kept = {k.frame: k for k in result.channel.keys}
    for key in outside:
        assert key.frame in kept and kept[key.frame].value == key.value
        if not result.replace[0] <= key.frame <= result.replace[1]:
            assert kept[key.frame] == key
    # and so does the curve there, at every frame
    frames = np.concatenate(
        [np.linspace(first_key - 5, first, 200, endpoint=False), np.linspace(last, last_key + 5, 200)[1:]]
    )
    np.testing.assert_allclose(spliced.sample(frames), old.sample(frames), atol=1e-7 * scale)
    # on both edges: a key with the old curve's value, so no jump
    for edge in (first, last):
        assert edge in kept
        assert spliced.sample(np.array([edge]))[0] == pytest.approx(old.sample(np.array([edge]))[0], abs=1e-9 * scale)
    # every new key inside the range is there as the animator's new take has it
    inner = [k for k in to_core(assume_new).keys if first < k.frame < last]
    shape = lambda k: (k.frame, k.value, k.in_slope, k.out_slope, k.in_type, k.out_type)  # noqa: E731
    assert all(shape(kept[k.frame]) == shape(k) for k in inner)


@pytest.mark.parametrize("weighted", [False, True])
def test_a_retake_is_smooth_at_its_edges_where_the_old_curve_was(weighted):
    rng = np.random.default_rng(3)
    times = np.cumsum(rng.uniform(2, 6, 12))
    old = Curve(
        tuple(Key(float(t), float(v), Tangent.SPLINE, Tangent.SPLINE) for t, v in zip(times, rng.normal(size=12))),
        weighted=weighted,
    )
    new = Curve(
        tuple(Key(float(t), float(v), Tangent.AUTO, Tangent.AUTO) for t, v in zip(times + 0.5, rng.normal(size=12)))
    )
    first, last = float(times[3] + 1.3), float(times[8] - 0.7)
    spliced = to_engine(splice(to_core(old), to_core(new), first, last).channel)
    for edge in (first, last):
        assert one_sided(spliced, edge, -1) == pytest.approx(one_sided(old, edge, -1), abs=1e-3)
        assert one_sided(spliced, edge, 1) == pytest.approx(one_sided(spliced, edge, -1), abs=1e-3)


def test_retaking_a_whole_curve_replaces_it_and_a_curve_with_no_old_keys_takes_the_new_ones_in_the_range():
    new = to_core(Curve(tuple(Key(float(t), float(t % 3)) for t in range(1, 30, 2))))
    whole = retake(None, new, None)
    assert whole.replace is None and whole.channel == new
    fresh = retake(None, new, (6.0, 14.0))
    assert [k.frame for k in fresh.keys][0] == 6.0 and [k.frame for k in fresh.keys][-1] == 14.0
    assert all(6.0 <= k.frame <= 14.0 for k in fresh.channel.keys)


@pytest.mark.parametrize(
    ("text", "frames"), [("1010-1040", (1010.0, 1040.0)), ("-10--2", (-10.0, -2.0)), ("5:9.5", (5.0, 9.5))]
)
def test_frame_ranges_parse(text, frames):
    assert parse_frames(text) == frames


@pytest.mark.parametrize("text", ["1040-1010", "12", "a-b", "3-3"])
def test_bad_frame_ranges_are_refused(text):
    with pytest.raises(ValueError, match="frames"):
        parse_frames(text)


# --- names ------------------------------------------------------------------------------------


def test_controllers_find_their_nodes_in_any_namespace_and_a_missing_one_is_reported():
    scene = ["mira:jaw_ctl", "mira:lips_ctl", "persp", "bolt:ctrl_jaw"]
    found = resolve(["jaw_ctl.open", "lips_ctl.press", "tongue_ctl.out"], scene)
    assert found.targets == {"jaw_ctl.open": "mira:jaw_ctl.open", "lips_ctl.press": "mira:lips_ctl.press"}
    assert found.missing == ("tongue_ctl.out",)


def test_two_namespaces_are_never_a_guess_and_the_map_picks_one():
    scene = ["shot1:mira:jaw_ctl", "mira1:jaw_ctl"]
    with pytest.raises(MappingError, match="several namespaces"):
        resolve(["jaw_ctl.open"], scene)
    assert resolve(["jaw_ctl.open"], scene, NameMap(namespace="mira1")).targets == {
        "jaw_ctl.open": "mira1:jaw_ctl.open"
    }


def test_a_name_map_file_renames_nodes_whole_controllers_and_adds_a_prefix(tmp_path):
    path = tmp_path / "mira.namemap.json"
    path.write_text(
        json.dumps(
            {
                "format": "a2r.namemap/1",
                "prefix": "MIRA_",
                "nodes": {"jaw_ctl": "Jaw_CTRL"},
                "controllers": {"lips_ctl.press": "Lips_CTRL.seal"},
            }
        )
    )
    name_map = load_name_map(path)
    scene = ["rig:MIRA_Jaw_CTRL", "rig:Lips_CTRL", "rig:MIRA_brow_ctl"]
    found = resolve(["jaw_ctl.open", "lips_ctl.press", "brow_ctl.furrow"], scene, name_map)
    assert found.targets == {
        "jaw_ctl.open": "rig:MIRA_Jaw_CTRL.open",
        "lips_ctl.press": "rig:Lips_CTRL.seal",
        "brow_ctl.furrow": "rig:MIRA_brow_ctl.furrow",
    }
    path.write_text(json.dumps({"nodes": {"a": 3}}))
    with pytest.raises(MappingError, match="'nodes' must map names to names"):
        load_name_map(path)


# --- running a2r ------------------------------------------------------------------------------


def test_the_request_is_the_command_line_an_animator_would_type():
    keyed = AnimateRequest(
        character="mira",
        audio="line.wav",
        emotion_keys=parse_emotion_keys("happy=1@1001, sad=0.8@1040 happy=0@1040"),
        smooth=2.5,
        rate=2,
        start_frame=1001,
        regions=("mouth",),
    )
    assert keyed.arguments() == [
        "animate", "line.wav", "--character", "mira", "--format", "json",
        "--emotion", "happy=1@1001", "--emotion", "sad=0.8@1040", "--emotion", "happy=0@1040",
        "--smooth", "2.5", "--rate", "2", "--start-frame", "1001", "--region", "mouth",
    ]  # fmt: skip
    constant = AnimateRequest(character="mira", audio="a.wav", emotions={"happy": 0.7, "sad": 0.0})
    assert constant.arguments()[6:8] == ["--emotion", "happy=0.7"]
    with pytest.raises(RunError, match="NAME=WEIGHT@FRAME"):
        parse_emotion_keys("happy=1")


def test_a2r_failures_reach_the_dcc_as_one_line(tmp_path):
    executable = str(Path(sys.executable).parent / "a2r")
    audio = tmp_path / "line.wav"  # not there: the real a2r refuses it before it loads a model
    with pytest.raises(RunError) as caught:
        run_animate(AnimateRequest(character="mira", audio=str(audio)), executable=executable, project=str(tmp_path))
    assert str(caught.value) == f"{audio}: no such file"
    with pytest.raises(RunError, match="not an executable"):
        run_animate(AnimateRequest(character="mira", audio=str(audio)), executable=str(tmp_path / "a2r"))


# --- plans and deliveries ---------------------------------------------------------------------


def keys_document(**curves: Curve) -> keysdoc.KeysDocument:
    return keysdoc.parse(keys_json.to_document(Clip(24.0, {n.replace("__", "."): c for n, c in curves.items()})))


def test_a_plan_edits_only_the_controllers_it_has_and_reads_old_curves_only_for_a_frame_range():
    new = Curve(tuple(Key(float(t), float(t % 4)) for t in range(1, 40, 3)))
    document = keys_document(jaw_ctl__open=new, lips_ctl__press=new, tongue_ctl__out=new)
    resolution = resolve(document.controllers, ["mira:jaw_ctl", "mira:lips_ctl"])
    asked: list[str] = []

    def existing(target: str) -> keysdoc.Channel | None:
        asked.append(target)
        return to_core(Curve(tuple(Key(float(t), 0.5) for t in range(1, 40, 5)))) if "jaw" in target else None

    whole = a2r_dcc.make_plan(document, resolution, existing)
    assert not asked and [e.target for e in whole.edits] == ["mira:jaw_ctl.open", "mira:lips_ctl.press"]
    assert all(e.replace is None for e in whole.edits) and whole.missing == ("tongue_ctl.out",)
    assert whole.summary().endswith("not in the scene: tongue_ctl.out")
    part = a2r_dcc.make_plan(document, resolution, existing, frames=(10.0, 20.0))
    assert asked == ["mira:jaw_ctl.open", "mira:lips_ctl.press"]
    jaw = part.edits[0]
    assert jaw.replace == (6.0, 21.0)  # the old keys beside the range are rewritten with pinned tangents
    assert [k.frame for k in jaw.channel.keys if k.frame < 6 or k.frame > 21] == [1.0, 26.0, 31.0, 36.0]


def test_a_delivery_is_written_whole_and_never_over_another(tmp_path):
    audio = tmp_path / "take.wav"
    audio.write_bytes(b"RIFF....WAVE")
    document = keys_document(jaw_ctl__open=Curve((Key(1.0, 0.0), Key(10.0, 1.0))))
    shot = a2r_dcc.shot_yaml({"happy": 0.7, "surprised": 0.3, "sad": 0.0}, fps=24.0, start_frame=1)
    assert shot == 'emotion:\n  "happy": 0.7\n  "surprised": 0.3\nfps: 24\nstart_frame: 1\n'
    folder = a2r_dcc.write_delivery(tmp_path / "shots" / "mira" / "sq010_0040", audio, shot, document)
    assert sorted(p.name for p in folder.iterdir()) == ["audio.wav", "curves.json", "shot.yaml"]
    assert (folder / "audio.wav").read_bytes() == audio.read_bytes()
    assert keysdoc.load(folder / "curves.json") == document
    assert [p.name for p in folder.parent.iterdir()] == ["sq010_0040"]  # no staging folder left behind
    with pytest.raises(a2r_dcc.DeliveryError, match="never overwritten"):
        a2r_dcc.write_delivery(folder, audio, shot, document)
    with pytest.raises(a2r_dcc.DeliveryError, match="the audio must be"):
        a2r_dcc.write_delivery(tmp_path / "shots" / "mira" / "x", tmp_path / "take.mp3", shot, document)
    with pytest.raises(a2r_dcc.DeliveryError, match="every weight is 0"):
        a2r_dcc.shot_yaml({"happy": 0.0})


def test_a_weighted_fixed_side_with_no_weight_reads_the_same_in_the_engine_and_the_core():
    keys = [{"frame": f, "value": v, "in_slope": s, "out_slope": s, "in_type": "fixed", "out_type": "fixed"}
            for f, v, s in ((1, 0.0, 0.5), (7, 1.0, -0.2), (10, 0.3, 0.0))]  # fmt: skip
    doc = {"format": "a2r.keys/1", "fps": 24, "controllers": {"c.v": {"weighted": True, "keys": keys}}}
    engine = keys_json.from_document(doc).curves["c.v"]
    core = keysdoc.parse(doc).controllers["c.v"]
    frames = np.linspace(0, 11, 89)
    np.testing.assert_allclose([value_at(core, float(f)) for f in frames], engine.sample(frames), atol=1e-12)
