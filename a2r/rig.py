"""The character registry: ``registry/<character>.yaml`` loaded into a validated ``Character``.

A registry file names the rig's controllers (``node.attr`` with their range), the emotions the
character's shots are labelled with, and the face regions the models are trained on, each a list
of ``fnmatch`` globs over the controller names plus region settings. Every controller belongs to
exactly one region or is listed under ``unused``. Any error names the file, the line and the key
path, e.g. ``registry/mira.yaml:12: regions.mouth.controllers[1]: glob 'jaw*' matches no
controller``.
"""

from __future__ import annotations

import difflib
import re
import types
import typing
from fnmatch import fnmatchcase
from pathlib import Path
from typing import Annotated, NamedTuple, Self

import yaml
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, StringConstraints, ValidationError, model_validator

__all__ = ["Character", "Controller", "Region", "RegistryError", "Issue", "load_character", "load_registry"]

_NAME = re.compile(r"[a-z][a-z0-9_]*")
_CONTROLLER = re.compile(r"[A-Za-z_][\w:]*\.[A-Za-z_]\w*")


def _check_name(value: str) -> str:
    if not _NAME.fullmatch(value):
        raise ValueError(f"{value!r} is not a valid name: lower case letters, digits and '_', starting with a letter")
    return value


def _check_controller_name(value: str) -> str:
    if not _CONTROLLER.fullmatch(value):
        raise ValueError(f"{value!r} is not a rig attribute 'node.attr' (the node may carry namespaces 'ns:node')")
    return value


Name = Annotated[str, AfterValidator(_check_name)]
"""Character, region and emotion names: they end up in file names and MLflow tags."""

ControllerName = Annotated[str, AfterValidator(_check_controller_name)]
"""A rig attribute ``node.attr``; the node may carry Maya namespaces (``ns:node.attr``)."""

Glob = Annotated[str, StringConstraints(min_length=1)]
Loc = tuple[str | int, ...]


class _LocatedError(ValueError):
    """A check that fails at a known place below the model being validated."""

    def __init__(self, loc: Loc, message: str) -> None:
        self.loc = loc
        self.message = message
        super().__init__(f"{_key_path(loc)}: {message}" if loc else message)


class _Model(BaseModel):
    """Strict, immutable, and unknown keys are errors."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, use_attribute_docstrings=True)


class Controller(_Model):
    """One animatable rig attribute and its range (and optional rest value) in its own units."""

    name: ControllerName
    min: float = Field(allow_inf_nan=False)
    max: float = Field(allow_inf_nan=False)
    default: float | None = Field(default=None, allow_inf_nan=False)

    @model_validator(mode="after")
    def _check_range(self) -> Self:
        if self.min >= self.max:
            raise _LocatedError(("max",), f"max {self.max:g} must be greater than min {self.min:g}")
        if self.default is not None and not self.min <= self.default <= self.max:
            raise _LocatedError(("default",), f"default {self.default:g} is outside [{self.min:g}, {self.max:g}]")
        return self


class Region(_Model):
    """A face region trained as its own set of nets: controller globs plus region settings."""

    controllers: list[Glob] = Field(min_length=1)
    smooth_sigma: float = Field(default=0.0, ge=0.0, allow_inf_nan=False)
    """Gaussian smoothing of the region's dense curves at inference, in frames (0: none)."""
    emotion_content: bool = False
    """Whether the region carries emotion, so evaluation's ``emotion_accuracy`` applies to it."""


class Character(_Model):
    """A character's rig as the face models see it: fps, emotions, controllers and regions."""

    character: Name
    fps: float = Field(gt=0, allow_inf_nan=False)
    emotions: list[Name] = Field(min_length=1)
    controllers: list[Controller] = Field(min_length=1)
    regions: dict[Name, Region] = Field(min_length=1)
    unused: list[Glob] = Field(default_factory=list)
    """Globs of rig controllers the face models never touch (eye aims, head, props...)."""

    @model_validator(mode="after")
    def _check_names_and_regions(self) -> Self:
        _first_duplicate([(("emotions", i), e) for i, e in enumerate(self.emotions)], "emotion")
        _first_duplicate([(("controllers", i, "name"), c.name) for i, c in enumerate(self.controllers)], "controller")
        names = [c.name for c in self.controllers]
        owner: dict[str, tuple[str, Loc]] = {}
        groups = [(f"region {r!r}", ("regions", r, "controllers"), reg.controllers) for r, reg in self.regions.items()]
        groups.append(("unused", ("unused",), self.unused))
        for label, loc, globs in groups:
            for i, glob in enumerate(globs):
                matched = [n for n in names if fnmatchcase(n, glob)]
                if not matched:
                    raise _LocatedError((*loc, i), f"glob {glob!r} matches no controller")
                for name in matched:
                    first_label, first_loc = owner.setdefault(name, (label, (*loc, i)))
                    if first_label != label:
                        via = f" (matched by {glob!r})" if glob != name else ""
                        raise _LocatedError(
                            (*loc, i),
                            f"controller {name!r}{via} is already in {first_label} ({_key_path(first_loc)}); "
                            "a controller belongs to one region",
                        )
        for i, name in enumerate(names):
            if name not in owner:
                message = f"controller {name!r} is in no region; add it to a region or to 'unused'"
                raise _LocatedError(("controllers", i, "name"), message)
        return self

    def region_controllers(self, region: str) -> list[str]:
        """The controllers of ``region``, in rig order; KeyError for an unknown region."""
        if region not in self.regions:
            raise KeyError(f"character {self.character!r} has no region {region!r}; regions: {', '.join(self.regions)}")
        globs = self.regions[region].controllers
        return [c.name for c in self.controllers if any(fnmatchcase(c.name, g) for g in globs)]

    def controller(self, name: str) -> Controller:
        """The controller called ``name``; KeyError if the rig has none."""
        for controller in self.controllers:
            if controller.name == name:
                return controller
        raise KeyError(f"character {self.character!r} has no controller {name!r}")


def _first_duplicate(items: list[tuple[Loc, str]], what: str) -> None:
    seen: dict[str, Loc] = {}
    for loc, value in items:
        if value in seen:
            raise _LocatedError(loc, f"duplicate {what} {value!r} (first at {_key_path(seen[value])})")
        seen[value] = loc


class Issue(NamedTuple):
    """One problem in a registry file: its line (1-based, or None), key path and message."""

    line: int | None
    key: str
    message: str


class RegistryError(ValueError):
    """A registry file that is not a valid character: one ``file:line: key: message`` per issue."""

    def __init__(self, path: str | Path, issues: list[Issue]) -> None:
        self.path = Path(path)
        self.issues = issues
        super().__init__("\n".join(_format_issue(self.path, issue) for issue in issues))


def _format_issue(path: Path, issue: Issue) -> str:
    where = f"{path}:{issue.line}" if issue.line is not None else str(path)
    return f"{where}: {issue.key}: {issue.message}" if issue.key else f"{where}: {issue.message}"


def _key_path(loc: Loc) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def load_character(path: str | Path) -> Character:
    """Load and validate one registry file; RegistryError names the file, line and key on bad input."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise RegistryError(path, [Issue(None, "", f"not UTF-8 text ({exc.reason} at byte {exc.start})")]) from None
    data, lines = _parse_yaml(path, text)
    try:
        character = Character.model_validate(data)
    except ValidationError as exc:
        raise RegistryError(path, [_issue(err, lines) for err in exc.errors()]) from None
    if character.character != path.stem:
        message = f"name {character.character!r} does not match the file name {path.name!r}"
        raise RegistryError(path, [Issue(_line(("character",), lines), "character", message)])
    return character


def load_registry(directory: str | Path) -> dict[str, Character]:
    """Load every ``<character>.yaml`` of a registry directory, keyed by character name."""
    directory = Path(directory)
    if not directory.is_dir():
        raise FileNotFoundError(f"{directory}: no such registry directory")
    return {path.stem: load_character(path) for path in sorted(directory.glob("*.yaml"))}


# --- YAML with line numbers -------------------------------------------------------------------


def _parse_yaml(path: Path, text: str, expected: str = "a character mapping") -> tuple[object, dict[Loc, int]]:
    """The document's data and the 1-based line of every key path; syntax errors and duplicate keys raise.

    Also used for other YAML files (``a2r.shots`` reads ``shot.yaml`` with it): ``expected`` says
    what an empty file should have held.
    """
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            raise RegistryError(path, [Issue(1, "", f"file is empty; expected {expected}")])
        lines: dict[Loc, int] = {(): node.start_mark.line + 1}
        _index(path, loader, node, (), lines)
        data = loader.construct_document(node)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        detail = "; ".join(p for p in (exc.context, exc.problem) if p)
        line = mark.line + 1 if mark else None
        raise RegistryError(path, [Issue(line, "", f"YAML syntax error: {detail}")]) from None
    except yaml.YAMLError as exc:
        raise RegistryError(path, [Issue(None, "", f"YAML error: {exc}")]) from None
    finally:
        loader.dispose()
    return data, lines


def _index(path: Path, loader: yaml.SafeLoader, node: yaml.Node, loc: Loc, lines: dict[Loc, int]) -> None:
    """Record the line of each mapping key and sequence item below ``node``; reject duplicate keys."""
    if isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            lines[(*loc, i)] = item.start_mark.line + 1
            _index(path, loader, item, (*loc, i), lines)
    elif isinstance(node, yaml.MappingNode):
        first_line: dict[object, int] = {}
        for key_node, value_node in node.value:
            if not isinstance(key_node, yaml.ScalarNode):
                continue
            key = loader.construct_object(key_node)
            line = key_node.start_mark.line + 1
            if key in first_line:
                message = f"duplicate key {key!r} (first at line {first_line[key]})"
                raise RegistryError(path, [Issue(line, _key_path((*loc, str(key))), message)])
            first_line[key] = line
            lines[(*loc, key)] = line
            _index(path, loader, value_node, (*loc, key), lines)


def _line(loc: Loc, lines: dict[Loc, int]) -> int:
    """The line of the deepest key path of ``loc`` that is in the file (missing keys: their parent)."""
    for end in range(len(loc), -1, -1):
        if loc[:end] in lines:
            return lines[loc[:end]]
    return 1


def _issue(err: dict, lines: dict[Loc, int], root: type[BaseModel] | None = None) -> Issue:
    """A pydantic error as an Issue, with the located checks' own key path and message.

    ``root`` is the model the document was validated against (default: ``Character``).
    """
    loc: Loc = tuple(part for part in err["loc"] if part != "[key]")
    message = err["msg"]
    cause = err.get("ctx", {}).get("error")
    if isinstance(cause, _LocatedError):
        loc, message = (*loc, *cause.loc), cause.message
    elif isinstance(cause, ValueError):
        message = str(cause)
    elif err["type"] == "extra_forbidden":
        message = _unknown_key_message(loc, root or Character)
    elif err["type"] == "missing":
        message = "required key is missing"
    elif isinstance(err["input"], str | int | float | bool | None):
        message = f"{message}, got {err['input']!r}"
    return Issue(_line(loc, lines), _key_path(loc), message)


def _unknown_key_message(loc: Loc, root: type[BaseModel]) -> str:
    """``unknown key 'x'``, with the keys allowed there and the closest match."""
    model = _model_at(loc[:-1], root)
    if model is None:
        return f"unknown key {loc[-1]!r}"
    allowed = list(model.model_fields)
    close = difflib.get_close_matches(str(loc[-1]), allowed, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return f"unknown key {loc[-1]!r} (allowed: {', '.join(allowed)}){hint}"


def _model_at(loc: Loc, root: type[BaseModel]) -> type[BaseModel] | None:
    """The model class that validates the mapping at ``loc`` inside a ``root`` document, if any."""
    annotation: object = root
    for part in loc:
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            field = annotation.model_fields.get(str(part))
            annotation = field.annotation if field else None
        else:
            args = [a for a in typing.get_args(annotation) if a is not types.NoneType]
            annotation = args[-1] if args else None
    return annotation if isinstance(annotation, type) and issubclass(annotation, BaseModel) else None

