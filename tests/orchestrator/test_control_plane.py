"""Only the run's own orchestrator steers its components (components.sdk.auth).

An outside Zenoh session on a run's bus sends life-cycle queries without the run's key, with
forged and replayed attachments, answers the components' control keys in their place, spoofs
liveliness tokens and puts random bytes on output keys, all during the run: the run's recording
and outcome are the same as a clean run's with the same seed, the components log one line per
kind of ignored query, and nothing dies.
"""

from __future__ import annotations

import json
import os
import threading
import time

import pytest

from components.sdk import auth, bus
from orchestrator.engine.bus import Orchestrator
from orchestrator.metrics import RunMetrics
from orchestrator.recording.mcap_file import read_messages
from orchestrator.scenario import load_scenario
from orchestrator.scenario.graph import check

SCENARIO = """
base_step: 0.01
stop_time: 3.0
seed: 7
components:
  a: {component: counter, parameters: {noise: 0.5}}
  g: {component: gain, parameters: {gain: 0.5}}
connections:
  - {from: a.count, to: g.u}
  - {from: g.y, to: a.increment, delay: 0.01}
"""
OPS = ("describe", "setup", "step", "terminate")


def payloads(out_dir):
    return [(topic, t, data) for topic, _, t, data in read_messages(out_dir / "recording.mcap")]


def test_queries_are_signed_per_component_operation_sequence_and_payload():
    key = auth.RunKey.new()
    tag = key.sign_query("run", "a", "step", 5, b"payload")
    assert key.verify_query("run", "a", "step", tag, b"payload") == 5
    for changed in (
        ("other", "a", "step", tag, b"payload"),
        ("run", "b", "step", tag, b"payload"),
        ("run", "a", "terminate", tag, b"payload"),
        ("run", "a", "step", tag, b"payload!"),
        ("run", "a", "step", tag, b"payloaD"),
        ("run", "a", "step", tag[:8] + (6).to_bytes(8, "big")[::-1] + tag[16:], b"payload"),
        ("run", "a", "step", None, b"payload"),
        ("run", "a", "step", b"\x00" * 24, b"payload"),
        ("run", "a", "step", tag[:-1], b"payload"),
    ):
        assert key.verify_query(*changed) is None, changed
    assert auth.RunKey.new().verify_query("run", "a", "step", tag, b"payload") is None
    reply = key.sign_reply("run", "a", "step", 5, b"answer")
    assert key.verify_reply("run", "a", "step", 5, b"answer", reply)
    assert not key.verify_reply("run", "a", "step", 6, b"answer", reply)
    assert not key.verify_reply("run", "a", "step", 5, b"answe", reply)
    assert not key.verify_reply("run", "a", "step", 5, b"answeR", reply)
    assert not key.verify_reply("run", "a", "step", 5, b"answer", None)


def test_the_protocol_documents_test_vector_holds():
    """docs/protocol.md gives implementers in other languages a vector to check against."""
    from pathlib import Path

    key = auth.RunKey(bytes(range(32)))
    query = key.sign_query("r1", "vision", "step", 1, b"abc").hex()
    reply = key.sign_reply("r1", "vision", "step", 1, b"abcd").hex()
    document = (Path(__file__).resolve().parents[2] / "docs" / "protocol.md").read_text()
    assert f"query attachment is `{query}`" in document
    assert f"reply attachment for the reply `abcd` is `{reply}`" in document


def test_the_key_travels_by_environment_and_bad_ones_are_named():
    key = auth.RunKey.new()
    again = auth.RunKey.from_environment(key.environment())
    assert again.verify_query("r", "c", "step", key.sign_query("r", "c", "step", 1, b""), b"") == 1
    with pytest.raises(auth.RunKeyError, match="HECTOR_RUN_KEY is not set"):
        auth.RunKey.from_environment({})
    with pytest.raises(auth.RunKeyError, match="not a 32-byte hex key"):
        auth.RunKey.from_environment({auth.ENV_VAR: "xyz"})
    with pytest.raises(auth.RunKeyError, match="has 32 bytes"):
        auth.RunKey.from_environment({auth.ENV_VAR: "ab" * 8})


def test_a_component_without_the_run_key_refuses_to_start(tmp_path):
    import subprocess
    import sys

    environment = {k: v for k, v in os.environ.items() if k != auth.ENV_VAR}
    done = subprocess.run(
        [sys.executable, "-m", "orchestrator.cli", "component", "counter", "--run-id", "r"],
        capture_output=True, text=True, timeout=60, env=environment,
    )  # fmt: skip
    assert done.returncode == 2
    assert "HECTOR_RUN_KEY is not set" in done.stderr and "Traceback" not in done.stderr


class Outsider:
    """A session on the run's bus that tries everything it can without the run's key."""

    def __init__(self, endpoint: str, run_id: str):
        self.run_id = run_id
        self.session = bus.open_session(listen=["tcp/127.0.0.1:0"], connect=[endpoint])
        self.captured: list[tuple[str, bytes, bytes | None]] = []
        self.lock = threading.Lock()
        self.own_payloads: set[bytes] = set()
        # answers every control query in the components' place, with junk and with a fake
        # "Timeout" error; declared complete, so that a querier sending only to the best
        # matching queryable would send to it alone
        self.impostor = self.session.declare_queryable(
            f"hector/{run_id}/*/_ctl/*", self._answer_with_junk, complete=True
        )

    def _answer_with_junk(self, query) -> None:
        payload = query.payload.to_bytes() if query.payload is not None else b""
        attachment = query.attachment.to_bytes() if query.attachment is not None else None
        with self.lock:
            self.captured.append((str(query.key_expr), payload, attachment))
        query.reply_err("Timeout")
        query.reply(query.key_expr, os.urandom(40), attachment=os.urandom(16))

    def wait_until_up(self, names, timeout_s=60.0) -> None:
        deadline = time.monotonic() + timeout_s
        for name in names:
            key = bus.alive_key(self.run_id, name)
            while not list(self.session.liveliness().get(key, timeout=1.0)):
                assert time.monotonic() < deadline, f"{name} did not come up"

    def attack(self, names) -> None:
        for name in names:
            for op in OPS:
                key = bus.control_key(self.run_id, name, op)
                for attachment in (None, os.urandom(24), os.urandom(3)):
                    junk = os.urandom(64)
                    self.own_payloads.add(junk)  # the impostor sees these queries too
                    list(self.session.get(key, payload=junk, attachment=attachment,
                                          timeout=0.3))  # fmt: skip
            for output in ("count", "y"):
                self.session.put(bus.output_key(self.run_id, name, output), os.urandom(32))
            for op in ("made_up", "made_up_too"):  # counted together, one log line
                list(self.session.get(bus.control_key(self.run_id, name, op), timeout=0.3))
        # replay a step query the orchestrator really sent (seen by the impostor)
        deadline = time.monotonic() + 10
        step = None
        while step is None and time.monotonic() < deadline:
            with self.lock:
                step = next(
                    (
                        c
                        for c in self.captured
                        if c[0].endswith("/_ctl/step") and c[1] not in self.own_payloads
                    ),
                    None,
                )
            time.sleep(0.01)
        assert step is not None, "the impostor saw no step query"
        key, payload, attachment = step
        assert attachment is not None  # the orchestrator signs its queries
        list(self.session.get(key, payload=payload, attachment=attachment, timeout=0.3))
        # liveliness tokens of the orchestrator and of a component, declared and dropped
        for token_key in (bus.orchestrator_key(self.run_id), bus.alive_key(self.run_id, "a")):
            token = self.session.liveliness().declare_token(token_key)
            time.sleep(0.1)
            token.undeclare()

    def close(self) -> None:
        self.impostor.undeclare()
        self.session.close()


def test_an_outside_session_cannot_steer_or_disturb_a_run(write_scenario, tmp_path):
    path = write_scenario(SCENARIO)
    metrics = {name: RunMetrics(load_scenario(path)) for name in ("clean", "attacked")}
    clean = Orchestrator(
        check(load_scenario(path)), tmp_path / "clean", observers=[metrics["clean"].observe]
    )
    clean.run()
    # paced at real time (pacing does not change the recording): the outsider has 3 s
    attacked = Orchestrator(
        check(load_scenario(path)),
        tmp_path / "attacked",
        realtime_speed=1.0,
        observers=[metrics["attacked"].observe],
    )
    outsider = Outsider(attacked.listen[0], attacked.run_id)
    errors = []
    thread = threading.Thread(target=lambda: _run(attacked, errors))
    thread.start()
    try:
        outsider.wait_until_up(["a", "g"])
        outsider.attack(["a", "g"])
    finally:
        thread.join(timeout=120)
        outsider.close()
    assert not thread.is_alive() and errors == []
    assert attacked.result.outcome == "time_limit"
    assert attacked.result.steps == clean.result.steps
    assert payloads(tmp_path / "attacked") == payloads(tmp_path / "clean")
    summaries = {
        name: {
            key: value
            for key, value in metrics[name].summary(run.result).items()
            if key
            not in (
                "run_id",
                "wall_time_s",
                "real_time_factor",
                "recording",
                "realtime_worst_lag_s",
            )
        }
        for name, run in (("clean", clean), ("attacked", attacked))
    }
    assert summaries["attacked"] == summaries["clean"]
    assert attacked.foreign_replies > 0  # the impostor's answers were seen and dropped
    for name in ("a", "g"):
        log = (tmp_path / "attacked" / "logs" / f"{name}.log").read_text()
        assert "Traceback" not in log, log
        for op in (*OPS, "other"):  # one line per kind of ignored query, however many came
            assert log.count(f"ignored a {op!r} query without this run's key") == 1, log
        assert "ignored queries from outside the run: describe 3, other 2, setup 3, step " in log, (
            log
        )


def _run(orchestrator, errors):
    try:
        orchestrator.run()
    except Exception as error:  # reported by the assertion on `errors`
        errors.append(error)


def _usrpwd_config(folder, user="hector", password="s3cret", accepts="hector:s3cret"):
    """A Zenoh config file that turns on user/password authentication of every link: this
    session presents ``user``/``password`` when it dials and accepts the ``accepts`` lines
    (``user:password``) from sessions that dial it."""
    credentials = folder / f"accepts-{user}-{password}.txt"
    credentials.write_text(accepts + "\n")
    config = folder / f"zenoh-{user}-{password}.json5"
    usrpwd = json.dumps({"user": user, "password": password, "dictionary_file": str(credentials)})
    config.write_text(f"{{ transport: {{ auth: {{ usrpwd: {usrpwd} }} }} }}\n")
    return config


def _listener(run_id, config=None):
    """An observer session (optionally authenticated) listening on a free loopback port and
    counting the run's samples; returns (endpoint, session, subscriber, samples)."""
    import zenoh

    endpoint = f"tcp/127.0.0.1:{bus.free_loopback_port()}"
    session = zenoh.open(bus.session_config([endpoint], [], config))
    samples = []
    subscriber = session.declare_subscriber(f"hector/{run_id}/a/count", samples.append)
    return endpoint, session, subscriber, samples


def _dialler(endpoint, config=None):
    """A session that dials ``endpoint`` (and goes on without a link if it is refused)."""
    import zenoh

    settings = bus.session_config(["tcp/127.0.0.1:0"], [endpoint], config and str(config))
    settings.insert_json5("connect/timeout_ms", "3000")
    settings.insert_json5("connect/exit_on_failure", "false")
    return zenoh.open(settings)


def test_zenoh_user_password_authentication_keeps_strangers_off_the_bus(write_scenario, tmp_path):
    """Every process of the run dials the observers itself (the ``connect`` endpoints): one with
    the credentials gets every sample; one without authentication and one that knows the user
    name but guesses the password refuse the run's credentials, and see nothing although the
    run reached them. The check is one way (documented in the README): a listener that accepts
    the run's credentials is sent the data whatever password it would present itself. And a
    session that dials an authenticated listener is linked with the credentials, refused
    without or with a wrong password."""
    path = write_scenario(SCENARIO)
    config = _usrpwd_config(tmp_path)
    run_id = "usrpwd"
    observers = {
        "member": _listener(run_id, str(config)),
        "stranger": _listener(run_id),
        "guesser": _listener(
            run_id, str(_usrpwd_config(tmp_path, "hector", "guess", "hector:guess"))
        ),
        "one_way": _listener(run_id, str(_usrpwd_config(tmp_path, "hector", "wrong"))),
    }
    try:
        run = Orchestrator(
            check(load_scenario(path)),
            tmp_path / "auth",
            run_id=run_id,
            connect=[endpoint for endpoint, *_ in observers.values()],
            realtime_speed=1.0,
            zenoh_config=config,
        )
        run.run()
        endpoint, member, *_ = observers["member"]
        member_zid = str(member.info.zid())
        linked = {}
        for name, dialler_config in (
            ("credentials", config),
            ("none", None),
            ("wrong password", _usrpwd_config(tmp_path, "hector", "wrong")),
        ):
            dialler = _dialler(endpoint, dialler_config)
            # a link is made at open, so wait for it with the credentials (bounded) and give a
            # refused one a second to show up without
            deadline = time.monotonic() + (10 if dialler_config is config else 1)
            while time.monotonic() < deadline:
                peers = [str(zid) for zid in dialler.info.peers_zid()]
                if peers and dialler_config is config:
                    break
                time.sleep(0.05)
            linked[name] = peers
            dialler.close()
    finally:
        for _, session, subscriber, _ in observers.values():
            subscriber.undeclare()
            session.close()
    assert member_zid in linked["credentials"]  # (and whom gossip adds)
    assert linked["none"] == [] and linked["wrong password"] == []
    assert run.result.outcome == "time_limit"  # every component joined with the credentials
    published = [data for topic, _, data in payloads(tmp_path / "auth") if topic == "/a/count"]
    seen = {name: [s.payload.to_bytes() for s in o[3]] for name, o in observers.items()}
    assert seen["member"] == published  # a direct link: every sample
    assert seen["stranger"] == [] and seen["guesser"] == []
    assert seen["one_way"] == published
    clean = Orchestrator(check(load_scenario(path)), tmp_path / "clean", run_id=run_id)
    clean.run()
    assert payloads(tmp_path / "auth") == payloads(tmp_path / "clean")


@pytest.mark.parametrize("content", [None, "{ this is: not json5 ", "{ mode: 12 }"])
def test_a_bad_zenoh_config_is_one_line(write_scenario, tmp_path, content):
    import subprocess
    import sys

    path = write_scenario(SCENARIO)
    config = tmp_path / "zenoh.json5"
    if content is not None:
        config.write_text(content)
    done = subprocess.run(
        [sys.executable, "-m", "orchestrator.cli", "run", str(path), "--out", str(tmp_path / "o"),
         "--zenoh-config", str(config)],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr, done.stderr
    assert "--zenoh-config" in done.stderr and str(config) in done.stderr


class SpoofedAtStartUp(Orchestrator):
    """An orchestrator whose bus, once open, gets an outsider that declares the liveliness
    tokens of every component before any component process is started (the hook runs just
    before the first one is spawned), and waits until the orchestrator has seen them."""

    outsider = None
    tokens = ()  # the outsider's liveliness tokens, once declared

    def _component_endpoints(self) -> list[str]:
        if self.outsider is None:
            self.outsider = bus.open_session(listen=["tcp/127.0.0.1:0"], connect=self.listen)
            names = set(self.scenario.components)
            self.tokens = [
                self.outsider.liveliness().declare_token(bus.alive_key(self.run_id, name))
                for name in sorted(names)
            ]
            deadline = time.monotonic() + 30
            while not names <= self.supervisor.alive and time.monotonic() < deadline:
                time.sleep(0.01)
            assert names <= self.supervisor.alive, "the orchestrator never saw the spoofed tokens"
            assert not self.processes  # no component is running yet
        return super()._component_endpoints()

    def shutdown(self) -> None:
        try:
            super().shutdown()
        finally:
            for token in self.tokens:
                token.undeclare()
            if self.outsider is not None:
                self.outsider.close()


def test_spoofed_liveliness_tokens_at_start_up_do_not_stop_the_run(write_scenario, tmp_path):
    """An outsider on the bus declares the components' liveliness tokens before they are up:
    the orchestrator takes the tokens as a hint only and waits for each component's own signed
    answer, so the run starts and its recording is the clean run's."""
    path = write_scenario(SCENARIO)
    clean = Orchestrator(check(load_scenario(path)), tmp_path / "clean")
    clean.run()
    spoofed = SpoofedAtStartUp(check(load_scenario(path)), tmp_path / "spoofed")
    result = spoofed.run()
    assert result.outcome == "time_limit"
    # every token was there before any component: setup went out at once and was sent again
    assert spoofed.start_up_retries > 0
    assert payloads(tmp_path / "spoofed") == payloads(tmp_path / "clean")
