"""Batches of ticks on the bus (``Orchestrator(batch_ticks=N)``, ``hector run --batch-ticks``):
one query per component for N ticks, the components taking each other's outputs from the bus.
The recording, the steps and every fault a component reports are those of the tick-by-tick
run; a hang is named at its step deadline; an abrupt crash at a tick at or before it."""

import json
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from components.examples.component import Counter
from components.sdk import auth, bus, wire
from orchestrator.engine.bus import (
    DEFAULT_BATCH_TICKS,
    ComponentFault,
    Orchestrator,
    batches_refused,
    default_batch_ticks,
)
from orchestrator.engine.history import setup_request, world_to_json
from orchestrator.recording.mcap_file import read_messages, read_signals
from orchestrator.scenario import load_scenario
from orchestrator.scenario.graph import check

SINGLE_CYLINDER = Path(__file__).resolve().parents[2] / "scenarios" / "single_cylinder.yaml"

# fast (every tick) -> camera (every 5th) -> g (feedthrough, the same tick: a later wave)
# -> fast again one camera period later; victim and late can be made to fail or hang
MULTI_RATE = """
base_step: 0.01
stop_time: 0.6
step_timeout: TIMEOUT
seed: 2
components:
  fast: {component: counter, parameters: {noise: 0.5}}
  camera: {component: counter, period: 0.05, parameters: {noise: 1.0}}
  g: {component: gain, period: 0.05, parameters: {gain: 0.5}}
  victim: {component: faulty, parameters: VICTIM}
connections:
  - {from: fast.count, to: camera.increment}
  - {from: camera.count, to: g.u}
  - {from: g.y, to: fast.increment, delay: 0.05}
  - {from: g.y, to: victim.u}
"""


def plan_for(write_scenario, victim="{}", timeout=5.0):
    text = MULTI_RATE.replace("VICTIM", victim).replace("TIMEOUT", str(timeout))
    return check(load_scenario(write_scenario(text, f"batches_{abs(hash(text))}.yaml")))


def messages(folder):
    return list(read_messages(folder / "recording.mcap"))


def records_by_tick(folder):
    """(topic, log time, publish time = the producing step's time, bytes) in the order the
    recorder wrote them: tick by tick. Log-time order would not do for a recording cut off
    at a tick: a camera sample stamped a period ahead sorts after later ticks' samples."""
    with open(folder / "recording.mcap", "rb") as stream:
        return [
            (channel.topic, message.log_time, message.publish_time, message.data)
            for _, channel, message in make_reader(stream).iter_messages(log_time_order=False)
        ]


def assert_ends_at_a_tick_of(batched, folder, ticked_folder):
    """The batched run's recording is the tick-by-tick one's up to the tick it completed:
    every sample of the steps before ``batched.completed_ns``, in the same order, and no
    other."""
    recorded = records_by_tick(folder)
    expected = [r for r in records_by_tick(ticked_folder) if r[2] < batched.completed_ns]
    assert recorded == expected


def run(plan, out, batch_ticks):
    orchestrator = Orchestrator(plan, out, batch_ticks=batch_ticks)
    fault = None
    try:
        orchestrator.run()
    except ComponentFault as error:
        fault = error
    return orchestrator, fault


def test_batches_record_the_tick_by_tick_bytes(write_scenario, tmp_path):
    plan = plan_for(write_scenario)
    ticked, fault = run(plan, tmp_path / "ticked", 1)
    assert fault is None
    recorded = messages(tmp_path / "ticked")
    assert len(recorded) > 300
    for batch_ticks in (4, 7):  # 7: batches that do not line up with the 5-tick period
        batched, fault = run(plan, tmp_path / f"b{batch_ticks}", batch_ticks)
        assert fault is None
        assert batched.result.steps == ticked.result.steps == {
            "fast": 60, "camera": 12, "g": 12, "victim": 60}  # fmt: skip
        assert messages(tmp_path / f"b{batch_ticks}") == recorded
        # queries per component: set-up, the batches, terminate (tick by tick: one per step)
        batches = -(-60 // batch_ticks)
        assert batched.control._sequence["fast"] == batches + 2
        assert ticked.control._sequence["fast"] == 60 + 2


def test_a_step_that_fails_in_a_batch_is_reported_and_recorded_as_tick_by_tick(
    write_scenario, tmp_path, assert_all_reaped
):
    plan = plan_for(write_scenario, "{fail_at: 0.33}")
    ticked, ticked_fault = run(plan, tmp_path / "ticked", 1)
    batched, batched_fault = run(plan, tmp_path / "batched", 8)
    assert str(ticked_fault) == str(batched_fault)
    assert "component 'victim' failed in step at t = 0.330 s" in str(batched_fault)
    assert batched.completed_ns == ticked.completed_ns == 330_000_000
    assert messages(tmp_path / "batched") == messages(tmp_path / "ticked")
    assert_all_reaped(batched)


def test_a_hang_in_a_batch_is_named_at_its_step_deadline(
    write_scenario, tmp_path, assert_all_reaped
):
    plan = plan_for(write_scenario, "{hang_at: 0.2}", timeout=1.0)
    batched, fault = run(plan, tmp_path / "batched", 8)
    assert fault.component == "victim"
    # named by the watchdog at the step's deadline (it kills the process), not at the batch
    # query's own timeout (2 x 8 x 1 s, which would read "deadline of 16 s")
    assert "did not answer step at t = 0.200 s within its deadline of 1 s; killed it" in str(fault)
    assert batched.completed_ns == 200_000_000
    ticked, _ = run(plan, tmp_path / "ticked", 1)
    assert messages(tmp_path / "batched") == messages(tmp_path / "ticked")
    assert_all_reaped(batched)


@pytest.mark.parametrize("batch_ticks", [4])
def test_an_abrupt_crash_in_a_batch_ends_the_recording_at_a_tick_at_or_before_it(
    write_scenario, tmp_path, batch_ticks, assert_all_reaped
):
    plan = plan_for(write_scenario, "{crash_at: 0.3}")
    batched, fault = run(plan, tmp_path / "batched", batch_ticks)
    assert fault.component == "victim"
    assert "component 'victim' died (exit code 3)" in str(fault)
    assert_all_reaped(batched)
    # the replies the crash took with it are at most the two open batches
    assert 300_000_000 - 2 * batch_ticks * 10_000_000 <= batched.completed_ns <= 300_000_000
    recorded = messages(tmp_path / "batched")
    ticked, _ = run(plan, tmp_path / "ticked", 1)
    assert_ends_at_a_tick_of(batched, tmp_path / "batched", tmp_path / "ticked")
    assert max(t for topic, _, t, _ in recorded if topic == "/fast/count") <= 300_000_000


# the victim feeds a chain (g the same tick, a later wave; h after g): in a batch both step
# ahead of the orchestrator and wait on the bus for the victim's samples
PRODUCER_FAULT = """
base_step: 0.01
stop_time: 0.6
step_timeout: 1.0
seed: 2
components:
  fast: {component: counter, parameters: {noise: 0.5}}
  victim: {component: faulty, parameters: VICTIM}
  g: {component: gain, parameters: {gain: 0.5}}
  h: {component: gain, parameters: {gain: 2.0}}
connections:
  - {from: fast.count, to: victim.u}
  - {from: victim.steps, to: g.u}
  - {from: g.y, to: h.u}
"""


@pytest.mark.parametrize(
    "victim, words",
    [
        ("{fail_at: 0.33}", "failed in step at t = 0.330 s"),
        ("{crash_at: 0.33}", "died (exit code 3)"),
        ("{hang_at: 0.33}", "did not answer step at t = 0.330 s within its deadline of 1 s"),
    ],
)
def test_consumers_waiting_in_a_batch_for_a_failed_producer_stop_at_once(
    write_scenario, tmp_path, assert_all_reaped, victim, words
):
    """The consumers of a producer whose step fails, that crashes or hangs (killed by the
    watchdog) give up their wait for its samples at once (its end notice, its liveliness
    token gone) and so answer the orchestrator's terminate: they exit 0, not by the
    shutdown's SIGTERM after the polite 2 s + 2 s. The fault named is the producer's."""
    text = PRODUCER_FAULT.replace("VICTIM", victim)
    plan = check(load_scenario(write_scenario(text, f"producer_fault_{abs(hash(text))}.yaml")))
    batched, fault = run(plan, tmp_path / "batched", 8)
    assert fault.component == "victim" and words in str(fault)
    exit_codes = {name: process.returncode for name, process in batched.processes.items()}
    assert exit_codes["g"] == exit_codes["h"] == exit_codes["fast"] == 0, exit_codes
    assert_all_reaped(batched)
    if "hang_at" in victim:  # its recording: test_a_hang_in_a_batch_is_named_at_its_step_deadline
        return
    recorded = messages(tmp_path / "batched")
    ticked, _ = run(plan, tmp_path / "ticked", 1)
    assert_ends_at_a_tick_of(batched, tmp_path / "batched", tmp_path / "ticked")
    if "fail_at" in victim:  # an error reply loses nothing: the same recording as tick by tick
        assert batched.completed_ns == ticked.completed_ns == 330_000_000
        assert recorded == messages(tmp_path / "ticked")
        # g stopped on the victim's end notice (its liveliness token was still up), and says
        # so in one line; h stopped on g's own end notice in turn
        g_log = (tmp_path / "batched" / "logs" / "g.log").read_text()
        assert "victim/steps at t = 0.340 s will not come: 'victim': its step at t = 0.330" in g_log
        assert "is gone" not in g_log and "Traceback" not in g_log
        assert (
            "will not come: 'g': its step at t = 0.340 s failed"
            in (tmp_path / "batched" / "logs" / "h.log").read_text()
        )


def test_a_batch_reply_verifies_only_for_its_own_step():
    """Each reply of a batch is signed for its step's time: one cannot stand in for another
    of the same query (a replayed or reordered reply is dropped as foreign)."""
    key = auth.RunKey.new()
    reply = b"the reply's bytes"
    tag = key.sign_reply("run", "fast", bus.batch_step_op(10_000_000), 3, reply)
    assert key.verify_reply("run", "fast", bus.batch_step_op(10_000_000), 3, reply, tag)
    assert not key.verify_reply("run", "fast", bus.batch_step_op(20_000_000), 3, reply, tag)
    assert not key.verify_reply("run", "fast", "step", 3, reply, tag)


def test_batches_refuse_what_they_cannot_keep(write_scenario, tmp_path):
    plan = plan_for(write_scenario)
    with pytest.raises(ValueError, match="at least 1"):
        Orchestrator(plan, tmp_path / "a", batch_ticks=0)
    with pytest.raises(ValueError, match="wall clock"):
        Orchestrator(plan, tmp_path / "b", batch_ticks=4, realtime_speed=1.0)
    with pytest.raises(ValueError, match="at most 16"):
        Orchestrator(plan, tmp_path / "c", batch_ticks=17)
    with pytest.raises(ValueError, match="remote components"):
        Orchestrator(plan, tmp_path / "d", batch_ticks=4, remote=["fast"])


def test_a_component_stopped_in_a_batch_is_named_and_killed(
    write_scenario, tmp_path, assert_all_reaped, start_in_thread
):
    """SIGSTOP while the components run ahead: the watchdog names the stopped one once the
    orchestrator waits for its reply (STOPPED_GRACE_S + a watchdog period; the step deadline
    is 60 s and zenoh's lease 10 s, so nothing else could name it this early)."""
    text = MULTI_RATE.replace("VICTIM", "{}").replace("TIMEOUT", "60")
    plan = check(load_scenario(write_scenario(text.replace("stop_time: 0.6", "stop_time: 600"))))
    detected: list[float] = []
    orchestrator = Orchestrator(
        plan, tmp_path / "out", batch_ticks=8, on_fault=lambda f: detected.append(time.monotonic())
    )
    thread, errors = start_in_thread(orchestrator)
    try:
        while orchestrator.steps.get("victim", 0) < 50 and thread.is_alive():
            thread.join(timeout=0.05)
        os.killpg(orchestrator.processes["victim"].pid, signal.SIGSTOP)
        stopped_at = time.monotonic()
        thread.join(timeout=60)
    finally:
        assert not thread.is_alive()
    assert len(errors) == 1 and errors[0].component == "victim"
    assert "is stopped (state T" in str(errors[0])  # the watchdog's words, not the lease's
    assert detected and detected[0] > stopped_at
    assert_all_reaped(orchestrator)


def test_a_consumer_subscribes_to_what_it_may_be_asked_to_take_from_the_bus(
    write_scenario, tmp_path
):
    """Tick by tick a small input comes in the step query, so only large ones are subscribed
    to (a subscription to a small one would only fill the consumer's store); with batches
    every connected input is named by key and stamp, so every one is subscribed to."""
    plan = check(load_scenario(SINGLE_CYLINDER))
    subscribed = {}
    for batch_ticks in (1, 8):
        orchestrator = Orchestrator(plan, tmp_path / str(batch_ticks), batch_ticks=batch_ticks)
        requests = {
            name: setup_request(plan, name, orchestrator.run_id, world_to_json(plan.scenario))
            for name in plan.descriptions
        }
        orchestrator._add_data_plane(requests)
        subscribed[batch_ticks] = {
            (name, source.input) for name, r in requests.items() for source in r.input_sources
        }
    assert subscribed[1] == {("vision", "image")}  # the camera frame, 320 kB
    assert subscribed[8] == {
        ("dynamics", "joint_targets"),
        ("walknet", "joint_angles"),
        ("walknet", "foot_contacts"),
        ("walknet", "body_velocity"),
        ("walknet", "command"),
        ("renderer", "camera_pose"),
        ("vision", "image"),
        ("vision", "body_pose"),
    }


# ramp (feedthrough, its set-up output -100 replaced by its step at t = 0) -> slow, and
# slow's count back into ramp: a chain inside each tick
CHAIN = """
base_step: 0.01
stop_time: STOP
step_timeout: TIMEOUT
components:
  ramp:
    class: components.examples.component:Ramp
    parameters: {sleep: SLEEP, setup_sleep: SETUP}
  slow: {class: "components.examples.component:Counter"}
connections:
  - {from: ramp.y, to: slow.increment}
  - {from: slow.count, to: ramp.u}
"""


def chain(write_scenario, stop=0.2, timeout=5.0, sleep=0.0, setup_sleep=0.0):
    text = CHAIN.replace("STOP", str(stop)).replace("TIMEOUT", str(timeout))
    text = text.replace("SETUP", str(setup_sleep)).replace("SLEEP", str(sleep))
    name = f"chain_{stop}_{timeout}_{sleep}_{setup_sleep}.yaml"
    return check(load_scenario(write_scenario(text, name)))


def test_a_feedthrough_step_at_the_start_replaces_its_set_up_output_in_batches(
    write_scenario, tmp_path
):
    """The consumer of a feedthrough producer takes the step's sample at t = 0, not the
    set-up value of the same stamp (the set-up outputs go out without a stamp). The ramp
    sets up 1 s late, so that its set-up output is published to a consumer already
    subscribed, and its steps take 0.2 s, so that the consumer asks before the step's
    sample is there."""
    plan = chain(write_scenario, stop=0.05, sleep=0.2, setup_sleep=1.0)
    run(plan, tmp_path / "ticked", 1)
    for batch_ticks in (4, 8):
        _, fault = run(plan, tmp_path / f"b{batch_ticks}", batch_ticks)
        assert fault is None
        assert messages(tmp_path / f"b{batch_ticks}") == messages(tmp_path / "ticked")
    first_seen = read_signals(tmp_path / "b8" / "recording.mcap", ["/slow/seen"])["/slow/seen"]
    # the step at t = 0 (stamped 0.01 s) saw ramp's y at t = 0: 0 + count 0, not -100
    assert first_seen[0][0] == 10_000_000
    assert float(first_seen[0][1]) == pytest.approx(0.0)


def test_a_slow_chain_in_batches_keeps_each_steps_deadline_not_the_batchs(write_scenario, tmp_path):
    """Each tick takes longer than the step deadline (three feedthrough steps of 0.3 s one
    after the other, and through a counter back to the first: no tick can start before the
    one before it ends), deadline 0.5 s, while every step keeps it: no fault, as tick by
    tick. A deadline on the whole batch query (2 N x 0.5 s, open for about 3 ticks of 0.9 s
    with N = 2) would have ended it."""
    ramp = '{class: "components.examples.component:Ramp", parameters: {sleep: 0.3}}'
    text = f"""
base_step: 0.01
stop_time: 0.05
step_timeout: 0.5
components:
  first: {ramp}
  second: {ramp}
  third: {ramp}
  back: {{component: counter}}
connections:
  - {{from: first.y, to: second.u}}
  - {{from: second.y, to: third.u}}
  - {{from: third.y, to: back.increment}}
  - {{from: back.count, to: first.u}}
"""
    plan = check(load_scenario(write_scenario(text, "slow_chain.yaml")))
    batched, fault = run(plan, tmp_path / "batched", 2)
    assert fault is None
    assert batched.result.steps == {"first": 5, "second": 5, "third": 5, "back": 5}


def test_after_a_failed_step_the_batch_sent_ahead_is_not_stepped(
    write_scenario, tmp_path, assert_all_reaped
):
    plan = plan_for(write_scenario, "{fail_at: 0.05}")
    batched, fault = run(plan, tmp_path / "batched", 8)
    assert "failed in step at t = 0.050 s" in str(fault)
    log = (tmp_path / "batched" / "logs" / "victim.log").read_text()
    assert log.count("RuntimeError: failing on purpose") == 1  # not again at t = 0.08
    assert_all_reaped(batched)


def test_a_carried_input_is_forgotten_by_the_consumers_subscription(tmp_path):
    """With batches every connected input is subscribed to; a delayed one whose sample the
    orchestrator already has comes in the query, stamped, and the consumer forgets the older
    samples of its subscription, as for the ones it takes from the bus."""
    from components.sdk.runner import DataPlane
    from components.sdk.samples import Sample, stamp_attachment

    description = Counter.describe()
    session = bus.open_session(listen=[f"tcp/127.0.0.1:{bus.free_loopback_port()}"])
    try:
        plane = DataPlane(session, "r", "counter")
        setup = wire.SetupRequest(data_plane=True)
        setup.input_sources.add(input="increment", key="hector/r/g/y")
        plane.setup(setup, [])
        for stamp in range(0, 20_000_000, 10_000_000):  # taken into the store before
            plane.store.put("hector/r/g/y", stamp, b"x")
        for stamp in range(20_000_000, 50_000_000, 10_000_000):  # still queued in the channel
            session.put("hector/r/g/y", b"x", attachment=stamp_attachment(stamp))
        sample = Sample(description.inputs["increment"], 30_000_000, array=np.array(2.0))
        request = wire.StepRequest(t_ns=60_000_000, dt_ns=10_000_000)
        request.inputs.add(name="increment", payload=sample.payload(), stamp_ns=30_000_000)
        inputs = plane.inputs(request, description)
        assert float(inputs["increment"]) == 2.0
        assert sorted(plane.store._samples["hector/r/g/y"]) == [30_000_000, 40_000_000]
        plane.close()
    finally:
        session.close()


def test_hector_run_steps_in_batches_by_default_and_records_the_tick_by_tick_run(hector, tmp_path):
    """The CLI end to end, on the walking scenario (dynamics, walknet and a scripted command
    as processes): without the flag the bus steps in batches of DEFAULT_BATCH_TICKS ticks,
    ``--batch-ticks 1`` tick by tick; exit 0 and the same recorded messages in all three, and
    the summary says how each was stepped."""
    walk = ["run", "scenarios/walk.yaml", "--set", "stop_time=0.3", "--quiet"]
    ticked = hector(*walk, "--out", tmp_path / "ticked", "--batch-ticks", "1")
    batched = hector(*walk, "--out", tmp_path / "batched", "--batch-ticks", "4")
    default = hector(*walk, "--out", tmp_path / "default")
    for done in (ticked, batched, default):
        assert done.returncode == 0, done.stderr
    assert messages(tmp_path / "batched") == messages(tmp_path / "ticked")
    assert messages(tmp_path / "default") == messages(tmp_path / "ticked")
    assert len(messages(tmp_path / "batched")) > 100
    stepped = {
        name: json.loads((tmp_path / name / "summary.json").read_text())
        for name in ("ticked", "batched", "default")
    }
    assert {name: s["batch_ticks"] for name, s in stepped.items()} == {
        "ticked": 1,
        "batched": 4,
        "default": DEFAULT_BATCH_TICKS,
    }
    assert {s["execution"] for s in stepped.values()} == {"bus"}


def test_batch_ticks_1_goes_with_what_batches_cannot_keep(hector, tmp_path):
    """``--batch-ticks 1`` (tick by tick) is accepted wherever batches are refused: a script
    may always pass it."""
    walk = ["run", "scenarios/walk.yaml", "--set", "stop_time=0.1", "--quiet", "--batch-ticks"]
    paced = hector(*walk, "1", "--realtime", "--speed", "20", "--out", tmp_path / "paced")
    local = hector(*walk, "1", "--in-process", "--out", tmp_path / "local")
    assert paced.returncode == 0 and local.returncode == 0, paced.stderr + local.stderr
    summary = json.loads((tmp_path / "paced" / "summary.json").read_text())
    assert summary["batch_ticks"] == 1 and summary["realtime_worst_lag_s"] >= 0.0
    assert json.loads((tmp_path / "local" / "summary.json").read_text())["execution"] == (
        "in_process"
    )


def test_batches_are_the_default_only_where_they_can_keep_the_run():
    """hector run's default: tick by tick with realtime pacing, external or remote
    components (what a batch cannot keep, as test_batches_refuse_what_they_cannot_keep),
    batches of DEFAULT_BATCH_TICKS ticks otherwise."""
    assert DEFAULT_BATCH_TICKS > 1
    assert default_batch_ticks(None, [], []) == DEFAULT_BATCH_TICKS
    assert default_batch_ticks(1.0, [], []) == 1
    assert default_batch_ticks(None, ["vision"], []) == 1
    assert default_batch_ticks(None, [], ["walknet"]) == 1
    # the one rule behind the default, the Orchestrator's refusal and hector run's check
    assert batches_refused(None, [], []) is None
    for refused, why in (
        (batches_refused(1.0, [], []), "wall clock"),
        (batches_refused(None, ["vision"], []), "outside blocks"),
        (batches_refused(None, [], ["walknet"]), "remote component"),
    ):
        assert refused is not None and why in refused[0] and "--batch-ticks" in refused[1]
