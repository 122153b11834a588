"""A finished shot out of a DCC, as a delivery folder that ``a2r ingest`` takes as it is.

The folder holds the curves (``curves.json`` in ``a2r.keys/1``, or a Maya ``curves.ma`` /
``curves.anim`` the caller renders), the line's audio copied byte for byte as ``audio.<ext>``, and
``shot.yaml`` with the emotion and the timing. It is written beside its final place and renamed
into it, so a wrangler's export never leaves half a shot for an ingest to find; an existing
delivery is never overwritten.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path

from .keysdoc import KeysDocument, dumps

AUDIO_SUFFIXES = (".wav", ".flac", ".ogg")
CURVES_NAMES = ("curves.json", "curves.ma", "curves.anim")
_SHOT_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


class DeliveryError(ValueError):
    """A delivery that cannot be written; the message is one line."""


def _yaml_scalar(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise DeliveryError(f"{value!r} is not a finite number")
        return repr(value)
    return json.dumps(str(value))  # a JSON string is a YAML string


def shot_yaml(
    emotion: str | Mapping[str, float],
    fps: float | None = None,
    start_frame: int | None = None,
    audio_offset_s: float = 0.0,
) -> str:
    """The text of ``shot.yaml`` (a label or weights; the timing only where it is given)."""
    if isinstance(emotion, str):
        if not emotion:
            raise DeliveryError("the shot needs an emotion label or weights")
        lines = [f"emotion: {_yaml_scalar(emotion)}"]
    else:
        weights = {k: float(v) for k, v in emotion.items() if v > 0}
        if not weights:
            raise DeliveryError("the shot needs an emotion: every weight is 0")
        lines = ["emotion:"] + [f"  {_yaml_scalar(k)}: {_yaml_scalar(w)}" for k, w in weights.items()]
    if fps is not None:
        lines.append(f"fps: {_yaml_scalar(float(fps) if fps != int(fps) else int(fps))}")
    if start_frame is not None:
        lines.append(f"start_frame: {int(start_frame)}")
    if audio_offset_s:
        lines.append(f"audio_offset_s: {_yaml_scalar(float(audio_offset_s))}")
    return "\n".join(lines) + "\n"


def write_delivery(
    folder: str | Path,
    audio: str | Path,
    shot: str,
    curves: KeysDocument | tuple[str, str],
) -> Path:
    """Write the delivery ``folder`` (``<shots>/<character>/<shot>``) and return it.

    ``curves`` is a keys document (written as ``curves.json``) or ``(file name, text)`` for a Maya
    file the caller rendered. ``shot`` is the text of ``shot.yaml`` (see :func:`shot_yaml`).
    """
    folder = Path(folder)
    if not _SHOT_NAME.match(folder.name):
        raise DeliveryError(f"{folder.name!r}: a shot name is letters, digits, '_', '-' and '.'")
    if folder.exists():
        raise DeliveryError(f"{folder}: a delivery is there already; it is never overwritten")
    audio = Path(audio)
    if audio.suffix.lower() not in AUDIO_SUFFIXES:
        raise DeliveryError(f"{audio}: the audio must be {', '.join(AUDIO_SUFFIXES)}, got {audio.suffix or '(none)'}")
    if not audio.is_file():
        raise DeliveryError(f"{audio}: no such audio file")
    name, text = ("curves.json", dumps(curves)) if isinstance(curves, KeysDocument) else curves
    if name not in CURVES_NAMES:
        raise DeliveryError(f"{name!r}: the curves file is one of {', '.join(CURVES_NAMES)}")
    folder.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    try:
        shutil.copyfile(audio, staging / f"audio{audio.suffix.lower()}")
        (staging / name).write_text(text, encoding="utf-8")
        (staging / "shot.yaml").write_text(shot, encoding="utf-8")
        os.chmod(staging, 0o755)
        os.rename(staging, folder)
    except OSError as exc:
        shutil.rmtree(staging, ignore_errors=True)
        raise DeliveryError(f"{folder}: cannot write the delivery: {exc.strerror or exc}") from None
    return folder
