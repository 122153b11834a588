"""Controller names (``node.attr`` in the character registry) onto a scene's own attributes.

A rig in a scene is rarely named as in the registry: it is referenced under a namespace
(``mira:jaw_ctl.open``, ``shot010:mira:jaw_ctl.open``), its nodes carry a prefix
(``MIRA_jaw_ctl``), or a TD renamed some of them. A :class:`NameMap` says how (all optional, in
this order: whole controllers, then nodes, then prefix and namespace) and :func:`resolve` finds
each controller among the scene's nodes. A name map file is JSON::

    {"format": "a2r.namemap/1", "namespace": "mira", "prefix": "",
     "nodes": {"jaw_ctl": "Jaw_CTRL"}, "controllers": {"lips_ctl.press": "Lips_CTRL.seal"}}
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

NAMEMAP_FORMAT = "a2r.namemap/1"


class MappingError(ValueError):
    """A name map that cannot be read, or a controller that matches several scene nodes."""


@dataclass(frozen=True)
class NameMap:
    """How registry controllers are named in a scene. ``namespace`` None: find it among the scene's nodes."""

    namespace: str | None = None
    prefix: str = ""
    nodes: dict[str, str] = field(default_factory=dict)
    controllers: dict[str, str] = field(default_factory=dict)

    def mapped(self, controller: str) -> tuple[str, str]:
        """(node, attribute) before the namespace: the controller renamed by the map."""
        name = self.controllers.get(controller, controller)
        node, dot, attribute = name.partition(".")
        if not dot:
            raise MappingError(f"controller {name!r}: expected node.attr")
        if controller not in self.controllers:
            node = self.prefix + self.nodes.get(node, node)
        return node, attribute


def load_name_map(path: str | Path) -> NameMap:
    """A name map file; errors name the file and the key that is wrong."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8-sig"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise MappingError(f"{path}: cannot read the name map: {exc}") from None
    if not isinstance(doc, dict) or doc.get("format", NAMEMAP_FORMAT) != NAMEMAP_FORMAT:
        raise MappingError(f"{path}: expected a JSON object with format {NAMEMAP_FORMAT!r}")
    unknown = sorted(set(doc) - {"format", "namespace", "prefix", "nodes", "controllers"})
    if unknown:
        raise MappingError(f"{path}: unknown key {unknown[0]!r}; expected namespace, prefix, nodes, controllers")
    for key in ("nodes", "controllers"):
        table = doc.get(key, {})
        if not isinstance(table, dict) or not all(isinstance(v, str) and v for v in table.values()):
            raise MappingError(f"{path}: {key!r} must map names to names")
    for key in ("namespace", "prefix"):
        if doc.get(key) is not None and not isinstance(doc[key], str):
            raise MappingError(f"{path}: {key!r} must be a string")
    return NameMap(
        namespace=doc.get("namespace"),
        prefix=doc.get("prefix") or "",
        nodes=dict(doc.get("nodes", {})),
        controllers=dict(doc.get("controllers", {})),
    )


def short_name(node: str) -> str:
    """A node's name without its namespaces (``shot:mira:jaw_ctl`` -> ``jaw_ctl``) or DAG path."""
    return node.rsplit("|", 1)[-1].rsplit(":", 1)[-1]


def namespace_of(node: str) -> str:
    """A node's namespace (``shot:mira:jaw_ctl`` -> ``shot:mira``; ``""`` for none)."""
    leaf = node.rsplit("|", 1)[-1]
    return leaf.rpartition(":")[0]


@dataclass(frozen=True)
class Resolution:
    """Where each controller goes in the scene (``node.attr``), and the controllers with no node there."""

    targets: dict[str, str]
    missing: tuple[str, ...]


def resolve(controllers: Iterable[str], scene_nodes: Iterable[str], name_map: NameMap | None = None) -> Resolution:
    """Each controller's scene attribute, by its mapped node among ``scene_nodes``.

    With no namespace in the map, a node matches in any namespace; a controller whose node is found
    in two namespaces is an error (say which with ``namespace``), never a guess.
    """
    name_map = name_map or NameMap()
    by_short: dict[str, list[str]] = {}
    for node in scene_nodes:
        by_short.setdefault(short_name(node), []).append(node)
    targets, missing = {}, []
    for controller in controllers:
        node, attribute = name_map.mapped(controller)
        candidates = by_short.get(short_name(node), [])
        if name_map.namespace is not None:
            wanted = name_map.namespace.strip(":")
            candidates = [c for c in candidates if namespace_of(c) == wanted]
        elif ":" in node:
            candidates = [c for c in candidates if c.rsplit("|", 1)[-1] == node]
        if len(candidates) > 1:
            spaces = ", ".join(sorted(namespace_of(c) or "(root)" for c in candidates))
            raise MappingError(f"{controller}: node {short_name(node)!r} is in several namespaces ({spaces}); pick one")
        if candidates:
            targets[controller] = f"{candidates[0]}.{attribute}"
        else:
            missing.append(controller)
    return Resolution(targets, tuple(missing))
