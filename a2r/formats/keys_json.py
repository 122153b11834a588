"""The ``a2r.keys/1`` JSON interchange: what the CLI prints for DCC tools and the add-ons apply.

Slopes are written resolved (value per frame) for every key, so a DCC tool needs no tangent
logic of its own; on reading, only fixed sides take their slope from the file, every other side
is recomputed from its type, which gives back the same curve.
"""

from __future__ import annotations

import json
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

import jsonschema
from a2r_dcc import keysdoc

from a2r.atomic import write_text_atomic
from a2r.curves import Clip, Curve, CurveKind, Infinity, Key, Tangent
from a2r.formats.errors import ParseError, read_text

FORMAT = keysdoc.FORMAT
_META_KEYS = ("character", "start_frame", "emotions", "emotion_keys")


@cache
def schema() -> dict[str, Any]:
    """The JSON Schema of the format (shipped in ``a2r/schemas/keys-1.json``)."""
    return json.loads(resources.files("a2r").joinpath("schemas/keys-1.json").read_text(encoding="utf-8"))


def curve_to_json(curve: Curve) -> dict[str, Any]:
    """One controller's entry: settings and keys with resolved slopes (written by the DCC core, which
    reads the format in the DCCs, so the two never disagree on it)."""
    in_slope, out_slope, in_len, out_len = curve.tangents()

    def fixed_weight(kind: Tangent, length: float) -> float | None:
        return float(length) if curve.weighted and kind is Tangent.FIXED else None

    keys = tuple(
        keysdoc.Key(
            frame=k.time,
            value=k.value,
            in_slope=float(in_slope[i]),
            out_slope=float(out_slope[i]),
            in_type=k.in_type.value,
            out_type=k.out_type.value,
            in_weight=fixed_weight(k.in_type, in_len[i]),
            out_weight=fixed_weight(k.out_type, out_len[i]),
            tan_locked=k.tan_locked,
            weight_locked=k.weight_locked,
            breakdown=k.breakdown,
        )
        for i, k in enumerate(curve.keys)
    )
    channel = keysdoc.Channel(
        keys,
        weighted=curve.weighted,
        pre_infinity=curve.pre_infinity.value,
        post_infinity=curve.post_infinity.value,
        kind=curve.kind.value,
    )
    return keysdoc.channel_to_dict(channel)


def to_document(
    clip: Clip, character: str | None = None, emotions: dict[str, float] | None = None, start_frame: float | None = None
) -> dict[str, Any]:
    """The whole interchange document for a clip."""
    doc: dict[str, Any] = {"format": FORMAT, "character": character or clip.meta.get("character"), "fps": clip.fps}
    if start_frame is None and "start_frame" in clip.meta:
        start_frame = float(clip.meta["start_frame"])
    doc["start_frame"] = start_frame if start_frame is not None else clip.frame_range[0]
    if emotions is None and "emotions" in clip.meta:
        emotions = json.loads(clip.meta["emotions"])
    doc["emotions"] = emotions or {}
    if "emotion_keys" in clip.meta:
        doc["emotion_keys"] = json.loads(clip.meta["emotion_keys"])
    extra = {k: v for k, v in clip.meta.items() if k not in _META_KEYS}
    if extra:
        doc["meta"] = extra
    doc["controllers"] = {name: curve_to_json(curve) for name, curve in clip.curves.items()}
    return doc


def _curve_from_json(entry: dict[str, Any]) -> Curve:
    weighted = bool(entry.get("weighted", False))
    frames = [float(k["frame"]) for k in entry["keys"]]
    keys = []
    for i, k in enumerate(entry["keys"]):
        in_type, out_type = Tangent(k["in_type"]), Tangent(k["out_type"])
        # A weighted fixed side with no weight gets its span's length, as every other side does (and the
        # DCC core reads it so): the handle a third of the way along.
        before = frames[i] - frames[i - 1] if i > 0 else None
        after = frames[i + 1] - frames[i] if i + 1 < len(frames) else None
        in_vec = out_vec = None
        if in_type is Tangent.FIXED:
            length = float(k.get("in_weight", before or after or 1.0)) if weighted else 1.0
            in_vec = (length, float(k["in_slope"]) * length)
        if out_type is Tangent.FIXED:
            length = float(k.get("out_weight", after or before or 1.0)) if weighted else 1.0
            out_vec = (length, float(k["out_slope"]) * length)
        keys.append(
            Key(
                float(k["frame"]),
                float(k["value"]),
                in_type,
                out_type,
                in_vec,
                out_vec,
                tan_locked=bool(k.get("tan_locked", True)),
                weight_locked=bool(k.get("weight_locked", False)),
                breakdown=bool(k.get("breakdown", False)),
            )
        )
    return Curve(
        tuple(keys),
        weighted=weighted,
        pre_infinity=Infinity(entry.get("pre_infinity", "constant")),
        post_infinity=Infinity(entry.get("post_infinity", "constant")),
        kind=CurveKind(entry.get("kind", "unitless")),
    )


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not a finite number")


def from_document(doc: Any, path: str | Path = "<keys>") -> Clip:
    """Validate a parsed document against the schema and build the clip."""
    errors = sorted(jsonschema.Draft202012Validator(schema()).iter_errors(doc), key=lambda e: list(e.absolute_path))
    if errors:
        first = errors[0]
        where = (
            "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in first.absolute_path).lstrip(".")
            or "(document)"
        )
        raise ParseError(path, None, f"{where}: {first.message}")
    curves = {}
    for name, entry in doc["controllers"].items():
        try:
            curves[name] = _curve_from_json(entry)
        except ValueError as exc:
            raise ParseError(path, None, f"controllers.{name}: {exc}") from None
    meta = dict(doc.get("meta", {}))
    if doc.get("character"):
        meta["character"] = doc["character"]
    if "start_frame" in doc:
        meta["start_frame"] = repr(float(doc["start_frame"]))
    if doc.get("emotions"):
        meta["emotions"] = json.dumps(doc["emotions"], sort_keys=True)
    if doc.get("emotion_keys"):
        meta["emotion_keys"] = json.dumps(doc["emotion_keys"])
    return Clip(float(doc["fps"]), curves, meta)


def read(path: str | Path) -> Clip:
    """Read an ``a2r.keys/1`` file; syntax errors name the line, schema errors the JSON path."""
    path = Path(path)
    text = read_text(path)
    try:
        doc = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as exc:
        raise ParseError(path, exc.lineno, f"invalid JSON: {exc.msg} (column {exc.colno})") from None
    except ValueError as exc:
        raise ParseError(path, None, str(exc)) from None
    return from_document(doc, path)


def dumps(clip: Clip, **kwargs: Any) -> str:
    """The document as JSON text (floats written exactly)."""
    return json.dumps(to_document(clip, **kwargs), indent=1, allow_nan=False) + "\n"


def write(clip: Clip, path: str | Path) -> None:
    """Write the document atomically."""
    write_text_atomic(path, dumps(clip))
