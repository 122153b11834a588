"""The Maya tool without Maya: plans into ``maya.cmds`` calls against a recorder of them, ``.ma`` curves re-read
by the engine, deliveries out of a scene through a real ingest.

The recorder answers what the tool asks of Maya from an in-memory scene and evaluates its curves the
way Maya defines them: a fixed tangent is the vector of angle ``a`` and weight ``w`` with x in
seconds (``w cos a`` seconds, ``w sin a`` value), any other type resolved by its name, which is what
the engine's readers of Maya's files (``a2r.curves``) do; so what the tool keyed is compared with the
document it was given, sampled at every frame.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from a2r_dcc import keysdoc
from a2r_dcc.keysdoc import KeysDocument
from a2r_dcc.maya import apply, export, scene
from a2r_dcc.names import MappingError, NameMap, load_name_map

from a2r.curves import Clip, Curve, CurveKind, Infinity, Key, Tangent
from a2r.formats import keys_json, read_curves

REPO = Path(__file__).resolve().parents[1]
FPS = 24.0
_KIND_OF_ATTR = {"translate": CurveKind.LINEAR, "rotate": CurveKind.ANGULAR}


class MayaRecorder:
    """``maya.cmds`` as far as the tool uses it: every call recorded, queries answered from a scene in memory.

    ``nodes`` maps node names (namespaces included) to their attributes' values. A curve is a dict of
    keys by frame; like Maya, a curve whose last key is cut is deleted (its settings with it), a locked
    tangent turns both sides when one is set, and a weight on an unweighted curve is an error. ``fail``
    names a command that raises (Maya's RuntimeError) on its n-th call.
    """

    def __init__(self, nodes: dict[str, dict[str, float]], time_unit: str = "film") -> None:
        self.nodes = {node: dict(attrs) for node, attrs in nodes.items()}
        self.time_unit = time_unit
        self.curves: dict[str, dict] = {}
        self.audio: dict[str, dict] = {}
        self.options: dict[str, object] = {}
        self.slider_sound = ""
        self.calls: list[tuple[str, tuple, dict]] = []
        self.chunks_open = 0
        self.fail: tuple[str, int] | None = None

    def _call(self, name: str, args: tuple, kwargs: dict) -> None:
        self.calls.append((name, args, kwargs))
        if self.fail and self.fail[0] == name and sum(c[0] == name for c in self.calls) == self.fail[1]:
            raise RuntimeError(f"{name}: failed (as asked by the test)")

    def named(self, name: str) -> list[tuple[tuple, dict]]:
        return [(args, kwargs) for command, args, kwargs in self.calls if command == name]

    def touched(self) -> set[str]:
        """Every plug a keying command named."""
        commands = ("cutKey", "setKeyframe", "keyTangent", "setInfinity")
        return {args[0] for command, args, kwargs in self.calls if command in commands and not kwargs.get("query")}

    @property
    def fps(self) -> float:
        return {"film": 24.0, "ntsc": 30.0, "pal": 25.0}[self.time_unit]

    # --- scene ---

    def currentUnit(self, query: bool = False, time: bool = False) -> str:
        self._call("currentUnit", (), {"query": query, "time": time})
        return self.time_unit

    def ls(self, names=None, recursive: bool = False, type: str | None = None) -> list[str]:
        self._call("ls", (names,), {"recursive": recursive, "type": type})
        if type == "audio":
            return list(self.audio)
        assert type is None and names, "the tool lists only the nodes it looks for"
        wanted = [names] if isinstance(names, str) else list(names)
        found = []
        for node in self.nodes:
            leaf = node.rsplit(":", 1)[-1]
            if node in wanted or (recursive and leaf in wanted):
                found.append(node)
        return found

    def objExists(self, name: str) -> bool:
        self._call("objExists", (name,), {})
        node, _, attr = name.partition(".")
        return node in self.nodes and (not attr or attr in self.nodes[node])

    def nodeType(self, name: str) -> str:
        self._call("nodeType", (name,), {})
        for plug, curve in self.curves.items():
            if curve["name"] == name:
                return {"linear": "animCurveTL", "angular": "animCurveTA", "unitless": "animCurveTU"}[curve["kind"]]
        return "audio" if name in self.audio else "transform"

    def getAttr(self, plug: str, **flags):
        self._call("getAttr", (plug,), flags)
        node, _, attr = plug.partition(".")
        if node in self.audio:
            return self.audio[node][attr]
        return self.nodes[node][attr]

    def setAttr(self, plug: str, value, **flags) -> None:
        self._call("setAttr", (plug, value), flags)
        node, _, attr = plug.partition(".")
        (self.audio[node] if node in self.audio else self.nodes[node])[attr] = value

    # --- keys ---

    def _curve(self, plug: str, make: bool = False) -> dict | None:
        if plug not in self.curves and make:
            node, _, attr = plug.partition(".")
            assert attr in self.nodes.get(node, {}), f"setKeyframe on {plug}, which the scene does not have"
            kind = next((k for prefix, k in _KIND_OF_ATTR.items() if attr.startswith(prefix)), CurveKind.UNITLESS)
            self.curves[plug] = {
                "name": plug.replace(":", "_").replace(".", "_"),
                "kind": kind.value,
                "weighted": False,
                "pre": "constant",
                "post": "constant",
                "keys": {},
            }
        return self.curves.get(plug)

    def _keys_at(self, curve: dict, time) -> list[float]:
        if time is None:
            return sorted(curve["keys"])
        first, last = (time, time) if isinstance(time, (int, float)) else time
        return [f for f in sorted(curve["keys"]) if first <= f <= last]

    def setKeyframe(self, plug: str, time: float, value: float, breakdown: bool = False) -> int:
        self._call("setKeyframe", (plug,), {"time": time, "value": value, "breakdown": breakdown})
        curve = self._curve(plug, make=True)
        key = curve["keys"].setdefault(
            float(time),
            # a new key as Maya's default preferences make it
            {"itt": "auto", "ott": "auto", "ia": 0.0, "oa": 0.0, "iw": None, "ow": None, "lock": True, "wlock": True},
        )
        key.update(value=float(value), breakdown=breakdown)
        return 1

    def cutKey(self, plug: str, time=None, clear: bool = False) -> int:
        self._call("cutKey", (plug,), {"time": time, "clear": clear})
        assert clear, "the tool deletes keys, it never cuts them to the clipboard"
        curve = self._curve(plug)
        if curve is None:
            return 0
        gone = self._keys_at(curve, time)
        for frame in gone:
            del curve["keys"][frame]
        if not curve["keys"]:
            del self.curves[plug]
        return len(gone)

    def keyTangent(self, plug: str, query: bool = False, edit: bool = False, time=None, **flags):
        self._call("keyTangent", (plug,), {"query": query, "edit": edit, "time": time, **flags})
        curve = self._curve(plug)
        assert curve is not None, f"keyTangent on {plug}, which has no curve"
        if query:
            return self._query_tangents(plug, curve, **flags)
        assert edit
        if "weightedTangents" in flags:
            curve["weighted"] = bool(flags.pop("weightedTangents"))
        for frame in self._keys_at(curve, time):
            self._edit_key(curve, curve["keys"][frame], flags)
        return None

    def _edit_key(self, curve: dict, key: dict, flags: dict) -> None:
        if ("inWeight" in flags or "outWeight" in flags) and not curve["weighted"]:
            raise RuntimeError("keyTangent: weights can only be set on a weighted curve")
        for side in ("i", "o"):
            long = "in" if side == "i" else "out"
            if f"{long}TangentType" in flags:
                key[f"{side}tt"] = flags[f"{long}TangentType"]
        for side, other in (("i", "o"), ("o", "i")):
            long, other_long = ("in", "out") if side == "i" else ("out", "in")
            if f"{long}Angle" in flags:
                key[f"{side}tt"], key[f"{side}a"] = "fixed", float(flags[f"{long}Angle"])
                if key["lock"] and f"{other_long}Angle" not in flags:  # a locked tangent turns as one
                    key[f"{other}tt"], key[f"{other}a"] = "fixed", float(flags[f"{long}Angle"])
            if f"{long}Weight" in flags:
                key[f"{side}w"] = float(flags[f"{long}Weight"])
                if key["wlock"] and f"{other_long}Weight" not in flags:
                    key[f"{other}w"] = float(flags[f"{long}Weight"])
        if "lock" in flags:
            key["lock"] = bool(flags["lock"])
        if "weightLock" in flags:
            key["wlock"] = bool(flags["weightLock"])

    def engine_curve(self, plug: str) -> Curve:
        """The scene's curve as Maya evaluates it, in the engine's terms (fixed vectors in frames)."""
        curve = self.curves[plug]
        keys = []
        for frame, k in sorted(curve["keys"].items()):
            vectors = []
            for side in ("i", "o"):
                if k[f"{side}tt"] != "fixed":
                    vectors.append(None)
                    continue
                weight = k[f"{side}w"] if curve["weighted"] else 1.0
                assert weight is not None, f"{plug} at {frame}: a fixed side of a weighted curve with no weight"
                angle = math.radians(k[f"{side}a"])
                vectors.append((weight * math.cos(angle) * self.fps, weight * math.sin(angle)))
            keys.append(
                Key(
                    frame,
                    k["value"],
                    Tangent(k["itt"]),
                    Tangent(k["ott"]),
                    vectors[0],
                    vectors[1],
                    tan_locked=k["lock"],
                    weight_locked=k["wlock"],
                    breakdown=k["breakdown"],
                )
            )
        return Curve(
            keys,
            weighted=curve["weighted"],
            pre_infinity=Infinity(curve["pre"]),
            post_infinity=Infinity(curve["post"]),
            kind=CurveKind(curve["kind"]),
        )

    def _query_tangents(self, plug: str, curve: dict, **flags) -> list:
        [(flag, _)] = flags.items()
        if flag == "weightedTangents":
            return [curve["weighted"]]
        keys = [curve["keys"][f] for f in sorted(curve["keys"])]
        simple = {"inTangentType": "itt", "outTangentType": "ott", "lock": "lock", "weightLock": "wlock"}
        if flag in simple:
            return [k[simple[flag]] for k in keys]
        # Angles and weights of every type, resolved as Maya shows them.
        ins, outs, in_len, out_len = self.engine_curve(plug).tangents()
        slopes, lengths = (ins, in_len) if flag.startswith("in") else (outs, out_len)
        x, y = lengths / self.fps, slopes * lengths
        return list(np.degrees(np.arctan2(y, x)) if flag.endswith("Angle") else np.hypot(x, y))

    def keyframe(self, plug: str, query: bool = False, **flags):
        self._call("keyframe", (plug,), {"query": query, **flags})
        assert query
        curve = self._curve(plug)
        if curve is None:
            return None
        [(flag, _)] = flags.items()
        frames = sorted(curve["keys"])
        if flag == "timeChange":
            return frames
        if flag == "valueChange":
            return [curve["keys"][f]["value"] for f in frames]
        if flag == "breakdown":
            return [f for f in frames if curve["keys"][f]["breakdown"]] or None
        if flag == "name":
            return [curve["name"]]
        raise AssertionError(f"keyframe query {flag}")

    def setInfinity(self, plug: str, query: bool = False, preInfinite=None, postInfinite=None):
        self._call("setInfinity", (plug,), {"query": query, "preInfinite": preInfinite, "postInfinite": postInfinite})
        curve = self._curve(plug)
        if query:
            return [curve["pre"] if preInfinite else curve["post"]]
        curve["pre"], curve["post"] = preInfinite, postInfinite
        return None

    # --- undo, messages, sound, preferences ---

    def undoInfo(self, openChunk: bool = False, closeChunk: bool = False, chunkName: str | None = None) -> None:
        self._call("undoInfo", (), {"openChunk": openChunk, "closeChunk": closeChunk, "chunkName": chunkName})
        self.chunks_open += 1 if openChunk else -1 if closeChunk else 0
        assert self.chunks_open >= 0, "a chunk closed that was never opened"

    def warning(self, message: str) -> None:
        self._call("warning", (message,), {})

    def sound(self, file: str, offset: float, name: str) -> str:
        self._call("sound", (), {"file": file, "offset": offset, "name": name})
        node, i = name, 1
        while node in self.audio or node in self.nodes:
            node, i = f"{name}{i}", i + 1
        self.audio[node] = {"filename": file, "offset": float(offset)}
        return node

    def confirmDialog(self, **flags) -> str:
        self._call("confirmDialog", (), flags)
        return "OK"

    def optionVar(self, query: str | None = None, exists: str | None = None, stringValue=None, remove=None):
        self._call("optionVar", (), {"query": query, "exists": exists, "stringValue": stringValue, "remove": remove})
        if exists is not None:
            return exists in self.options
        if query is not None:
            return self.options.get(query, 0)  # Maya answers 0 for a preference never set
        if stringValue is not None:
            self.options[stringValue[0]] = stringValue[1]
        if remove is not None:
            self.options.pop(remove, None)
        return None

    def timeControl(self, slider: str, edit: bool = False, query: bool = False, **flags):
        self._call("timeControl", (slider,), {"edit": edit, "query": query, **flags})
        if query:
            return self.slider_sound
        self.slider_sound = flags.get("sound", self.slider_sound)
        return None


# --- documents --------------------------------------------------------------------------------------


def document_of(curves: dict[str, Curve], fps: float = FPS, start_frame: float = 1.0) -> KeysDocument:
    """The ``a2r.keys/1`` document of engine curves, as ``a2r`` prints it (slopes resolved by the engine)."""
    clip = Clip(fps, curves)
    return keysdoc.parse(keys_json.to_document(clip, character="mira", start_frame=start_frame))


def engine_curves(document: KeysDocument) -> dict[str, Curve]:
    """A core document read back by the engine's own reader."""
    return keys_json.from_document(keysdoc.to_dict(document)).curves


def fixed(t: float, v: float, slope: float, out: float | None = None, weights: tuple | None = None) -> Key:
    """An engine key with fixed sides (the out side of another slope when ``out`` is given)."""
    out = slope if out is None else out
    lin, lout = weights or (1.0, 1.0)
    return Key(t, v, Tangent.FIXED, Tangent.FIXED, (lin, slope * lin), (lout, out * lout), tan_locked=out == slope)


def every_tangent_type() -> dict[str, Curve]:
    """A curve per tangent type Maya has (both sides), unweighted and weighted fixed ones with broken
    tangents, mixed sides, every infinity and the three curve kinds."""
    times = [1.0, 5.0, 9.0, 12.0, 18.0, 23.0]
    values = [0.0, 0.8, 0.75, -0.3, 0.4, 0.1]
    curves = {}
    for kind in Tangent:
        if kind is Tangent.FIXED:
            continue
        keys = tuple(Key(t, v, kind, kind) for t, v in zip(times, values))
        curves[f"face_ctl.{kind.value}"] = Curve(keys)
    curves["face_ctl.fixed"] = Curve(
        (fixed(1, 0, 0.1), fixed(5, 0.8, 0.05, out=-0.2), fixed(9, 0.2, -0.1), fixed(14, 0.6, 0.3)),
        pre_infinity=Infinity.LINEAR,
        post_infinity=Infinity.CYCLE,
    )
    weighted = (
        fixed(1, 0, 0.2, weights=(2.0, 1.5)),
        fixed(7, 1.0, 0.0, out=-0.1, weights=(4.0, 2.5)),
        replace(fixed(13, 0.3, 0.05, weights=(3.0, 3.0)), weight_locked=True),
        fixed(20, 0.9, -0.2, weights=(5.0, 1.0)),
    )
    curves["face_ctl.weighted"] = Curve(weighted, weighted=True, post_infinity=Infinity.OSCILLATE)
    curves["face_ctl.translateY"] = Curve(
        (
            Key(1, 0.0, Tangent.SPLINE, Tangent.STEP),
            Key(6, 2.0, Tangent.LINEAR, Tangent.CLAMPED),
            Key(11, 1.5, Tangent.FLAT, Tangent.FIXED, None, (1.0, 0.4)),
            Key(17, -1.0, Tangent.PLATEAU, Tangent.STEPNEXT, breakdown=True),
            Key(21, 0.5, Tangent.AUTO, Tangent.LINEAR),
        ),
        kind=CurveKind.LINEAR,
        pre_infinity=Infinity.CYCLE_RELATIVE,
    )
    curves["face_ctl.rotateZ"] = Curve(
        (Key(1, 10.0, Tangent.SLOW, Tangent.FAST), fixed(8, 35.0, 2.0), Key(15, -5.0, Tangent.FAST, Tangent.SLOW)),
        kind=CurveKind.ANGULAR,
        weighted=True,
    )
    return curves


def rig(controllers, namespace: str = "") -> dict[str, dict[str, float]]:
    """Scene nodes holding the controllers' attributes (``node.attr``), under a namespace."""
    nodes: dict[str, dict[str, float]] = {}
    for name in controllers:
        node, _, attr = name.partition(".")
        nodes.setdefault(f"{namespace}{node}", {})[attr] = 0.0
    return nodes


def frames_around(curve: Curve, pad: float = 12.0, step: float = 0.25) -> np.ndarray:
    """Every quarter frame from before the first key to past the last (the infinities too)."""
    return np.arange(curve.times[0] - pad, curve.times[-1] + pad + step / 2, step)


def assert_same_curve(got: Curve, want: Curve, what: str, tolerance: float = 1e-9) -> None:
    t = frames_around(want)
    scale = max(1.0, float(np.ptp(want.sample(t))))
    difference = float(np.max(np.abs(got.sample(t) - want.sample(t))))
    assert difference <= tolerance * scale, f"{what}: the curves differ by up to {difference:g}"


def applied_to(scene_nodes: dict, document: KeysDocument, **options) -> tuple[MayaRecorder, apply.Applied]:
    maya = MayaRecorder(scene_nodes)
    return maya, apply.key_document(maya, document, **options)


# --- tangents -----------------------------------------------------------------------------------------


def test_every_tangent_type_keys_maya_as_the_document_says():
    curves = every_tangent_type()
    document = document_of(curves)
    maya, done = applied_to(rig(curves), document)

    assert set(done.keyed) == set(curves) and done.missing == ()
    # Every type the writer emits went to Maya by its own name, on both sides.
    flags = [kwargs for _, kwargs in maya.named("keyTangent") if "inTangentType" in kwargs]
    assert {f["inTangentType"] for f in flags} | {f["outTangentType"] for f in flags} == set(keysdoc.TANGENTS)
    # Fixed sides by angle: atan(slope * fps) unweighted; on a weighted curve Maya's vector (w / fps, w * slope).
    for name, channel in document.controllers.items():
        calls = [kwargs for args, kwargs in maya.named("keyTangent") if args[0] == name and "inTangentType" in kwargs]
        assert [c["time"] for c in calls] == [(k.frame, k.frame) for k in channel.keys]
        for key, call in zip(channel.keys, calls):
            for side, slope, weight in (("in", key.in_slope, key.in_weight), ("out", key.out_slope, key.out_weight)):
                if getattr(key, f"{side}_type") != "fixed":
                    assert f"{side}Angle" not in call and f"{side}Weight" not in call
                elif channel.weighted:
                    assert call[f"{side}Angle"] == pytest.approx(math.degrees(math.atan2(slope * weight, weight / FPS)))
                    assert call[f"{side}Weight"] == pytest.approx(math.hypot(weight / FPS, slope * weight))
                else:
                    assert call[f"{side}Angle"] == pytest.approx(math.degrees(math.atan(slope * FPS)))
                    assert f"{side}Weight" not in call
    # What Maya now evaluates is the document's curve, at every quarter frame and on both infinities.
    for name, want in engine_curves(document).items():
        got = maya.engine_curve(name)
        assert got.weighted == want.weighted and got.kind == want.kind, name
        assert (got.pre_infinity, got.post_infinity) == (want.pre_infinity, want.post_infinity), name
        assert [k.breakdown for k in got.keys] == [k.breakdown for k in want.keys], name
        assert_same_curve(got, want, name)


def test_broken_and_locked_tangents_keep_their_locks():
    curves = every_tangent_type()
    maya, _ = applied_to(rig(curves), document_of(curves))
    keys = maya.curves["face_ctl.fixed"]["keys"]
    assert [keys[f]["lock"] for f in sorted(keys)] == [True, False, True, True]  # frame 5 is broken
    weighted = maya.curves["face_ctl.weighted"]["keys"]
    assert [weighted[f]["wlock"] for f in sorted(weighted)] == [False, False, True, False]
    assert [weighted[f]["iw"] for f in sorted(weighted)] == pytest.approx(
        [math.hypot(w / FPS, s * w) for w, s in ((2.0, 0.2), (4.0, 0.0), (3.0, 0.05), (5.0, -0.2))]
    )


def test_the_scene_reads_back_as_the_document():
    """scene.read_channel gives the core channel the scene holds: the same curve, by the core's own evaluation."""
    from a2r_dcc.evaluate import value_at

    curves = every_tangent_type()
    document = document_of(curves)
    maya, _ = applied_to(rig(curves), document)
    for name, want in document.controllers.items():
        got = scene.read_channel(maya, name, FPS)
        assert [(k.frame, k.value, k.in_type, k.out_type) for k in got.keys] == [
            (k.frame, k.value, k.in_type, k.out_type) for k in want.keys
        ]
        assert (got.weighted, got.kind, got.pre_infinity, got.post_infinity) == (
            want.weighted,
            want.kind,
            want.pre_infinity,
            want.post_infinity,
        )
        for k, w in zip(got.keys, want.keys):
            assert (k.in_slope, k.out_slope) == pytest.approx((w.in_slope, w.out_slope), abs=1e-9), name
        t = frames_around(engine_curves(document)[name])
        assert max(abs(value_at(got, f) - value_at(want, f)) for f in t) < 1e-9, name
    assert scene.read_channel(maya, "face_ctl.nothing", FPS) is None


# --- names, missing controllers ------------------------------------------------------------------------

MOUTH = ("jaw_ctl.open", "jaw_ctl.side", "lips_ctl.press", "tongue_ctl.out")


def mouth_document(seed: int = 0, start: float = 1001.0) -> KeysDocument:
    """Fixed, unweighted keys on a few mouth controllers, as a2r animate gives them."""
    rng = np.random.default_rng(seed)
    curves = {}
    for name in MOUTH:
        times = start + np.cumsum(rng.integers(2, 6, size=12)).astype(float)
        keys = [
            fixed(float(t), float(v), float(s)) for t, v, s in zip(times, rng.uniform(0, 1, 12), rng.normal(0, 0.1, 12))
        ]
        curves[name] = Curve(keys)
    return document_of(curves, start_frame=start)


def test_controllers_are_found_in_their_namespace():
    document = mouth_document()
    maya, done = applied_to(rig(MOUTH, "mira:"), document)
    assert done.keyed == tuple(f"mira:{c}" for c in MOUTH) and done.missing == ()
    for name, want in engine_curves(document).items():
        assert_same_curve(maya.engine_curve(f"mira:{name}"), want, name)


def test_a_rig_in_two_namespaces_needs_the_name_map_to_say_which():
    document = mouth_document()
    nodes = {**rig(MOUTH, "mira:"), **rig(MOUTH, "mira1:")}
    with pytest.raises(MappingError, match="several namespaces.*mira, mira1"):
        applied_to(nodes, document)
    maya, done = applied_to(nodes, document, name_map=NameMap(namespace="mira1"))
    assert done.keyed == tuple(f"mira1:{c}" for c in MOUTH)
    assert maya.touched() == set(done.keyed)


def test_a_rig_named_otherwise_is_keyed_through_a_name_map_file(tmp_path):
    names = {"jaw_ctl.open": "MIRA_Jaw_CTRL.open", "jaw_ctl.side": "MIRA_Jaw_CTRL.side"}
    names |= {"lips_ctl.press": "MIRA_Lips_CTRL.seal", "tongue_ctl.out": "MIRA_tongue_ctl.out"}
    nodes = rig(names.values(), "shot010:")
    path = tmp_path / "mira.namemap.json"
    path.write_text(
        json.dumps(
            {
                "format": "a2r.namemap/1",
                "prefix": "MIRA_",
                "nodes": {"jaw_ctl": "Jaw_CTRL", "lips_ctl": "Lips_CTRL"},
                "controllers": {"lips_ctl.press": "MIRA_Lips_CTRL.seal"},
            }
        )
    )
    document = mouth_document()
    maya, done = applied_to(nodes, document, name_map=load_name_map(path))
    assert dict(zip(MOUTH, done.keyed)) == {c: f"shot010:{t}" for c, t in names.items()}
    for controller, want in engine_curves(document).items():
        assert_same_curve(maya.engine_curve(f"shot010:{names[controller]}"), want, controller)


def test_a_missing_controller_is_reported_and_the_others_are_keyed():
    nodes = rig(MOUTH, "mira:")
    del nodes["mira:tongue_ctl"]  # no such node
    del nodes["mira:jaw_ctl"]["side"]  # the node, without the attribute
    maya, done = applied_to(nodes, mouth_document())
    assert done.missing == ("jaw_ctl.side", "tongue_ctl.out")
    assert done.keyed == ("mira:jaw_ctl.open", "mira:lips_ctl.press")
    assert maya.touched() == set(done.keyed) and set(maya.curves) == set(done.keyed)
    [(args, _)] = maya.named("warning")
    assert "jaw_ctl.side" in args[0] and "tongue_ctl.out" in args[0]
    assert "not in the scene: jaw_ctl.side, tongue_ctl.out" in done.summary()


# --- undo ---------------------------------------------------------------------------------------------


def test_one_undo_chunk_holds_every_edit_and_the_sound(tmp_path):
    maya = MayaRecorder(rig(MOUTH, "mira:"))
    audio = tmp_path / "line.wav"
    audio.write_bytes(b"")
    done = apply.key_document(maya, mouth_document(), audio=str(audio), slider="timeControl1")
    opened = [i for i, call in enumerate(maya.calls) if call[0] == "undoInfo" and call[2]["openChunk"]]
    closed = [i for i, call in enumerate(maya.calls) if call[0] == "undoInfo" and call[2]["closeChunk"]]
    assert len(opened) == len(closed) == 1 and maya.chunks_open == 0
    assert maya.calls[opened[0]][2]["chunkName"] == apply.CHUNK_NAME
    edits = [i for i, call in enumerate(maya.calls) if call[0] in ("cutKey", "setKeyframe", "sound", "timeControl")]
    assert opened[0] < min(edits) and max(edits) < closed[0]
    assert done.sound in maya.audio and maya.audio[done.sound] == {"filename": str(audio), "offset": 1001.0}
    assert maya.slider_sound == done.sound
    assert (
        "timeControl",
        ("timeControl1",),
        {"edit": True, "query": False, "sound": done.sound, "displaySound": True},
    ) in maya.calls


@pytest.mark.parametrize("command, nth", [("setKeyframe", 5), ("keyTangent", 7), ("setInfinity", 2), ("sound", 1)])
def test_the_undo_chunk_closes_when_a_call_fails_midway(tmp_path, command, nth):
    maya = MayaRecorder(rig(MOUTH, "mira:"))
    maya.fail = (command, nth)
    with pytest.raises(RuntimeError, match="as asked by the test"):
        apply.key_document(maya, mouth_document(), audio=str(tmp_path / "line.wav"))
    assert maya.chunks_open == 0
    assert maya.calls[-1] == ("undoInfo", (), {"openChunk": False, "closeChunk": True, "chunkName": None})
    assert sum(call[0] == command for call in maya.calls) == nth  # it stopped at the failing call


def test_keys_at_another_frame_rate_are_refused_before_anything_is_touched():
    maya = MayaRecorder(rig(MOUTH, "mira:"), time_unit="ntsc")
    with pytest.raises(scene.SceneError, match="30 fps and the keys at 24 fps"):
        apply.key_document(maya, mouth_document())
    assert maya.touched() == set() and not maya.named("undoInfo")


# --- retakes ----------------------------------------------------------------------------------------

UPPER = ("brow_L_ctl.raise", "lid_upper_L_ctl.close")


def animators_document(controllers, seed: int = 7) -> KeysDocument:
    """An animator's curves: every few frames from 1001 to 1060, a mix of the types animators use."""
    rng = np.random.default_rng(seed)
    kinds = [Tangent.SPLINE, Tangent.AUTO, Tangent.CLAMPED, Tangent.FLAT, Tangent.LINEAR, Tangent.PLATEAU]
    curves = {}
    for i, name in enumerate(controllers):
        times = [1001.0]
        while times[-1] < 1060:
            times.append(times[-1] + float(rng.integers(3, 8)))
        keys = [
            Key(t, float(rng.uniform(0, 1)), kinds[(i + j) % 6], kinds[(i + j + 1) % 6]) for j, t in enumerate(times)
        ]
        keys[3] = fixed(times[3], keys[3].value, 0.05)
        curves[name] = Curve(keys, weighted=i % 2 == 1)
    return document_of(curves, start_frame=1001.0)


def keys_of(maya: MayaRecorder, plug: str) -> dict[float, dict]:
    return {f: dict(k) for f, k in maya.curves[plug]["keys"].items()}


def test_a_retake_of_frames_keeps_every_key_outside_them_and_joins_the_old_curve():
    maya = MayaRecorder(rig(MOUTH + UPPER, "mira:"))
    apply.key_document(maya, animators_document(MOUTH + UPPER))
    before = {plug: keys_of(maya, plug) for plug in maya.curves}
    old = {plug: maya.engine_curve(plug) for plug in maya.curves}
    maya.calls.clear()

    first, last = 1017.0, 1038.5
    mouth = mouth_document(seed=3, start=1001.0)
    done = apply.key_document(maya, mouth, frames=(first, last))

    assert maya.touched() == {f"mira:{c}" for c in MOUTH}  # the upper face is not in the new keys
    for plug in before:
        t = np.arange(990.0, 1075.0, 0.25)
        new, was = maya.engine_curve(plug).sample(t), old[plug].sample(t)
        outside = (t < first) | (t > last)
        assert np.max(np.abs(new[outside] - was[outside])) < 1e-9, plug
        edge = np.isin(t, [first, last])
        assert np.max(np.abs(new[edge] - was[edge])) < 1e-9, f"{plug}: a jump at an edge of the retake"
    for edit in done.plan.edits:
        low, high = edit.replace
        assert low <= first and last <= high
        kept = {f: k for f, k in before[edit.target].items() if f < low or f > high}
        assert kept and {f: k for f, k in keys_of(maya, edit.target).items() if f < low or f > high} == kept
        inside = [k for k in edit.keys if first < k.frame < last]
        wanted = [(k.frame, k.value) for k in mouth.controllers[edit.controller].keys if first < k.frame < last]
        assert wanted and [(k.frame, k.value) for k in inside] == wanted
        assert all(maya.curves[edit.target]["keys"][f]["value"] == v for f, v in wanted)
    for plug in (f"mira:{c}" for c in UPPER):
        assert keys_of(maya, plug) == before[plug]


def test_a_retake_of_whole_regions_replaces_only_their_curves():
    maya = MayaRecorder(rig(MOUTH + UPPER, "mira:"))
    apply.key_document(maya, animators_document(MOUTH + UPPER))
    before = {plug: keys_of(maya, plug) for plug in maya.curves}
    maya.calls.clear()
    mouth = mouth_document(seed=4)
    apply.key_document(maya, mouth)
    assert maya.touched() == {f"mira:{c}" for c in MOUTH}
    assert [args for args, kwargs in maya.named("cutKey")] == [(f"mira:{c}",) for c in MOUTH]
    assert all(kwargs["time"] is None for _, kwargs in maya.named("cutKey"))  # every old key of a mouth curve
    for name, want in engine_curves(mouth).items():
        assert_same_curve(maya.engine_curve(f"mira:{name}"), want, name)
    for plug in (f"mira:{c}" for c in UPPER):
        assert keys_of(maya, plug) == before[plug]


# --- the line's sound ------------------------------------------------------------------------------


def test_the_lines_sound_is_reused_when_the_scene_has_it_and_moved_to_the_start_frame(tmp_path):
    maya = MayaRecorder(rig(MOUTH, "mira:"))
    audio = str(tmp_path / "line.wav")
    first = apply.key_document(maya, mouth_document(start=1001.0), audio=audio).sound
    again = apply.key_document(maya, mouth_document(start=1101.0), audio=f"{tmp_path}/./line.wav").sound
    assert again == first and list(maya.audio) == [first] and len(maya.named("sound")) == 1
    assert maya.audio[first]["offset"] == 1101.0
    other = apply.key_document(maya, mouth_document(start=1201.0), audio=str(tmp_path / "other.wav")).sound
    assert other != first and maya.audio[other] == {"filename": str(tmp_path / "other.wav"), "offset": 1201.0}
    flac = apply.key_document(maya, mouth_document(start=1301.0), audio=str(tmp_path / "line.flac"))
    assert flac.sound is None and len(maya.audio) == 2 and flac.keyed
    assert maya.named("warning")[-1][0][0] == "Audio2Rig: Maya's timeline plays .wav, .aif, .aiff files, not line.flac"


def test_the_timeline_sound_is_the_sliders_else_the_only_one():
    maya = MayaRecorder({})
    with pytest.raises(scene.SceneError, match="no sound node: put the line's sound on the time slider"):
        scene.timeline_sound(maya)
    maya.audio = {"a": {"filename": "a.wav", "offset": 1.0}}
    assert scene.timeline_sound(maya) == ("a", "a.wav", 1.0)
    maya.audio["b"] = {"filename": "b.wav", "offset": 12.0}
    with pytest.raises(scene.SceneError, match=r"2 sound nodes \(a, b\)"):
        scene.timeline_sound(maya, "timeControl1")
    maya.slider_sound = "b"
    assert scene.timeline_sound(maya, "timeControl1") == ("b", "b.wav", 12.0)


# --- Maya files ------------------------------------------------------------------------------------


def read_back(text: str, path: Path) -> dict[str, Curve]:
    """A Maya file through the project's own CLI (which must accept it) and reader."""
    path.write_text(text)
    listed = subprocess.run(
        [str(Path(sys.executable).parent / "a2r"), "curves", str(path), "--json"], capture_output=True, text=True
    )
    assert listed.returncode == 0, listed.stderr
    clip = read_curves(path)
    summary = json.loads(listed.stdout)
    assert {c["name"]: c["keys"] for c in summary["controllers"]} == {n: c.n_keys for n, c in clip.curves.items()}
    return clip.curves


@pytest.mark.parametrize("suffix", [".ma", ".anim"])
def test_maya_files_written_by_the_core_read_back_as_the_same_curves(tmp_path, suffix):
    from a2r_dcc import anim_text, maya_ascii

    document = document_of(every_tangent_type())
    writer = maya_ascii.document_text if suffix == ".ma" else anim_text.document_text
    curves = read_back(writer(document), tmp_path / f"curves{suffix}")
    want = engine_curves(document)
    assert list(curves) == list(want)
    for name, curve in curves.items():
        assert [(k.time, k.value, k.in_type, k.out_type) for k in curve.keys] == [
            (k.time, k.value, k.in_type, k.out_type) for k in want[name].keys
        ]
        assert [(k.tan_locked, k.weight_locked, k.breakdown) for k in curve.keys] == [
            (k.tan_locked, k.weight_locked, k.breakdown) for k in want[name].keys
        ]
        assert (curve.weighted, curve.kind, curve.pre_infinity, curve.post_infinity) == (
            want[name].weighted,
            want[name].kind,
            want[name].pre_infinity,
            want[name].post_infinity,
        )
        assert_same_curve(curve, want[name], name, tolerance=1e-12)


def test_a_plan_writes_as_ma_on_the_scenes_attributes(tmp_path):
    from a2r_dcc import maya_ascii

    maya = MayaRecorder(rig(MOUTH, "mira:"))
    done = apply.key_document(maya, mouth_document())
    curves = read_back(maya_ascii.plan_text(done.plan), tmp_path / "line.ma")
    assert list(curves) == list(done.keyed)
    for plug, curve in curves.items():
        assert_same_curve(curve, maya.engine_curve(plug), plug, tolerance=1e-12)


# --- the windows' forms, preferences, the shelf, the module ----------------------------------------


CHARACTERS = [
    {
        "character": "mira",
        "fps": 24.0,
        "emotions": ["neutral", "happy", "sad", "angry", "surprised", "fearful"],
        "regions": {"mouth": list(MOUTH[:3]), "tongue": [MOUTH[3]], "upper": list(UPPER)},
    }
]


def fake_a2r(tmp_path: Path, document: KeysDocument | None = None, error: str = "") -> Path:
    """An ``a2r`` executable that prints ``document`` as ``a2r animate --format json`` does (or fails with
    ``error`` as a2r does) and keeps the arguments it was given."""
    script = tmp_path / "a2r"
    printed = tmp_path / "printed.json"
    printed.write_text(keysdoc.dumps(document) if document else "")
    body = f"""#!{sys.executable}
import sys, pathlib
pathlib.Path({str(tmp_path / "args.json")!r}).write_text(__import__("json").dumps(sys.argv[1:]))
if {error!r}:
    sys.stderr.write("error: " + {error!r} + "\\n")
    sys.exit(2)
if sys.argv[1] == "characters":
    print({json.dumps(CHARACTERS)!r})
else:
    sys.stdout.write(pathlib.Path({str(printed)!r}).read_text())
"""
    script.write_text(body)
    script.chmod(0o755)
    return script


def test_the_form_is_the_request_a2r_animate_gets(tmp_path):
    from a2r_dcc.maya.dialog import Form

    audio = tmp_path / "line.wav"
    audio.write_bytes(b"")
    form = Form(
        character="mira",
        audio=f" {audio} ",
        emotions={"neutral": 0.0, "happy": 0.75, "sad": 0.25},
        smooth=3.5,
        rate=2,
        start_frame=1001.0,
        regions=("mouth", "upper"),
        frames="1010-1040",
    )
    args = form.request().arguments()
    assert args[:4] == ["animate", str(audio), "--character", "mira"]
    assert " ".join(args).count("--emotion") == 2 and "happy=0.75" in args and "sad=0.25" in args
    assert args[args.index("--smooth") + 1] == "3.5" and args[args.index("--rate") + 1] == "2"
    assert args[args.index("--start-frame") + 1] == "1001"
    assert [args[i + 1] for i, a in enumerate(args) if a == "--region"] == ["mouth", "upper"]
    assert form.retake_frames() == (1010.0, 1040.0)

    keyed = replace(form, emotion_keys="happy=1@1001 sad=1@1040", smooth=None)
    args = keyed.request().arguments()
    assert "happy=1@1001" in args and "sad=1@1040" in args and "happy=0.75" not in args and "--smooth" not in args


@pytest.mark.parametrize(
    "change, message",
    [
        ({"character": ""}, "pick a character"),
        ({"audio": ""}, "pick the line's audio file"),
        ({"audio": "nowhere.wav"}, "nowhere.wav: no such audio file"),
        ({"regions": ()}, "pick at least one region"),
        ({"emotion_keys": "happy=2@1001"}, "the weight must be between 0 and 1"),
    ],
)
def test_a_form_that_cannot_be_a_request_says_which_field(tmp_path, change, message):
    from a2r_dcc.maya.dialog import Form
    from a2r_dcc.runner import RunError

    audio = tmp_path / "line.wav"
    audio.write_bytes(b"")
    form = replace(Form(character="mira", audio=str(audio), regions=("mouth",)), **change)
    with pytest.raises(RunError, match=message):
        form.request()


def test_the_animate_button_keys_the_rig_with_the_lines_sound(tmp_path, monkeypatch):
    from a2r_dcc.maya.dialog import Form, animate_form

    document = mouth_document()
    monkeypatch.setenv("A2R_EXECUTABLE", str(fake_a2r(tmp_path, document)))  # the preference unset
    audio = tmp_path / "line.wav"
    audio.write_bytes(b"")
    maya = MayaRecorder(rig(MOUTH, "mira:"))
    form = Form(character="mira", audio=str(audio), regions=("mouth", "tongue"), start_frame=1001.0)
    done = animate_form(maya, form, project=str(tmp_path), slider="timeControl1")
    args = json.loads((tmp_path / "args.json").read_text())
    assert args[0] == "animate" and args[args.index("--root") + 1] == str(tmp_path)
    assert done.keyed == tuple(f"mira:{c}" for c in MOUTH) and maya.audio[done.sound]["offset"] == 1001.0
    for name, want in engine_curves(document).items():
        assert_same_curve(maya.engine_curve(f"mira:{name}"), want, name)


def test_a_failing_run_is_shown_in_one_line_and_touches_nothing(tmp_path):
    from a2r_dcc.maya.dialog import Form, animate_form, report

    script = fake_a2r(tmp_path, error="no model registered for 'mira' region 'mouth' (alias champion)")
    audio = tmp_path / "line.wav"
    audio.write_bytes(b"")
    maya = MayaRecorder(rig(MOUTH, "mira:"))
    with pytest.raises(Exception) as caught:
        animate_form(maya, Form(character="mira", audio=str(audio), regions=("mouth",)), executable=str(script))
    shown = report(maya, caught.value)
    assert shown == "no model registered for 'mira' region 'mouth' (alias champion)"
    assert maya.named("warning") == [((f"Audio2Rig: {shown}",), {})]
    assert maya.named("confirmDialog") == [((), {"title": "Audio2Rig", "message": shown, "button": ["OK"]})]
    assert maya.touched() == set() and not maya.named("undoInfo")


def test_a_bug_is_shown_in_one_line_too_with_its_traceback_in_the_script_editor(capsys):
    from a2r_dcc.maya.dialog import report

    try:
        {}["missing"]
    except KeyError as exc:
        shown = report(MayaRecorder({}), exc)
    assert shown == "KeyError: 'missing'" and "Traceback" in capsys.readouterr().err


def test_preferences_live_in_option_vars_and_an_empty_field_removes_its_own():
    from a2r_dcc.maya.dialog import preferences, save_preferences

    maya = MayaRecorder({})
    assert preferences(maya) == (None, None)
    save_preferences(maya, " /opt/a2r/bin/a2r ", "/shows/demo")
    assert preferences(maya) == ("/opt/a2r/bin/a2r", "/shows/demo")
    save_preferences(maya, "", "/shows/demo")
    assert preferences(maya) == (None, "/shows/demo") and "a2r_executable" not in maya.options


class ShelfRecorder:
    """Maya's shelf commands, over a dict of shelves and their buttons."""

    def __init__(self) -> None:
        self.shelves: dict[str, list[dict]] = {}
        self.parents: list[str] = []

    def eval(self, expression: str) -> str:  # maya.mel
        assert "$gShelfTopLevel" in expression
        return "ShelfLayout"

    def shelfLayout(self, name: str, exists: bool = False, query: bool = False, childArray: bool = False, parent=None):
        if exists:
            return name in self.shelves
        if query:
            return [f"{name}|button{i}" for i in range(len(self.shelves[name]))] or None
        self.shelves[name] = []
        self.parents.append(parent)
        return name

    def objectTypeUI(self, name: str) -> str:
        return "shelfButton"

    def shelfButton(self, name: str | None = None, query: bool = False, label=None, parent=None, **flags):
        if query:
            shelf, _, index = name.rpartition("|button")
            return self.shelves[shelf][int(index)]["label"]
        self.shelves[parent].append({"label": label, **flags})
        return f"{parent}|button{len(self.shelves[parent]) - 1}"


def test_the_shelf_gets_its_buttons_once():
    from a2r_dcc.maya import dialog, shelf

    maya = ShelfRecorder()
    assert shelf.install(maya, maya) == "Audio2Rig" and shelf.install(maya, maya) == "Audio2Rig"
    assert maya.parents == ["ShelfLayout"]
    buttons = maya.shelves["Audio2Rig"]
    assert [b["label"] for b in buttons] == ["A2R", "A2R out"]
    opened = []
    for button, window in zip(buttons, ("show", "show_export")):
        assert button["sourceType"] == "python"
        namespace = {}
        # the button's command, run with the windows replaced by a note of which one it opened
        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(dialog, window, lambda window=window: opened.append(window))
            exec(compile(button["command"], "shelf button", "exec"), namespace)
    assert opened == ["show", "show_export"]


def test_the_module_file_puts_the_package_and_the_start_up_script_on_maya_s_paths():
    """``dcc/`` on MAYA_MODULE_PATH: Maya reads each file there as a module description, its ``+`` line
    (module path relative to the file) then variables until a blank line; ``scripts/`` joins the paths."""
    folder = REPO / "dcc"
    assert [p.name for p in folder.iterdir() if p.is_file()] == ["a2r.mod"], "Maya reads every file here as a .mod"
    lines = (folder / "a2r.mod").read_text().splitlines()
    plus, *settings = lines
    words = plus.split()
    assert words[0] == "+" and len(words) == 4, "+ NAME VERSION PATH, a space after the +"
    module = (folder / words[3]).resolve()
    assert module.is_dir() and settings and all(line.strip() and not line.startswith("#") for line in settings)
    paths = [line.split("+:=", 1)[1] for line in settings if line.startswith("PYTHONPATH+:=")]
    assert any((module / p / "a2r_dcc" / "maya" / "__init__.py").is_file() for p in paths)
    user_setup = module / "scripts" / "userSetup.py"
    compile(user_setup.read_text(), str(user_setup), "exec")
    assert "evalDeferred" in user_setup.read_text()


def test_the_maya_tool_imports_without_maya_or_anything_installed():
    modules = ["a2r_dcc.maya." + m for m in ("apply", "scene", "export", "dialog", "shelf")]
    modules += ["a2r_dcc.maya_ascii", "a2r_dcc.anim_text"]
    code = (
        f"import sys; sys.path.insert(0, {str(REPO / 'dcc')!r}); "
        + "; ".join(f"import {m}" for m in modules)
        + "; assert not {'maya', 'numpy', 'a2r'} & set(sys.modules), sorted(sys.modules)"
    )
    done = subprocess.run([sys.executable, "-I", "-S", "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


# --- deliveries out of the scene -----------------------------------------------------------------------


def toy_scene(tmp_path: Path, sound_frame: float = 995.0) -> tuple[MayaRecorder, Path, list[dict]]:
    """A scene of the toy rig under the ``toy:`` namespace, keyed from 1001 with an animator's mixed tangents
    (``tests.deliveries.toy_clip``), its line's sound from ``sound_frame``; and a project of the toy rig with
    its characters as ``a2r characters --json`` lists them."""
    from a2r_dcc.runner import list_characters

    from tests.deliveries import TOY_RIG, toy_clip, write_audio, write_project

    root = write_project(tmp_path / "show")
    characters = list_characters(str(Path(sys.executable).parent / "a2r"), str(root))
    controllers = [c["name"] for c in TOY_RIG["controllers"]]
    maya = MayaRecorder(rig(controllers, "toy:"))
    apply.key_document(maya, document_of(toy_clip(48, seed=5, start=1001).curves, start_frame=1001.0))
    audio = tmp_path / "takes" / "toy_line.wav"
    audio.parent.mkdir()
    write_audio(audio, seconds=(1001 - sound_frame + 48) / FPS + 0.1, seed=5)
    maya.audio["toy_line"] = {"filename": str(audio), "offset": sound_frame}
    return maya, root, characters


@pytest.mark.integration
def test_an_exported_shot_is_accepted_by_a_real_ingest_as_the_scene_has_it(tmp_path, prefect_harness):
    import pandas as pd
    from a2r_dcc.maya.dialog import ExportForm, export_form

    from a2r.layout import ProjectPaths
    from flows.ingest import ingest

    maya, root, characters = toy_scene(tmp_path)
    maya.calls.clear()
    shots = root / "data" / "shots"
    for fmt in export.CURVES_FORMATS:
        form = ExportForm(
            character="toy", shots=str(shots), shot=f"sh_{fmt}", emotion="happy=0.7 sad=0.3", curves_format=fmt
        )
        done = export_form(maya, form, characters)
        assert done.folder == shots / "toy" / f"sh_{fmt}" and done.missing == ()
        assert sorted(p.name for p in done.folder.iterdir()) == ["audio.wav", f"curves.{fmt}", "shot.yaml"]
        assert (done.folder / "audio.wav").read_bytes() == Path(maya.audio["toy_line"]["filename"]).read_bytes()
        spec = yaml.safe_load((done.folder / "shot.yaml").read_text())
        assert spec == {"emotion": {"happy": 0.7, "sad": 0.3}, "fps": 24, "start_frame": 1001, "audio_offset_s": 0.25}
    assert maya.touched() == set() and not maya.named("undoInfo")  # an export only reads the scene

    [summary] = ingest(root=str(root), record_versions=False)
    assert summary.accepted == [f"sh_{fmt}" for fmt in sorted(export.CURVES_FORMATS)] and summary.quarantined == {}
    paths = ProjectPaths.at(root)
    frames = pd.read_parquet(paths.frames_table("toy"))
    shots_table = pd.read_parquet(paths.shots_table("toy")).set_index("shot")
    for fmt in export.CURVES_FORMATS:
        assert shots_table.loc[f"sh_{fmt}", "audio_offset_s"] == 0.25
        assert shots_table.loc[f"sh_{fmt}", "emotion_happy"] == pytest.approx(0.7)
        for controller in ("jaw_ctl.open", "lips_ctl.pucker", "brow_ctl.raise"):
            rows = frames[(frames["shot"] == f"sh_{fmt}") & (frames["controller"] == controller)]
            assert rows["frame"].tolist() == list(range(1001, 1049))
            scene_values = maya.engine_curve(f"toy:{controller}").sample(rows["frame"].to_numpy(float))
            np.testing.assert_allclose(rows["value"], scene_values, atol=1e-9, err_msg=f"{fmt} {controller}")


def test_an_export_refuses_a_shot_it_cannot_deliver_in_one_line(tmp_path):
    from a2r_dcc.delivery import DeliveryError

    maya, root, characters = toy_scene(tmp_path, sound_frame=1003.0)
    [toy] = characters
    shots = root / "data" / "shots"
    with pytest.raises(DeliveryError, match=r"the keys start at frame 1001, before the sound \(frame 1003\)"):
        export.export_shot(maya, toy, shots, "sh010", "happy")
    maya.audio["toy_line"]["offset"] = 1001.0
    with pytest.raises(DeliveryError, match="curves format 'fbx'"):
        export.export_shot(maya, toy, shots, "sh010", "happy", curves_format="fbx")
    with pytest.raises(DeliveryError, match="the scene runs at 24 fps, toy at 30 fps"):
        export.export_shot(maya, {**toy, "fps": 30.0}, shots, "sh010", "happy")
    with pytest.raises(DeliveryError, match="expected a label, or NAME=WEIGHT"):
        export.parse_emotion("happy=1.5")
    assert not (shots / "toy" / "sh010").exists()
    done = export.export_shot(maya, toy, shots, "sh010", "happy")
    assert yaml.safe_load((done.folder / "shot.yaml").read_text()) == {
        "emotion": "happy",
        "fps": 24,
        "start_frame": 1001,
    }
    with pytest.raises(DeliveryError, match="a delivery is there already"):
        export.export_shot(maya, toy, shots, "sh010", "happy")
    del maya.nodes["toy:tongue_ctl"]
    assert export.export_shot(maya, toy, shots, "sh011", "happy").missing == ("tongue_ctl.up",)
    bare = MayaRecorder(rig(["jaw_ctl.open"], "toy:"))
    with pytest.raises(scene.SceneError, match="no keys on toy's face controllers in this scene"):
        export.export_shot(bare, toy, shots, "sh020", "happy")


# --- a line animated by a trained model -------------------------------------------------------------


@pytest.mark.integration
def test_a_line_from_a_trained_model_keys_the_rig_as_animated_and_retakes_keep_the_rest(animatable_project, tmp_path):
    """Real ``a2r animate`` output, run as the dialog runs it (the executable here reads the project's bundles),
    keyed on a namespaced rig; its ``.ma`` re-read by the engine; then a retake of the mouth over some frames."""
    from a2r_dcc.maya_ascii import plan_text
    from a2r_dcc.runner import AnimateRequest, list_characters, run_animate

    root, _ = animatable_project
    held = [
        p.parent for p in (root / "data" / "shots" / "mira").glob("*/shot.yaml") if "holdout: true" in p.read_text()
    ]
    line = min((p / "audio.wav" for p in held), key=lambda p: p.stat().st_size)
    executable = tmp_path / "a2r"
    a2r = Path(sys.executable).parent / "a2r"
    bundles = root / "models"
    executable.write_text(
        f'#!/bin/sh\n[ "$1" = animate ] && exec "{a2r}" "$@" --bundles "{bundles}"\nexec "{a2r}" "$@"\n'
    )
    executable.chmod(0o755)
    [mira] = [c for c in list_characters(str(executable), str(root)) if c["character"] == "mira"]
    maya = MayaRecorder(rig(export.face_controllers(mira), "mira:"))

    request = AnimateRequest(character="mira", audio=str(line), emotions={"happy": 0.8}, start_frame=1001.0)
    document = run_animate(request, str(executable), str(root))
    done = apply.key_document(maya, document, audio=str(line), slider="timeControl1")
    assert done.missing == () and done.keyed == tuple(f"mira:{c}" for c in document.controllers)
    assert set(document.controllers) <= set(export.face_controllers(mira))  # the model's (moving) controllers
    assert maya.audio[done.sound]["offset"] == 1001.0 and maya.slider_sound == done.sound
    tangents = {(k.in_type, k.out_type, c.weighted) for c in document.controllers.values() for k in c.keys}
    assert tangents == {("fixed", "fixed", False)}  # what the engine emits
    want = engine_curves(document)
    for name, curve in want.items():
        assert_same_curve(maya.engine_curve(f"mira:{name}"), curve, name)
    for plug, curve in read_back(plan_text(done.plan), tmp_path / "line.ma").items():
        assert_same_curve(curve, want[plug.removeprefix("mira:")], plug, tolerance=1e-12)

    before = {plug: keys_of(maya, plug) for plug in maya.curves}
    old = {plug: maya.engine_curve(plug) for plug in maya.curves}
    retake = AnimateRequest(**{**request.__dict__, "emotions": {"sad": 1.0}, "regions": ("mouth",)})
    first, last = 1011.0, 1030.0
    mouth_keys = run_animate(retake, str(executable), str(root))
    assert set(mouth_keys.controllers) <= set(mira["regions"]["mouth"])
    redone = apply.key_document(maya, mouth_keys, frames=(first, last))
    mouth = {f"mira:{c}" for c in mouth_keys.controllers}
    assert set(redone.keyed) == mouth
    t = np.arange(1001.0, max(c.times[-1] for c in old.values()) + 1)
    for plug in before:
        if plug not in mouth:
            assert keys_of(maya, plug) == before[plug], f"{plug}: not in the retake's regions"
            continue
        new, was = maya.engine_curve(plug).sample(t), old[plug].sample(t)
        assert np.max(np.abs(new[(t <= first) | (t >= last)] - was[(t <= first) | (t >= last)])) < 1e-9, plug
    assert any(np.max(np.abs(maya.engine_curve(p).sample(t) - old[p].sample(t))) > 1e-3 for p in mouth), (
        "the retake changed nothing inside its frames"
    )


class WidgetRecorder:
    """Maya's UI commands, any of them: each call recorded, a widget made is named after its command, and a
    query answered from ``answers`` (by flag), so a window's code runs through as a click would run it."""

    def __init__(self, answers: dict[str, object]) -> None:
        self.answers = answers
        self.calls: list[tuple[str, tuple, dict]] = []

    def __getattr__(self, command: str):
        def call(*args, **flags):
            self.calls.append((command, args, flags))
            if flags.get("query") or flags.get("exists"):
                flag = next((f for f in flags if f not in ("query", "exists")), "exists")
                return self.answers.get(flag)
            return args[0] if args and flags.get("edit") else f"{command}{len(self.calls)}"

        return call

    def eval(self, expression: str) -> str:  # maya.mel
        return "timeControl1"


@pytest.mark.parametrize("window", ["AnimateWindow", "ExportWindow"])
def test_the_windows_list_the_characters_and_say_what_stops_a_click_in_one_line(tmp_path, monkeypatch, window):
    from a2r_dcc.maya import dialog

    monkeypatch.setenv("A2R_EXECUTABLE", str(fake_a2r(tmp_path)))
    ui = WidgetRecorder({"value": "mira", "text": "", "value1": 1001.0, "select": 1, "minTime": 1001.0})
    shown = getattr(dialog, window)(ui, ui)
    shown.show()
    labels = [flags.get("label") for command, _, flags in ui.calls if command == "menuItem"]
    assert labels == ["mira"]
    assert [flags["label"] for c, _, flags in ui.calls if c == "text" and flags.get("edit")] == [
        f"characters in {Path.cwd()}: mira"
    ]
    if window == "AnimateWindow":
        sliders = [flags["label"] for c, _, flags in ui.calls if c == "floatSliderGrp" and flags.get("edit")]
        assert sliders == CHARACTERS[0]["emotions"]
        assert [f["label"] for c, _, f in ui.calls if c == "checkBox"] == list(CHARACTERS[0]["regions"])
    ui.calls.clear()
    shown.run(shown.animate if window == "AnimateWindow" else shown.deliver)
    [status] = [flags["label"] for c, _, flags in ui.calls if c == "text" and flags.get("edit")]
    assert status == ("pick the line's audio file" if window == "AnimateWindow" else "name the shot")
    assert [c for c, _, _ in ui.calls if c in ("warning", "confirmDialog")] == ["warning", "confirmDialog"]
