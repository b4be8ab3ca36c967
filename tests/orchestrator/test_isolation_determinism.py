"""Determinism (same scenario + seed = identical recorded bytes) and isolation (two runs at
once on one machine give the same results as alone and never see each other's messages)."""

import threading
import time

from components.sdk import bus
from orchestrator.engine.bus import Orchestrator
from orchestrator.recording.mcap_file import read_messages
from orchestrator.scenario import load_scenario
from orchestrator.scenario.graph import check

NOISY = """
base_step: 0.01
stop_time: {stop}
seed: 1
components:
  a: {{component: counter, parameters: {{noise: 0.5}}}}
  b: {{component: counter, period: 0.02, parameters: {{noise: 1.0}}}}
  g: {{component: gain, parameters: {{gain: 0.5}}}}
connections:
  - {{from: a.count, to: g.u}}
  - {{from: g.y, to: b.increment}}
  - {{from: b.count, to: a.increment, delay: 0.02}}
"""


def payloads(out_dir):
    return [(topic, t, data) for topic, _, t, data in read_messages(out_dir / "recording.mcap")]


def run(path, out, seed=None):
    orchestrator = Orchestrator(check(load_scenario(path, seed=seed)), out)
    orchestrator.run()
    return orchestrator


def test_same_seed_gives_identical_recorded_payloads(write_scenario, tmp_path):
    path = write_scenario(NOISY.format(stop=0.3))
    run(path, tmp_path / "first")
    run(path, tmp_path / "second")
    run(path, tmp_path / "other", seed=2)
    first, second, other = (payloads(tmp_path / n) for n in ("first", "second", "other"))
    assert len(first) > 60
    assert first == second
    assert first != other  # the seed reaches the components


def test_two_runs_at_once_match_each_alone_and_stay_apart(write_scenario, tmp_path):
    path = write_scenario(NOISY.format(stop=1.0))
    run(path, tmp_path / "alone1", seed=1)
    run(path, tmp_path / "alone2", seed=2)
    together = {}
    orchestrators = {
        seed: Orchestrator(check(load_scenario(path, seed=seed)), tmp_path / f"together{seed}")
        for seed in (1, 2)
    }
    seen_keys: list[str] = []
    observer = bus.open_session(listen=["tcp/127.0.0.1:0"], connect=[orchestrators[1].listen[0]])
    subscriber = observer.declare_subscriber(
        "hector/**", lambda s: seen_keys.append(str(s.key_expr))
    )
    try:
        threads = [
            threading.Thread(target=lambda o=o: together.setdefault(o.run_id, o.run()))
            for o in orchestrators.values()
        ]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(timeout=120)
            assert not thread.is_alive()
        time.sleep(0.2)  # let in-flight samples to the observer land
    finally:
        subscriber.undeclare()
        observer.close()
    assert len(together) == 2
    assert orchestrators[1].run_id != orchestrators[2].run_id
    assert orchestrators[1].listen != orchestrators[2].listen
    assert payloads(tmp_path / "together1") == payloads(tmp_path / "alone1")
    assert payloads(tmp_path / "together2") == payloads(tmp_path / "alone2")
    # an observer on run 1's endpoint sees run 1's outputs and nothing of run 2
    assert any(key.startswith(f"hector/{orchestrators[1].run_id}/a/count") for key in seen_keys)
    assert all(key.startswith(f"hector/{orchestrators[1].run_id}/") for key in seen_keys)


def test_default_endpoints_are_loopback_only(write_scenario, tmp_path):
    path = write_scenario(NOISY.format(stop=0.05))
    orchestrator = Orchestrator(check(load_scenario(path)), tmp_path / "out")
    assert all(e.startswith("tcp/127.0.0.1:") for e in orchestrator.listen)
    assert orchestrator.connect == []
    config = bus.session_config()
    assert '"enabled":false' in config.get_json("scouting/multicast").replace(" ", "")
