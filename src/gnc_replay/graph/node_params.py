"""``gnc-replay run --params-file FILE -p NODE:NAME:=VALUE``: the user's node parameters.

Params files are in ROS 2's layout (``<node>: ros__parameters: {...}``, ``/**`` for every
node), as ``--ros-args --params-file`` takes; ``-p NODE:NAME:=VALUE`` is one override in
ROS's own node-prefixed form (``-p NAME:=VALUE``: every node declaring NAME; the value is
YAML, as ROS reads it). Later wins: files in order, a node's own section over ``/**`` in one
file, then each ``-p`` in order. Everything is checked before ROS starts (unknown node or
parameter, a value of the wrong type or out of range: :class:`~gnc_replay.errors.ConfigError`);
the parameters the run sets itself (bags, pace, output directories, flow control,
checkpoints) are not the user's to set.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from gnc_replay.core import spec
from gnc_replay.errors import ConfigError

#: Every node of the graph (ROS node name) and the settings classes of its parameters.
SETTINGS: dict[str, tuple[str, ...]] = {
    "player": ("gnc_replay.nodes.player.options:PlayerOptions",),
    "ekf": ("gnc_replay.nodes.ekf:EkfNodeSettings", "gnc_replay.core.mekf:MekfConfig"),
    "reacquisition": (
        "gnc_replay.nodes.reacquisition:ReacqNodeSettings",
        "gnc_replay.core.reacq:ReacqConfig",
    ),
    "delta_v": ("gnc_replay.nodes.delta_v:DeltaVSettings",),
    "dashboard": ("gnc_replay.nodes.dashboard.node:DashboardSettings",),
    "foxglove_bridge": ("gnc_replay.nodes.foxglove_bridge:BridgeSettings",),
    "iru_calibration": (
        "gnc_replay.nodes.iru_calibration:IruNodeSettings",
        "gnc_replay.core.iru:IruConfig",
    ),
}
#: ``run``'s names of nodes whose ROS node name differs.
ALIASES = {"foxglove": "foxglove_bridge"}
WILDCARD = "/**"
#: the option of ``run`` that starts an optional node (the others: ``--<node>``)
STARTED_BY = {"foxglove_bridge": "--foxglove", "iru_calibration": "--iru-store PATH"}


@dataclass(frozen=True)
class NodeParams:
    """The user's parameters of each node of one run, checked.

    Attributes:
        values: ROS node name → parameter name → value (bool, int, float, str, or a list
            of floats or strings), the nodes started in this run only.
        sources: the params files and ``-p`` overrides given, in order.
    """

    values: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    sources: tuple[str, ...] = ()

    def of(self, node: str) -> dict[str, Any]:
        """The parameters given for ``node`` (``run``'s name or the ROS node name)."""
        return dict(self.values.get(ALIASES.get(node, node), {}))

    def as_dict(self) -> dict[str, Any]:
        """For the manifest: the files and overrides given and the values they set."""
        return {
            "given": list(self.sources),
            "values": {n: dict(v) for n, v in self.values.items() if v},
        }


def _settings(node: str) -> dict[str, tuple[type, spec.Spec]]:
    """Parameter name → (its settings class, its spec) of ``node`` (``use_sim_time`` too)."""
    out: dict[str, tuple[type, spec.Spec]] = {}
    for path in SETTINGS[node]:
        module, cls_name = path.split(":")
        cls = getattr(importlib.import_module(module), cls_name)
        out.update({name: (cls, s) for name, s in spec.parameters(cls).items()})
    return out


def _checked(node: str, name: str, value: Any, where: str, known: Mapping[str, Any]) -> Any:
    """``value`` of ``node``'s parameter ``name`` converted to its type and checked.

    Raises:
        ConfigError: naming where it was given, the node, the parameter and why.
    """
    at = f"{where}: {node} parameter {name}"
    if name == "use_sim_time":
        if not isinstance(value, bool):
            raise ConfigError(f"{at} must be true or false, got {value!r}")
        return value
    cls, s = known[name]
    kind = spec.kind(cls, name)
    if kind in (float, int, list) and isinstance(value, bool):
        raise ConfigError(f"{at} must be a number, got {value!r}")
    if kind is str and not isinstance(value, str):
        raise ConfigError(f"{at} must be a string, got {value!r}")
    try:
        coerced = spec.coerce(cls, name, value)
    except (ConfigError, TypeError, ValueError) as exc:
        raise ConfigError(f"{at}: not a {kind.__name__} value: {value!r} ({exc})") from exc
    why = s.violation(coerced.lower() if isinstance(coerced, str) and s.choices else coerced)
    if why:
        raise ConfigError(f"{at} {why}, got {value!r}")
    if isinstance(coerced, np.ndarray):
        return [float(v) for v in coerced]
    return list(coerced) if isinstance(coerced, tuple) else coerced


def read_params_file(path: Path) -> dict[str, dict[str, Any]]:
    """A ROS 2 params file: node name (``/ekf`` or ``ekf``; ``/**``) → its parameters.

    Raises:
        ConfigError: when it cannot be read or is not in that layout.
    """
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ConfigError(f"--params-file {path}: cannot be read: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"--params-file {path}: not a mapping of node names")
    out: dict[str, dict[str, Any]] = {}
    for key, section in data.items():
        node = str(key) if str(key) == WILDCARD else str(key).lstrip("/")
        values = section.get("ros__parameters") if isinstance(section, dict) else None
        if not isinstance(values, dict):
            raise ConfigError(
                f"--params-file {path}: {key}: no 'ros__parameters:' mapping (ROS 2 layout: "
                "<node>: ros__parameters: {name: value})"
            )
        out.setdefault(node, {}).update({str(k): v for k, v in values.items()})
    return out


def parse_override(text: str) -> tuple[str, str, Any]:
    """``NODE:NAME:=VALUE`` (or ``NAME:=VALUE``: every node) → (node or ``/**``, name, value).

    The value is read as YAML, as ROS reads it; the raw text is kept for a string setting.

    Raises:
        ConfigError: when it is not of that form.
    """
    head, sep, raw = text.partition(":=")
    if not sep or not head:
        raise ConfigError(f"-p {text}: expected NODE:NAME:=VALUE (or NAME:=VALUE for every node)")
    node, _, name = head.rpartition(":")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError as exc:
        raise ConfigError(f"-p {text}: the value is not YAML: {exc}") from exc
    return (node.lstrip("/") or WILDCARD), name, _Raw(value, raw)


@dataclass(frozen=True)
class _Raw:
    """A ``-p`` value: as YAML read it, and as typed (a string setting takes the text)."""

    value: Any
    text: str


def load(
    files: Sequence[Path],
    overrides: Sequence[str],
    started: Sequence[str],
    run_sets: Mapping[str, Sequence[str]],
) -> NodeParams:
    """Read, merge and check the user's node parameters of a run.

    Args:
        files: ``--params-file`` paths, in order.
        overrides: ``-p`` texts, in order.
        started: the nodes of this run (``run``'s names: ``foxglove`` is the bridge).
        run_sets: per node, the parameters the run sets itself (refused).

    Raises:
        ConfigError: an unknown node or parameter, a node not started in this run (for a
            ``-p``), a parameter the run sets, a value of the wrong type or out of range.
    """
    nodes = [ALIASES.get(n, n) for n in started]
    given: list[tuple[str, str, str, Any]] = []  # where, node, name, value
    for path in files:
        sections = read_params_file(Path(path))
        for node in sorted(sections, key=lambda n: n != WILDCARD):  # /** first: nodes win
            for name, value in sections[node].items():
                given.append((f"--params-file {path}", node, name, value))
    for text in overrides:
        node, name, value = parse_override(text)
        given.append((f"-p {text}", node, name, value))
    known = {n: _settings(n) for n in nodes}
    values: dict[str, dict[str, Any]] = {n: {} for n in nodes}
    sets = {ALIASES.get(k, k): list(v) for k, v in run_sets.items()}
    for where, node, name, value in given:
        targets = _targets(where, ALIASES.get(node, node), name, nodes, known)
        if node == WILDCARD:  # every node that has it and where the run does not set it
            targets = [t for t in targets if name not in sets.get(t, ())] or targets[:1]
        for target in targets:
            if name in sets.get(target, ()):
                raise ConfigError(
                    f"{where}: {target} parameter {name} is set by gnc-replay run itself "
                    "(see its options: -o, -r/--max, --merge, --qos-profile-overrides-path, "
                    "--dashboard-port, --foxglove-port)"
                )
            typed = _typed(known[target], name, value) if isinstance(value, _Raw) else value
            values[target][name] = _checked(target, name, typed, where, known[target])
    return NodeParams(
        values, (*(f"--params-file {p}" for p in files), *(f"-p {t}" for t in overrides))
    )


def _typed(known: Mapping[str, tuple[type, spec.Spec]], name: str, value: _Raw) -> Any:
    """A ``-p`` value as its setting takes it: the raw text for a string setting."""
    if name in known and spec.kind(known[name][0], name) is str:
        return value.text
    return value.value


def _targets(
    where: str,
    node: str,
    name: str,
    nodes: Sequence[str],
    known: Mapping[str, Mapping[str, Any]],
) -> list[str]:
    """The started nodes a parameter given for ``node`` (or ``/**``) goes to.

    Raises:
        ConfigError: for an unknown node, a node not started (given by ``-p``), or a
            parameter no such node has.
    """
    has = {n: name == "use_sim_time" or name in known[n] for n in nodes}
    if node == WILDCARD:
        found = [n for n in nodes if has[n]]
        if not found:
            raise ConfigError(f"{where}: no node of this run has a parameter {name}")
        return found
    if node not in SETTINGS:
        raise ConfigError(
            f"{where}: unknown node {node!r}; the graph's nodes: {', '.join(SETTINGS)}"
        )
    if node not in nodes:
        if where.startswith("--params-file"):
            return []  # a section for a display not started: ignored, as ROS does
        flag = STARTED_BY.get(node, f"--{node}")
        raise ConfigError(f"{where}: {node} is not started in this run (add {flag})")
    if not has[node]:
        near = [k for k in known[node] if name in k or k in name][:3]
        hint = f" (did you mean {', '.join(near)}?)" if near else ""
        raise ConfigError(f"{where}: {node} has no parameter {name}{hint}")
    return [node]


def describe(node: str) -> list[str]:
    """One line per parameter of ``node`` (``gnc-replay node NAME --help``): its name, type,
    allowed values and description, from the node's declared settings.

    Raises:
        ConfigError: for a node that has no settings here.
    """
    key = ALIASES.get(node, node)
    if key not in SETTINGS:
        raise ConfigError(f"unknown node '{node}'; the graph's nodes: {', '.join(SETTINGS)}")
    lines = []
    for name, (cls, s) in sorted(_settings(key).items()):
        allowed = s.constraint()
        kind = (
            spec.kind(cls, name)
            .__name__.replace("tuple", "string list")
            .replace("list", "float list")
        )
        lines.append(f"  {name} ({kind}{'; ' + allowed if allowed else ''}): {s.text()}")
    return lines
