"""A sweep's gate on its ``--out`` folder: no run folder lands there after the sweep has exited.

A Dask task cannot always be stopped: once the scheduler is lost, the runs under way on the
workers go on, and each would move its finished folder into place minutes after the sweep wrote
its row as ``error`` and exited. So the tasks run in a staging folder of the sweep's own
(``<out>/.staging/<sweep id>/<point>/trial<k>``, :func:`gated_sweep_task`) and land in
``<out>/<point>/trial<k>`` only through the gate: under an exclusive ``flock`` on the gate's
lock file, and only while the gate is open. :meth:`Gate.close` (the sweep's last act before it
reads the run folders for results.csv) takes the same lock and closes it; a run that ends later
removes its own staged folder. results.csv and the run folders thus agree at exit and after.

``flock`` on the shared ``--out`` must work across the hosts (local disks, NFSv4, CephFS do;
the attempt folders of :class:`orchestrator.sweep.Attempt` rely on it too).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import shutil
import uuid
from pathlib import Path

STAGING = ".staging"  # in --out: one folder per sweep under way (or with runs left behind)
LOCK = "gate.lock"  # the gate's lock file, in the sweep's staging folder
OPEN = "open"  # there while the sweep takes runs in


class Gate:
    """The gate of one sweep on ``out_dir``: :meth:`open` it before the first task is
    submitted, :meth:`close` it before the run folders are read for the last time."""

    def __init__(self, out_dir: Path, sweep_id: str | None = None):
        self.out_dir = Path(out_dir)
        self.root = self.out_dir / STAGING / (sweep_id or uuid.uuid4().hex[:12])

    def open(self) -> None:
        """Create the staging folder with its lock file and the open mark; remove what the
        staging folders of earlier sweeps left (their runs that are over)."""
        for old in _children(self.out_dir / STAGING):
            if not (old / OPEN).exists():
                _remove_finished(old)
        self.root.mkdir(parents=True, exist_ok=True)
        (self.root / LOCK).touch()
        (self.root / OPEN).touch()

    def staged(self, job: dict) -> dict:
        """``job`` as :func:`gated_sweep_task` takes it: run in the staging folder, land in
        the job's ``run_dir``."""
        final = Path(job["run_dir"])
        staged = self.root / final.relative_to(self.out_dir)
        return {**job, "run_dir": str(staged), "final_run_dir": str(final), "gate": str(self.root)}

    def close(self) -> list[Path]:
        """Close the gate (a run landing now finishes first); remove the staged folders of the
        runs that are over. Returns the attempt folders of runs still under way (on workers
        cut off from the sweep): each removes itself when its run ends."""
        try:
            descriptor = os.open(self.root / LOCK, os.O_RDWR)
        except FileNotFoundError:
            return []  # closed already
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX)
            with contextlib.suppress(FileNotFoundError):
                (self.root / OPEN).unlink()
            with contextlib.suppress(FileNotFoundError):
                (self.root / LOCK).unlink()  # a task opening it now finds the gate closed
        finally:
            os.close(descriptor)
        return _remove_finished(self.root)


def gated_sweep_task(job: dict) -> dict:
    """One Dask task: :func:`orchestrator.sweep.sweep_task` in the staging folder, then the
    finished folder moved to ``final_run_dir`` through the gate; its row. A run that finishes
    after the gate closed removes its folder and lands nothing."""
    from orchestrator.sweep import sweep_task

    row = sweep_task(job)
    return land(Path(job["run_dir"]), Path(job["final_run_dir"]), Path(job["gate"]), row)


def land(staged: Path, final: Path, gate: Path, row: dict) -> dict:
    """Move the finished run folder ``staged`` to ``final`` if ``gate`` is open (else remove
    it); the row, its paths naming ``final``."""
    from orchestrator.metrics import write_summary
    from orchestrator.sweep import MARKER, _relocated

    row = _relocated(row, str(staged), str(final))
    summary_path = staged / "summary.json"
    if summary_path.is_file():
        summary = json.loads(summary_path.read_text())
        write_summary(summary_path, _relocated(summary, str(staged), str(final)))
    marker = staged / MARKER
    if marker.is_file():
        marker.write_text(json.dumps(_relocated(json.loads(marker.read_text()), str(staged),
                                                str(final)), default=str))  # fmt: skip
    try:
        descriptor = os.open(gate / LOCK, os.O_RDWR)
    except FileNotFoundError:
        descriptor = None  # the gate is closed
    try:
        if descriptor is not None:
            fcntl.flock(descriptor, fcntl.LOCK_EX)
        if descriptor is not None and (gate / OPEN).exists():
            _move(staged, final)
            return row
    finally:
        if descriptor is not None:
            os.close(descriptor)
    shutil.rmtree(staged, ignore_errors=True)
    _prune(staged.parent, gate.parent.parent)
    return {**row, "outcome": "error", "error": "the sweep had ended: its folder was removed"}


def _move(staged: Path, final: Path) -> None:
    """Rename ``staged`` to ``final``; a folder already there is renamed aside first and
    removed after (one rename either way: the folder appears whole)."""
    final.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.rename(staged, final)
        return
    except OSError as error:
        if error.errno not in (errno.ENOTEMPTY, errno.EEXIST):
            raise
    aside = final.with_name(f".{final.name}.replaced-{uuid.uuid4().hex[:12]}")
    os.rename(final, aside)
    os.rename(staged, final)
    shutil.rmtree(aside, ignore_errors=True)


def _remove_finished(root: Path) -> list[Path]:
    """Remove everything under a closed staging folder ``root`` but the attempt folders whose
    run is under way (their lock is held); those, and ``root`` itself once empty."""
    from orchestrator.sweep import Attempt

    live = []
    for point in _children(root):
        for folder in _children(point):
            lock = folder / Attempt.LOCK
            if lock.exists() and not _lock_is_free(lock):
                live.append(folder)
            else:
                shutil.rmtree(folder, ignore_errors=True)
        _prune(point, root.parent.parent)
    _prune(root, root.parent.parent)
    return live


def _lock_is_free(path: Path) -> bool:
    try:
        descriptor = os.open(path, os.O_RDWR)
    except OSError:
        return True
    try:
        fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except OSError:
        return False
    finally:
        os.close(descriptor)


def _children(folder: Path) -> list[Path]:
    try:
        return [child for child in folder.iterdir() if child.is_dir()]
    except OSError:
        return []


def _prune(folder: Path, stop: Path) -> None:
    """Remove ``folder`` and its parents while they are empty, up to (not including) ``stop``."""
    folder, stop = Path(folder), Path(stop)
    while folder != stop and stop in folder.parents:
        try:
            folder.rmdir()
        except OSError:
            return
        folder = folder.parent
