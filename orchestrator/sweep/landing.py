"""Landing a sweep's runs in its ``--out`` folder: each run's attempt folder, its marker, and
the sweep's gate, so that a run folder appears whole, once, and only while the sweep is there.

Attempts: Dask runs a task again when its worker dies; each attempt at a run writes its own
hidden folder beside the run's (:class:`Attempt`, under an exclusive ``flock`` while it is
under way) and only a finished attempt is moved into place, with its marker (:data:`MARKER`:
the run's key and row, so that a rerun of the same sweep skips it, :func:`completed_row`).

The gate: a Dask task cannot always be stopped: once the scheduler is lost, the runs under way
on the workers go on, and each would move its finished folder into place minutes after the
sweep wrote its row as ``error`` and exited. So the tasks run in a staging folder of the
sweep's own (``<out>/.staging/<sweep id>/<point>/trial<k>``,
:func:`orchestrator.sweep.running.gated_sweep_task`) and land in ``<out>/<point>/trial<k>``
only through the gate: under an exclusive ``flock`` on the gate's lock file, and only while the
gate is open. :meth:`Gate.close` (the sweep's last act before it reads the run folders for
results.csv) takes the same lock and closes it; a run that ends later removes its own staged
folder. results.csv and the run folders thus agree at exit and after.

``flock`` on the shared ``--out`` must work across the hosts (local disks, NFSv4, CephFS do;
the attempt folders rely on it too).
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

MARKER = "sweep_run.json"  # in each run's folder: {"key": ..., "row": ...} once the run is done
FAILED = ("error", "fault")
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
        """``job`` as :func:`orchestrator.sweep.running.gated_sweep_task` takes it: run in the
        staging folder, land in the job's ``run_dir``."""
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


def land(staged: Path, final: Path, gate: Path, row: dict) -> dict:
    """Move the finished run folder ``staged`` to ``final`` if ``gate`` is open (else remove
    it); the row, its paths naming ``final``."""
    from orchestrator.metrics import write_summary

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


def completed_row(run_dir: Path, key: str) -> dict | None:
    """The stored row of a run folder whose marker holds ``key`` (else None)."""
    try:
        marker = json.loads((Path(run_dir) / MARKER).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(marker, dict) or marker.get("key") != key:
        return None
    if (
        not (Path(run_dir) / "summary.json").is_file()
        and marker.get("row", {}).get("outcome") not in FAILED
    ):
        return None  # the outputs were deleted
    return marker.get("row")


class Attempt:
    """One attempt at a run's folder ``run_dir``: a fresh hidden folder beside it,
    ``.<name>.attempt-<12 hex>``, that only this attempt writes, moved into place once done.

    While the attempt is under way its process holds an exclusive ``flock`` on the folder's
    lock file (:data:`Attempt.LOCK`): the kernel lets go of it when the process ends, however
    it ends, so an attempt folder whose lock can be taken is one whose worker died (its run
    died with it, see :func:`orchestrator.sweep.running.run_one`), and only those are
    removed."""

    LOCK = ".attempt.lock"

    def __init__(self, run_dir: Path):
        self.run_dir = Path(run_dir)
        self.prefix = f".{self.run_dir.name}.attempt-"
        self.folder = self.run_dir.with_name(f"{self.prefix}{uuid.uuid4().hex[:12]}")
        self._lock: int | None = None

    def __enter__(self) -> Attempt:
        self.folder.mkdir(parents=True)
        fresh = self.folder / f"{self.LOCK}.new"  # named LOCK only once locked
        self._lock = os.open(fresh, os.O_CREAT | os.O_EXCL | os.O_RDWR)
        fcntl.flock(self._lock, fcntl.LOCK_EX)
        fresh.rename(self.folder / self.LOCK)
        return self

    def __exit__(self, *exc) -> None:
        self._release()

    def _release(self) -> None:
        """Remove the lock file, then let go of the lock (in this order: whoever gets the
        lock afterwards sees the file gone, so never takes this folder for a dead one)."""
        if self._lock is not None:
            with contextlib.suppress(FileNotFoundError):
                (self.folder / self.LOCK).unlink()
            os.close(self._lock)
            self._lock = None

    def move_into_place(self) -> None:
        """Rename the finished attempt's folder to ``run_dir`` (one rename: the folder appears
        complete, marker included, or not at all); a folder already there (an older run of the
        same point: another key, ``--retry-failed``, an attempt that finished too) is renamed
        aside first and removed after. Then remove the folders of dead attempts."""
        self._release()
        replaced: list[Path] = []
        try:
            for _ in range(3):  # a concurrent finisher can put a folder back in between (rare)
                try:
                    os.rename(self.folder, self.run_dir)
                    break
                except OSError as error:
                    if error.errno not in (errno.ENOTEMPTY, errno.EEXIST):
                        raise
                aside = f".{self.run_dir.name}.replaced-{uuid.uuid4().hex[:12]}"
                replaced.append(self.run_dir.with_name(aside))
                with contextlib.suppress(FileNotFoundError):
                    os.rename(self.run_dir, replaced[-1])
            else:
                raise OSError(
                    errno.EEXIST, f"cannot move {self.folder} into place", str(self.run_dir)
                )
        finally:
            for folder in replaced:
                shutil.rmtree(folder, ignore_errors=True)
        remove_dead_attempts(self.run_dir)


def remove_dead_attempts(run_dir: Path) -> None:
    """Remove the folders of ``run_dir``'s attempts whose process ended without finishing
    (:func:`_is_dead_attempt`; those under way are left alone)."""
    prefix = f".{run_dir.name}.attempt-"
    with contextlib.suppress(FileNotFoundError):
        for other in run_dir.parent.iterdir():
            if other.name.startswith(prefix) and _is_dead_attempt(other):
                shutil.rmtree(other, ignore_errors=True)


def _is_dead_attempt(folder: Path) -> bool:
    """Whether ``folder``'s attempt ended without finishing: its lock file is there and its
    lock free (a folder without one is starting, or finished and being moved: not dead)."""
    try:
        descriptor = os.open(folder / Attempt.LOCK, os.O_RDWR)
    except OSError:
        return False
    try:
        fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return False  # held: the attempt is under way
    else:
        return os.fstat(descriptor).st_nlink > 0  # 0: removed by an attempt that finished
    finally:
        os.close(descriptor)


def _relocated(value, old: str, new: str):
    """``value`` (JSON-like: dicts, lists, strings) with ``old`` replaced by ``new`` in every
    string (the attempt folder's path by the run folder's)."""
    if isinstance(value, str):
        return value.replace(old, new)
    if isinstance(value, dict):
        return {k: _relocated(v, old, new) for k, v in value.items()}
    if isinstance(value, list):
        return [_relocated(v, old, new) for v in value]
    return value
