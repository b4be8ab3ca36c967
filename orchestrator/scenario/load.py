"""Loading a scenario file: UTF-8 YAML text -> its data (a key given twice is a problem, not
the last one kept) -> ``--set`` overrides and ``--seed`` applied -> :func:`parse_scenario`.

Every problem is a :class:`components.sdk.problems.ProblemsError` with one line per problem
(the file, the field or line, what is wrong and how to fix it); no traceback for user error.
"""

from __future__ import annotations

import copy
import dataclasses
import re
from pathlib import Path
from typing import Any

import yaml

from components.sdk.problems import Problem, ProblemsError, check_seed, did_you_mean
from orchestrator.options import CLI, Door
from orchestrator.scenario.model import Scenario
from orchestrator.scenario.reader import TOP_LEVEL, parse_scenario


class _ScenarioLoader(yaml.SafeLoader):
    """PyYAML's safe loader that rejects a key given twice in one mapping (PyYAML keeps the last
    one silently), reads timestamps as plain strings (a scenario has no dates; a ``date``
    would not survive the JSON the run sends to components) and floats as YAML 1.2 does
    (``1e9`` and ``1E-3`` too, which YAML 1.1 reads as strings)."""

    def construct_document(self, node):
        self.duplicates = []
        self._find_duplicates(node, "", set())
        if self.duplicates:
            raise _DuplicateKeys(self.duplicates)
        return super().construct_document(node)

    def _find_duplicates(self, node, path: str, seen: set[int]) -> None:
        if id(node) in seen:  # an alias of a node checked already
            return
        seen.add(id(node))
        if isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                self._find_duplicates(item, f"{path}[{i}]", seen)
        elif isinstance(node, yaml.MappingNode):
            first: dict[Any, Any] = {}
            for key_node, value_node in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":  # << merges: overriding is allowed
                    continue
                if isinstance(key_node, yaml.ScalarNode):
                    try:
                        key = self.construct_object(key_node)
                        hash(key)
                    except (yaml.YAMLError, TypeError):
                        key = (key_node.tag, key_node.value)
                    name = str(key_node.value)
                else:
                    key, name = (key_node.tag, id(key_node)), "?"
                where = f"{path}.{name}" if path else name
                if key in first:
                    self.duplicates.append((where, first[key].start_mark, key_node.start_mark))
                else:
                    first[key] = key_node
                self._find_duplicates(value_node, where, seen)


_ScenarioLoader.add_constructor("tag:yaml.org,2002:timestamp", yaml.SafeLoader.construct_yaml_str)
#: YAML 1.2's floats with an exponent (core schema): ``1e9``, ``1.5e3``, ``-2E-3`` (YAML 1.1
#: wants a dot and a signed exponent; the other floats read the same in both)
_YAML12_FLOAT = re.compile(r"^[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)[eE][-+]?[0-9]+$")
_ScenarioLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float", _YAML12_FLOAT, list("-+.0123456789")
)


class _DuplicateKeys(yaml.YAMLError):
    def __init__(self, duplicates):
        self.duplicates = duplicates
        super().__init__(f"{len(duplicates)} duplicate keys")


def _duplicate_problems(error: _DuplicateKeys, file: str, prefix: str = "") -> list[Problem]:
    def at(mark, other) -> str:
        column = f", column {mark.column + 1}" if mark.line == other.line else ""
        return f"line {mark.line + 1}{column}"

    return [
        Problem(
            f"{prefix}: {where}" if prefix else where,
            f"key given twice, on {at(one, two)} and {at(two, one)} (YAML would keep only the "
            "last)",
            "remove or rename one of them",
            file,
        )
        for where, one, two in error.duplicates
    ]


def yaml_value(text: str) -> Any:
    """One YAML value (a ``--vary`` item) read as a scenario's are (:class:`_ScenarioLoader`:
    ``1e9`` is a float); a ``yaml.YAMLError`` where it is not YAML."""
    return yaml.load(text, Loader=_ScenarioLoader)  # a SafeLoader subclass: safe


def read_yaml(text: str, file: str = "") -> Any:
    """Parse YAML text (a scenario, a ``--set`` value) with :class:`_ScenarioLoader`; every
    problem (syntax, a key given twice, a character YAML does not allow) is a ProblemsError."""
    try:
        return yaml.load(text, Loader=_ScenarioLoader)  # a SafeLoader subclass: safe
    except _DuplicateKeys as error:
        raise ProblemsError(_duplicate_problems(error, file)) from None
    except yaml.reader.ReaderError as error:
        offset = len(text[: error.position].encode("utf-8", "surrogatepass"))
        line = text.count("\n", 0, error.position) + 1
        code = error.character if isinstance(error.character, int) else ord(error.character)
        raise ProblemsError(
            [
                Problem(
                    "(file)",
                    f"not YAML text: character {code:#06x} at byte offset {offset} "
                    f"(line {line}) is not allowed in YAML",
                    "a scenario is a UTF-8 YAML text file",
                    file,
                )
            ]
        ) from None
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "(yaml)"
        reason = getattr(error, "problem", None) or str(error).splitlines()[0]
        raise ProblemsError(
            [Problem(where, f"invalid YAML: {reason}", "fix the syntax", file)]
        ) from None
    except RecursionError:
        raise ProblemsError(
            [Problem("(yaml)", "nested too deeply", "flatten the structure", file)]
        ) from None


def read_scenario_text(path: Path) -> str:
    """The text of a scenario file: UTF-8, else a one-line problem naming the byte offset."""
    file = str(path)
    try:
        raw = path.read_bytes()
    except OSError as error:
        raise ProblemsError(
            [Problem("(file)", f"cannot read the file: {error.strerror or error}", "", file)]
        ) from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as error:
        line = raw.count(b"\n", 0, error.start) + 1
        raise ProblemsError(
            [
                Problem(
                    "(file)",
                    f"not UTF-8 text: byte {raw[error.start]:#04x} at byte offset {error.start} "
                    f"(line {line}) is invalid UTF-8 ({error.reason})",
                    "a scenario is a UTF-8 YAML text file; re-save it as UTF-8",
                    file,
                )
            ]
        ) from None


def apply_overrides(
    data: dict[str, Any], overrides: list[str], file: str, door: Door = CLI
) -> list[Problem]:
    """Apply ``--set KEY=VALUE`` overrides in place. ``a.b=v`` with ``a`` a component instance
    sets its parameter ``b``; otherwise the dotted key is a path into the top level. A
    problem names the override in ``door``'s words (``--set KEY``, the API's ``set['KEY']``)."""
    problems = []
    for item in overrides:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            problems.append(
                Problem(door.set, f"{item!r} is not KEY=VALUE", f"e.g. {door.set_example}", file)
            )
            continue
        try:
            value = yaml.load(text, Loader=_ScenarioLoader)  # a SafeLoader subclass: safe
        except _DuplicateKeys as error:
            problems.extend(_duplicate_problems(error, file, door.set_of.format(key)))
            continue
        except (yaml.YAMLError, RecursionError):
            value = text  # not YAML: the text as a string (validation says what is wrong)
        parts = key.split(".")
        components = data.get("components") if isinstance(data.get("components"), dict) else {}
        if len(parts) >= 2 and parts[0] in components:
            spec = components[parts[0]]
            if not isinstance(spec, dict):
                continue  # reported by validation
            if spec.get("parameters") is None:
                spec["parameters"] = {}
            target = spec["parameters"]
            if not isinstance(target, dict):
                continue  # reported by validation
            for i, part in enumerate(parts[1:-1], start=1):
                target = target.setdefault(part, {})
                if not isinstance(target, dict):
                    problems.append(
                        Problem(
                            door.set_of.format(key),
                            f"{'.'.join(parts[: i + 1])} is {target!r}, not a mapping",
                            f"set {'.'.join(parts[: i + 1])} itself",
                            file,
                        )
                    )
                    break
            else:
                target[parts[-1]] = value
            continue
        if parts[0] not in TOP_LEVEL:
            problems.append(
                Problem(
                    door.set_of.format(key),
                    f"{parts[0]!r} is neither a top-level field nor a component"
                    + did_you_mean(parts[0], [*TOP_LEVEL, *components]),
                    f"use one of {', '.join(sorted(TOP_LEVEL))} or a component name",
                    file,
                )
            )
            continue
        target = data
        for part in parts[:-1]:
            if not isinstance(target.get(part), dict):
                target[part] = {}
            target = target[part]
        target[parts[-1]] = value
    return problems


def load_scenario(
    path: str | Path,
    overrides: list[str] | None = None,
    seed: int | None = None,
    door: Door = CLI,
) -> Scenario:
    """Read and validate a scenario file (wiring is checked separately, see
    :func:`orchestrator.scenario.graph.check`); the overrides' and seed's problems in
    ``door``'s words."""
    path = Path(path)
    file = str(path)
    if not path.is_file():
        raise ProblemsError([_missing_file(path)])
    text = read_scenario_text(path)
    data = read_yaml(text, file)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ProblemsError(
            [Problem("(top level)", "must be a mapping", "write key: value pairs", file)]
        )
    data = copy.deepcopy(data)
    problems = apply_overrides(data, overrides or [], file, door)
    seed_override = None
    if seed is not None:
        seed_override, message, fix = check_seed(_integer_text(seed))
        if seed_override is None:
            problems.append(Problem(door.seed, message, fix, file))
    scenario = parse_scenario(data, file=file, base_dir=path.parent, problems=problems, text=text)
    if seed_override is not None:
        scenario = dataclasses.replace(scenario, seed=seed_override)
    return scenario


def _missing_file(path: Path) -> Problem:
    """A scenario path that is no file: a folder (named so, with the scenarios in it), or
    nothing there."""
    if path.is_dir():
        inside = sorted(p.name for p in path.glob("*.yaml"))[:5]
        fix = f"give one of its files, e.g. {path / inside[0]}" if inside else "give a .yaml file"
        return Problem("(file)", "is a folder, not a scenario file", fix, str(path))
    return Problem("(file)", "scenario file not found", "check the path", str(path))


def _integer_text(value: Any) -> Any:
    """``--seed`` as given on the command line (a string): an int if it is one, else as is."""
    if isinstance(value, str):
        try:
            return int(value.strip(), 10)
        except ValueError:
            return value
    return value
