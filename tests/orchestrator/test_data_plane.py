"""The data plane: large samples go from producer to consumer on their output keys, the step
queries name only their stamps; a consumer that missed a publication gets it from the
producer's cache; the recording is the in-process run's, byte for byte."""

import threading
import time

import numpy as np
import pytest
import zenoh

from components.examples.component import ImageSum, Signals
from components.sdk import bus, wire
from components.sdk.runner import ComponentHost, DataPlane
from components.sdk.samples import Sample, SampleEnded, SampleStore, stamp_attachment
from orchestrator.engine.bus import Orchestrator, Published
from orchestrator.engine.in_process import InProcessOrchestrator
from orchestrator.recording.mcap_file import read_messages
from orchestrator.scenario import load_scenario
from orchestrator.scenario.graph import check


def test_store_waits_for_a_sample_and_names_one_that_does_not_come():
    store = SampleStore()
    threading.Timer(0.05, store.put, ("k", 20, b"late")).start()
    started = time.monotonic()
    assert store.take("k", 20, timeout_s=2.0) == b"late"
    assert time.monotonic() - started >= 0.04
    store.put("k", 10, b"old")
    store.put("k", 30, b"new")
    assert store.take("k", 30, 0.1, forget_older=False) == b"new" and len(store) == 3
    store.forget_before("k", 30)
    assert len(store) == 1
    with pytest.raises(TimeoutError, match=r"the sample of k at t = 0\.040 s did not arrive"):
        store.take("k", 40_000_000, timeout_s=0.05)


def test_an_ended_key_fails_a_waiting_take_at_once_and_still_gives_what_arrived():
    store = SampleStore()
    store.put("k", 10, b"before")
    threading.Timer(0.05, store.end, ("k", 20, "'p': its step at t = 0.000 s failed")).start()
    started = time.monotonic()
    with pytest.raises(SampleEnded, match=r"k at t = 0\.000 s will not come: 'p': its step"):
        store.take("k", 30, timeout_s=20.0)  # woken by the end, not by its 20 s timeout
    assert time.monotonic() - started < 10.0
    assert store.take("k", 10, 0.01) == b"before"  # arrived before the end: still there
    with pytest.raises(TimeoutError):  # before the ended stamp: still waited for
        store.take("k", 15, timeout_s=0.05)
    store.end("k", 40, "later")  # a later end does not move the earlier one
    with pytest.raises(SampleEnded, match="its step"):
        store.take("k", 20, 0.01)
    store.gone("other", "'q' is gone")
    with pytest.raises(SampleEnded, match="'q' is gone"):
        store.take("other", -5, 0.01)
    store.resume("other")  # its producer is back
    store.gone("k", "'p' is gone")  # the failed producer goes ...
    assert store.ended("k") == "'p' is gone"
    store.resume("k")  # ... and comes back: the failed step's end stays
    assert store.ended("k") == "'p': its step at t = 0.000 s failed"
    with pytest.raises(TimeoutError):
        store.take("other", -5, 0.01)
    with pytest.raises(SampleEnded, match="its step"):
        store.take("k", 20, 0.01)


def test_a_failed_step_is_the_reason_for_its_samples_when_its_producer_has_gone_too():
    """A producer whose step fails sends its end notice and then exits; a consumer may learn
    of its going before it has taken the end notice from its channel. For the stamps the
    notice covers, the failed step is the reason given, whichever came first; for earlier
    ones, the producer's going."""
    end_first, gone_first = SampleStore(), SampleStore()
    end_first.end("k", 20, "'p': its step at t = 0.000 s failed")
    end_first.gone("k", "'p' is gone")
    gone_first.gone("k", "'p' is gone")
    gone_first.end("k", 20, "'p': its step at t = 0.000 s failed")
    for store in (end_first, gone_first):
        with pytest.raises(SampleEnded, match=r"at t = 0\.000 s will not come: 'p': its step"):
            store.take("k", 20, 0.01)
        with pytest.raises(SampleEnded, match="will not come: 'p' is gone"):
            store.take("k", 10, 0.01)


@pytest.fixture
def two_sessions():
    port = bus.free_loopback_port()
    producer = bus.open_session(listen=[f"tcp/127.0.0.1:{port}"])
    consumer = bus.open_session(connect=[f"tcp/127.0.0.1:{port}"])
    yield producer, consumer
    consumer.close()
    producer.close()


def test_a_missed_publication_comes_from_the_producers_cache(two_sessions):
    producer_session, consumer_session = two_sessions
    image = Signals.describe().outputs["image"]
    producer = DataPlane(producer_session, "dp", "signals")
    producer.setup(wire.SetupRequest(data_plane=True), ["image"])
    frames = {
        t: np.full((4, 6), t // 10_000_000, dtype=np.uint16) for t in (10_000_000, 20_000_000)
    }
    producer.publish([Sample(image, 10_000_000, array=frames[10_000_000])])  # nobody listens yet
    key = bus.output_key("dp", "signals", "image")
    consumer = DataPlane(consumer_session, "dp", "image_sum")
    request = wire.SetupRequest(data_plane=True)
    request.input_sources.add(input="image", key=key)
    consumer.setup(request, ["total"])
    description = ImageSum.describe()
    step = wire.StepRequest(t_ns=20_000_000, dt_ns=10_000_000)
    step.inputs.add(name="image", schema=wire.RAW_IMAGE, source=key, stamp_ns=10_000_000)
    assert len(consumer.store) == 0  # it missed the publication ...
    inputs = consumer.inputs(step, description)  # ... and asked the producer's cache
    assert np.array_equal(inputs["image"], frames[10_000_000])
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:  # the subscription is known to the producer by now
        producer.publish([Sample(image, 20_000_000, array=frames[20_000_000])])
        consumer.channels.drain_all()  # what the subscription queued, into the store
        if len(consumer.store):
            break
        time.sleep(0.05)
    step.inputs[0].stamp_ns = 20_000_000
    assert np.array_equal(consumer.inputs(step, description)["image"], frames[20_000_000])
    replies = consumer.reply_ports(
        [Sample(description.outputs["total"], 30_000_000, array=np.array(1.0))]
    )
    assert replies[0].payload == b"" and replies[0].stamp_ns == 30_000_000  # by stamp only
    producer.close()
    consumer.close()


def test_a_producers_end_notice_and_its_going_end_the_consumers_waits(two_sessions):
    """A failed step's end notice on the producer's keys, and the producer's liveliness
    token withdrawn, each end a consumer's wait for its samples at once (batches of ticks: a
    consumer stepping ahead would otherwise wait its whole input deadline)."""
    producer_session, consumer_session = two_sessions
    description = ImageSum.describe()
    consumers, steps = {}, {}
    for name in ("failing", "going"):  # two producers, a consumer of each
        key = bus.output_key("dp", name, "image")
        consumers[name] = DataPlane(consumer_session, "dp", f"sum_of_{name}")
        request = wire.SetupRequest(data_plane=True)
        request.input_sources.add(input="image", key=key)
        consumers[name].setup(request, ["total"])
        steps[name] = wire.StepRequest(t_ns=20_000_000, dt_ns=10_000_000)
        steps[name].inputs.add(name="image", schema=wire.RAW_IMAGE, source=key, stamp_ns=20_000_000)
    failing = DataPlane(producer_session, "dp", "failing")
    failing.setup(wire.SetupRequest(data_plane=True), ["image"])
    token = producer_session.liveliness().declare_token(bus.alive_key("dp", "going"))

    def end_until_seen():  # until the consumer's subscription is known to the producer
        while not consumers["failing"].store.ended(bus.output_key("dp", "failing", "image")):
            failing.end_outputs(10_000_000, "'failing': its step at t = 0.010 s failed")
            time.sleep(0.05)

    threading.Thread(target=end_until_seen, daemon=True).start()
    started = time.monotonic()
    with pytest.raises(SampleEnded, match=r"will not come: 'failing': its step at t = 0\.010"):
        consumers["failing"].inputs(steps["failing"], description)
    assert time.monotonic() - started < 10.0  # not the 30 s input deadline

    time.sleep(0.3)  # the consumer's liveliness subscription is known to the producer's session
    threading.Timer(0.2, token.undeclare).start()
    started = time.monotonic()
    with pytest.raises(SampleEnded, match="'going' is gone"):
        consumers["going"].inputs(steps["going"], description)
    assert time.monotonic() - started < 10.0
    failing.close()
    for consumer in consumers.values():
        consumer.close()


def test_an_end_notice_leaves_the_samples_before_it_to_the_producers_cache(two_sessions):
    """A non-feedthrough producer's step at t that fails ends its outputs from t + dt (its
    first output stamp): the sample at t, published by the step before and missed by the
    consumer's subscription, still comes from the producer's cache."""
    producer_session, consumer_session = two_sessions
    image = Signals.describe().outputs["image"]
    producer = DataPlane(producer_session, "dp", "signals")
    producer.setup(wire.SetupRequest(data_plane=True), ["image"])
    frame = np.full((4, 6), 7, dtype=np.uint16)
    producer.publish([Sample(image, 20_000_000, array=frame)])  # nobody listens yet
    host = ComponentHost(Signals, "signals")
    host.setup_samples(wire.SetupRequest(parameters_json="{}", seed=0))
    assert not host.description.feedthrough
    first = host.output_stamp(20_000_000, 10_000_000)  # the failed step's first output
    assert first == 30_000_000
    key = bus.output_key("dp", "signals", "image")
    consumer = DataPlane(consumer_session, "dp", "image_sum")
    request = wire.SetupRequest(data_plane=True)
    request.input_sources.add(input="image", key=key)
    consumer.setup(request, ["total"])
    deadline = time.monotonic() + 5.0
    while not consumer.store.ended(key) and time.monotonic() < deadline:
        producer.end_outputs(first, "'signals': its step at t = 0.020 s failed")
        time.sleep(0.05)
        consumer.channels.drain_all()
    description = ImageSum.describe()
    step = wire.StepRequest(t_ns=20_000_000, dt_ns=10_000_000)
    step.inputs.add(name="image", schema=wire.RAW_IMAGE, source=key, stamp_ns=20_000_000)
    assert np.array_equal(consumer.inputs(step, description)["image"], frame)  # the cache's
    step.inputs[0].stamp_ns = 30_000_000
    with pytest.raises(SampleEnded, match=r"at t = 0\.030 s will not come: 'signals'"):
        consumer.inputs(step, description)
    producer.close()
    consumer.close()


def test_a_producer_is_gone_only_when_no_token_of_it_answers_and_back_when_one_does(
    two_sessions,
):
    """A withdrawn token ends the producer's keys only once a liveliness get finds no token
    of it (a DELETE can come from an outside session's token of the same key: zenoh sends it
    when no other token of the key is left on that route); a producer that declares its
    token again can be waited for again."""
    producer_session, consumer_session = two_sessions
    key = bus.output_key("dp", "p", "image")
    token = producer_session.liveliness().declare_token(bus.alive_key("dp", "p"))
    consumer = DataPlane(consumer_session, "dp", "c")
    request = wire.SetupRequest(data_plane=True)
    request.input_sources.add(input="image", key=key)
    consumer.setup(request, ["total"])
    time.sleep(0.3)  # the token is known to the consumer's session
    consumer._end_if_gone("p", (key,))  # what a DELETE starts, while the token answers
    assert consumer.store.ended(key) is None
    token.undeclare()  # now the producer goes: a real DELETE
    deadline = time.monotonic() + 10.0
    while not consumer.store.ended(key) and time.monotonic() < deadline:
        time.sleep(0.05)
    with pytest.raises(SampleEnded, match="'p' is gone"):
        consumer.store.take(key, 10_000_000, timeout_s=0.01)
    token = producer_session.liveliness().declare_token(bus.alive_key("dp", "p"))  # back
    while consumer.store.ended(key) and time.monotonic() < deadline:
        time.sleep(0.05)
    with pytest.raises(TimeoutError):  # waited for again, not ended
        consumer.store.take(key, 10_000_000, timeout_s=0.05)
    consumer.close()
    token.undeclare()


@pytest.mark.timeout(60)
def test_a_take_waits_in_its_channel_and_names_a_sample_that_does_not_come(two_sessions):
    """The consumer's subscription queues samples in zenoh's channel; a take moves them into
    the store and waits in the channel for the one it needs; with nothing on the key, only
    the watchdog ends the wait, at its deadline."""
    producer_session, consumer_session = two_sessions
    key = bus.output_key("dp", "p", "y")
    store = SampleStore()
    channels = bus.InputChannels(consumer_session, store)
    subscriber = channels.subscribe(key)
    stop = threading.Event()

    def publish_until_stopped():  # until the subscription is known to the producer
        while not stop.is_set():
            producer_session.put(key, b"ten", attachment=stamp_attachment(10_000_000))
            time.sleep(0.05)

    threading.Thread(target=publish_until_stopped, daemon=True).start()
    try:
        assert channels.take(key, 10_000_000, timeout_s=10.0) == b"ten"
    finally:
        stop.set()
    time.sleep(0.2)  # the last publications are in
    producer_session.put(key, b"twenty", attachment=stamp_attachment(20_000_000))
    assert channels.take(key, 20_000_000, timeout_s=10.0) == b"twenty"
    assert channels.take(key, 10_000_000, timeout_s=0.0) == b"ten"  # older ones stay
    started = time.monotonic()
    with pytest.raises(
        TimeoutError,
        match=r"the sample of hector/dp/p/y at t = 0\.030 s did not arrive within 0\.3 s",
    ):
        channels.take(key, 30_000_000, timeout_s=0.3)
    waited = time.monotonic() - started
    assert 0.3 <= waited < 0.3 + bus.WAKE_PERIOD_S + 1.0
    channels.close()
    subscriber.undeclare()


@pytest.mark.timeout(60)
def test_a_take_blocked_in_its_channel_ends_when_its_producer_goes(two_sessions):
    """The producer's going is decided on another thread (the liveliness subscriber's):
    :meth:`bus.InputChannels.wake` makes the blocked take look at the store again, which
    ends it with the reason at once, not at its deadline; so does the consumer's own check
    that no token of the producer answers (:meth:`DataPlane._end_if_gone`)."""
    _, consumer_session = two_sessions
    key = bus.output_key("dp", "p", "y")
    store = SampleStore()
    channels = bus.InputChannels(consumer_session, store)
    subscriber = channels.subscribe(key)

    def go():
        store.gone(key, "'p' is gone")
        channels.wake(key)

    threading.Timer(0.2, go).start()
    started = time.monotonic()
    with pytest.raises(SampleEnded, match=r"at t = 0\.010 s will not come: 'p' is gone"):
        channels.take(key, 10_000_000, timeout_s=20.0)
    assert time.monotonic() - started < 5.0
    channels.close()
    subscriber.undeclare()

    consumer = DataPlane(consumer_session, "dp", "c")
    request = wire.SetupRequest(data_plane=True)
    request.input_sources.add(input="image", key=bus.output_key("dp", "q", "image"))
    consumer.setup(request, ["total"])
    key = bus.output_key("dp", "q", "image")  # no token of 'q' answers: it is gone
    threading.Timer(0.2, consumer._end_if_gone, ("q", (key,))).start()
    started = time.monotonic()
    with pytest.raises(SampleEnded, match=r"will not come: 'q' is gone"):
        consumer.channels.take(key, 10_000_000, timeout_s=20.0)
    assert time.monotonic() - started < 10.0  # the liveliness get's 2 s, not the 20 s
    consumer.close()


@pytest.mark.timeout(60)
def test_a_channel_no_step_reads_is_emptied_and_does_not_hold_up_the_link(two_sessions):
    """A consumer that does not take one key (it steps less often than its producer
    publishes, or waits for another key) never lets that key's channel fill: the watchdog
    empties it into the store, nothing is dropped, and the producer's other key still comes
    through (a full channel would stall the whole link from that producer)."""
    producer_session, consumer_session = two_sessions
    fast, slow = bus.output_key("dp", "p", "fast"), bus.output_key("dp", "p", "slow")
    store = SampleStore()
    channels = bus.InputChannels(consumer_session, store, capacity=8)
    subscribers = [channels.subscribe(fast), channels.subscribe(slow)]
    publishers = {
        key: producer_session.declare_publisher(
            key, congestion_control=zenoh.CongestionControl.BLOCK
        )
        for key in (fast, slow)
    }
    deadline = time.monotonic() + 10.0
    while not len(store):  # until the subscriptions are known to the producer
        publishers[fast].put(b"first", attachment=stamp_attachment(0))
        time.sleep(0.05)
        channels.drain_all()
        assert time.monotonic() < deadline, "the subscription never came through"
    published = list(range(10_000_000, 2_010_000_000, 10_000_000))  # 200, 25 x the channel
    done = threading.Event()

    def publish():
        for stamp in published:
            publishers[fast].put(b"f", attachment=stamp_attachment(stamp))
        publishers[slow].put(b"s", attachment=stamp_attachment(10_000_000))
        done.set()

    threading.Thread(target=publish, daemon=True).start()
    assert channels.take(slow, 10_000_000, timeout_s=10.0) == b"s"  # fast is never taken
    assert done.wait(10.0)
    deadline = time.monotonic() + 5.0
    while store.poll(fast, published[-1], forget_older=False) is None:
        assert time.monotonic() < deadline, "the fast key's last sample did not come"
        time.sleep(0.05)
    assert all(store.poll(fast, stamp, forget_older=False) == b"f" for stamp in published)
    channels.close()
    for subscriber in subscribers:
        subscriber.undeclare()


IMAGES = """
base_step: 0.01
stop_time: 0.3
components:
  signals: {component: signals}
  summer: {class: "components.examples.component:ImageSum"}
connections:
  - {from: signals.image, to: summer.image}
"""


def test_images_go_producer_to_consumer_and_the_recording_is_the_in_process_one(
    write_scenario, tmp_path
):
    plan = check(load_scenario(write_scenario(IMAGES)))
    on_bus = Orchestrator(plan, tmp_path / "bus")
    on_bus.run()
    history = on_bus.history[("signals", "image")]
    assert history.payloads and all(isinstance(s, Published) for s in history.payloads[-3:])
    assert all(isinstance(s, Sample) for s in on_bus.history[("signals", "vector")].payloads)
    local = InProcessOrchestrator(plan, tmp_path / "local")
    local.run()
    recorded = list(read_messages(tmp_path / "bus" / "recording.mcap"))
    assert recorded == list(read_messages(tmp_path / "local" / "recording.mcap"))
    totals = [m for m in recorded if m[0] == "/summer/total"]
    images = [m for m in recorded if m[0] == "/signals/image"]
    assert len(totals) == len(images) == 30  # stamped 10 ... 300 ms (no set-up outputs)
    decoded = [float(wire.decode(ImageSum.describe().outputs["total"], m[3])) for m in totals]
    # the step at t = 0 sees the image's start value; the one at t = j * 10 ms the image
    # stamped j * 10 ms, made by the producer's step at (j - 1) * 10 ms from k = j - 1
    k = np.arange(29)
    expected = ((np.arange(24) * 40)[None, :] + k[:, None]) % 1024
    assert decoded[0] == 0.0 and decoded[1:] == expected.sum(axis=1).astype(float).tolist()
