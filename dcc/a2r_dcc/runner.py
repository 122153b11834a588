"""Running ``a2r animate`` from inside a DCC: the command line, and its one-line errors.

The DCC never imports the engine (torch and numpy do not load in every DCC's Python): it runs the
configured ``a2r`` executable, which prints the ``a2r.keys/1`` document on stdout and, when it
cannot animate, one line on stderr with exit code 2. The executable comes from the tool's
preferences, else ``$A2R_EXECUTABLE``, else ``a2r`` on the PATH; the project (registry, model
cache) from the preferences, else ``$A2R_PROJECT``, else the current folder.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from .keysdoc import KeysDocument, KeysError, loads

ENV_EXECUTABLE = "A2R_EXECUTABLE"
ENV_PROJECT = "A2R_PROJECT"
EMOTION_COUNT = 6  # the sliders a dialog shows; a character's registry names them


class RunError(RuntimeError):
    """``a2r animate`` could not give keys; the message is one line for the DCC's UI."""


@dataclass(frozen=True)
class AnimateRequest:
    """What an animator picks in the dialog, as ``a2r animate`` options."""

    character: str
    audio: str
    emotions: Mapping[str, float] = field(default_factory=dict)  # a constant mix
    emotion_keys: Sequence[tuple[float, Mapping[str, float]]] = ()  # (scene frame, mix): keyed over the line
    smooth: float | None = None  # frames of upper-face smoothing; None: the model's own
    rate: int = 1
    start_frame: float = 1.0
    regions: Sequence[str] = ()  # none: every region
    min_change: float = 0.0
    flat_below: float = 0.0
    alias: str = "champion"

    def arguments(self) -> list[str]:
        """The ``a2r animate`` arguments after the executable."""
        args = ["animate", self.audio, "--character", self.character, "--format", "json"]
        if self.emotion_keys:
            for frame, mix in self.emotion_keys:
                args += [arg for e, w in mix.items() for arg in ("--emotion", f"{e}={w:g}@{frame:g}")]
        else:
            args += [arg for e, w in self.emotions.items() if w > 0 for arg in ("--emotion", f"{e}={w:g}")]
        if self.smooth is not None:
            args += ["--smooth", f"{self.smooth:g}"]
        args += ["--rate", str(self.rate), "--start-frame", f"{self.start_frame:g}"]
        args += [arg for r in self.regions for arg in ("--region", r)]
        if self.min_change:
            args += ["--min-change", f"{self.min_change:g}"]
        if self.flat_below:
            args += ["--flat-below", f"{self.flat_below:g}"]
        if self.alias != "champion":
            args += ["--alias", self.alias]
        return args


_EMOTION_KEY = re.compile(r"^([A-Za-z_][\w-]*)=([0-9]*\.?[0-9]+)@(-?[0-9]*\.?[0-9]+)$")


def parse_emotion_keys(text: str) -> list[tuple[float, dict[str, float]]]:
    """``happy=1@1001 sad=0.8@1040`` (spaces or commas between) as mixes keyed at scene frames, in order."""
    by_frame: dict[float, dict[str, float]] = {}
    for item in re.split(r"[\s,]+", text.strip()):
        if not item:
            continue
        match = _EMOTION_KEY.match(item)
        if not match:
            raise RunError(f"emotion key {item!r}: expected NAME=WEIGHT@FRAME, e.g. happy=1@1001")
        weight = float(match[2])
        if not 0 <= weight <= 1:
            raise RunError(f"emotion key {item!r}: the weight must be between 0 and 1")
        by_frame.setdefault(float(match[3]), {})[match[1]] = weight
    return sorted(by_frame.items())


def find_executable(configured: str | None = None) -> str:
    """The ``a2r`` to run: the configured path, else ``$A2R_EXECUTABLE``, else the PATH's."""
    chosen = configured or os.environ.get(ENV_EXECUTABLE) or shutil.which("a2r")
    if not chosen:
        raise RunError(f"no a2r executable: set its path in the tool's preferences or in ${ENV_EXECUTABLE}")
    if not (os.path.isfile(chosen) and os.access(chosen, os.X_OK)):
        raise RunError(f"a2r executable {chosen!r} is not an executable file")
    return chosen


def project_folder(configured: str | None = None) -> str:
    """The project the models come from: configured, else ``$A2R_PROJECT``, else the current folder."""
    return configured or os.environ.get(ENV_PROJECT) or os.getcwd()


def _run(command: list[str], timeout_s: float) -> str:
    """stdout of a successful run; else a :class:`RunError` with the tool's last stderr line."""
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=timeout_s, check=False)
    except subprocess.TimeoutExpired:
        raise RunError(f"a2r {command[1]} took more than {timeout_s:g} s and was stopped") from None
    except OSError as exc:
        raise RunError(f"cannot run {command[0]}: {exc.strerror or exc}") from None
    if done.returncode != 0:
        # the last line that says something: a usage error ends in a box's border
        lines = [line.strip() for line in done.stderr.splitlines() if any(c.isalnum() for c in line)]
        raise RunError(lines[-1].removeprefix("error: ") if lines else f"a2r {command[1]}: exit code {done.returncode}")
    return done.stdout


def list_characters(executable: str | None = None, project: str | None = None) -> list[dict]:
    """The project's characters (``a2r characters --json``): name, fps, emotions, regions and controllers."""
    text = _run([find_executable(executable), "characters", "--json", "--root", project_folder(project)], 120.0)
    try:
        rows = json.loads(text)
    except ValueError as exc:
        raise RunError(f"a2r characters printed no JSON: {exc}") from None
    return rows


def run_animate(
    request: AnimateRequest,
    executable: str | None = None,
    project: str | None = None,
    timeout_s: float = 900.0,
) -> KeysDocument:
    """Keys for the request from ``a2r animate``; any failure is a :class:`RunError` of one line."""
    command = [find_executable(executable), *request.arguments(), "--root", project_folder(project)]
    text = _run(command, timeout_s)
    try:
        return loads(text, "a2r animate")
    except KeysError as exc:
        raise RunError(str(exc)) from None
