"""docs/architecture.md opens with the package tree: one line per top-level folder and per
Python package (a folder with an __init__.py) of the code, each with what it holds, and
nothing else. Adding, moving or removing a package without its line fails here."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CODE = ("hector", "orchestrator", "components", "experiments")


def tree_lines() -> list[tuple[str, str]]:
    text = (ROOT / "docs" / "architecture.md").read_text()
    section = text.split("## The packages", 1)[1]
    block = re.search(r"```text\n(.*?)```", section, re.S).group(1)
    rows = []
    for line in block.splitlines():
        folder, _, what = line.partition(" ")
        rows.append((folder, what.strip()))
    return rows


def tracked_folders() -> set[str]:
    """Top-level folders and the code's packages, as git sees the checkout."""
    files = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    folders = {f"{Path(f).parts[0]}/" for f in files if len(Path(f).parts) > 1}
    folders = {f for f in folders if not f.startswith(".")}
    for name in files:
        path = Path(name)
        if path.name == "__init__.py" and path.parts[0] in CODE and (ROOT / path).exists():
            folders.add(f"{path.parent.as_posix()}/")
    return folders


def test_the_tree_is_the_packages_and_the_top_level_folders():
    rows = tree_lines()
    listed = [folder for folder, _ in rows]
    assert len(listed) == len(set(listed)), "a folder listed twice"
    assert set(listed) == tracked_folders()
    assert all(what for _, what in rows), "every folder says what it holds"


def test_the_tree_opens_the_document():
    text = (ROOT / "docs" / "architecture.md").read_text()
    headings = re.findall(r"^## (.+)$", text, re.M)
    assert headings[0] == "The packages"
