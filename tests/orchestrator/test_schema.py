"""``hector schema``: the scenario format as a JSON Schema for editors. Every shipped scenario
validates against it and points an editor at it; malformed scenarios fail it at the field that
is wrong, and ``hector validate`` rejects each of them too (the schema never flags what the
validator accepts in these cases, and it is built from the validator's own field tables)."""

from __future__ import annotations

import copy
import json
import os
from pathlib import Path

import pytest
import yaml
from jsonschema import Draft7Validator, Draft202012Validator

from components.sdk.problems import ProblemsError
from components.world.reader import WORLD_FIELDS
from orchestrator.scenario import TOP_LEVEL_FIELDS, load_scenario, read_scenario_text, read_yaml
from orchestrator.scenario.graph import check
from orchestrator.scenario.schema import build_schema, schema_text

ROOT = Path(__file__).resolve().parents[2]
COMMITTED = ROOT / "docs" / "scenario.schema.json"
SHIPPED = sorted((ROOT / "scenarios").rglob("*.yaml"))
MODELINE = "# yaml-language-server: $schema="


@pytest.fixture(scope="module")
def validator():
    return Draft202012Validator(build_schema())


@pytest.fixture(scope="module")
def draft7():
    """The schema read as draft-07, the draft of the YAML language server (VS Code's YAML
    extension): it must mean the same there (orchestrator.scenario.schema uses no newer keyword)."""
    schema = build_schema()
    del schema["$schema"]
    return Draft7Validator(schema)


def where(path) -> str:
    """A jsonschema error path as the validator names fields: ``connections[0].delay``."""
    text = ""
    for part in path:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text


def errors(validator, data) -> list[tuple[str, str]]:
    """(field, message) of every schema error."""
    return [(where(e.absolute_path), e.message) for e in validator.iter_errors(data)]


def test_the_schema_is_a_valid_draft_2020_12_schema_and_hector_schema_prints_it(hector, tmp_path):
    done = hector("schema")
    assert done.returncode == 0, done.stderr
    assert done.stdout.endswith("}\n") and done.stdout == schema_text()
    schema = json.loads(done.stdout)
    Draft202012Validator.check_schema(schema)
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert schema["$id"] and schema["title"] and schema["description"]
    assert schema["additionalProperties"] is False and schema["required"] == ["components"]
    assert set(schema["properties"]) == set(TOP_LEVEL_FIELDS)  # the validator's own table
    assert set(schema["properties"]["world"]["properties"]) == set(WORLD_FIELDS)
    out = tmp_path / "scenario.schema.json"
    done = hector("schema", "--out", out)
    assert done.returncode == 0 and out.read_text() == schema_text()


def test_the_committed_schema_is_the_generated_one():
    assert COMMITTED.read_text(encoding="utf-8") == schema_text(), (
        "docs/scenario.schema.json is stale: run `hector schema --out docs/scenario.schema.json`"
    )


def test_component_parameters_come_from_describe_with_units_defaults_and_choices():
    schema = build_schema()
    vision = schema["$defs"]["vision"]
    assert vision["additionalProperties"] is False
    assert vision["properties"]["cad_reading"]["enum"] == [
        "negated_scaled",
        "opposite_scaled",
        "opposite",
    ]
    tau = vision["properties"]["tau_hp"]
    assert tau["type"] == "number" and tau["default"] == 0.02
    assert "[s]" in tau["description"] and "Default: 0.02" in tau["description"]
    offset = schema["$defs"]["dynamics"]["properties"]["camera_offset"]
    assert offset["default"] == [0.65, 0.0, 0.19] and "[m]" in offset["description"]
    frames = vision["properties"]["translation_frames"]
    assert frames["type"] == "integer"
    assert schema["$defs"]["dynamics"]["properties"]["collision_detector"]["enum"]
    assert schema["$defs"]["renderer"]["properties"]["fisheye_pass"]["enum"]
    assert "robot_description" in schema["$defs"]["walknet"]["properties"]


@pytest.mark.parametrize("path", SHIPPED, ids=[p.name for p in SHIPPED])
def test_every_shipped_scenario_validates_and_points_its_editor_at_the_schema(
    path, validator, draft7
):
    text = read_scenario_text(path)
    first = text.splitlines()[0]
    assert first.startswith(MODELINE), f"{path} does not start with {MODELINE}..."
    target = (path.parent / first[len(MODELINE) :]).resolve()
    assert target == COMMITTED.resolve()
    assert first == MODELINE + os.path.relpath(COMMITTED, path.parent).replace(os.sep, "/")
    assert errors(validator, read_yaml(text, str(path))) == []
    assert errors(draft7, read_yaml(text, str(path))) == []
    check(load_scenario(path))  # and the validator still reads it (the modeline is a comment)


GOOD = """\
components:
  vision: {component: vision}
  a: {component: counter}
"""
#: malformed scenarios: (name, text, the field the schema names (jsonschema's path), a word of
#: its message, the field ``hector validate`` names)
MALFORMED = [
    (
        "unknown top-level field",
        "stop_tme: 5\n" + GOOD,
        "",
        "'stop_tme' was unexpected",
        "stop_tme",
    ),
    (
        "unknown vision parameter",
        "components:\n  vision: {component: vision, parameters: {gian: 2}}\n",
        "components.vision.parameters",
        "'gian' was unexpected",
        "components.vision.parameters",
    ),
    (
        "stop_time of the wrong type",
        "stop_time: ten\n" + GOOD,
        "stop_time",
        "is not of type 'number'",
        "stop_time",
    ),
    (
        "negative period",
        "components:\n  a: {component: counter, period: -0.01}\n",
        "components.a.period",
        "less than or equal to the minimum of 0",
        "components.a.period",
    ),
    (
        "bad execution",
        "execution: threads\n" + GOOD,
        "execution",
        "is not one of ['bus', 'in_process']",
        "execution",
    ),
    ("seed of -1", "seed: -1\n" + GOOD, "seed", "less than the minimum of 0", "seed"),
    (
        "not a vision cad_reading",
        "components:\n  vision: {component: vision, parameters: {cad_reading: mirrored}}\n",
        "components.vision.parameters.cad_reading",
        "is not one of",
        "components.vision.parameters",
    ),
    (
        "unknown stop_when field",
        GOOD + "stop_when:\n  - {signal: a.count, opp: '>', value: 1}\n",
        "stop_when[0]",
        "'opp' was unexpected",
        "stop_when[0].opp",
    ),
]


@pytest.mark.parametrize("case", MALFORMED, ids=[c[0] for c in MALFORMED])
def test_malformed_scenarios_fail_the_schema_at_the_field_and_hector_validate(
    hector, case, validator, draft7, write_scenario
):
    name, text, field, message, validator_field = case
    found = errors(validator, read_yaml(text))
    assert any(f == field and message in m for f, m in found), found
    assert sorted(errors(draft7, read_yaml(text))) == sorted(found)
    path = write_scenario(text, "bad.yaml")
    done = hector("validate", path)
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert done.stderr.startswith(f"{path}: {validator_field}: "), done.stderr


def test_good_scenario_passes_both(validator, write_scenario):
    assert errors(validator, read_yaml(GOOD)) == []
    check(load_scenario(write_scenario(GOOD)))


# --------------------------------------------------------------------------- every field
# One valid scenario with every section, and for every field of the validator's tables a value
# of the wrong kind or out of bounds: the schema and the validator must both reject it, at that
# field. This is what keeps the tables' kinds and bounds true to the parsers that read them.
def _base(mesh: str) -> dict:
    return {
        "name": "every_field",
        "seed": 1,
        "base_step": 0.01,
        "stop_time": 1.0,
        "step_timeout": 10.0,
        "startup_timeout": 60.0,
        "execution": "bus",
        "world": {
            "room": {"size": [14, 14, 10], "center": [0, 0]},
            "cylinders": [{"center": [3, 3], "radius": 0.5, "height": 2.0}],
            "random_cylinders": {"count": 1, "radius": [0.2, 0.3], "height": 2.0, "seed": 0},
            "meshes": [{"path": mesh, "position": [-3, -3, 0], "texture": {"seed": 1}}],
            "texture": {
                "frequency": 2.0,
                "octaves": 4,
                "seed": 0,
                "contrast": 1.0,
                "mapping": "per_object",
                "cells_per_object": 20.0,
            },
            "ground": {"friction": 1.0, "texture": True},
            "start": {"position": [-5, 0], "yaw": 0},
            "goal": {"position": [5, 0], "radius": 0.5},
            "collision_margin": 0.5,
        },
        "components": {
            "a": {"component": "counter", "period": 0.01, "parameters": {"initial": 0.0}},
            "g": {"component": "gain"},
        },
        "connections": [{"from": "a.count", "to": "g.u", "delay": 0.01}],
        "stop_when": [{"signal": "a.count", "op": ">", "value": 5}],
        "robot": {"stop_on_goal": True, "stop_on_collision": True},
        "record": {"images": True, "exclude": ["g.y"], "every": {"a.count": 2}},
    }


def _bad_values(field) -> list:
    kind = field.kind
    if kind == "name":
        return ["", 3]
    if kind == "string":
        return [3]
    if kind == "boolean":
        return ["maybe", 1]
    if kind in ("number", "integer"):
        values = ["many", [1]] + ([1.5] if kind == "integer" else [])
        if field.exclusive_minimum is not None:
            values.append(field.exclusive_minimum)
        if field.minimum is not None:
            values.append(field.minimum - 1)
        if field.maximum is not None:
            values.append(field.maximum + 1)
        return values
    if kind == "number_or_boolean":
        return ["many", None]
    if kind == "seed":
        return [-1, 2**63, 1.5, "0"]
    if kind == "duration":
        return ["1 s", -1.0] + ([0] if field.minimum is None else [])
    if kind == "choice":
        return ["bogus"]
    if kind == "vector":
        values = [[1.0] * (field.length + 1), ["x"] * field.length, 1.0]
        if field.exclusive_minimum is not None:
            values.append([field.exclusive_minimum] * field.length)
        return values
    if kind == "vectors":
        return [[[1.0] * (field.length + 1)], "x"]
    if kind == "signal":
        return ["nodot", "a.b.c", 3]
    if kind == "signals":
        return [["nodot"], "a.count"]
    if kind == "counts":
        return [{"a.count": 0}, {"a.count": 1.5}, ["a.count"]]
    if kind in ("mapping", "list", "instances"):
        return [3, "text"]
    return []  # "any": every value is fine


def _cases():
    """(dotted field, path of keys, the field) of every field the tables describe."""

    def walk(fields, prefix, keys):
        for name, field in fields.items():
            dotted, path = (f"{prefix}.{name}" if prefix else name), keys + [name]
            if name in ("class", "fmu"):  # a second kind beside component: its own test above
                continue
            yield dotted, path, field
            if field.kind == "mapping" and field.fields is not None:
                yield from walk(field.fields, dotted, path)
            elif field.kind == "list":
                yield from walk(field.fields, f"{dotted}[0]", path + [0])
            elif field.kind == "instances":
                yield from walk(field.fields, f"{dotted}.a", path + ["a"])

    return list(walk(TOP_LEVEL_FIELDS, "", []))


CASES = _cases()


def _set(data, path, value):
    target = data
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value


@pytest.fixture(scope="module")
def mesh(tmp_path_factory):
    path = tmp_path_factory.mktemp("mesh") / "tri.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 1\nf 1 2 3\n")
    return str(path)


def test_the_every_field_scenario_is_valid(validator, mesh, tmp_path):
    data = _base(mesh)
    assert errors(validator, data) == []
    path = tmp_path / "every.yaml"
    path.write_text(yaml.safe_dump(data))
    check(load_scenario(path))


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_every_field_is_checked_alike_by_the_schema_and_the_validator(
    case, validator, draft7, mesh, tmp_path
):
    dotted, path, field = case
    for value in _bad_values(field):
        data = copy.deepcopy(_base(mesh))
        _set(data, path, value)
        found = errors(validator, data)
        assert any(f.startswith(dotted) for f, _ in found), (value, found)
        assert sorted(errors(draft7, data)) == sorted(found)
        file = tmp_path / "bad.yaml"
        file.write_text(yaml.safe_dump(data))
        with pytest.raises(ProblemsError) as caught:
            check(load_scenario(file))
        fields = [p.field for p in caught.value.problems]
        assert any(f.startswith(dotted) for f in fields), (value, fields)


def _boundary_values(field) -> list:
    """Values the table calls fine at the edge of its bounds (checked by both sides)."""
    if field.kind in ("number", "integer"):
        values = [v for v in (field.minimum, field.maximum) if v is not None]
        if field.exclusive_minimum is not None:
            values.append(field.exclusive_minimum + (1 if field.kind == "integer" else 0.25))
        return values
    if field.kind == "seed":
        return [0, 2**63 - 1]
    if field.kind == "duration" and field.minimum == 0:
        return [0]
    return []


BOUNDED = [case for case in CASES if _boundary_values(case[2])]


@pytest.mark.parametrize("case", BOUNDED, ids=[c[0] for c in BOUNDED])
def test_values_at_the_bounds_pass_both(case, validator, mesh, tmp_path):
    dotted, path, field = case
    for value in _boundary_values(field):
        data = copy.deepcopy(_base(mesh))
        _set(data, path, value)
        assert errors(validator, data) == [], (value, errors(validator, data))
        file = tmp_path / "edge.yaml"
        file.write_text(yaml.safe_dump(data))
        check(load_scenario(file))


REQUIRED = [case for case in CASES if case[2].required]


@pytest.mark.parametrize("case", REQUIRED, ids=[c[0] for c in REQUIRED])
def test_a_required_field_left_out_fails_both(case, validator, mesh, tmp_path):
    dotted, path, field = case
    data = copy.deepcopy(_base(mesh))
    parent = data
    for key in path[:-1]:
        parent = parent[key]
    del parent[path[-1]]
    message = f"{path[-1]!r} is a required property"
    assert any(message in m for _, m in errors(validator, data)), errors(validator, data)
    file = tmp_path / "missing.yaml"
    file.write_text(yaml.safe_dump(data))
    with pytest.raises(ProblemsError) as caught:
        check(load_scenario(file))
    assert dotted in [p.field for p in caught.value.problems]
