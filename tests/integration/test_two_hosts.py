"""Components on two hosts, the way a lab runs them: two network namespaces made by the test
(host A: the orchestrator, dynamics, walknet, renderer; host B: the vision block), joined by a
veth pair with their own addresses, every link over TLS with mutual authentication
(certificates made by the test with openssl). Needs root (CAP_NET_ADMIN) and openssl; skipped
with the reason where either is missing. Traffic stays inside the two namespaces."""

from __future__ import annotations

import json
import os
import secrets
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from orchestrator.recording.mcap_file import read_messages

ROOT = Path(__file__).resolve().parents[2]
SINGLE_CYLINDER = ROOT / "scenarios" / "single_cylinder.yaml"

PORT = 7447  # each namespace has its own port space


def ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10)


class Hosts:
    """Namespaces ``a`` and ``b`` with addresses ``address_a`` and ``address_b``."""

    def __init__(self, spawn):
        self.spawn = spawn  # the conftest's spawn fixture
        tag = secrets.token_hex(3)
        self.a, self.b = f"hector-a-{tag}", f"hector-b-{tag}"
        self.address_a, self.address_b = "10.213.0.1", "10.213.0.2"
        self.veth = (f"hva{tag}", f"hvb{tag}")

    def create(self) -> str | None:
        """Make them; the reason where this machine cannot (then nothing is left behind)."""
        if shutil.which("ip") is None:
            return "no ip command (iproute2)"
        made = ip("netns", "add", self.a)
        if made.returncode != 0:
            return f"cannot make a network namespace: {made.stderr.strip()}"
        steps = [
            ("netns", "add", self.b),
            ("link", "add", self.veth[0], "netns", self.a, "type", "veth", "peer", "name",
             self.veth[1], "netns", self.b),
            ("-n", self.a, "addr", "add", f"{self.address_a}/30", "dev", self.veth[0]),
            ("-n", self.b, "addr", "add", f"{self.address_b}/30", "dev", self.veth[1]),
            ("-n", self.a, "link", "set", self.veth[0], "up"),
            ("-n", self.b, "link", "set", self.veth[1], "up"),
            ("-n", self.a, "link", "set", "lo", "up"),
            ("-n", self.b, "link", "set", "lo", "up"),
        ]  # fmt: skip
        for step in steps:
            done = ip(*step)
            if done.returncode != 0:
                self.remove()
                return f"ip {' '.join(step)}: {done.stderr.strip()}"
        return None

    def remove(self) -> None:
        for name in (self.a, self.b):  # the veth pair goes with its namespaces
            ip("netns", "del", name)

    def popen(self, host: str, argv: list[str], log: Path, env=None) -> subprocess.Popen:
        """``argv`` in namespace ``host``, in its own process group, logged to ``log``."""
        return self.spawn(["ip", "netns", "exec", host, *argv], log, cwd=ROOT, env=env)


def openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=60)


def make_certificates(folder: Path, hosts: dict[str, str]) -> None:
    """A CA and, for each name -> IP address, a key and a certificate for that address, usable
    for both ends of a link (server and client authentication); ``rogue``: the same for the
    first address, signed by another CA."""
    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
    for ca in ("ca", "rogue-ca"):
        openssl("req", "-x509", *ec, "-keyout", f"{ca}.key", "-out", f"{ca}.pem", "-days", "2",
                "-subj", f"/CN=hector test {ca}", cwd=folder)  # fmt: skip
    signed = {name: ("ca", address) for name, address in hosts.items()}
    signed["rogue"] = ("rogue-ca", next(iter(hosts.values())))
    for name, (ca, address) in signed.items():
        (folder / f"{name}.ext").write_text(
            f"subjectAltName=IP:{address}\nextendedKeyUsage=serverAuth,clientAuth\n"
            "keyUsage=digitalSignature\nbasicConstraints=CA:FALSE\n"
        )
        openssl("req", *ec, "-keyout", f"{name}.key", "-out", f"{name}.csr",
                "-subj", f"/CN=hector {name}", cwd=folder)  # fmt: skip
        openssl("x509", "-req", "-in", f"{name}.csr", "-CA", f"{ca}.pem", "-CAkey", f"{ca}.key",
                "-CAcreateserial", "-out", f"{name}.pem", "-days", "2",
                "-extfile", f"{name}.ext", cwd=folder)  # fmt: skip


def zenoh_config(folder: Path, name: str, ca: str = "ca") -> Path:
    """mTLS: trust ``ca``, present ``name``'s certificate when listening and when dialling."""
    tls = {
        "root_ca_certificate": str(folder / f"{ca}.pem"),
        "listen_private_key": str(folder / f"{name}.key"),
        "listen_certificate": str(folder / f"{name}.pem"),
        "connect_private_key": str(folder / f"{name}.key"),
        "connect_certificate": str(folder / f"{name}.pem"),
        "enable_mtls": True,
    }
    path = folder / f"{name}.json5"
    path.write_text(json.dumps({"transport": {"link": {"tls": tls}}}, indent=2))
    return path


@pytest.fixture(scope="module")
def lab(tmp_path_factory, spawn):
    if os.geteuid() != 0:
        pytest.skip("network namespaces need root (CAP_NET_ADMIN)")
    if shutil.which("openssl") is None:
        pytest.skip("no openssl to make the test's certificates")
    hosts = Hosts(spawn)
    reason = hosts.create()
    if reason:
        pytest.skip(reason)
    folder = tmp_path_factory.mktemp("certs")
    try:
        make_certificates(folder, {"a": hosts.address_a, "b": hosts.address_b})
        configs = {n: zenoh_config(folder, n) for n in ("a", "b")}
        configs["rogue"] = zenoh_config(folder, "rogue")  # trusts our CA, its cert is not ours
        yield hosts, configs
    finally:
        hosts.remove()


def hector(*args) -> list[str]:
    return [sys.executable, "-m", "orchestrator.cli", *[str(a) for a in args]]


def run_across(lab, reap, out: Path, stop_time: float, kill_after_s: float | None = None):
    """The single cylinder with the vision block on host B; returns (run exit code, run log
    lines with their arrival times, the time the vision block was killed or None)."""
    hosts, configs = lab
    env = dict(os.environ, HECTOR_RUN_KEY=secrets.token_hex(32))
    run_id = f"lab{secrets.token_hex(4)}"
    endpoint = f"tls/{hosts.address_a}:{PORT}"
    out.mkdir(parents=True, exist_ok=True)
    run = subprocess.Popen(
        ["ip", "netns", "exec", hosts.a, *hector(
            "run", SINGLE_CYLINDER, "--set", f"stop_time={stop_time}", "--out", out / "run",
            "--remote", "vision", "--run-id", run_id, "--listen", endpoint,
            "--zenoh-config", configs["a"], "--quiet")],
        cwd=ROOT, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True, start_new_session=True,
    )  # fmt: skip
    lines: list[tuple[float, str]] = []
    reader = threading.Thread(
        target=lambda: [lines.append((time.monotonic(), line)) for line in run.stdout],
        daemon=True,
    )
    reader.start()
    vision = hosts.popen(
        hosts.b,
        hector("component", "vision", "--run-id", run_id, "--connect", endpoint,
               "--listen", f"tls/{hosts.address_b}:0", "--zenoh-config", configs["b"]),
        out / "vision.log", env,
    )  # fmt: skip
    killed = None
    try:
        if kill_after_s is not None:
            deadline = time.monotonic() + 90
            while not (out / "run" / "logs").is_dir() or not any(
                "vision is remote" in line for _, line in lines
            ):
                assert time.monotonic() < deadline and run.poll() is None, lines
                time.sleep(0.1)
            time.sleep(kill_after_s)
            assert run.poll() is None, "the run ended before the kill"
            os.killpg(vision.pid, signal.SIGKILL)
            killed = time.monotonic()
        run.wait(timeout=180)
        reader.join(timeout=10)
    finally:
        for process in (run, vision):
            reap(process)
    return run.returncode, lines, killed


def test_the_vision_block_on_another_host_over_mutual_tls(lab, reap, tmp_path, mcap_records):
    """The recording of the two-host run (vision in namespace B, every link TLS with client
    certificates) equals the loopback run's record for record (only the run's id in its
    metadata differs)."""
    code, lines, _ = run_across(lab, reap, tmp_path / "lab", 2.0)
    text = "".join(line for _, line in lines)
    assert code == 0, text + (tmp_path / "lab" / "vision.log").read_text()
    assert "time_limit: reached stop_time 2 s" in text
    local = subprocess.run(
        hector("run", SINGLE_CYLINDER, "--set", "stop_time=2.0", "--out", tmp_path / "local",
               "--quiet"),
        cwd=ROOT, capture_output=True, text=True, timeout=180,
    )  # fmt: skip
    assert local.returncode == 0, local.stderr
    remote_file, local_file = (
        tmp_path / "lab" / "run" / "recording.mcap",
        tmp_path / "local" / "recording.mcap",
    )
    assert mcap_records(remote_file) == mcap_records(local_file)
    vision_topics = {t for t, *_ in read_messages(remote_file) if t.startswith("/vision/")}
    assert "/vision/command" in vision_topics and "/vision/nearness" in vision_topics


def test_a_component_killed_across_the_link_is_named_within_2_s(lab, reap, tmp_path):
    code, lines, killed = run_across(lab, reap, tmp_path / "kill", 60.0, kill_after_s=4.0)
    errors = [(t, line) for t, line in lines if line.startswith("error: component 'vision'")]
    assert code != 0 and errors, "".join(line for _, line in lines)
    seen, line = errors[0]
    assert "served elsewhere" in line or "did not answer" in line, line
    print(f"named {seen - killed:.3f} s after the kill: {line.strip()}")
    assert seen - killed < 2.0, f"named {seen - killed:.2f} s after the kill: {line}"
    summary = json.loads((tmp_path / "kill" / "run" / "summary.json").read_text())
    assert summary["outcome"] == "fault" and summary["failed_component"] == "vision"


ROBOT = textwrap.dedent(
    """
    import json, sys, time
    import numpy as np
    from components.sdk import bus, wire
    from components.sdk.protocol import Causality, Variable
    endpoint, config, seconds, role = sys.argv[1:5]
    session = bus.open_session(listen=[], connect=[endpoint], config_file=config)
    commands = []
    session.declare_subscriber("lab/command", lambda s: commands.append(s.payload.to_bytes()))
    image = Variable("image", Causality.INPUT, "uint16", (400, 400), kind="image")
    pose = Variable("body_pose", Causality.INPUT, "float64", (7,), kind="pose")
    texture = np.random.default_rng(0).integers(100, 900, (400, 400)).astype(np.uint16)
    end = time.monotonic() + float(seconds)
    k = 0
    while time.monotonic() < end:
        if role == "robot":
            session.put("lab/pose", wire.encode(pose, [0, 0, 0.3, 0, 0, 0, 1], k * 50_000_000))
            session.put("lab/camera", wire.encode(image, np.roll(texture, k, axis=1), k * 50_000_000))
        k += 1
        time.sleep(0.05)
    print(json.dumps({"commands": len(commands)}))
    session.close()
    """
)


def test_free_running_across_the_link_and_a_peer_without_our_certificate_gets_nothing(
    lab, reap, tmp_path
):
    """The free-running block on host B, a robot-side session on host A over mutual TLS: the
    robot gets its commands; a session on A whose certificate our CA did not sign (it trusts
    our CA, so it would accept B's) subscribed to the same key gets none."""
    hosts, configs = lab
    endpoint = f"tls/{hosts.address_b}:{PORT}"
    vision = hosts.popen(
        hosts.b,
        hector("component", "vision", "--free-running", "--listen", endpoint,
               "--zenoh-config", configs["b"], "--camera-key", "lab/camera",
               "--pose-key", "lab/pose", "--command-key", "lab/command"),
        tmp_path / "vision.log",
    )  # fmt: skip
    time.sleep(3)  # the block up (a robot simply keeps streaming)
    sides = {}
    try:
        for role, config in (("robot", configs["a"]), ("rogue", configs["rogue"])):
            sides[role] = subprocess.Popen(
                ["ip", "netns", "exec", hosts.a, sys.executable, "-c", ROBOT, endpoint,
                 str(config), "8", role],
                cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                start_new_session=True,
            )  # fmt: skip
        results = {}
        for role, process in sides.items():
            stdout, stderr = process.communicate(timeout=60)
            assert process.returncode == 0, stderr
            results[role] = json.loads(stdout.strip().splitlines()[-1])["commands"]
    finally:
        for process in (vision, *sides.values()):
            reap(process)
    log = (tmp_path / "vision.log").read_text()
    assert results["robot"] >= 60, (results, log)  # 8 s at 20 Hz, less the start-up
    assert results["rogue"] == 0, (results, log)
