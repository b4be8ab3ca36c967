"""Bad input, class by class: the real CLI exits 2 with exactly one line per problem (naming the
file and the field), never a traceback, and `hector validate` rejects what `hector run` would.

Each CLI test puts several examples of its class into one invocation where the problems are
reported together (one line each), so the whole class costs a few CLI starts; the fast
in-process tests below them cover every field of a class with every kind of bad value.
"""

import shutil
import socket
import zipfile
from pathlib import Path

import pytest

from components.sdk import bus
from components.sdk.problems import INT64_MAX, SEED_MAX, ProblemsError
from orchestrator.scenario import load_scenario
from orchestrator.scenario.graph import check

ROOT = Path(__file__).resolve().parents[2]
COUNTER = "components:\n  a: {component: counter}\n"


def assert_problems(done, expected, file=None):
    """``done`` exited 2 without a traceback, printing exactly one line per ``(field, text)`` of
    ``expected``: ``FILE: FIELD: ...text...``."""
    assert "Traceback" not in done.stderr, done.stderr
    assert done.returncode == 2, (done.returncode, done.stdout, done.stderr)
    lines = done.stderr.strip().splitlines()
    assert len(lines) == len(expected), "\n".join(lines)
    for field, text in expected:
        head = f"{file}: {field}: " if file is not None else f"{field}: "
        matching = [line for line in lines if line.startswith(head) and text in line]
        assert len(matching) == 1, f"{head!r} + {text!r} not exactly once in:\n" + "\n".join(lines)
    return lines


def problems(path, overrides=(), seed=None):
    """The one-line problems ``hector validate`` prints for a scenario (in-process, fast)."""
    with pytest.raises(ProblemsError) as caught:
        check(load_scenario(path, list(overrides), seed))
    return caught.value.problems


# --------------------------------------------------------------------------- encodings
ENCODINGS = {
    "invalid_utf8": (b"stop_time: 1\nname: \xff\xfe\n" + COUNTER.encode(), "byte offset 19"),
    "binary": (bytes(range(256)) * 4, "byte offset 128"),
    "nul_in_utf8": (b"stop_time: 1\x00\n" + COUNTER.encode(), "byte offset 12"),
    "latin1": ("name: caf\xe9\n".encode("latin-1") + COUNTER.encode(), "byte offset 9"),
    "utf16": (("stop_time: 1\n" + COUNTER).encode("utf-16"), "byte offset 0"),
}


@pytest.mark.parametrize("name", ENCODINGS)
def test_scenario_that_is_not_utf8_yaml_text_is_one_line_naming_file_and_offset(
    hector, tmp_path, name
):
    content, offset = ENCODINGS[name]
    path = tmp_path / f"{name}.yaml"
    path.write_bytes(content)
    assert_problems(hector("validate", path), [("(file)", offset)], file=path)
    if name == "invalid_utf8":  # run rejects it the same way, before starting anything
        out = tmp_path / "out"
        assert_problems(hector("run", path, "--out", out), [("(file)", offset)], file=path)
        assert not out.exists()


# --------------------------------------------------------------------------- files
def _copy_fmu(source: Path, target: Path, xml=None, drop=lambda name: False) -> Path:
    """A copy of the FMU ``source`` with its modelDescription.xml rewritten by ``xml`` (a
    function of the text) and the members for which ``drop`` is true left out."""
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w") as zout:
        for item in zin.infolist():
            if drop(item.filename):
                continue
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml" and xml is not None:
                data = xml(data.decode()).encode()
            zout.writestr(item.filename, data)
    return target


def _bad_fmus(scaler_fmu: Path, folder: Path) -> dict[str, tuple[Path, str]]:
    """Instance name -> (an unusable FMU made from the real one, what the problem says)."""
    import re

    from fmpy import platform

    cosim = re.compile(r"<CoSimulation[^>]*/>")
    text = folder / "text.fmu"
    text.write_text("this is a text file, not a zip archive\n")
    made = {
        "text": (text, "not an FMU: not a zip archive"),
        "nomd": (
            _copy_fmu(scaler_fmu, folder / "nomd.fmu", drop=lambda n: n == "modelDescription.xml"),
            "not an FMU: the archive has no modelDescription.xml",
        ),
        "badxml": (
            _copy_fmu(scaler_fmu, folder / "badxml.fmu", xml=lambda x: x[: len(x) // 2]),
            "modelDescription.xml is not well-formed XML",
        ),
        "fmi1": (
            _copy_fmu(
                scaler_fmu,
                folder / "fmi1.fmu",
                xml=lambda x: x.replace('fmiVersion="2.0"', 'fmiVersion="1.0"'),
            ),
            "is an FMI 1.0 FMU; only FMI 2.0 and 3.0 are supported",
        ),
        "me": (
            _copy_fmu(
                scaler_fmu,
                folder / "me.fmu",
                xml=lambda x: cosim.sub('<ModelExchange modelIdentifier="Scaler"/>', x),
            ),
            "is not a co-simulation FMU (model exchange only: no <CoSimulation> element)",
        ),
        "nobin": (
            _copy_fmu(
                scaler_fmu,
                folder / "nobin.fmu",
                drop=lambda n: n.startswith(f"binaries/{platform}/"),
            ),
            f"has no binary for this platform ({platform})",
        ),
        "schema": (
            _copy_fmu(
                scaler_fmu, folder / "schema.fmu", xml=lambda x: re.sub(r' guid="[^"]*"', "", x)
            ),
            "modelDescription.xml does not follow the FMI 2.0 schema: ",
        ),
        "step": (
            _copy_fmu(
                scaler_fmu,
                folder / "step.fmu",
                xml=lambda x: x.replace(
                    "</LogCategories>", '</LogCategories>\n<DefaultExperiment stepSize="1e-12"/>'
                ),
            ),
            "DefaultExperiment stepSize 1e-12",
        ),
    }
    return made


def test_unusable_fmus_and_meshes_are_one_line_each_at_validation(hector, scaler_fmu, tmp_path):
    fmus = _bad_fmus(scaler_fmu, tmp_path)
    meshes = {
        "missing.obj": "file not found",
        "binary.obj": "not UTF-8 text",
        "words.obj": "no triangles",
        "noise.ply": "not a readable mesh",
        "zeros.stl": "no triangles",
        "notes.txt": "not a readable mesh",
    }
    (tmp_path / "binary.obj").write_bytes(bytes(range(256)) * 8)
    (tmp_path / "words.obj").write_text("this is not a mesh\n")
    (tmp_path / "noise.ply").write_text("hello\n")
    (tmp_path / "zeros.stl").write_bytes(bytes(10))
    (tmp_path / "notes.txt").write_text("1 2 3\n")
    path = tmp_path / "files.yaml"
    path.write_text(
        "components:\n"
        + "".join(f"  {name}: {{fmu: {fmu.name}}}\n" for name, (fmu, _) in fmus.items())
        + "world:\n  meshes:\n"
        + "".join(f"    - {{path: {mesh}}}\n" for mesh in meshes)
    )
    expected = [(f"components.{name}.fmu", f"{fmu}: {what}") for name, (fmu, what) in fmus.items()]
    expected += [(f"world.meshes[{i}].path", what) for i, what in enumerate(meshes.values())]
    lines = assert_problems(hector("validate", path), expected, file=path)
    mesh_lines = [line for line in lines if ": world.meshes[" in line]
    for line, mesh in zip(mesh_lines, meshes, strict=True):
        assert str(tmp_path / mesh) in line  # each mesh line names its file
    # `run` rejects the text file in the FMU slot the same way, before starting anything
    one = tmp_path / "one.yaml"
    one.write_text("components:\n  text: {fmu: text.fmu}\n")
    out = tmp_path / "out"
    assert_problems(hector("run", one, "--out", out), [expected[0]], file=one)
    assert not out.exists()


def test_the_real_fmu_and_a_real_mesh_still_validate(scaler_fmu, tmp_path):
    shutil.copy(ROOT / "scenarios" / "forest" / "trunks.obj", tmp_path / "trunks.obj")
    path = tmp_path / "good.yaml"
    path.write_text(
        f"components:\n  s: {{fmu: {scaler_fmu}}}\nworld: {{meshes: [{{path: trunks.obj}}]}}\n"
    )
    check(load_scenario(path))


# --------------------------------------------------------------------------- numbers
DURATIONS = ["base_step", "stop_time", "step_timeout", "startup_timeout", "period", "delay"]
#: (YAML text, what the problem says); every duration rejects each of them
BAD_DURATIONS = [
    ("1.0e+300", "does not fit in int64 nanoseconds"),
    ("9.3e+9", "does not fit in int64 nanoseconds"),
    (".nan", "finite"),
    ("-.inf", "finite"),
    ("-1", "must be >"),
    ("1.0e-12", "below 1 ns (it would round to 0)"),  # an error, not 0
    ("1.5e-9", "is not a whole number of nanoseconds"),
    ("1e300", "does not fit in int64 nanoseconds"),  # a float, as YAML 1.2 reads it
    ("true", "must be a number of seconds"),
    ("[1]", "must be a number of seconds"),
]


def _with_duration(field: str, text: str) -> tuple[str, str]:
    """A scenario whose ``field`` is ``text``, and the problem's field name."""
    if field == "period":
        return f"components:\n  a: {{component: counter, period: {text}}}\n", "components.a.period"
    if field == "delay":
        return (
            "components:\n  a: {component: counter}\n  g: {component: gain}\n"
            f"connections:\n  - {{from: a.count, to: g.u, delay: {text}}}\n",
            "connections[0].delay",
        )
    return f"{field}: {text}\n{COUNTER}", field


@pytest.mark.parametrize("text,says", BAD_DURATIONS, ids=[b[0] for b in BAD_DURATIONS])
@pytest.mark.parametrize("field", DURATIONS)
def test_every_duration_rejects_values_out_of_range(write_scenario, field, text, says):
    if field == "delay" and text == "1.0e-12":
        says = "is not a whole number of nanoseconds"  # a delay may be 0, but not 1e-12
    scenario, name = _with_duration(field, text)
    found = problems(write_scenario(scenario))
    assert [p.field for p in found] == [name]
    assert says in found[0].line() and found[0].fix


SEEDS = {  # where a seed goes (SEED is replaced), and the problem's field
    "seed": ("seed: SEED\n" + COUNTER, "seed"),
    "random_cylinders": (
        "world: {room: {size: [10, 10, 3]}, random_cylinders: {count: 2, seed: SEED}}\n" + COUNTER,
        "world.random_cylinders.seed",
    ),
    "texture": ("world: {texture: {seed: SEED}}\n" + COUNTER, "world.texture.seed"),
    "mesh_texture": (
        f"world: {{meshes: [{{path: {ROOT}/scenarios/forest/trunks.obj, texture: {{seed: SEED}}}}]}}\n"
        + COUNTER,
        "world.meshes[0].texture.seed",
    ),
}
BAD_SEEDS = ["-1", str(2**63), str(2**64), "1.0e+30", "1e30", "2.5", "true", "x"]


@pytest.mark.parametrize("text", BAD_SEEDS)
@pytest.mark.parametrize("kind", SEEDS)
def test_every_seed_must_be_an_integer_from_0_to_2_63_minus_1(write_scenario, kind, text):
    template, name = SEEDS[kind]
    found = problems(write_scenario(template.replace("SEED", text)))
    assert [p.field for p in found] == [name]
    assert "must be an integer from 0 to 2**63 - 1" in found[0].message


def test_overrides_and_seed_option_are_checked_like_the_file(write_scenario):
    path = write_scenario(COUNTER)
    found = problems(
        path,
        ["stop_time=1.0e-12", "seed=1.0e+30", "world.texture.seed=-1", "components.a.period=.nan"],
        seed="-1",
    )
    assert sorted(p.field for p in found) == sorted(
        ["--seed", "stop_time", "seed", "world.texture.seed", "components.a.period"]
    )
    assert [p.field for p in problems(path, seed=str(2**64))] == ["--seed"]


def test_the_extremes_of_the_ranges_are_accepted(write_scenario):
    path = write_scenario(
        f"seed: {SEED_MAX}\nbase_step: 1.0e-9\nstop_time: 9.2e+9\nstep_timeout: 9.2e+9\n"
        f"world: {{texture: {{seed: {SEED_MAX}}}}}\n{COUNTER}"
    )
    scenario = load_scenario(path, seed=str(SEED_MAX))
    check(scenario)
    assert scenario.seed == SEED_MAX and scenario.stop_time_ns == 9_200_000_000 * 10**9
    assert scenario.stop_time_ns <= INT64_MAX and scenario.base_step_ns == 1


def test_numbers_out_of_range_through_the_cli(hector, tmp_path):
    path = tmp_path / "numbers.yaml"
    path.write_text(
        "stop_time: 1.0e+300\nseed: 18446744073709551616\nstep_timeout: .nan\n"
        "startup_timeout: 1.0e+300\nbase_step: 1.0e-12\n"
        "world: {room: {size: [10, 10, 3]}, random_cylinders: {count: 1, seed: -1},"
        f" texture: {{seed: {2**63}}}}}\n" + COUNTER
    )
    expected = [
        ("stop_time", "does not fit in int64 nanoseconds"),
        ("seed", "must be an integer from 0 to 2**63 - 1"),
        ("step_timeout", "finite"),
        ("startup_timeout", "does not fit in int64 nanoseconds"),
        ("base_step", "below 1 ns"),
        ("world.random_cylinders.seed", "got -1"),
        ("world.texture.seed", f"got {2**63}"),
    ]
    assert_problems(hector("validate", path), expected, file=path)
    good = tmp_path / "good.yaml"
    good.write_text(COUNTER)
    assert_problems(hector("validate", good, "--seed", "-1"), [("--seed", "got -1")], file=good)
    out = tmp_path / "out"
    done = hector("run", good, "--out", out, "--seed", "1e30", "--set", "stop_time=1.0e-12")
    assert_problems(done, [("--seed", "got '1e30'"), ("stop_time", "below 1 ns")], file=good)
    assert not out.exists()


def test_a_scenario_at_the_edges_of_the_ranges_runs(hector, tmp_path):
    path = tmp_path / "edge.yaml"
    path.write_text(f"seed: {SEED_MAX}\nbase_step: 1.0e-9\nstop_time: 3.0e-9\n{COUNTER}")
    done = hector("run", path, "--out", tmp_path / "out", "--in-process", "--quiet")
    assert done.returncode == 0, done.stderr
    assert "reached stop_time" in done.stdout


# --------------------------------------------------------------------------- duplicate keys
def test_a_key_given_twice_names_the_key_and_both_lines(hector, tmp_path):
    path = tmp_path / "dup.yaml"
    path.write_text(
        "stop_time: 1\n"  # line 1
        "components:\n"
        "  a: {component: counter}\n"  # line 3
        "  g:\n"
        "    component: gain\n"
        "    parameters: {gain: 1, gain: 2}\n"  # line 6
        "  a: {component: gain}\n"  # line 7
        "connections:\n"
        "  - {from: a.count, to: g.u, to: g.x}\n"  # line 9
        "stop_time: 2\n"  # line 10
    )
    expected = [
        ("components.g.parameters.gain", "on line 6, column 18 and line 6, column 27"),
        ("components.a", "on line 3 and line 7"),
        ("connections[0].to", "line 9, column 21 and line 9, column 30"),
        ("stop_time", "on line 1 and line 10"),
    ]
    assert_problems(hector("validate", path), expected, file=path)
    good = tmp_path / "good.yaml"
    good.write_text(COUNTER)
    done = hector("validate", good, "--set", "a.schedule={x: 1, x: 2}")
    assert_problems(done, [("--set a.schedule: x", "key given twice")], file=good)


def test_merge_keys_are_not_duplicates(write_scenario):
    path = write_scenario(
        "defaults: &d {component: gain, parameters: {gain: 2}}\n"
        "components:\n  g: {<<: *d, parameters: {gain: 3}}\n"
    )
    found = problems(path)
    assert [p.field for p in found] == ["defaults"]  # only the unknown top-level field


def test_values_json_cannot_carry_are_rejected_and_dates_read_as_text(write_scenario):
    """The run sends the scenario and parameters to components as JSON: a ``!!binary`` or
    ``!!set`` would fail there, so validation names it; a date is just text in a scenario."""
    path = write_scenario(
        "description: 2024-01-01\nname: 2024-01-02\n"
        "components:\n  a: {component: counter, parameters: {noise: !!set {x}}}\n"
        "record: {exclude: [!!binary aGVsbG8=]}\n"
    )
    found = problems(path)
    assert sorted(p.field for p in found) == [
        "components.a.parameters.noise",
        "record.exclude[0]",
    ]
    ok = write_scenario("description: 2024-01-01\nname: 2024-01-02\n" + COUNTER, "ok.yaml")
    assert load_scenario(ok).name == "2024-01-02"


# --------------------------------------------------------------------------- messages
def test_a_float_without_a_dot_is_a_float_and_fields_are_named_as_written(hector, tmp_path):
    """``1e300``, ``1E-3``, ``2e3`` are floats, as YAML 1.2 reads them (YAML 1.1 would read
    strings): the problems are those of the values, not of their spelling."""
    path = tmp_path / "messages.yaml"
    path.write_text(
        "stop_time: 1e300\nbase_step: 1E-3\nseed: 1e3\n"
        "stop_when:\n  - {signal: a.count, op: '>', value: 2e3}\n" + COUNTER
    )
    expected = [
        ("stop_time", "does not fit in int64 nanoseconds"),
        ("seed", "write it without a dot: 1000"),
    ]
    assert_problems(hector("validate", path), expected, file=path)
    path.write_text("stop_time: 1e0\nbase_step: 1E-3\n" + COUNTER)
    assert hector("validate", path).returncode == 0
    world = tmp_path / "world.yaml"
    world.write_text("world: 5\n" + COUNTER)
    assert_problems(
        hector("validate", world), [("world", "must be a mapping, got int")], file=world
    )


def test_world_numbers_read_as_yaml_1_2_floats(write_scenario):
    path = write_scenario(
        "world:\n  cylinders: [{center: [1e1, 0], radius: 2e-1}]\n  goal: {position: [.nan, 0]}\n"
        + COUNTER
    )
    found = {p.field: p for p in problems(path)}
    assert set(found) == {"world.goal.position"}  # 1e1 and 2e-1 are numbers
    assert "finite numbers" in found["world.goal.position"].message


# --------------------------------------------------------------------------- command line
def test_run_rejects_a_bad_command_line_before_starting(hector, tmp_path):
    path = tmp_path / "ok.yaml"
    path.write_text(COUNTER)
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    done = hector("run", path, "--out", blocker / "out")
    assert_problems(done, [("--out", "cannot create the directory")])
    done = hector("run", path, "--out", tmp_path / "out", "--listen", "nonsense")
    assert_problems(done, [("--listen", "'nonsense' is not a zenoh endpoint")])
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------- parameter ranges
def test_parameters_setup_would_reject_are_rejected_by_validate(hector, tmp_path):
    """Ranges the components check when they set up (each component's check_parameters): a
    scenario that validates starts."""
    path = tmp_path / "ranges.yaml"
    path.write_text(
        "stop_time: 1\ncomponents:\n"
        "  dynamics: {component: dynamics, parameters: {stiffness: -1}}\n"
        "  renderer: {component: renderer, parameters: {fov_deg: 400, near_clip: 0}}\n"
        "  vision: {component: vision, parameters: {tau_hp: -0.5}}\n"
        "  v2: {component: vision, parameters: {cad_reading: mirrored}}\n"
    )
    expected = [
        ("components.dynamics.parameters", "stiffness must be > 0, got -1.0"),
        ("components.renderer.parameters", "'fov_deg' = 400.0: must be in (0, 360) degrees"),
        ("components.renderer.parameters", "'near_clip' = 0.0: must be > 0 m"),
        ("components.vision.parameters", "tau_hp and tau_lp must be > 0 s"),
        ("components.v2.parameters", "'cad_reading' must be one of negated_scaled"),
    ]
    assert_problems(hector("validate", path), expected, file=path)


@pytest.mark.parametrize("name", ["dynamics", "renderer", "vision", "walknet"])
def test_every_packaged_components_defaults_pass_its_own_check(name):
    from components.sdk.protocol import resolve_parameters
    from components.sdk.runner import load_class
    from orchestrator.scenario import BUILTIN_COMPONENTS

    component_class = load_class(BUILTIN_COMPONENTS[name])
    defaults = resolve_parameters(component_class.describe({}), {})
    assert component_class.check_parameters(defaults) == []


@pytest.fixture
def busy_port():
    """A loopback port something else listens on."""
    with socket.socket() as holder:
        holder.bind(("127.0.0.1", 0))
        holder.listen()
        yield holder.getsockname()[1]


def one_line_error(done, flag: str) -> str:
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr and done.stderr.count("\n") == 1, done.stderr
    assert done.stderr.startswith(f"{flag}: "), done.stderr
    return done.stderr


def test_a_busy_or_unknown_listen_endpoint_is_one_line_exit_2(hector, busy_port, tmp_path):
    walk = ["scenarios/walk.yaml", "--set", "stop_time=0.1", "--quiet"]
    busy = f"tcp/127.0.0.1:{busy_port}"
    done = hector("run", *walk, "--out", tmp_path / "a", "--listen", busy)
    assert f"{busy} is in use" in one_line_error(done, "--listen")
    assert not (tmp_path / "a").exists()  # refused before anything was written
    done = hector("run", *walk, "--out", tmp_path / "b", "--listen", "bogus/xyz")
    assert "no protocol 'bogus'" in one_line_error(done, "--listen")
    done = hector("component", "gain", "--run-id", "r", "--listen", busy)
    assert f"{busy} is in use" in one_line_error(done, "--listen")


def test_an_unreachable_connect_endpoint_is_named(hector, tmp_path):
    nowhere = f"tcp/127.0.0.1:{bus.free_loopback_port()}"  # nothing listens there
    done = hector(
        "run", "scenarios/walk.yaml", "--set", "stop_time=0.1", "--quiet",
        "--out", tmp_path / "run", "--connect", nowhere,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr  # the scenario needs nothing from it: it goes on
    warnings = [line for line in done.stderr.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and f"--connect {nowhere}: no Zenoh peer answered" in warnings[0]
    assert (tmp_path / "run" / "summary.json").is_file()
    port = bus.free_loopback_port()
    peer = bus.open_session(listen=[f"tcp/127.0.0.1:{port}"])  # something does listen here
    try:
        done = hector(
            "run", "scenarios/walk.yaml", "--set", "stop_time=0.1", "--quiet",
            "--out", tmp_path / "reached", "--connect", f"tcp/127.0.0.1:{port}",
        )  # fmt: skip
    finally:
        peer.close()
    assert done.returncode == 0 and "warning" not in done.stderr, done.stderr
    done = hector(
        "component", "vision", "--free-running", "--camera-key", "t/camera", "--pose-key",
        "t/pose", "--command-key", "t/command", "--connect", nowhere,
    )  # fmt: skip
    assert f"{nowhere}: no Zenoh peer answered" in one_line_error(done, "--connect")


def test_ros2_flags_are_checked_before_anything_starts(hector):
    ros = ["component", "vision", "--free-running", "--encoding", "ros2"]
    done = hector(*ros, "--camera-topic", "/cam", "--pose-topic", "/p", "--command-topic", "/2x")
    assert "'/2x' is not a ROS 2 topic name" in one_line_error(done, "command topic")
    done = hector(*ros, "--camera-key", "robot/cam", "--command-topic", "/cmd_vel")
    assert "is for --encoding protobuf" in done.stderr and "--camera-topic" in done.stderr
    assert done.returncode == 2 and "Traceback" not in done.stderr
    done = hector(*ros, "--camera-topic", "/c", "--command-topic", "/v", "--ros-domain-id", "300")
    assert "300 is not a ROS 2 domain id" in one_line_error(done, "--ros-domain-id")
    done = hector("component", "vision", "--free-running", "--camera-topic", "/c")
    assert "is for --encoding ros2" in done.stderr and done.returncode == 2


def test_a_bad_or_unreachable_sweep_scheduler_is_one_line_exit_2(hector, tmp_path):
    """hector sweep's endpoint is its Dask scheduler: malformed, or nothing listening (a free
    loopback port): one line naming --scheduler, exit 2, nothing written."""
    sweep = ["sweep", "scenarios/walk.yaml", "--vary", "stop_time=0.1,0.2"]
    nowhere = f"tcp://127.0.0.1:{bus.free_loopback_port()}"
    for address, says in (
        ("bogus/xyz", "is not a Dask address"),
        ("tcp://127.0.0.1", "missing port number"),
        (nowhere, "nothing accepts a connection there (Connection refused)"),
    ):
        done = hector(*sweep, "--scheduler", address, "--out", tmp_path / "sweep")
        assert says in one_line_error(done, "--scheduler"), done.stderr
        assert not (tmp_path / "sweep").exists()


def test_remote_components_are_checked_before_anything_starts(hector, tmp_path):
    walk = ["run", "scenarios/walk.yaml", "--set", "stop_time=0.1", "--quiet"]
    done = hector(*walk, "--out", tmp_path / "a", "--remote", "walknet")
    assert "needs the run's key" in one_line_error(done, "--remote")
    assert not (tmp_path / "a").exists()
    done = hector(*walk, "--out", tmp_path / "b", "--remote", "nobody", "--in-process")
    assert done.returncode == 2 and "no component 'nobody'" in done.stderr
    assert "needs the bus" in done.stderr and "Traceback" not in done.stderr


def test_in_process_flags_on_the_bus_are_one_line_and_nothing_starts(hector, tmp_path):
    walk = ["run", "scenarios/walk.yaml", "--set", "stop_time=0.1", "--quiet"]
    for flag in ("--parallel", "--no-pipeline"):
        done = hector(*walk, "--out", tmp_path / flag, flag)
        assert "only means something in-process" in one_line_error(done, flag), done.stderr
        assert not (tmp_path / flag).exists()


def test_batch_ticks_out_of_place_are_one_line_and_nothing_starts(hector, tmp_path):
    walk = ["run", "scenarios/walk.yaml", "--set", "stop_time=0.1", "--quiet"]
    cases = [
        (["--batch-ticks", "0"], "must be 1 to 16"),
        (["--batch-ticks", "17"], "must be 1 to 16"),
        (["--batch-ticks", "4", "--in-process"], "only means something on the bus"),
        (["--batch-ticks", "4", "--realtime"], "run ahead of the wall clock"),
    ]
    for index, (flags, message) in enumerate(cases):
        done = hector(*walk, "--out", tmp_path / str(index), *flags)
        assert message in one_line_error(done, "--batch-ticks"), done.stderr
        assert not (tmp_path / str(index)).exists()
