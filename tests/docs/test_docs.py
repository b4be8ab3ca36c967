"""The documents stay true: every command or Python snippet in README.md and docs/*.md runs in a
test or is marked ``<!-- not run -->`` on the line before it; docs/cli.md is the parser's help.

A snippet is a fenced block tagged ``bash``, ``sh``, ``shell``, ``console``, ``python`` or
``py``; other blocks (``text``, ``yaml``, ``json5``, a diagram) are output or data. This file
runs the cheap snippets itself (the README's CLI checks, its Python API snippet, its own-block
example); :data:`RUN_ELSEWHERE` names the snippets other tests run and where.
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
SNIPPET = {"bash", "sh", "shell", "console", "python", "py"}
NOT_RUN = "<!-- not run -->"
#: snippets other tests run: (document, a text the block contains) -> (the test that runs it,
#: a text that test contains, showing what it runs)
RUN_ELSEWHERE = {
    ("docs/protocol.md", "--free-running"): ("tests/hil/test_protocol_doc.py", "protocol.md"),
    ("docs/protocol.md", "import zenoh"): ("tests/hil/test_protocol_doc.py", "protocol.md"),
    # opt-in (-m slow): the first cargo build takes ~10 minutes
    ("docs/protocol.md", "cargo build"): ("tests/hil/test_rust_client.py", "rust_client"),
    # the environment's quick start and the worked example's short form
    ("docs/learning.md", "gymnasium.make"): ("tests/docs/test_learning_doc.py", "learning.md"),
    ("docs/learning.md", "--iterations 1"): ("tests/docs/test_learning_doc.py", "learning.md"),
    # the guide's controller, its check, its unit test, its run and its comparison; its
    # history block and its check on a scenario's inputs; the robot's geometry
    **{
        ("docs/writing-a-component.md", contains): (
            "tests/docs/test_writing_a_component.py",
            "writing-a-component.md",
        )
        for contains in (
            "class Centring",
            "class Looming",
            "set_up(block",
            "check-component",
            "robot_geometry.py",
            "hector run",
            "compare.py",
        )
    },
}
#: the CLI commands cheap enough to run here (a second or two each)
CHEAP = re.compile(r"^(\.venv/bin/)?hector (validate|graph|schema|describe)\b")


@dataclass(frozen=True)
class Block:
    """One fenced code block of a document."""

    doc: str  #: path relative to the repository
    line: int  #: 1-based line of the opening fence
    language: str
    text: str
    marked: bool  #: preceded by the not-run marker

    def __str__(self) -> str:
        return f"{self.doc}:{self.line} ({self.language})"


def blocks(path: Path) -> list[Block]:
    lines = path.read_text(encoding="utf-8").split("\n")
    found, index = [], 0
    while index < len(lines):
        match = re.match(r"^```(\S*)\s*$", lines[index])
        if not match:
            index += 1
            continue
        end = next(i for i in range(index + 1, len(lines)) if lines[i].startswith("```"))
        before = next((lines[i] for i in range(index - 1, -1, -1) if lines[i].strip()), "")
        found.append(
            Block(
                str(path.relative_to(ROOT)),
                index + 1,
                match.group(1),
                "\n".join(lines[index + 1 : end]) + "\n",
                before.strip() == NOT_RUN,
            )
        )
        index = end + 1
    return found


ALL = [block for path in DOCS for block in blocks(path)]
SNIPPETS = [b for b in ALL if b.language in SNIPPET]


def commands(block: Block) -> list[str]:
    """The block's commands, continuation lines joined, comments and blank lines left out."""
    text = block.text.replace("\\\n", " ")
    return [line.strip() for line in text.split("\n") if line.strip() and not line.startswith("#")]


def is_cheap_cli(block: Block) -> bool:
    return block.language in {"bash", "sh"} and all(
        CHEAP.match(command) for command in commands(block)
    )


def readme(language: str, contains: str) -> Block:
    (block,) = [
        b
        for b in ALL
        if b.doc == "README.md" and b.language == language and contains in b.text and not b.marked
    ]
    return block


#: the README blocks this file runs besides the cheap CLI ones
API = readme("python", "hector.run(")
OWN_BLOCK = readme("python", "class Doubler")
OWN_SCENARIO = readme("yaml", "my_blocks:Doubler")
OWN_RUN = readme("bash", "my_study.yaml")
(FIGURE3,) = [b for b in SNIPPETS if b.doc == "docs/reproduction.md" and "figure3 --out" in b.text]
(READINGS,) = [b for b in SNIPPETS if b.doc == "docs/reproduction.md" and "$P readings" in b.text]
(PARTS,) = [
    b for b in SNIPPETS if b.doc == "docs/architecture.md" and "--out runs/sc_one" in b.text
]
RUNS = readme("bash", "--out runs/first_sweep")
(CLUTTERED_RUN,) = [
    b for b in SNIPPETS if b.doc == "docs/reproduction.md" and "E's S2, seed 0" in b.text
]
(READ_SIGNALS,) = [
    b for b in SNIPPETS if b.doc == "docs/architecture.md" and "read_signals(" in b.text
]
(FMU_EXPORTS,) = [
    b for b in SNIPPETS if b.doc == "docs/fmu.md" and "export-fmu my_blocks:Doubler" in b.text
]
RUN_HERE = {
    FMU_EXPORTS,
    API,
    OWN_BLOCK,
    OWN_RUN,
    FIGURE3,
    READINGS,
    PARTS,
    RUNS,
    READ_SIGNALS,
    CLUTTERED_RUN,
} | {b for b in SNIPPETS if is_cheap_cli(b)}


def elsewhere(block: Block) -> tuple[str, str] | None:
    for (doc, contains), test in RUN_ELSEWHERE.items():
        if block.doc == doc and contains in block.text:
            return test
    return None


def test_every_snippet_runs_in_a_test_or_is_marked_not_run():
    unmarked = [
        str(b) for b in SNIPPETS if not b.marked and b not in RUN_HERE and elsewhere(b) is None
    ]
    assert not unmarked, (
        f"snippets that no test runs: {', '.join(unmarked)}; run them in a test, or put "
        f"{NOT_RUN} on the line before the block"
    )
    # the README's first Python snippet is the API's, and it runs here
    first_python = next(b for b in SNIPPETS if b.doc == "README.md" and b.language == "python")
    assert first_python == API
    for block in SNIPPETS:
        where = elsewhere(block)
        if where is not None and not block.marked:
            test, evidence = where
            assert evidence in (ROOT / test).read_text(), (str(block), test)


def test_the_list_of_blocks_is_what_the_documents_hold():
    """The blocks this test sees, by document, so that a parsing slip shows (at least the
    README's quick start, its API, its own block and its checks)."""
    by_doc = {}
    for block in SNIPPETS:
        by_doc.setdefault(block.doc, []).append(block)
    assert len(by_doc["README.md"]) >= 5 and all(b.marked for b in by_doc["README.md"][:1])
    assert {b.doc for b in RUN_HERE} == {
        "README.md",
        "docs/reproduction.md",
        "docs/architecture.md",
        "docs/fmu.md",
    }
    assert any(is_cheap_cli(b) for b in by_doc["README.md"])


def shell_env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    return env


def in_checkout_copy(tmp_path: Path) -> Path:
    """A folder that looks like the checkout for a snippet (scenarios, .venv, docs), so that
    what a snippet writes lands in tmp_path, not in the repository."""
    for name in ("scenarios", ".venv", "docs", "components", "experiments"):
        (tmp_path / name).symlink_to(ROOT / name)
    return tmp_path


@pytest.mark.parametrize("block", [b for b in SNIPPETS if is_cheap_cli(b)], ids=str)
def test_the_cheap_commands_run(block, tmp_path):
    if not (ROOT / ".venv" / "bin" / "hector").exists():  # a venv elsewhere: the same CLI
        text = block.text.replace(".venv/bin/hector", f"{sys.executable} -m orchestrator.cli")
    else:
        text = block.text
    done = subprocess.run(
        ["bash", "-euo", "pipefail", "-c", text],
        cwd=in_checkout_copy(tmp_path),
        capture_output=True,
        text=True,
        timeout=120,
        env=shell_env(),
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip()


def test_the_readme_api_snippet_runs_as_it_stands(tmp_path):
    """From the checkout's root, as a newcomer pastes it (a 2 s run and a sweep of two short
    runs: seconds); the sweep's table is the one the README shows after it (its progress bar
    goes to a terminal only: none here)."""
    done = subprocess.run(
        [sys.executable, "-c", API.text],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
        env=shell_env(),
    )
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
    first, second, *table = done.stdout.strip().split("\n")
    assert first.startswith("RunResult(time_limit at t = 2 s, path ") and "folder '" in first
    assert "unknown parameter 'gian' (did you mean 'gain'?)" in second
    shown = readme("text", "sweep: 100%").text.strip().split("\n")
    assert table == shown[1:]


def test_the_readme_own_block_runs_in_its_scenario(tmp_path):
    folder = in_checkout_copy(tmp_path)
    (folder / "my_blocks.py").write_text(OWN_BLOCK.text)
    (folder / "my_study.yaml").write_text(OWN_SCENARIO.text)
    text = OWN_RUN.text
    if not (ROOT / ".venv" / "bin" / "hector").exists():
        text = text.replace(".venv/bin/hector", f"{sys.executable} -m orchestrator.cli")
    done = subprocess.run(
        ["bash", "-euo", "pipefail", "-c", text],
        cwd=folder,
        capture_output=True,
        text=True,
        timeout=120,
        env=shell_env(),
    )
    assert done.returncode == 0, done.stderr
    import hector

    run = hector.load_run(folder / "runs" / "my_study")
    doubled, counted = run.signals("double.y").values, run.signals("count.count").values
    assert run.outcome == "time_limit" and len(doubled) == 100
    # y(t) = 2 u(t): each y is twice the count it was given (the same tick's sample)
    assert (doubled[1:] == 2 * counted[1 : len(doubled)]).all()


def test_the_fmu_exports_work_as_written(tmp_path):
    """docs/fmu.md's exports, in its order: the built-ins, the README's own block (my_blocks.py
    in this folder) and the vision block as it runs in a scenario; each FMU is written."""
    folder = in_checkout_copy(tmp_path)
    (folder / "my_blocks.py").write_text(OWN_BLOCK.text)
    text = FMU_EXPORTS.text
    if not (ROOT / ".venv" / "bin" / "hector").exists():
        text = text.replace(".venv/bin/hector", f"{sys.executable} -m orchestrator.cli")
    done = _bash(text, folder)
    assert done.returncode == 0, done.stderr
    written = sorted(path.name for path in folder.glob("*.fmu"))
    assert written == [
        "counter.fmu", "doubler.fmu", "vision.fmu", "walknet-fmi2.fmu", "walknet.fmu"
    ]  # fmt: skip


def test_the_documented_figure3_command_draws_fig3_from_the_committed_data(tmp_path):
    """docs/reproduction.md's figure3 commands, as they stand: Fig. 3A-F from the committed
    csvs and trajectories under each reading, in seconds, each panel's count in its title."""
    text = FIGURE3.text
    if not (ROOT / ".venv" / "bin" / "python").exists():
        text = text.replace(".venv/bin/python", sys.executable)
    folder = in_checkout_copy(tmp_path)
    done = subprocess.run(
        ["bash", "-euo", "pipefail", "-c", text],
        cwd=folder,
        capture_output=True,
        text=True,
        timeout=120,
        env=shell_env(),
    )
    assert done.returncode == 0, done.stderr
    assert (folder / "runs" / "fig3.png").stat().st_size > 50_000
    assert (folder / "runs" / "fig3_physical.png").stat().st_size > 50_000
    rendered, physical = done.stdout.split("wrote ")[1:]
    assert "obstacles rendered only; E/F collision: contact or camera touching" in rendered
    assert "A  420 runs (210 points x 2 trials): 90 points reach" in rendered
    assert "E  cluttered room: 6/9 reach the goal (paper: 9/9)" in rendered
    assert "F  forest stand-in: 5/5 reach the goal (paper: 5/5)" in rendered
    assert "obstacles physical; E/F collision: contact or camera touching" in physical
    assert "A  630 runs (210 points x 3 trials)" in physical
    assert "E  cluttered room: 3/9 reach the goal (paper: 9/9)" in physical
    assert "F  forest stand-in: 1/5 reach the goal (paper: 5/5)" in physical
    for printed in (rendered, physical):
        assert "B  g 10, n0 0: 10/10 reach the goal (paper: 10/10)" in printed
        assert "C  g 10, n0 20: 10/10 collide (paper: 10/10)" in printed
        assert "D  g 1, n0 12: 10/10 reach the goal (paper: 10/10)" in printed


def _bash(text: str, cwd: Path, timeout: int = 300) -> subprocess.CompletedProcess:
    if not (ROOT / ".venv" / "bin" / "hector").exists():  # a venv elsewhere: the same tools
        text = text.replace(".venv/bin/hector", f"{sys.executable} -m orchestrator.cli")
        text = text.replace(".venv/bin/python", sys.executable)
    return subprocess.run(
        ["bash", "-euo", "pipefail", "-c", text],
        cwd=cwd, capture_output=True, text=True, timeout=timeout, env=shell_env(),
    )  # fmt: skip


def test_the_readings_commands_print_the_documents_numbers(tmp_path):
    """docs/reproduction.md's pairing of the two readings, from the committed csvs (seconds):
    the 100 worlds' row and the overlap sentence the document quotes."""
    done = _bash(READINGS.text, in_checkout_copy(tmp_path))
    assert done.returncode == 0, done.stderr
    assert "| contact or camera touching | 100 | 91 | 64 | 64 | 27 | 0 | 9 |" in done.stdout
    doc = (ROOT / "docs" / "reproduction.md").read_text()
    assert "| 100 worlds | contact or camera touching | 91 | 64 | 64 / 27 / 0 / 9 |" in doc
    sentence = done.stdout.strip().splitlines()[-1]
    assert sentence.startswith("27 of 91 goal runs had a link inside an obstacle")
    assert " ".join(sentence.split()) in " ".join(doc.split())


def _shortened(text: str) -> str:
    """A block's commands with ``--set stop_time=1`` added to each ``hector run`` and ``hector
    sweep`` (1 s of simulated time per run), continuation lines joined, comments dropped."""
    joined = text.replace("\\\n", " ")
    return re.sub(r"^(\S*hector (?:run|sweep) .*?)(\s+#.*)?$", r"\1 --set stop_time=1",
                  joined, flags=re.M)  # fmt: skip


def test_the_readme_runs_work_in_order(tmp_path):
    """The README's runs, sweep, replay, exports, check and recovery, in its order (1 s runs):
    each writes what its comment says; ``my_blocks.py`` is the README's own block."""
    folder = in_checkout_copy(tmp_path)
    (folder / "my_blocks.py").write_text(OWN_BLOCK.text)
    done = _bash(_shortened(RUNS.text), folder)
    assert done.returncode == 0, done.stderr
    assert (folder / "runs" / "sc" / "recording.mcap").is_file()
    assert len(_csv_rows(folder / "runs" / "first_sweep" / "results.csv")) == 4
    assert "identical:" in done.stdout and (folder / "runs" / "sc" / "bag").is_dir()
    assert (folder / "walknet.fmu").is_file()
    assert "is complete: nothing to recover" in done.stdout


def test_reading_a_recording_in_python_works_on_the_demos_folder(tmp_path):
    """docs/architecture.md's read_signals snippet on a run where the demo writes its (1 s)."""
    folder = in_checkout_copy(tmp_path)
    run = f"{sys.executable} -m orchestrator.cli run scenarios/single_cylinder.yaml --in-process "
    made = _bash(run + "--out runs/single_cylinder --set stop_time=1 --quiet", folder)
    assert made.returncode == 0, made.stderr
    code = READ_SIGNALS.text + "print(len(can), len(signals['/dynamics/body_pose']))\n"
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=folder, capture_output=True, text=True, timeout=60,
        env=shell_env(),
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["20", "101"]  # 20 camera frames, body poses every 10 ms


def test_the_papers_reading_of_a_cluttered_run_starts_as_written(tmp_path):
    """docs/reproduction.md's one run of the paper's reading (1 s of it): it runs as written,
    with the reading it names recorded in its summary."""
    folder = in_checkout_copy(tmp_path)
    done = _bash(_shortened(CLUTTERED_RUN.text), folder)
    assert done.returncode == 0, done.stderr
    (summary,) = (folder / "runs" / "cluttered").glob("*/summary.json")
    import json

    assert json.loads(summary.read_text())["obstacles"] == "rendered"


def _csv_rows(path: Path) -> list[dict]:
    import csv

    with open(path, newline="") as stream:
        return list(csv.DictReader(stream))


def test_the_architecture_commands_run_in_order(tmp_path):
    """docs/architecture.md's "Using the parts", each run 1 s of simulated time (``--set
    stop_time=1`` added): the five runs in their own folders, the FMU, the replay identical.
    Its docs/ is a folder of the copy's own (the schema lands there, not in the repository)."""
    folder = in_checkout_copy(tmp_path)
    (folder / "docs").unlink()
    (folder / "docs").mkdir()
    done = _bash(_shortened(PARTS.text), folder)
    assert done.returncode == 0, done.stderr
    for run in ("sc", "walk", "sc_one", "sc_serial", "sc_ticks"):
        assert (folder / "runs" / run / "summary.json").is_file(), run
    assert (folder / "docs" / "scenario.schema.json").is_file() and (
        folder / "walknet.fmu"
    ).is_file()
    assert "identical: 20 steps of vision replayed" in done.stdout


def test_docs_cli_md_is_the_parsers_help():
    spec = importlib.util.spec_from_file_location(
        "make_cli_doc", ROOT / "scripts" / "make_cli_doc.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    committed = (ROOT / "docs" / "cli.md").read_text(encoding="utf-8")
    assert committed == module.cli_markdown(), (
        "docs/cli.md is stale: run `.venv/bin/python scripts/make_cli_doc.py`"
    )
