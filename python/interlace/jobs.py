"""Independent output jobs (each writes its own files) on more than one core.

Drawing figures and building meshes is Python code that holds the GIL, so threads do
not run it side by side. On Linux the caller forks ``workers - 1`` children right
before the jobs start; parent and children take job numbers from one pipe (a queue:
whoever is free takes the next), so the slowest job, not a fixed split, sets the
wall time. A child inherits everything already built (the result, its meshes) and
reports each job's time, or its exception, in an unnamed temporary file; the parent
waits for every child and raises the first error. If the parent fails or is
interrupted, its children are killed and reaped before it returns, so nothing writes
into the staging folder after the caller removes it. A child leaves with
``os._exit``: no atexit handlers, no flush of buffers it inherited.

Elsewhere (no ``fork``), with one usable core, or with ``workers=1`` the jobs run in
order in the calling process; the files are the same either way.
"""

from __future__ import annotations

import importlib
import os
import pickle
import signal
import struct
import sys
import tempfile
import time
import traceback
import warnings
from collections.abc import Callable, Sequence
from typing import IO, NoReturn

Job = tuple[str, Callable[[], None]]  # (group name for the timings, what to run)
Record = tuple[int, float, BaseException | None]  # (job index, seconds, error)

_INDEX = struct.Struct("<H")


def usable_cores() -> int:
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


ENV = "INTERLACE_OUTPUT_WORKERS"


def default_workers() -> int:
    """Processes :func:`run` uses when none are asked for: ``$INTERLACE_OUTPUT_WORKERS``
    if set (an integer >= 1; 1 writes everything in the calling process), else two where
    ``fork`` is safe to use (Linux) and two cores are usable, else one."""
    text = os.environ.get(ENV, "").strip()
    if text:
        try:
            n = int(text)
        except ValueError:
            n = 0
        if n < 1:
            raise ValueError(f"{ENV}={text!r}: must be an integer >= 1 (1: no worker processes)")
        return n if hasattr(os, "fork") else 1
    return 2 if sys.platform == "linux" and usable_cores() >= 2 else 1


def run(
    jobs: Sequence[Job],
    workers: int | None = None,
    timings: dict[str, float] | None = None,
    shared: Sequence[str] = (),
) -> None:
    """Runs every job once; ``timings[group]`` receives the summed seconds of its jobs.
    Raises the first job's error (after every process has stopped). ``shared``: modules
    more than one job imports, imported once before forking so that no worker pays
    for them again (run in one process, the jobs import them as they need them)."""
    if len(jobs) >= 2**16:
        raise ValueError(f"{len(jobs)} jobs: at most 65535")
    n = default_workers() if workers is None else workers
    if not n >= 1:
        raise ValueError(f"workers {workers!r} must be an integer >= 1")
    n = min(n, len(jobs))
    if n <= 1 or not hasattr(os, "fork"):
        records = [_one(jobs, i) for i in range(len(jobs))]
        _finish(jobs, records, timings)
        return
    t = time.perf_counter()
    for name in shared:
        importlib.import_module(name)
    if timings is not None and shared:
        timings["imports before fork"] = timings.get("imports before fork", 0.0) + time.perf_counter() - t
    _forked(jobs, n, timings)


def _one(jobs: Sequence[Job], i: int) -> Record:
    t = time.perf_counter()
    try:
        jobs[i][1]()
    except Exception as e:  # noqa: BLE001 — handed to the caller by _finish
        return i, time.perf_counter() - t, e
    return i, time.perf_counter() - t, None


def _take(jobs: Sequence[Job], queue: int) -> list[Record]:
    """Runs jobs from the queue until it is empty or one fails."""
    records: list[Record] = []
    while True:
        b = os.read(queue, _INDEX.size)  # two bytes from one pipe: no other reader splits them
        if len(b) < _INDEX.size:
            return records
        records.append(_one(jobs, _INDEX.unpack(b)[0]))
        if records[-1][2] is not None:
            return records


def _forked(jobs: Sequence[Job], n: int, timings: dict[str, float] | None) -> None:
    queue, feed = os.pipe()
    try:
        os.write(feed, b"".join(_INDEX.pack(i) for i in range(len(jobs))))  # < 64 KiB: never blocks
    finally:
        os.close(feed)  # readers see the end of the queue once it is empty
    reports = [tempfile.TemporaryFile() for _ in range(n - 1)]
    children: list[int] = []
    try:
        with warnings.catch_warnings():
            # Python >= 3.12 warns on fork with threads alive (here: BLAS's, idle).
            warnings.simplefilter("ignore", DeprecationWarning)
            for report in reports:
                pid = os.fork()
                if pid == 0:
                    _child(jobs, queue, report)
                children.append(pid)
        records = _take(jobs, queue)
        if any(r[2] is not None for r in records):
            _stop(children)
        failed = []
        for pid in list(children):
            _, status = os.waitpid(pid, 0)
            children.remove(pid)
            if os.waitstatus_to_exitcode(status) != 0:
                failed.append(os.waitstatus_to_exitcode(status))
        for report in reports:
            report.seek(0)
            while True:
                try:
                    records.append(pickle.load(report))
                except Exception:  # noqa: BLE001 — the end, or the cut-off record of a stopped child
                    break
        if failed and all(r[2] is None for r in records):
            raise RuntimeError(f"an output worker process ended with exit code {failed[0]} and no error")
        _finish(jobs, records, timings)
    finally:
        _stop(children)
        os.close(queue)
        for report in reports:
            report.close()


def _child(jobs: Sequence[Job], queue: int, report: IO[bytes]) -> NoReturn:
    code = 1
    try:
        # Ctrl-C reaches the whole process group: the parent handles it and stops us.
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        for i, seconds, error in _take(jobs, queue):
            pickle.dump((i, seconds, _portable(error)), report)
        report.flush()
        code = 0
    finally:
        os._exit(code)


def _portable(error: BaseException | None) -> BaseException | None:
    """The error with the worker's traceback as a note, as something that pickles."""
    if error is None:
        return None
    note = "in an output worker process:\n" + "".join(traceback.format_exception(error)).rstrip()
    try:
        error.add_note(note)
        pickle.loads(pickle.dumps(error))
        return error
    except Exception:  # noqa: BLE001 — an exception that does not pickle
        plain = RuntimeError(f"{type(error).__name__}: {error}")
        plain.add_note(note)
        return plain


def _stop(children: list[int]) -> None:
    for pid in children:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        try:
            os.waitpid(pid, 0)
        except ChildProcessError:
            pass
    children.clear()


def _finish(jobs: Sequence[Job], records: list[Record], timings: dict[str, float] | None) -> None:
    errors = [(i, e) for i, _, e in records if e is not None]
    if errors:
        raise min(errors, key=lambda r: r[0])[1]
    done = sorted(i for i, _, _ in records)
    if done != list(range(len(jobs))):
        missing = sorted(set(range(len(jobs))) - set(done))
        raise RuntimeError(f"output jobs {missing} did not run")
    if timings is not None:
        for i, seconds, _ in records:
            name = jobs[i][0]
            timings[name] = timings.get(name, 0.0) + seconds
