"""Lockstep stepping through real component processes over Zenoh: the exact step schedule per
rate, direct (same-tick) connections, explicit loop delays, recording contents."""

import numpy as np
import pytest

MS = 1_000_000


def steps(values, topic):
    return [(stamp, float(v)) for stamp, v in values[topic]]


def test_multi_rate_schedule_is_exact(write_scenario, run_scenario_file, read_recording, tmp_path):
    path = write_scenario(
        """
        base_step: 0.01
        stop_time: 0.1
        components:
          fast: {component: counter}
          mid: {component: counter, period: 0.02}
          slow: {component: counter, period: 0.05}
          echo: {component: gain, period: 0.03}
        """
    )
    orchestrator, result = run_scenario_file(path, tmp_path / "out")
    assert result.outcome == "time_limit" and result.end_time_ns == 100 * MS
    assert result.steps == {"fast": 10, "mid": 5, "slow": 2, "echo": 4}
    values = read_recording(tmp_path / "out" / "recording.mcap")

    # step_time = t of each step; samples of a non-feedthrough component are stamped t + period
    def schedule(period_ms, count, feedthrough=False):
        return [
            ((k + (0 if feedthrough else 1)) * period_ms * MS, k * period_ms * MS * 1e-9)
            for k in range(count)
        ]

    assert steps(values, "/fast/step_time") == schedule(10, 10)
    assert steps(values, "/mid/step_time") == schedule(20, 5)
    assert steps(values, "/slow/step_time") == schedule(50, 2)
    # a feedthrough component's samples are stamped at t itself
    assert steps(values, "/echo/step_time") == schedule(30, 4, feedthrough=True)
    # setup's initial outputs are recorded at t = 0; the counter then counts one per step
    assert steps(values, "/fast/count") == [(k * 10 * MS, float(k)) for k in range(11)]


def test_direct_connection_steps_producer_first_in_the_same_tick(
    write_scenario, run_scenario_file, read_recording, tmp_path
):
    # c(t + dt) = c(t) + g.y(t) with g.y(t) = c(t): g must step before c at every tick
    path = write_scenario(
        """
        base_step: 0.01
        stop_time: 0.08
        components:
          c: {component: counter, parameters: {initial: 1}}
          g: {component: gain, parameters: {gain: 1}}
        connections:
          - {from: c.count, to: g.u}
          - {from: g.y, to: c.increment}
        """
    )
    run_scenario_file(path, tmp_path / "out")
    values = read_recording(tmp_path / "out" / "recording.mcap")
    assert steps(values, "/c/count") == [(k * 10 * MS, 2.0**k) for k in range(9)]
    assert steps(values, "/c/seen") == [((k + 1) * 10 * MS, 2.0**k) for k in range(8)]


def test_connection_delay_is_honoured_with_start_values_before(
    write_scenario, run_scenario_file, read_recording, tmp_path
):
    path = write_scenario(
        """
        base_step: 0.01
        stop_time: 0.1
        components:
          c: {component: counter}
          late: {class: "components.examples.component:Sink"}
          now: {class: "components.examples.component:Sink"}
        connections:
          - {from: c.count, to: late.value, delay: 0.03}
          - {from: c.count, to: now.value}
        """
    )
    run_scenario_file(path, tmp_path / "out")
    values = read_recording(tmp_path / "out" / "recording.mcap")
    # c.count(t) = t / 10 ms; 'late' sees it 30 ms old; before that, the output's start value 0
    late = steps(values, "/late/echo")
    now = steps(values, "/now/echo")
    assert now == [((k + 1) * 10 * MS, float(k)) for k in range(10)]
    assert late == [((k + 1) * 10 * MS, float(max(0, k - 3))) for k in range(10)]


def test_every_port_kind_is_recorded_with_its_foxglove_schema(
    write_scenario, run_scenario_file, tmp_path
):
    from orchestrator.recording.mcap_file import read_messages

    path = write_scenario(
        """
        base_step: 0.01
        stop_time: 0.03
        components:
          s: {component: signals}
        connections:
          - {from: s.pose, to: s.pose_in, delay: 0.01}
        """
    )
    run_scenario_file(path, tmp_path / "out")
    schemas = {}
    payloads = {}
    for topic, schema, _, payload in read_messages(tmp_path / "out" / "recording.mcap"):
        schemas[topic] = schema
        payloads.setdefault(topic, []).append(payload)
    assert schemas["/s/pose"] == "foxglove.PoseInFrame"
    assert schemas["/s/image"] == "foxglove.RawImage"
    assert schemas["/s/depth"] == "foxglove.RawImage"
    assert schemas["/s/vector"] == "hector.Tensor"
    # The pose of the step at t is stamped t + 10 ms (no feedthrough); through a 10 ms delay
    # the step at t sees the pose at t - 10 ms, i.e. the one computed two steps earlier.
    from components.sdk import wire

    poses = [wire.decode_with_time("pose", p)[0] for p in payloads["/s/pose"]]
    echoes = [wire.decode_with_time("pose", p)[0] for p in payloads["/s/echo_pose"]]
    start = np.array([0, 0, 0, 0, 0, 0, 1.0])
    np.testing.assert_array_equal(echoes[0], start)
    np.testing.assert_array_equal(echoes[1], start)
    np.testing.assert_array_equal(echoes[2], poses[0])


@pytest.mark.parametrize("bad", ["stop_time=0.05", "c.initial=3"])
def test_overrides_reach_the_running_components(
    bad, write_scenario, run_scenario_file, read_recording, tmp_path
):
    path = write_scenario(
        "base_step: 0.01\nstop_time: 0.1\ncomponents:\n  c: {component: counter}\n"
    )
    _, result = run_scenario_file(path, tmp_path / "out", overrides=[bad])
    values = read_recording(tmp_path / "out" / "recording.mcap")
    if bad.startswith("stop_time"):
        assert result.steps["c"] == 5
    else:
        assert steps(values, "/c/count")[0] == (0, 3.0)


def test_record_settings_choose_what_the_recording_holds(
    write_scenario, run_scenario_file, read_recording, tmp_path, assert_compressed_at
):
    path = write_scenario(
        """
        base_step: 0.01
        stop_time: 0.1
        components:
          s: {component: signals}
          c: {component: counter}
        record:
          images: false
          exclude: [s.flags]
          every: {c.count: 3}
          zstd_level: 7
        """
    )
    orchestrator, _ = run_scenario_file(path, tmp_path / "out")
    assert_compressed_at(tmp_path / "out" / "recording.mcap", 7)
    values = read_recording(tmp_path / "out" / "recording.mcap")
    assert "/s/image" not in values and "/s/depth" not in values  # images left out
    assert "/s/flags" not in values  # excluded
    assert len(values["/s/vector"]) == 10  # everything else, every sample
    # every 3rd sample of c.count: the setup value at 0, then steps 3, 6, 9 (stamped t + 10 ms)
    assert [t for t, _ in values["/c/count"]] == [0, 30 * MS, 60 * MS, 90 * MS]
    assert orchestrator.steps == {"s": 10, "c": 10}  # recording less does not step less
