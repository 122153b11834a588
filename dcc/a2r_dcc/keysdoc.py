"""The ``a2r.keys/1`` document in plain Python: what ``a2r animate --format json`` prints, read and written.

Every key carries its resolved slopes (value per frame) on both sides whatever its tangent type,
so a DCC needs no tangent logic: it sets fixed tangents from the slopes, or passes the type on
where its own DCC has the same type. Checked here by hand (no jsonschema in a DCC's Python): a bad
document raises :class:`KeysError` naming the JSON path.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

FORMAT = "a2r.keys/1"
TANGENTS = ("fixed", "linear", "flat", "step", "stepnext", "spline", "clamped", "plateau", "auto", "slow", "fast")
INFINITIES = ("constant", "linear", "cycle", "cycleRelative", "oscillate")
KINDS = ("linear", "angular", "unitless")


class KeysError(ValueError):
    """A keys document that cannot be used: ``source: path: message``."""

    def __init__(self, source: str, where: str, message: str) -> None:
        self.source, self.where, self.message = source, where, message
        super().__init__(f"{source}: {where}: {message}" if where else f"{source}: {message}")


@dataclass(frozen=True)
class Key:
    """One key in scene frames; slopes are resolved (value per frame); weights are handle lengths in frames."""

    frame: float
    value: float
    in_slope: float = 0.0
    out_slope: float = 0.0
    in_type: str = "fixed"
    out_type: str = "fixed"
    in_weight: float | None = None  # weighted curves, fixed sides only
    out_weight: float | None = None
    tan_locked: bool = True
    weight_locked: bool = False
    breakdown: bool = False


@dataclass(frozen=True)
class Channel:
    """One controller's curve: keys in frame order and how it extends past them."""

    keys: tuple[Key, ...]
    weighted: bool = False
    pre_infinity: str = "constant"
    post_infinity: str = "constant"
    kind: str = "unitless"

    def with_keys(self, keys: tuple[Key, ...]) -> Channel:
        return replace(self, keys=tuple(keys))


@dataclass
class KeysDocument:
    """A whole ``a2r.keys/1`` document: curves by controller (``node.attr``) and what made them."""

    fps: float
    controllers: dict[str, Channel]
    character: str | None = None
    start_frame: float | None = None
    emotions: dict[str, float] = field(default_factory=dict)
    emotion_keys: list[dict[str, Any]] | None = None
    meta: dict[str, str] = field(default_factory=dict)

    @property
    def frame_range(self) -> tuple[float, float] | None:
        """First and last key over every controller, or None when there is no key."""
        frames = [k.frame for c in self.controllers.values() for k in c.keys]
        return (min(frames), max(frames)) if frames else None


# --- reading ----------------------------------------------------------------------------------


class _Checker:
    """Type checks that name the JSON path of what is wrong."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, where: str, message: str) -> None:
        raise KeysError(self.source, where, message)

    def number(self, obj: dict, name: str, where: str, default: float | None = None) -> float:
        if name not in obj:
            if default is None:
                self.fail(where, f"missing {name!r}")
            return default
        value = obj[name]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            self.fail(f"{where}.{name}", f"expected a finite number, got {value!r}")
        return float(value)

    def word(self, obj: dict, name: str, where: str, allowed: tuple[str, ...], default: str | None) -> str:
        if name not in obj and default is None:
            self.fail(where, f"missing {name!r}")
        value = obj.get(name, default)
        if value not in allowed:
            self.fail(f"{where}.{name}", f"{value!r} is not one of {', '.join(allowed)}")
        return value

    def flag(self, obj: dict, name: str, where: str, default: bool) -> bool:
        value = obj.get(name, default)
        if not isinstance(value, bool):
            self.fail(f"{where}.{name}", f"expected true or false, got {value!r}")
        return value

    def mapping(self, value: Any, where: str) -> dict:
        if not isinstance(value, dict):
            self.fail(where, f"expected an object, got {type(value).__name__}")
        return value


def _key(check: _Checker, entry: Any, where: str) -> Key:
    entry = check.mapping(entry, where)
    in_type = check.word(entry, "in_type", where, TANGENTS, None)
    out_type = check.word(entry, "out_type", where, TANGENTS, None)
    weights = {}
    for side in ("in_weight", "out_weight"):
        if side in entry:
            weights[side] = check.number(entry, side, where)
            if weights[side] <= 0:
                check.fail(f"{where}.{side}", "a handle length must be above 0")
    return Key(
        frame=check.number(entry, "frame", where),
        value=check.number(entry, "value", where),
        in_slope=check.number(entry, "in_slope", where),
        out_slope=check.number(entry, "out_slope", where),
        in_type=in_type,
        out_type=out_type,
        in_weight=weights.get("in_weight"),
        out_weight=weights.get("out_weight"),
        tan_locked=check.flag(entry, "tan_locked", where, True),
        weight_locked=check.flag(entry, "weight_locked", where, False),
        breakdown=check.flag(entry, "breakdown", where, False),
    )


def _channel(check: _Checker, entry: Any, where: str) -> Channel:
    entry = check.mapping(entry, where)
    keys_entry = entry.get("keys")
    if not isinstance(keys_entry, list):
        check.fail(f"{where}.keys", "expected a list of keys")
    keys = tuple(_key(check, k, f"{where}.keys[{i}]") for i, k in enumerate(keys_entry))
    for i in range(1, len(keys)):
        if keys[i].frame <= keys[i - 1].frame:
            check.fail(f"{where}.keys[{i}]", f"frame {keys[i].frame:g} is not after the previous key's")
    return Channel(
        keys=keys,
        weighted=check.flag(entry, "weighted", where, False),
        pre_infinity=check.word(entry, "pre_infinity", where, INFINITIES, "constant"),
        post_infinity=check.word(entry, "post_infinity", where, INFINITIES, "constant"),
        kind=check.word(entry, "kind", where, KINDS, "unitless"),
    )


def parse(doc: Any, source: str = "<keys>") -> KeysDocument:
    """A parsed JSON value as a :class:`KeysDocument`; raises :class:`KeysError` on anything wrong."""
    check = _Checker(source)
    doc = check.mapping(doc, "(document)")
    if doc.get("format") != FORMAT:
        check.fail("format", f"expected {FORMAT!r}, got {doc.get('format')!r}")
    fps = check.number(doc, "fps", "(document)")
    if fps <= 0:
        check.fail("fps", f"must be above 0, got {fps:g}")
    controllers = check.mapping(doc.get("controllers"), "controllers")
    emotions = check.mapping(doc.get("emotions", {}), "emotions")
    for name, weight in emotions.items():
        if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not 0 <= weight <= 1:
            check.fail(f"emotions.{name}", f"expected a weight in [0, 1], got {weight!r}")
    character = doc.get("character")
    if character is not None and not isinstance(character, str):
        check.fail("character", f"expected a name, got {character!r}")
    meta = check.mapping(doc.get("meta", {}), "meta")
    return KeysDocument(
        fps=fps,
        controllers={str(name): _channel(check, e, f"controllers.{name}") for name, e in controllers.items()},
        character=character,
        start_frame=check.number(doc, "start_frame", "(document)") if "start_frame" in doc else None,
        emotions={str(k): float(v) for k, v in emotions.items()},
        emotion_keys=doc.get("emotion_keys"),
        meta={str(k): str(v) for k, v in meta.items()},
    )


def _no_constants(name: str) -> float:
    raise ValueError(f"{name} is not a finite number")


def loads(text: str, source: str = "<keys>") -> KeysDocument:
    """A document from JSON text; syntax errors name the line."""
    try:
        return parse(json.loads(text, parse_constant=_no_constants), source)
    except json.JSONDecodeError as exc:
        raise KeysError(source, f"line {exc.lineno}", f"invalid JSON: {exc.msg} (column {exc.colno})") from None
    except (ValueError, RecursionError) as exc:
        if isinstance(exc, KeysError):
            raise
        raise KeysError(source, "", str(exc) or "too deeply nested") from None


def load(path: str | Path) -> KeysDocument:
    """A document from a file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise KeysError(str(path), "", f"cannot read: {exc}") from None
    return loads(text, str(path))


# --- writing ----------------------------------------------------------------------------------


def key_to_dict(key: Key, weighted: bool) -> dict[str, Any]:
    entry: dict[str, Any] = {
        "frame": key.frame,
        "value": key.value,
        "in_slope": key.in_slope,
        "out_slope": key.out_slope,
        "in_type": key.in_type,
        "out_type": key.out_type,
    }
    if weighted and key.in_type == "fixed" and key.in_weight is not None:
        entry["in_weight"] = key.in_weight
    if weighted and key.out_type == "fixed" and key.out_weight is not None:
        entry["out_weight"] = key.out_weight
    if not key.tan_locked:
        entry["tan_locked"] = False
    if key.weight_locked:
        entry["weight_locked"] = True
    if key.breakdown:
        entry["breakdown"] = True
    return entry


def channel_to_dict(channel: Channel) -> dict[str, Any]:
    """One controller's entry: its settings and keys."""
    return {
        "kind": channel.kind,
        "weighted": channel.weighted,
        "pre_infinity": channel.pre_infinity,
        "post_infinity": channel.post_infinity,
        "keys": [key_to_dict(k, channel.weighted) for k in channel.keys],
    }


def to_dict(doc: KeysDocument) -> dict[str, Any]:
    """The JSON value of a document, in the order ``a2r`` writes it."""
    out: dict[str, Any] = {"format": FORMAT, "character": doc.character, "fps": doc.fps}
    if doc.start_frame is not None:
        out["start_frame"] = doc.start_frame
    out["emotions"] = dict(doc.emotions)
    if doc.emotion_keys:
        out["emotion_keys"] = doc.emotion_keys
    if doc.meta:
        out["meta"] = dict(doc.meta)
    out["controllers"] = {name: channel_to_dict(c) for name, c in doc.controllers.items()}
    return out


def dumps(doc: KeysDocument) -> str:
    """The document as JSON text (floats written exactly)."""
    return json.dumps(to_dict(doc), indent=1, allow_nan=False) + "\n"
