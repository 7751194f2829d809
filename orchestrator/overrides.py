"""Overrides of scenario keys, ``--set KEY=VALUE`` on the command line and the Python API's
``overrides`` (:mod:`orchestrator.api`).

A key is the dotted path of a scenario key, as the scenario reference names it:
``sea.state``, ``mission.depth``, ``experiment.stop``, ``physics.predictor.drag``,
``fmus.controller.fmu``. Below ``fmus.<instance>.parameters.`` the rest is the FMU parameter's
name, dots and brackets included (``fmus.vehicle.parameters.x0.depth``,
``fmus.controller.parameters.Kp.heave``). A value is read as a TOML value (``12``, ``12.5``,
``true``, ``"W2"``, ``[1.0, 2.0]``); text that is not one is a string, so ``sea.state=W2``
needs no quotes (quote a string that reads as another type: ``--set 'sea.state="1"'``).

The overrides are written into the scenario's TOML data, in the order given, and the result is
parsed and checked exactly as a file would be (:func:`orchestrator.scenario.parse`): a wrong
type, an unknown key or a contradiction is the same error, naming the key, with the override
that caused it. The scenario records them (``Scenario.overrides``, and ``overrides`` in
summary.json and study.json).
"""
from __future__ import annotations

import copy
from dataclasses import replace
import tomllib
from typing import Any, Dict, Iterable, List, Mapping, Sequence, Tuple, Union

from .scenario import Scenario, ScenarioError, parse

Overrides = Union[Mapping[str, Any], Sequence[str], Sequence[Tuple[str, Any]]]


def parse_assignment(text: str) -> Tuple[str, Any]:
    """``"KEY=VALUE"`` -> (key, value) (module docstring); raises :class:`ScenarioError`."""
    key, eq, raw = text.partition("=")
    key = key.strip()
    if not eq or not key:
        raise ScenarioError(f"--set {text!r}: expected KEY=VALUE, e.g. mission.depth=12")
    return key, parse_value(raw.strip())


def parse_value(raw: str) -> Any:
    """A TOML value, or the text itself when it is not one."""
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw


def normalise(overrides: Overrides) -> List[Tuple[str, Any]]:
    """(key, value) pairs from a mapping, "KEY=VALUE" strings or pairs."""
    if isinstance(overrides, Mapping):
        pairs = list(overrides.items())
    else:
        pairs = [parse_assignment(o) if isinstance(o, str) else tuple(o) for o in overrides]
    for key, _ in pairs:
        if not isinstance(key, str) or not key or any(not part for part in split_key(key)):
            raise ScenarioError(f"override {key!r}: a key is a dotted path such as mission.depth")
    return [(k, v) for k, v in pairs]


def split_key(key: str) -> List[str]:
    """The path of tables to a key: ``fmus.vehicle.parameters.x0.depth`` ->
    ``["fmus", "vehicle", "parameters", "x0.depth"]``."""
    parts = key.split(".")
    if len(parts) > 4 and parts[0] == "fmus" and parts[2] == "parameters":
        return parts[:3] + [".".join(parts[3:])]
    return parts


# Two names of one quantity (orchestrator.mission): overriding one also sets the other where
# the file gives it, so that ``--set mission.start_x=80`` on a file with ``buoy_distance = 50``
# moves the mission rather than contradicting the file.
ALIASES = {"mission.start_x": "geometry.buoy_distance", "geometry.buoy_distance": "mission.start_x"}


def apply(data: Mapping[str, Any], overrides: Overrides) -> Dict[str, Any]:
    """A copy of a scenario's TOML ``data`` with ``overrides`` written in (and the key's alias,
    :data:`ALIASES`, where the data has it); a key below a value that is not a table
    (``experiment.stop.x``) or into an array (``connections``) raises."""
    out = copy.deepcopy(dict(data))
    pairs = normalise(overrides)
    pairs = pairs + [(ALIASES[k], v) for k, v in pairs if k in ALIASES and _has(out, ALIASES[k])
                     and ALIASES[k] not in dict(pairs)]
    for key, value in pairs:
        path = split_key(key)
        table = out
        for i, part in enumerate(path[:-1]):
            here = ".".join(path[:i + 1])
            node = table.setdefault(part, {})
            if not isinstance(node, dict):
                what = "an array of tables: edit the file" if isinstance(node, list) else f"{node!r}, not a table"
                raise ScenarioError(f"override {key}={value!r}: {here} is {what}")
            table = node
        table[path[-1]] = copy.deepcopy(value)
    return out


def _has(data: Mapping[str, Any], key: str) -> bool:
    node: Any = data
    for part in split_key(key):
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


def describe(pairs: Iterable[Tuple[str, Any]]) -> str:
    return ", ".join(f"--set {k}={_toml(v)}" for k, v in pairs)


def _toml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return value
    return repr(value)


def mentioned(message: str, pairs: Sequence[Tuple[str, Any]]) -> List[Tuple[str, Any]]:
    """The overrides whose key (or whose instance's parameter) an error message names."""
    found = []
    for key, value in pairs:
        path = split_key(key)
        names = {key, ".".join(path[:-1]) + "." + path[-1]}
        if path[0] == "fmus" and len(path) == 4:
            names.add(f"fmus.{path[1]}.parameters")
        if any(n in message for n in names):
            found.append((key, value))
    return found


def override(scenario: Scenario, overrides: Overrides) -> Scenario:
    """The scenario with ``overrides`` applied to its keys, parsed and checked as a file is;
    the overrides are recorded in ``Scenario.overrides`` (after those it already had). An
    error names the override(s) it comes from."""
    pairs = normalise(overrides)
    if not pairs:
        return scenario
    data = apply(scenario.data, pairs)
    try:
        new = parse(data, default_name=scenario.name, base_dir=scenario.base_dir, source=scenario.source)
    except ScenarioError as exc:
        raise type(exc)(f"{exc} (from {describe(mentioned(str(exc), pairs) or pairs)})") from None
    return replace(new, overrides={**scenario.overrides, **dict(pairs)})
