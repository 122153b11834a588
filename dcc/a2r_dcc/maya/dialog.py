"""The Maya windows: the animator's (a line of dialogue to keys on the rig), the wrangler's (a shot as a delivery).

What a window holds is a :class:`Form` (or :class:`ExportForm`), plain values turned into the
core's request, retake range and name map here, so all but the widgets is tested without Maya.
Anything that stops a run (``a2r`` refusing the line, a name map that does not fit, the scene at
another frame rate) is shown in one line, in the window and in a dialog, never as a traceback.
Preferences (the ``a2r`` executable, the project folder) are Maya ``optionVar`` values; unset,
``$A2R_EXECUTABLE`` and ``$A2R_PROJECT`` are used (see :mod:`a2r_dcc.runner`).
"""

from __future__ import annotations

import os
import sys
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from ..delivery import DeliveryError
from ..keysdoc import KeysError
from ..names import MappingError, NameMap, load_name_map
from ..runner import (
    EMOTION_COUNT,
    ENV_EXECUTABLE,
    AnimateRequest,
    RunError,
    list_characters,
    parse_emotion_keys,
    project_folder,
)
from ..splice import parse_frames
from .apply import Applied, animate_line
from .export import CURVES_FORMATS, Exported, export_shot, parse_emotion

OPTION_EXECUTABLE = "a2r_executable"
OPTION_PROJECT = "a2r_project"
WINDOW = "a2rAnimateWindow"
EXPORT_WINDOW = "a2rExportWindow"
TITLE = "Audio2Rig"
RATES = ("ones", "twos", "threes")
AUDIO_FILTER = "Audio (*.wav *.flac *.ogg)"
# What a run can stop on, each said in one line (Maya's commands raise RuntimeError, a locked attribute say);
# anything else is a bug, also printed whole in the Script Editor for a report.
EXPECTED = (RuntimeError, MappingError, KeysError, DeliveryError, ValueError, OSError)


# --- what the windows hold --------------------------------------------------------------------------


def _name_map(path: str) -> NameMap | None:
    return load_name_map(path.strip()) if path.strip() else None


@dataclass(frozen=True)
class Form:
    """The animator's choices, as typed into the window."""

    character: str
    audio: str
    emotions: Mapping[str, float] = field(default_factory=dict)  # the sliders, by the character's emotion names
    emotion_keys: str = ""  # ``happy=1@1001 sad=1@1040``; when given, it replaces the sliders' constant mix
    smooth: float | None = None  # upper-face smoothing (frames); None: the model's own
    rate: int = 1
    start_frame: float = 1.0
    regions: tuple[str, ...] = ()
    frames: str = ""  # a retake of ``FIRST-LAST`` only; empty: the whole line
    name_map: str = ""  # a name map file; empty: the registry's names, in any namespace

    def request(self) -> AnimateRequest:
        """The ``a2r animate`` request; RunError for a field that cannot be one."""
        if not self.character:
            raise RunError("pick a character (none is listed: check the a2r executable and project in Preferences)")
        if not self.audio.strip():
            raise RunError("pick the line's audio file")
        if not os.path.isfile(self.audio.strip()):
            raise RunError(f"{self.audio.strip()}: no such audio file")
        if not self.regions:
            raise RunError("pick at least one region to animate")
        return AnimateRequest(
            character=self.character,
            audio=self.audio.strip(),
            emotions={name: weight for name, weight in self.emotions.items() if weight > 0},
            emotion_keys=parse_emotion_keys(self.emotion_keys) if self.emotion_keys.strip() else (),
            smooth=self.smooth,
            rate=self.rate,
            start_frame=self.start_frame,
            regions=self.regions,
        )

    def retake_frames(self) -> tuple[float, float] | None:
        """The retake's frame range, or None for the whole line."""
        return parse_frames(self.frames) if self.frames.strip() else None

    def names(self) -> NameMap | None:
        return _name_map(self.name_map)


@dataclass(frozen=True)
class ExportForm:
    """The wrangler's choices: which character, where the deliveries go, the shot's name and emotion."""

    character: str
    shots: str
    shot: str
    emotion: str
    curves_format: str = "ma"
    name_map: str = ""

    def names(self) -> NameMap | None:
        return _name_map(self.name_map)


def animate_form(
    cmds: Any, form: Form, *, executable: str | None = None, project: str | None = None, slider: str | None = None
) -> Applied:
    """What the Animate button does with the window's form."""
    request = form.request()  # before the name map: the fields the animator sees first
    return animate_line(
        cmds,
        request,
        name_map=form.names(),
        frames=form.retake_frames(),
        executable=executable,
        project=project,
        slider=slider,
    )


def export_form(cmds: Any, form: ExportForm, characters: list[dict], slider: str | None = None) -> Exported:
    """What the Deliver button does with the export window's form."""
    character = next((c for c in characters if c["character"] == form.character), None)
    if character is None:
        raise DeliveryError("pick a character (none is listed: check the a2r executable and project in Preferences)")
    if not form.shot.strip():
        raise DeliveryError("name the shot")
    return export_shot(
        cmds,
        character,
        form.shots,
        form.shot.strip(),
        parse_emotion(form.emotion),
        curves_format=form.curves_format,
        name_map=form.names(),
        slider=slider,
    )


def one_line(exc: BaseException) -> str:
    """An error as the one line the window shows."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    return lines[0] if lines else type(exc).__name__


def report(cmds: Any, exc: BaseException) -> str:
    """Show an error in one line (a warning and a dialog); a bug's traceback goes to the Script Editor only."""
    message = one_line(exc) if isinstance(exc, EXPECTED) else f"{type(exc).__name__}: {one_line(exc)}"
    if not isinstance(exc, EXPECTED):
        traceback.print_exception(type(exc), exc, exc.__traceback__, file=sys.stderr)
    cmds.warning(f"{TITLE}: {message}")
    cmds.confirmDialog(title=TITLE, message=message, button=["OK"])
    return message


def preferences(cmds: Any) -> tuple[str | None, str | None]:
    """(a2r executable, project folder) from Maya's preferences; None where unset (the runner then reads
    ``$A2R_EXECUTABLE`` / ``$A2R_PROJECT``)."""
    return tuple(
        (cmds.optionVar(query=name) or None) if cmds.optionVar(exists=name) else None
        for name in (OPTION_EXECUTABLE, OPTION_PROJECT)
    )


def save_preferences(cmds: Any, executable: str, project: str) -> None:
    """Keep the executable and project in Maya's preferences; an empty field removes its preference."""
    for name, value in ((OPTION_EXECUTABLE, executable.strip()), (OPTION_PROJECT, project.strip())):
        if value:
            cmds.optionVar(stringValue=(name, value))
        else:
            cmds.optionVar(remove=name)


# --- the windows (Maya's UI) ---------------------------------------------------------------------------


class _Window:
    """What both windows share: Maya's modules, the preferences fields and the character menu."""

    name = ""
    title = ""

    def __init__(self, cmds: Any, mel: Any) -> None:
        self.cmds, self.mel = cmds, mel
        self.characters: list[dict] = []

    def slider(self) -> str | None:
        """Maya's time slider (None in a session without its UI)."""
        return self.mel.eval("$a2rSlider = $gPlayBackSlider") or None

    def run(self, action: Callable[[], str]) -> None:
        """Run a button's action; its one-line result or error goes to the status line."""
        try:
            message = action()
        except Exception as exc:  # every failure reaches the animator as one line (see report)
            message = report(self.cmds, exc)
        self.cmds.text(self.status, edit=True, label=message)

    def build(self) -> None:
        c = self.cmds
        if c.window(self.name, exists=True):
            c.deleteUI(self.name)
        c.window(self.name, title=self.title, widthHeight=(480, 640))
        c.columnLayout(adjustableColumn=True, rowSpacing=4)
        executable, project = preferences(c)
        c.frameLayout(
            label="Preferences", collapsable=True, collapse=bool(executable or os.environ.get(ENV_EXECUTABLE))
        )
        self.executable = c.textFieldButtonGrp(
            label="a2r executable", text=executable or "", buttonLabel="...", adjustableColumn=2
        )
        c.textFieldButtonGrp(self.executable, edit=True, buttonCommand=lambda *_: self.browse(self.executable, 1))
        self.project = c.textFieldButtonGrp(
            label="Project folder", text=project or "", buttonLabel="...", adjustableColumn=2
        )
        c.textFieldButtonGrp(self.project, edit=True, buttonCommand=lambda *_: self.browse(self.project, 3))
        c.button(label="Save and list the characters again", command=lambda *_: self.save_and_reload())
        c.setParent("..")
        self.character = c.optionMenuGrp(label="Character", changeCommand=lambda *_: self.character_changed())

    def finish(self, button: str, action: Callable[[], str]) -> None:
        c = self.cmds
        c.button(label=button, height=36, command=lambda *_: self.run(action))
        self.status = c.text(label="", align="left")
        c.showWindow(self.name)
        self.run(self.load_characters)

    def browse(self, field: str, mode: int, file_filter: str | None = None) -> None:
        """A file (mode 1) or folder (mode 3) picker filling ``field``."""
        flags = {"fileFilter": file_filter} if file_filter else {}
        picked = self.cmds.fileDialog2(fileMode=mode, dialogStyle=2, **flags)
        if picked:
            self.cmds.textFieldButtonGrp(field, edit=True, text=picked[0])

    def field(self, name: str) -> str:
        return self.cmds.textFieldButtonGrp(name, query=True, text=True)

    def runner_settings(self) -> tuple[str | None, str | None]:
        """The executable and project typed in Preferences (None: the environment's)."""
        return self.field(self.executable).strip() or None, self.field(self.project).strip() or None

    def save_and_reload(self) -> None:
        save_preferences(self.cmds, self.field(self.executable), self.field(self.project))
        self.run(self.load_characters)

    def load_characters(self) -> str:
        c = self.cmds
        for item in c.optionMenuGrp(self.character, query=True, itemListLong=True) or ():
            c.deleteUI(item)
        self.characters = []  # an error below leaves the menu empty, not stale
        self.characters = list_characters(*self.runner_settings())
        for character in self.characters:
            c.menuItem(label=character["character"], parent=f"{self.character}|OptionMenu")
        self.character_changed()
        names = ", ".join(c["character"] for c in self.characters) or "none"
        return f"characters in {project_folder(self.runner_settings()[1])}: {names}"

    def chosen(self) -> dict | None:
        if not self.characters:
            return None
        name = self.cmds.optionMenuGrp(self.character, query=True, value=True)
        return next((c for c in self.characters if c["character"] == name), None)

    def character_changed(self) -> None:
        """Fields that depend on the character (sliders' names, regions)."""


class AnimateWindow(_Window):
    """The animator's window: a line's audio, emotions and settings, then keys on the rig."""

    name = WINDOW
    title = f"{TITLE}: animate a line"

    def show(self) -> None:
        c = self.cmds
        self.region_boxes: dict[str, str] = {}
        self.build()
        self.audio = c.textFieldButtonGrp(label="Audio", buttonLabel="Browse", adjustableColumn=2)
        c.textFieldButtonGrp(self.audio, edit=True, buttonCommand=lambda *_: self.browse(self.audio, 1, AUDIO_FILTER))
        c.frameLayout(label="Emotion")
        self.sliders = [
            c.floatSliderGrp(label=f"emotion {i + 1}", field=True, minValue=0.0, maxValue=1.0, value=0.0, step=0.05)
            for i in range(EMOTION_COUNT)
        ]
        self.emotion_keys = c.textFieldGrp(
            label="Keyed over time",
            adjustableColumn=2,
            annotation="e.g. happy=1@1001 sad=1@1040 (replaces the sliders)",
        )
        c.setParent("..")
        self.smooth_on = c.checkBoxGrp(label="Upper-face smoothing", label1="set (else the model's own)")
        self.smooth = c.floatSliderGrp(label="sigma (frames)", field=True, minValue=0.0, maxValue=10.0, value=2.0)
        self.rate = c.radioButtonGrp(label="Keys on", numberOfRadioButtons=3, labelArray3=list(RATES), select=1)
        start = c.playbackOptions(query=True, minTime=True)
        self.start = c.floatFieldGrp(label="Start frame", numberOfFields=1, value1=start)
        c.text(label="Regions", align="left")
        self.regions = c.rowLayout(numberOfColumns=8)
        c.setParent("..")
        self.frames = c.textFieldGrp(
            label="Retake frames", adjustableColumn=2, annotation="FIRST-LAST, e.g. 1010-1040; empty: the whole line"
        )
        self.name_map = c.textFieldButtonGrp(label="Name map file", buttonLabel="...", adjustableColumn=2)
        c.textFieldButtonGrp(self.name_map, edit=True, buttonCommand=lambda *_: self.browse(self.name_map, 1))
        self.finish("Animate", self.animate)

    def character_changed(self) -> None:
        c = self.cmds
        character = self.chosen() or {"emotions": [], "regions": {}}
        for i, slider in enumerate(self.sliders):
            named = i < len(character["emotions"])
            label = character["emotions"][i] if named else f"emotion {i + 1}"
            c.floatSliderGrp(slider, edit=True, label=label, enable=named)
        for child in c.rowLayout(self.regions, query=True, childArray=True) or ():
            c.deleteUI(child)
        self.region_boxes = {
            region: c.checkBox(label=region, value=True, parent=self.regions) for region in character["regions"]
        }

    def form(self) -> Form:
        c = self.cmds
        character = self.chosen() or {"character": "", "emotions": []}
        return Form(
            character=character["character"],
            audio=self.field(self.audio),
            emotions={
                name: c.floatSliderGrp(slider, query=True, value=True)
                for name, slider in zip(character["emotions"], self.sliders)
            },
            emotion_keys=c.textFieldGrp(self.emotion_keys, query=True, text=True),
            smooth=c.floatSliderGrp(self.smooth, query=True, value=True)
            if c.checkBoxGrp(self.smooth_on, query=True, value1=True)
            else None,
            rate=c.radioButtonGrp(self.rate, query=True, select=True),
            start_frame=c.floatFieldGrp(self.start, query=True, value1=True),
            regions=tuple(r for r, box in self.region_boxes.items() if c.checkBox(box, query=True, value=True)),
            frames=c.textFieldGrp(self.frames, query=True, text=True),
            name_map=self.field(self.name_map),
        )

    def animate(self) -> str:
        executable, project = self.runner_settings()
        return animate_form(
            self.cmds, self.form(), executable=executable, project=project, slider=self.slider()
        ).summary()


class ExportWindow(_Window):
    """The wrangler's window: the scene's shot as a delivery folder for ``a2r ingest``."""

    name = EXPORT_WINDOW
    title = f"{TITLE}: deliver a shot"

    def show(self) -> None:
        c = self.cmds
        self.build()
        self.shots = c.textFieldButtonGrp(label="Deliveries folder", buttonLabel="...", adjustableColumn=2)
        c.textFieldButtonGrp(self.shots, edit=True, buttonCommand=lambda *_: self.browse(self.shots, 3))
        scene_name = c.file(query=True, sceneName=True, shortName=True) or ""
        self.shot = c.textFieldGrp(label="Shot", text=os.path.splitext(scene_name)[0], adjustableColumn=2)
        self.emotion = c.textFieldGrp(label="Emotion", adjustableColumn=2, annotation="happy, or happy=0.7 sad=0.3")
        self.curves_format = c.radioButtonGrp(
            label="Curves", numberOfRadioButtons=3, labelArray3=[f"curves.{f}" for f in CURVES_FORMATS], select=1
        )
        self.name_map = c.textFieldButtonGrp(label="Name map file", buttonLabel="...", adjustableColumn=2)
        c.textFieldButtonGrp(self.name_map, edit=True, buttonCommand=lambda *_: self.browse(self.name_map, 1))
        self.finish("Deliver", self.deliver)

    def character_changed(self) -> None:
        project = self.runner_settings()[1]
        if not self.field(self.shots):
            self.cmds.textFieldButtonGrp(
                self.shots, edit=True, text=os.path.join(project_folder(project), "data", "shots")
            )

    def form(self) -> ExportForm:
        c = self.cmds
        character = self.chosen() or {"character": ""}
        return ExportForm(
            character=character["character"],
            shots=self.field(self.shots),
            shot=c.textFieldGrp(self.shot, query=True, text=True),
            emotion=c.textFieldGrp(self.emotion, query=True, text=True),
            curves_format=CURVES_FORMATS[c.radioButtonGrp(self.curves_format, query=True, select=True) - 1],
            name_map=self.field(self.name_map),
        )

    def deliver(self) -> str:
        return export_form(self.cmds, self.form(), self.characters, slider=self.slider()).summary()


def show() -> AnimateWindow:
    """Open the animator's window (the shelf button's command)."""
    from maya import cmds, mel

    window = AnimateWindow(cmds, mel)
    window.show()
    return window


def show_export() -> ExportWindow:
    """Open the wrangler's delivery window."""
    from maya import cmds, mel

    window = ExportWindow(cmds, mel)
    window.show()
    return window
