"""Scenario validation: every problem reported at once, one line each, with field and fix."""

import subprocess
import sys

import pytest

from components.sdk.problems import ProblemsError
from orchestrator.scenario import load_scenario
from orchestrator.scenario.graph import check

GOOD = """
base_step: 0.01
stop_time: 0.1
components:
  a: {component: counter}
  g: {component: gain}
connections:
  - {from: a.count, to: g.u}
"""

# (scenario text, substring expected in the one-line problem)
MALFORMED = [
    ("base_step: 0.01\ncomponents: {a: {component: counter}\n", "invalid YAML"),
    ("- just\n- a list\n", "(top level): must be a mapping"),
    ("stop_time: 1\n", "components: must be a mapping of at least one component"),
    ("stpo_time: 1\ncomponents: {a: {component: counter}}\n", "stpo_time: unknown top-level field"),
    ("stop_time: -1\ncomponents: {a: {component: counter}}\n", "stop_time: must be > 0 s"),
    (
        "base_step: fast\ncomponents: {a: {component: counter}}\n",
        "base_step: must be a number of seconds",
    ),
    ("seed: -3\ncomponents: {a: {component: counter}}\n", "seed: must be an integer from 0 to"),
    (
        "components: {a: {component: teleporter}}\n",
        "components.a.component: unknown component 'teleporter'",
    ),
    ("components: {a: {class: nocolon}}\n", "components.a.class: 'nocolon' is not module:Class"),
    ("components: {a: {fmu: missing.fmu}}\n", "components.a.fmu: FMU file not found"),
    (
        "components: {a: {component: counter, fmu: x.fmu}}\n",
        "needs exactly one of component, class or fmu",
    ),
    ("components: {a: {component: counter, speed: 3}}\n", "components.a.speed: unknown field"),
    ("components: {a: {component: counter, parameters: {initial: fast}}}\n", "parameter 'initial'"),
    (
        "components: {a: {component: counter, parameters: {inital: 1}}}\n",
        "unknown parameter 'inital'",
    ),
    ("components: {a: {component: counter, period: 0.015}}\n", "is not a multiple of base_step"),
    (
        "components: {a: {class: no.such.module:Thing}}\n",
        "components.a: cannot import the component",
    ),
    (
        GOOD.replace("a.count, to: g.u", "a.cont, to: g.u"),
        "connections[0].from: a has no output 'cont'",
    ),
    (GOOD.replace("a.count, to: g.u", "a.count, to: g.x"), "connections[0].to: g has no input 'x'"),
    (
        GOOD.replace("a.count, to: g.u", "b.count, to: g.u"),
        "connections[0].from: unknown component 'b'",
    ),
    (GOOD.replace("a.count, to: g.u", "a_count, to: g.u"), "must be component.variable"),
    (GOOD.replace("to: g.u}", "to: g.u, delay: 0.005}"), "delay is not a multiple of base_step"),
    (GOOD + "  - {from: a.step_time, to: g.u}\n", "g.u is already driven by connections[0]"),
    (
        "components:\n  s: {component: signals}\n  g: {component: gain}\nconnections:\n  - {from: s.pose, to: g.u}\n",
        "type mismatch: s.pose is pose float64[7] but g.u is float64",
    ),
    (
        GOOD + "stop_when:\n  - {signal: a.count, op: '=>', value: 3}\n",
        "stop_when[0].op: unknown operator",
    ),
    (
        GOOD + "stop_when:\n  - {signal: a.count, op: [1], value: 3}\n",
        "stop_when[0].op: unknown operator [1]",
    ),
    (
        GOOD + "stop_when:\n  - {signal: a.count, opp: '>', value: 3}\n",
        "stop_when[0].opp: unknown field",
    ),
    (
        "components: {v: {component: vision, parameters: {cad_reading: mirrored}}}\n",
        "components.v.parameters: parameter 'cad_reading' must be one of negated_scaled, ",
    ),
    (GOOD + "robot: {body_pose: a.count}\n", "robot.body_pose: a.count is not a pose"),
    (GOOD + "world: {room: {size: [14, 14]}}\n", "world.room.size: must be a list of 3 numbers"),
    (GOOD + "record: {images: maybe}\n", "record.images: must be true or false"),
    (GOOD + "record: {exclude: [a.nothing]}\n", "record.exclude[0]: a has no output 'nothing'"),
    (GOOD + "record: {every: {a.count: 0}}\n", "record.every.a.count: must be an integer >= 1"),
    (GOOD + "record: {keep: all}\n", "record.keep: unknown field"),
    (GOOD + "record: {zstd_level: 0}\n", "record.zstd_level: must be an integer from 1 to 19"),
    (GOOD + "record: {zstd_level: 3.0}\n", "record.zstd_level: must be an integer from 1 to 19"),
    (
        GOOD + "world: {cylinders: [{center: [0, 0], radius: -1}]}\n",
        "world.cylinders[0].radius: must be > 0",
    ),
    (
        GOOD + "world: {room: {size: [4, 4, 3]}, goal: {position: [9, 0]}}\n",
        "world.goal.position: [9.0, 0.0] lies outside the room",
    ),
    (GOOD + "world: {meshes: [{path: nowhere.obj}]}\n", "world.meshes[0].path: file not found"),
    (
        GOOD
        + "world: {room: {size: [3, 3, 3]}, random_cylinders: {count: 50, radius: [0.5, 0.6]}}\n",
        "random_cylinders.count: only",
    ),
]


@pytest.mark.parametrize("text,expected", MALFORMED, ids=[m[1][:40] for m in MALFORMED])
def test_malformed_scenario_gives_its_one_line_problem(write_scenario, text, expected):
    path = write_scenario(text)
    with pytest.raises(ProblemsError) as caught:
        check(load_scenario(path))
    lines = str(caught.value).splitlines()
    matching = [line for line in lines if expected in line]
    assert matching, f"{expected!r} not in {lines}"
    assert all(line.startswith(str(path)) for line in lines)  # every line names the file


def test_every_problem_is_reported_at_once(write_scenario):
    path = write_scenario(
        "stop_time: -1\nseed: x\ncomponents:\n  a: {component: counter, parameters: {inital: 1}}\n"
        "  b: {component: nope}\nconnections:\n  - {from: a.count, to: c.u}\n"
    )
    with pytest.raises(ProblemsError) as caught:
        check(load_scenario(path))
    text = str(caught.value)
    for expected in ("stop_time", "seed", "components.b.component", "connections[0].to"):
        assert expected in text
    assert len(caught.value.problems) >= 4


def test_unconnected_input_without_start_value_is_rejected(write_scenario):
    path = write_scenario("components:\n  k: {class: components.examples.component:Sink}\n")
    with pytest.raises(ProblemsError) as caught:
        check(load_scenario(path))
    assert "input 'value' is not connected and has no start value" in str(caught.value)
    wired = write_scenario(
        "components:\n  k: {class: components.examples.component:Sink}\n  a: {component: counter}\n"
        "connections:\n  - {from: a.count, to: k.value}\n",
        name="wired.yaml",
    )
    check(load_scenario(wired))


def test_algebraic_loop_is_rejected_naming_its_path(write_scenario):
    path = write_scenario(
        """
        components:
          g1: {component: gain}
          g2: {component: gain}
        connections:
          - {from: g1.y, to: g2.u}
          - {from: g2.y, to: g1.u}
        """
    )
    with pytest.raises(ProblemsError) as caught:
        check(load_scenario(path))
    assert "algebraic loop: g1.y -> g2.u -> g2.y -> g1.u" in str(caught.value)
    assert "add a delay" in str(caught.value)
    # the same loop with a delay on one edge is fine
    fixed = path.read_text().replace("to: g1.u}", "to: g1.u, delay: 0.01}")
    path.write_text(fixed)
    check(load_scenario(path))


def test_overrides_set_top_level_fields_and_component_parameters(write_scenario):
    path = write_scenario(GOOD)
    scenario = load_scenario(path, ["stop_time=5", "g.gain=2.5", "seed=9"])
    assert scenario.stop_time_ns == 5_000_000_000
    assert scenario.components["g"].parameters == {"gain": 2.5}
    assert scenario.seed == 9
    assert load_scenario(path, seed=4).seed == 4
    with pytest.raises(ProblemsError, match="neither a top-level field nor a component"):
        load_scenario(path, ["nothing.here=1"])


def test_the_scenario_keeps_its_files_text(write_scenario):
    """``source_text`` is the file's text, whatever the file says (``record.every`` too)."""
    text = GOOD + "record: {every: {a.count: 2}, exclude: [g.y]}\n"
    path = write_scenario(text)
    scenario = load_scenario(path)
    assert scenario.source_text == path.read_text()
    assert {str(ref): n for ref, n in scenario.record.every.items()} == {"a.count": 2}


def test_the_check_loads_each_class_once_and_reports_what_setup_would_reject(
    write_scenario, monkeypatch
):
    """The wiring check resolves and checks parameters as every host does
    (components.sdk.protocol.parameter_report): one class load per component, the check's
    messages and a failing check each one line."""
    from orchestrator.scenario import graph

    loaded = []
    real = graph.load_class

    def counting(spec):
        loaded.append(spec)
        return real(spec)

    monkeypatch.setattr(graph, "load_class", counting)
    plan = check(load_scenario(write_scenario(GOOD)))
    assert sorted(loaded) == sorted(spec.class_spec for spec in plan.scenario.components.values())
    assert plan.parameters["g"] == {"gain": 1.0}

    from components.examples.component import Gain

    def rejecting(cls, parameters):
        return ["gain is too large", "gain is odd"]

    monkeypatch.setattr(Gain, "check_parameters", classmethod(rejecting))
    with pytest.raises(ProblemsError) as caught:
        check(load_scenario(write_scenario(GOOD)))
    assert [p.line().split(": ", 1)[1] for p in caught.value.problems] == [
        "components.g.parameters: gain is too large (fix: its parameters, units and ranges: "
        "hector describe gain)",
        "components.g.parameters: gain is odd (fix: its parameters, units and ranges: hector "
        "describe gain)",
    ]

    def failing(cls, parameters):
        raise RuntimeError("no\ncheck")

    monkeypatch.setattr(Gain, "check_parameters", classmethod(failing))
    with pytest.raises(ProblemsError) as caught:
        check(load_scenario(write_scenario(GOOD)))
    assert [p.message for p in caught.value.problems] == ["check_parameters failed: no; check"]


def test_cli_prints_one_line_per_problem_without_traceback(write_scenario):
    path = write_scenario("stop_time: -1\ncomponents: {a: {component: teleporter}}\n")
    done = subprocess.run(
        [sys.executable, "-m", "orchestrator.cli", "validate", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 2
    assert "Traceback" not in done.stderr
    assert "stop_time: must be > 0 s" in done.stderr
    assert "(fix: use one of" in done.stderr
    ok = subprocess.run(
        [
            sys.executable,
            "-m",
            "orchestrator.cli",
            "validate",
            str(write_scenario(GOOD, "ok.yaml")),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert ok.returncode == 0 and "ok (2 components, 1 connections" in ok.stdout


def test_world_geometry_helpers_and_seeded_clutter():
    import numpy as np

    from components.world.reader import parse_world

    data = {
        "room": {"size": [25, 25, 10]},
        "random_cylinders": {
            "count": 30,
            "radius": [0.25, 1.0],
            "seed": 1,
            "clear_radius": 1.5,
            "keep_clear": [[-10, 7.5]],
        },
        "start": {"position": [-10, 0]},
        "goal": {"position": [10, 0]},
    }
    world, problems = parse_world(data)
    assert problems == [] and len(world.cylinders) == 30
    again, _ = parse_world(data)
    assert again.cylinders == world.cylinders  # same seed, same layout
    other, _ = parse_world({**data, "random_cylinders": {**data["random_cylinders"], "seed": 2}})
    assert other.cylinders != world.cylinders
    # start, goal and the extra point keep clear_radius from every cylinder surface
    clearance, _ = world.clearance(np.array([[-10, 0], [10, 0], [-10, 7.5]]))
    assert np.all(clearance >= 1.5)
    # clearance is the horizontal distance to the nearest surface, with its name
    simple, _ = parse_world(
        {"room": {"size": [10, 10, 3]}, "cylinders": [{"center": [2, 0], "radius": 1}]}
    )
    distance, names = simple.clearance(np.array([[0.0, 0.0], [0.0, 4.5]]))
    np.testing.assert_allclose(distance, [1.0, 0.5])
    assert names == ["cylinder_0", "wall_+y"]
    assert parse_world(simple.to_dict())[0] == simple  # the form sent to components reads back


def test_clearance_is_the_norm_to_every_cylinder_wall_and_mesh_vertex_bit_for_bit(tmp_path):
    """clearance's own arithmetic (made once, squares before the root) against the plain
    np.linalg.norm over every obstacle: the same floats, the same names."""
    import numpy as np

    from components.world import WALL_NAMES, mesh_vertices_world
    from components.world.reader import parse_world

    rng = np.random.default_rng(5)
    vertices = rng.uniform(-1.0, 1.0, (500, 3))
    obj = tmp_path / "rock.obj"
    obj.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in vertices) + "f 1 2 3\n")
    world, problems = parse_world(
        {
            "room": {"size": [12, 10, 3], "center": [0.5, -0.25]},
            "cylinders": [
                {"center": [2, 1], "radius": 0.5},
                {"center": [-3, -2], "radius": 1.25},
                {"center": [0, 3.5], "radius": 0.3},
            ],
            "meshes": [{"path": str(obj), "position": [-2, 2, 0], "yaw": 0.7, "scale": 1.5}],
        }
    )
    assert problems == []
    points = rng.uniform(-6.5, 6.5, (400, 2))
    placed = mesh_vertices_world(world.meshes[0])[:, :2]
    centres, radii = world.cylinder_arrays()
    hx, hy = 6.0, 5.0
    walls = np.stack(
        [
            0.5 + hx - points[:, 0],
            points[:, 0] - (0.5 - hx),
            -0.25 + hy - points[:, 1],
            points[:, 1] - (-0.25 - hy),
        ],
        axis=1,
    )
    mesh = np.min(np.linalg.norm(points[:, None, :] - placed[None], axis=2), axis=1)
    expected = np.concatenate(
        [np.linalg.norm(points[:, None, :] - centres[None], axis=2) - radii, walls, mesh[:, None]],
        axis=1,
    )
    labels = ["cylinder_0", "cylinder_1", "cylinder_2", *WALL_NAMES, world.meshes[0].name]
    for _ in range(2):  # the second call uses the geometry made by the first
        distance, names = world.clearance(points)
        assert np.array_equal(distance, np.min(expected, axis=1))
        assert names == [labels[i] for i in np.argmin(expected, axis=1)]
    assert {n for n in names} >= {"cylinder_0", world.meshes[0].name, "wall_+x"}
    single, name = world.clearance(points[7])  # one point
    assert single[0] == distance[7] and name == [names[7]]
    assert world.clearance_at(*map(float, points[7])) == (distance[7], names[7])  # with a mesh


def test_clearance_at_one_point_is_the_arrays_clearance_bit_for_bit():
    """The run metrics' one-point clearance (Python floats without meshes) against the arrays'
    path: the same floats and names, ties included (the first obstacle, as np.argmin)."""
    import numpy as np

    from components.world.reader import parse_world

    world, problems = parse_world(
        {
            "room": {"size": [12, 10, 3], "center": [0.5, -0.25]},
            "cylinders": [
                {"center": [2, 1], "radius": 0.5},
                {"center": [-3, -2], "radius": 1.25},
                {"center": [0.1, 3.5], "radius": 0.3},
            ],
        }
    )
    assert problems == []
    rng = np.random.default_rng(11)
    points = np.concatenate(
        [
            rng.uniform(-6.5, 6.5, (2000, 2)),  # inside and outside the room and cylinders
            [[0.5, -0.25], [3.0, 1.0], [1.0, 1.0], [-3.0, -2.0], [7.0, 5.0], [1e150, 0.0]],
        ]
    )
    distance, names = world.clearance(points)
    at = [world.clearance_at(float(x), float(y)) for x, y in points]
    assert np.array_equal(np.array([d for d, _ in at]), distance)
    assert [n for _, n in at] == names
    assert all(type(d) is float for d, _ in at)
    # a tie: the centre of a square room without cylinders is as far from every wall
    square, _ = parse_world({"room": {"size": [4, 4, 3]}})
    assert square.clearance_at(0.0, 0.0) == (2.0, "wall_+x")
    assert square.clearance(np.array([[0.0, 0.0]]))[1] == ["wall_+x"]
    # NaN, or no obstacle at all: what the arrays give
    nan_d, nan_name = world.clearance_at(float("nan"), 0.0)
    assert np.isnan(nan_d) and nan_name == world.clearance(np.array([[np.nan, 0.0]]))[1][0]
    empty, _ = parse_world({})
    assert empty.clearance_at(1.0, 2.0) == (np.inf, "")


def test_every_shipped_scenario_validates():
    from pathlib import Path

    for path in sorted((Path(__file__).resolve().parents[2] / "scenarios").glob("*.yaml")):
        check(load_scenario(path))
