"""Writes a run's output folder: all of it, or none of it.

Everything a run writes (result.json and the exports, or a failed run's last iterate)
goes to a staging folder ``.<name>.staging-<pid>-<random>`` beside the output folder
first. The complete staging folder then takes the output folder's place in one
``rename`` (an atomic exchange on Linux), so a reader or a kill at any moment sees
the old folder or the new one, never a mix, and a failed run never leaves an old
``result.json`` beside its last iterate (nor a successful one an old last iterate).
Staging folders left by killed runs are removed by the next run into the same place.

An existing folder is only replaced if it is an interlace output folder (it holds the
marker ``.interlace-output``, ``result.json`` or a ``last_iterate_*.json``).

The files are written by independent jobs, shared with a forked second process where
two CPUs are free (:func:`_run_jobs`; docs/outputs-speed.md). :func:`open_out` starts
that process before the solve, so that it imports and sets up what writes the files
while the design is solved (:class:`OutFolder`).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import errno
import fcntl
import os
import shutil
import signal
import tempfile
import time
import weakref
from collections.abc import Callable, Iterator
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, NoReturn

from .errors import DesignError, SolveError, short
from .names import quiet_text
from .result import Result, dumps, write_atomic

if TYPE_CHECKING:
    from .export import PanelMesh
    from .plots import PngWriter, _PanelSheet, _Renders

MARKER = ".interlace-output"
_STAGING = ".staging-"
_OLD = ".old-"


def default_out(design_name: str, design_path: str | Path | None = None) -> Path:
    """``out/<design name>`` (the file's stem when the design has no name), made safe
    as a folder name."""
    from .names import safe_stem

    stem = design_name or (Path(design_path).stem if design_path else "") or "design"
    return Path("out") / safe_stem(stem)


def _is_output_folder(path: Path) -> bool:
    if (path / MARKER).exists() or (path / "result.json").exists():
        return True
    return any(path.glob("last_iterate_*.json"))


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_stale(out: Path) -> list[Path]:
    """Removes staging/old folders beside ``out`` left by runs that no longer live."""
    removed: list[Path] = []
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        return removed
    for prefix in (_STAGING, _OLD):
        for p in parent.glob(f".{out.name}{prefix}*"):
            pid = p.name[len(f".{out.name}{prefix}") :].split("-", 1)[0]
            if pid.isdigit() and _pid_alive(int(pid)) and int(pid) != os.getpid():
                continue  # another run is writing there right now
            shutil.rmtree(p, ignore_errors=True)
            removed.append(p)
    return removed


def prepare_out(out: str | Path) -> Path:
    """Checks, before anything is solved, that ``out`` can become the output folder:
    raises :class:`DesignError` (exit 2) if it cannot. Creates its parent folders and
    removes stale staging folders."""
    text = str(out)
    if not text.strip():
        raise DesignError("--out", "'' is not a folder name")
    path = Path(out)
    if path.name in ("", ".", ".."):
        raise DesignError("--out", f"{short(text)} names no folder of its own: give e.g. out/run1")
    if path.exists() or path.is_symlink():
        if not path.is_dir() or path.is_symlink():
            raise DesignError("--out", f"{short(text)} exists and is not a folder")
        if any(path.iterdir()) and not _is_output_folder(path):
            raise DesignError(
                "--out", f"{short(text)} is a folder with other files in it, not an interlace output folder: not replaced"
            )
    parent = path.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise DesignError("--out", f"{short(text)}: cannot create the folder {short(str(parent))} ({e.strerror})") from None
    if not parent.is_dir():
        raise DesignError("--out", f"{short(text)}: {short(str(parent))} is not a folder")
    clean_stale(path)
    try:
        probe = Path(tempfile.mkdtemp(dir=parent, prefix=f".{path.name}{_STAGING}{os.getpid()}-"))
    except OSError as e:
        raise DesignError("--out", f"{short(text)}: cannot write in {short(str(parent))} ({e.strerror})") from None
    probe.rmdir()
    return path


def _staging(out: Path) -> Path:
    out.parent.mkdir(parents=True, exist_ok=True)
    return Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}{_STAGING}{os.getpid()}-"))


_RENAME_EXCHANGE = 2


def _exchange(a: Path, b: Path) -> bool:
    """Swaps two paths atomically (Linux renameat2 RENAME_EXCHANGE); False if unsupported."""
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError, TypeError):
        return False
    AT_FDCWD = -100
    r = renameat2(AT_FDCWD, os.fsencode(a), AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if r == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def swap_in(staging: Path, out: Path) -> None:
    """Puts the complete folder ``staging`` where ``out`` is, in one step."""
    (staging / MARKER).write_text("written by interlace; this whole folder is replaced by the next run\n")
    if not out.exists():
        os.rename(staging, out)
        return
    if _exchange(staging, out):
        shutil.rmtree(staging, ignore_errors=True)  # now the old contents
        return
    # No atomic exchange here: move the old folder aside first (one rename each way).
    old = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}{_OLD}{os.getpid()}-"))
    old.rmdir()
    os.rename(out, old)
    os.rename(staging, out)
    shutil.rmtree(old, ignore_errors=True)


def write_outputs(
    result: Result,
    out: str | os.PathLike[str],
    scale: float = 1.0,
    timings: dict[str, float] | None = None,
) -> Path:
    """Writes result.json and every export into ``out``, replacing the whole folder;
    ``scale``: the SVG cutting sheets are 1:scale. ``timings``, if given, receives the
    seconds spent on each group of files (see :func:`write_exports`). ``out`` may be
    an :class:`OutFolder` from :func:`open_out`: then its early process writes them
    (once; it is ended either way)."""
    worker = out.take_worker() if isinstance(out, OutFolder) else None
    out = Path(out)
    staging = _staging(out)
    try:
        if worker is not None and worker.hand_off(result, staging, scale, timings):
            # Meanwhile, here: the two files that need no library set up.
            try:
                with _collecting_less():
                    _run(_own_jobs(result, staging, timings), timings)
            except BaseException:
                worker.end()  # the folder is about to go: stop writing into it
                raise
            worker.wait(timings)
        else:
            _write_files(result, staging, scale, timings)
        with _Clock(timings)("swap"):
            swap_in(staging, out)
    finally:
        if worker is not None:
            worker.end()
        shutil.rmtree(staging, ignore_errors=True)
    return out


def _own_jobs(result: Result, staging: Path, timings: dict[str, float] | None) -> list[Job]:
    """result.json and the report (``result.to_dict()`` made for both, timed as the first)."""
    with _Clock(timings)("result.json"):
        saved = result.to_dict()

    def save() -> None:
        result.save(staging, saved)

    return [("result.json", save), ("report", _report_job(result, staging, saved))]


def _write_files(
    result: Result, staging: Path, scale: float, timings: dict[str, float] | None, figures: _Figures | None = None
) -> None:
    """Everything :func:`write_outputs` writes, into ``staging``; without ``figures``
    (this process's, set up ahead) all of it, with them what the early process writes
    (all but :func:`_own_jobs`)."""
    if figures is None:
        save, report = _own_jobs(result, staging, timings)
        _write_exports(result, staging, scale, timings, [save], [report], _Figures())
    else:
        _write_exports(result, staging, scale, timings, [], [], figures)


def open_out(out: str | Path) -> OutFolder:
    """:func:`prepare_out`, and where a second CPU is free (:func:`_forking`), a process
    forked now, before the solve, that imports and sets up what writes the outputs
    (matplotlib, the panel sheet, ezdxf, rhino3dm, pygltflib) while the design is
    solved, then writes them when the result is handed to it (:func:`write_outputs`).
    Use it as a context manager around the solve: leaving it (a failed or interrupted
    solve, or no :func:`write_outputs`) ends that process at once."""
    path = prepare_out(out)
    return OutFolder(path, _Worker.start() if _forking() else None)


class OutFolder(os.PathLike[str]):
    """An output folder checked by :func:`prepare_out` (``path``) and the process started
    early to write its files, if any (:func:`open_out`). A path wherever one is taken;
    :meth:`close`, or leaving its ``with`` block, ends the process if it has not written."""

    def __init__(self, path: Path, worker: _Worker | None = None) -> None:
        self.path = path
        self._worker = worker
        # Also ended when this object goes, and at exit (weakref.finalize runs then).
        self._end = weakref.finalize(self, worker.end) if worker is not None else None

    def __fspath__(self) -> str:
        return os.fspath(self.path)

    def __repr__(self) -> str:
        return f"OutFolder({str(self.path)!r}, early={self._worker is not None})"

    @property
    def early(self) -> bool:
        """Whether a process started early waits to write the files."""
        return self._worker is not None

    def take_worker(self) -> _Worker | None:
        """The early process, for one :func:`write_outputs`; None after the first call."""
        worker, self._worker = self._worker, None
        if self._end is not None:
            self._end.detach()
        return worker

    def close(self) -> None:
        """Ends the early process unless it was taken; it has written nothing."""
        if self._end is not None:
            self._worker = None
            self._end()

    def __enter__(self) -> OutFolder:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


class _Clock:
    """Adds the wall time of each ``with clock(name):`` block to ``timings[name]``."""

    def __init__(self, timings: dict[str, float] | None) -> None:
        self.timings = timings

    @contextlib.contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        t = time.perf_counter()
        try:
            yield
        finally:
            if self.timings is not None:
                self.timings[name] = self.timings.get(name, 0.0) + time.perf_counter() - t


def write_failure(error: SolveError, out: str | os.PathLike[str]) -> Path | None:
    """A failed run's folder: ``last_iterate_stage_<S>.json`` only, replacing the whole
    folder (so no older result.json stays beside it). Returns the file's path. An
    :class:`OutFolder`'s early process is ended first (it has nothing to write)."""
    if isinstance(out, OutFolder):
        out.close()
    if error.last_iterate is None:
        return None
    out = Path(out)
    staging = _staging(out)
    name = f"last_iterate_stage_{error.stage}.json"
    last = error.last_iterate
    doc: dict[str, Any] = {
        "error": str(error),
        "stage": error.stage,
        "status": error.status,
        "message": error.ipopt_message,
        "hint": error.hint,
        "last_iterate": last.to_dict() if hasattr(last, "to_dict") else last,
    }
    try:
        write_atomic(staging / name, dumps(doc, indent=1))
        swap_in(staging, out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return out / name


def summary(out: Path) -> str:
    """A few lines on what a run wrote into ``out``."""
    files = [p for p in out.rglob("*") if p.is_file() and p.name != MARKER]
    size = sum(p.stat().st_size for p in files)
    groups: dict[str, int] = {}
    for p in files:
        rel = p.relative_to(out)
        key = rel.parts[0] + "/" if len(rel.parts) > 1 else rel.name
        groups[key] = groups.get(key, 0) + 1
    parts = ", ".join(f"{k} ({n} files)" if k.endswith("/") else k for k, n in sorted(groups.items()))
    return f"wrote {out}/: {len(files)} files, {size / 1e6:.1f} MB — {parts}"


def write_exports(
    result: Result,
    directory: Path,
    scale: float = 1.0,
    saved: dict[str, Any] | None = None,
    timings: dict[str, float] | None = None,
    jobs: list[Job] | None = None,
) -> None:
    """Meshes (GLB, .3dm, PLY), report, figures, cut files and cutting sheets of a result.
    ``saved``: ``result.to_dict()``, if already made; ``timings``: as in
    :func:`write_outputs`; ``jobs``: the caller's own files, written first, with these."""
    report = [("report", _report_job(result, directory, saved))]
    _write_exports(result, directory, scale, timings, jobs or [], report, _Figures())


def _write_exports(
    result: Result,
    directory: Path,
    scale: float,
    timings: dict[str, float] | None,
    first: list[Job],
    report: list[Job],
    figures: _Figures,
) -> None:
    """:func:`write_exports`: the jobs ``first``, the meshes, ``report`` (the report's
    job, or none), figures and fabrication files, with this process's ``figures``."""
    from .export import mesh_jobs, view_meshes

    meshes = view_meshes(result)
    # Longest first, so that where two processes share them neither is left with a
    # long job at the end while the other waits: the figures (0.15-0.5 s each on the
    # trefoil) and the fabrication files (0.15 s with ezdxf's import), then the report
    # and the meshes (largest first, 0.03-0.15 s).
    figure_jobs = _figure_jobs(result, directory, scale, meshes["final"], figures)
    mesh_files = [("meshes", job) for job in mesh_jobs(result, directory / "meshes", meshes)]
    todo: list[Job] = [*first, *figure_jobs, *report, *mesh_files]
    try:
        _run_jobs(todo, figures, timings)
    finally:
        figures.abandon()


def write_report(
    result: Result,
    directory: Path,
    scale: float = 1.0,
    saved: dict[str, Any] | None = None,
    final_meshes: list[PanelMesh] | None = None,
    timings: dict[str, float] | None = None,
) -> None:
    """Report, figures and cutting sheets (also from a saved result: no solving).
    ``saved`` and ``final_meshes``: ``result.to_dict()`` and ``panel_meshes(result,
    "final")``, if already made; ``timings``: as in :func:`write_outputs`."""
    figures = _Figures()
    try:
        todo = [("report", _report_job(result, directory, saved))]
        _run_jobs(todo + _figure_jobs(result, directory, scale, final_meshes, figures), figures, timings)
    finally:
        figures.abandon()


class _Figures:
    """What a process's figure jobs share, made on first use: one PNG writer (each
    figure's PNG is encoded on its thread while the next figure, or the next group of
    files, is drawn; :meth:`close` waits for it), one sheet for the panel figures, and
    the renders' figure once drawn, for the utilisation figure to draw on. Made before
    the jobs' processes fork, so each process makes its own."""

    def __init__(self) -> None:
        self._png: PngWriter | None = None
        self._sheet: _PanelSheet | None = None
        self.renders: _Renders | None = None  # the renders' figure, once drawn here

    def png(self) -> PngWriter:
        if self._png is None:
            from .plots import PngWriter

            self._png = PngWriter()
        return self._png

    def sheet(self) -> _PanelSheet:
        if self._sheet is None:
            from .plots import _PanelSheet

            self._sheet = _PanelSheet()
        return self._sheet

    def close(self) -> None:
        """Waits for every queued PNG; raises the first failed write's error."""
        if self._png is not None:
            png, self._png = self._png, None
            png.close()

    def abandon(self) -> None:
        """After a failed job: stops the thread, the files it wrote go with the staging folder."""
        if self._png is not None:
            png, self._png = self._png, None
            png.__exit__(RuntimeError, None, None)


Job = tuple[str, Callable[[], None]]  # (group name for the timings, what writes its files)
_PNG = "figures: png"  # the group of the last step of each process: waiting for its PNGs


def _run(todo: list[Job], timings: dict[str, float] | None) -> None:
    """Runs the jobs in order; ``timings[group]`` receives the summed seconds of its jobs."""
    clock = _Clock(timings)
    for group, job in todo:
        with clock(group), quiet_text():
            job()


def _forking() -> bool:
    """Whether :func:`_run_jobs` uses a second process: on Linux, where two of the CPUs
    this process may run on are free. On a busy machine a second process gains nothing
    (Linux shares the CPUs out by session, so this run's share stays what it is) and
    costs the few things both processes set up (fonts, the panel figure), so then one
    process writes them all. ``INTERLACE_OUTPUT_FORK=0``: never, ``=1``: whenever this
    process may run on two CPUs (to measure)."""
    choice = os.environ.get("INTERLACE_OUTPUT_FORK", "auto")
    if choice == "0" or not hasattr(os, "sched_getaffinity") or not _alone():
        return False
    cpus = len(os.sched_getaffinity(0))
    return cpus >= 2 if choice == "1" else cpus - _running_elsewhere() >= 2


def _alone() -> bool:
    """Whether this process runs no Python thread but this one. A fork copies only the
    calling thread: a lock another thread holds (a stream's, a library's) would stay
    held in the child for good. What runs no Python code is left: numpy's BLAS threads
    (OpenBLAS stops its pool around a fork) and IPOPT's, which the child never calls;
    the Rust core starts no thread."""
    import threading

    return threading.active_count() == 1 and threading.current_thread() is threading.main_thread()


_RUN_PARENT: list[int] = []  # in the early process: the run's own process, which forked it


def _running_elsewhere() -> int:
    """Threads running or waiting for a CPU now, on the whole machine, but this one (and
    in the early process its parent, which writes two files of the run meanwhile): the
    least of three readings of /proc/loadavg's ``running/total``, 1 ms apart (a blip is
    not load); a large number where it cannot be read."""
    least = 1 << 20
    try:
        for k in range(3):
            if k:
                time.sleep(0.001)
            with open("/proc/loadavg") as f:
                running = int(f.read().split()[3].split("/")[0]) - 1
            least = min(least, running - sum(_running(pid) for pid in _RUN_PARENT))
    except (OSError, ValueError, IndexError):
        pass
    return least


def _running(pid: int) -> bool:
    """Whether the process ``pid``'s main thread runs or waits for a CPU (state R)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "R"
    except (OSError, IndexError):
        return False


def _run_jobs(todo: list[Job], figures: _Figures, timings: dict[str, float] | None) -> None:
    """Runs the jobs, then waits for the PNGs (the group ``figures: png``). Where
    :func:`_forking`, two processes share the jobs: this one and a child forked here
    each take the next job not yet taken, in the list's order, until none is left,
    then each waits for its own PNGs. The jobs write files into one folder and return
    nothing, so the child reports only its timings, or its error, which is raised here
    (the same exception, the child's traceback in a note). An error in either process
    stops the other one's taking of jobs; an error here also ends the child at once.

    Why a process: the figures are drawn by matplotlib in Python, holding the GIL, so
    a thread would not draw beside the meshes (rhino3dm, also called per vertex); a
    fork shares everything already built and imported (matplotlib is imported before
    it, once for both)."""
    with _collecting_less():
        if len(todo) < 2 or not _forking():
            _run([*todo, (_PNG, figures.close)], timings)
        else:
            _run_forked(todo, figures, timings)


@contextlib.contextmanager
def _collecting_less() -> Iterator[None]:
    """Python's cycle collector, while the outputs are written: the objects made before
    (the result, matplotlib's modules) left out of its scans (``gc.freeze``), and a
    young collection every 20000 allocations instead of 700. Matplotlib makes many
    small objects; the collector's scans of them cost ~10 % of the outputs' time (0.2 s
    of the trefoil's, 0.35 s of the gridshell's), and a second process forked with the
    old objects frozen does not copy their pages when it runs. Restored after."""
    import gc

    thresholds = gc.get_threshold()
    own = gc.get_freeze_count() == 0  # else the caller froze objects: theirs to unfreeze
    if own:
        gc.freeze()
    gc.set_threshold(20000, 10, 10)
    try:
        yield
    finally:
        gc.set_threshold(*thresholds)
        if own:
            gc.unfreeze()


def _run_forked(todo: list[Job], figures: _Figures, timings: dict[str, float] | None) -> None:
    """:func:`_run_jobs` in two processes."""

    from . import gltf, plots, rhino  # noqa: F401  (imported once, for both processes)

    # The queue: one 2-byte job number each, in a pipe (written whole before the fork,
    # far below its 64 kB buffer); a read of 2 bytes takes one job, whichever process reads.
    queue, fill = os.pipe()
    os.write(fill, b"".join(k.to_bytes(2, "big") for k in range(len(todo))))
    os.close(fill)
    report, tell = os.pipe()
    parent = os.getpid()
    pid = os.fork()
    if pid == 0:  # the child: jobs from the queue, then its timings or error down `tell`
        code = 1
        try:
            _die_with(parent)
            os.close(report)

            def share(done: dict[str, float]) -> None:
                _take_jobs(todo, queue, done)
                _run([(_PNG, figures.close)], done)

            code = _answer(tell, share)
        finally:
            os._exit(code)  # none of the parent's cleanup (its staging folder stays)
    os.close(tell)
    try:
        _take_jobs(todo, queue, timings)
        _run([(_PNG, figures.close)], timings)
        with _Clock(timings)("figures: wait"), os.fdopen(report, "rb", closefd=False) as pipe:
            data = pipe.read()
    except BaseException:
        os.kill(pid, signal.SIGKILL)  # the folder is about to go: stop writing into it
        raise
    finally:
        os.close(report)
        os.close(queue)
        _, status = os.waitpid(pid, 0)
    _reported(data, status, "the second process writing the outputs", timings)


def _answer(tell: int, work: Callable[[dict[str, float]], None]) -> int:
    """In a forked child: ``work(timings)``, then its timings or its error (with the
    traceback) up ``tell`` (:func:`_reported` reads them); the exit code."""
    import traceback

    done: dict[str, float] = {}
    try:
        work(done)
        message: tuple[Any, ...] = (done, None, "")
        code = 0
    except BaseException as e:
        message = (done, e, traceback.format_exc())
        code = 1
    _write_all(tell, _report_bytes(message))
    return code


def _report_bytes(message: tuple[dict[str, float], BaseException | None, str]) -> bytes:
    """A child's report (its timings, its error or None, the error's traceback), pickled."""
    import pickle

    try:
        data = pickle.dumps(message)
        pickle.loads(data)  # an exception whose class cannot be made again from its args fails here
    except Exception:  # then its text
        data = pickle.dumps((message[0], RuntimeError(repr(message[1])), message[2]))
    return data


def _reported(data: bytes, status: int, who: str, timings: dict[str, float] | None) -> None:
    """A child's report read here: its timings added to ``timings``, its error raised."""
    import pickle

    if not data:
        raise RuntimeError(f"{who} ended with status {status} and no report")
    done, error, trace = pickle.loads(data)
    if timings is not None:
        for group, t in done.items():
            timings[group] = timings.get(group, 0.0) + t
    if error is not None:
        error.add_note(f"raised in {who}:\n{trace}")
        raise error


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view) :]


def _read_all(fd: int, n: int | None = None) -> bytes:
    """``n`` bytes from ``fd`` (fewer if it ends first), or all of them up to its end."""
    parts: list[bytes] = []
    left = n if n is not None else -1
    while left:
        part = os.read(fd, min(left, 1 << 20) if left > 0 else 1 << 20)
        if not part:
            break
        parts.append(part)
        left = max(left - len(part), 0) if left > 0 else left
    return b"".join(parts)


def _die_with(parent: int) -> None:
    """In a forked child: to be killed when ``parent`` (the thread that forked it) ends,
    however it ends (Linux PR_SET_PDEATHSIG), so that no child outlives its run; ends
    now if it has ended already."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
    if os.getppid() != parent:
        os._exit(1)


_WORKER_FDS: set[int] = set()  # the parent's ends of the early processes' pipes
_F_SETPIPE_SZ = 1031  # Linux fcntl
_PIPE_SIZE = 1 << 20  # /proc/sys/fs/pipe-max-size's default


class _Worker:
    """A process forked before the solve (:func:`open_out`) that sets up the outputs'
    libraries, then waits for one result to write: a pickled ``(result, staging, scale)``
    down one pipe (its length first), answered, once the files are in ``staging``, by
    its timings or error up the other (as :func:`_run_forked`'s child answers). It
    writes the files as this process would (:func:`_write_files`), forking its own
    second process for them where two CPUs are free then. It ignores SIGINT (the
    parent's Ctrl-C ends it) and dies with the parent; :meth:`end` kills it at once."""

    def __init__(self, pid: int, send: int, report: int) -> None:
        self.pid: int | None = pid
        self.send, self.report = send, report
        _WORKER_FDS.update((send, report))

    @staticmethod
    def start() -> _Worker:
        parent = os.getpid()
        take, send = os.pipe()
        report, tell = os.pipe()
        pid = os.fork()
        if pid == 0:
            for fd in (send, report, *_WORKER_FDS):
                os.close(fd)
            _serve(parent, take, tell)
        os.close(take)
        os.close(tell)
        with contextlib.suppress(OSError):  # a result's pickle is 0.3-0.6 MB on the case studies
            fcntl.fcntl(send, _F_SETPIPE_SZ, _PIPE_SIZE)
        return _Worker(pid, send, report)

    def hand_off(self, result: Result, staging: Path, scale: float, timings: dict[str, float] | None) -> bool:
        """Gives it the result to write into ``staging`` (all but :func:`_own_jobs`);
        False if it had ended before or the result does not pickle (then nothing is
        written: write it all here)."""
        import pickle

        try:
            data = pickle.dumps((result, os.fspath(staging), scale), protocol=pickle.HIGHEST_PROTOCOL)
        except Exception:  # a result that does not pickle (a caller's own object in it)
            return False
        try:
            # In the pipe's buffer at once where it fits (see start), so this process
            # writes its own files while the other one still sets up.
            with _Clock(timings)("early: hand-off"):
                _write_all(self.send, len(data).to_bytes(8, "big") + data)
        except BrokenPipeError:
            return False
        return True

    def wait(self, timings: dict[str, float] | None) -> None:
        """Waits for it to have written its files; raises what failed there."""
        with _Clock(timings)("early: wait"):
            data = _read_all(self.report)
        assert self.pid is not None
        status = _reap(self.pid)
        self.pid = None
        _reported(data, status, "the process writing the outputs", timings)

    def end(self) -> None:
        """Kills the process if it still runs and waits for it, and for its own second
        process (which dies with it), so that nothing is left behind. Idempotent."""
        if self.pid is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, signal.SIGKILL)
            _reap(self.pid)
            self.pid = None
            # Its end of `report` is closed once it and its child are gone (bounded wait).
            import select

            deadline = time.monotonic() + 5.0
            while (left := deadline - time.monotonic()) > 0 and select.select([self.report], [], [], left)[0]:
                if not os.read(self.report, 1 << 16):
                    break
        for fd in (self.send, self.report):
            if fd in _WORKER_FDS:
                _WORKER_FDS.discard(fd)
                os.close(fd)


def _reap(pid: int) -> int:
    """Waits for the child ``pid``; its status (0 where children are reaped unasked:
    SIGCHLD ignored)."""
    try:
        return os.waitpid(pid, 0)[1]
    except ChildProcessError:
        return 0


def _serve(parent: int, take: int, tell: int) -> NoReturn:
    """The early process: set-up, then one result's files (see :class:`_Worker`)."""
    import pickle

    code = 1
    try:
        _die_with(parent)
        _RUN_PARENT.append(parent)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        figures = _set_up(take)
        head = _read_all(take, 8)
        if len(head) < 8:  # not used: the parent closed the pipe
            os._exit(0)
        data = _read_all(take, int.from_bytes(head, "big"))
        os.close(take)

        def write(done: dict[str, float]) -> None:
            result, staging, scale = pickle.loads(data)
            _write_files(result, Path(staging), scale, done, figures)

        code = _answer(tell, write)
    finally:
        os._exit(code)  # none of the parent's cleanup


_DXF_WAIT = 0.1  # s: how long the set-up waits for the result before it imports ezdxf


def _set_up(take: int) -> _Figures:
    """What writing any result's files needs first: the libraries imported; then what
    one job only needs, each only while the result is not yet in ``take`` (else that job
    makes it, beside the other process's jobs, rather than hold up the start of all of
    them): the panel figures' sheet (~25 ms), then ezdxf for the cut files (~0.13 s),
    this one only if the result has not come within ``_DXF_WAIT`` either. A solve that
    ends while ezdxf is imported holds up every job by the rest of the import; waiting a
    little first (this process has nothing else to do) leaves that to solves longer than
    the set-up by more than the wait (the trefoil's is about as long as the set-up). A
    failure here is left to the job that meets it."""
    import select

    figures = _Figures()
    with contextlib.suppress(Exception):
        from . import export, gltf, plots, ply, rhino  # noqa: F401

        if not select.select([take], [], [], 0)[0]:
            figures.sheet()
            if not select.select([take], [], [], _DXF_WAIT)[0]:
                from . import dxf  # noqa: F401
    return figures


def _take_jobs(todo: list[Job], queue: int, timings: dict[str, float] | None) -> None:
    """Runs the jobs whose numbers this process reads from ``queue`` until it is empty;
    after a failed job, empties it (the other process then stops after its job)."""
    clock = _Clock(timings)
    while len(taken := os.read(queue, 2)) == 2:
        group, job = todo[int.from_bytes(taken, "big")]
        try:
            with clock(group), quiet_text():
                job()
        except BaseException:
            while os.read(queue, 1 << 16):
                pass
            raise


def _report_job(result: Result, directory: Path, saved: dict[str, Any] | None) -> Callable[[], None]:
    """The report (report.md, report.json); ``saved``: ``result.to_dict()``, if made."""

    def report() -> None:
        from .report import write_report as write_report_files

        write_report_files(result, directory, saved)

    return report


def _figure_jobs(
    result: Result,
    directory: Path,
    scale: float,
    final_meshes: list[PanelMesh] | None,
    figures: _Figures,
) -> list[Job]:
    """Each group of figures (one job per panel figure) and the fabrication files, as
    independent jobs; each imports what it draws with. The figures' PNGs are encoded
    meanwhile, on one thread per process (``figures``)."""
    folder = directory / "figures"

    def diagram() -> None:
        from .plots import write_diagram

        write_diagram(result, folder, figures.png())

    def renders() -> None:
        from .plots import write_renders

        figures.renders = write_renders(result, folder, figures.png())

    def utilisation() -> None:
        from .plots import write_utilisation

        # On the renders' figure where this process drew them (their axes and ticks kept).
        kept, figures.renders = figures.renders, None
        write_utilisation(result, folder, final_meshes, figures.png(), kept)

    def panels(ks: list[int]) -> Callable[[], None]:
        def draw() -> None:
            from .plots import write_panel_figures

            write_panel_figures(result, folder, figures.png(), ks, figures.sheet())

        return draw

    def fabrication() -> None:
        from .fabrication import write_fabrication

        write_fabrication(result, directory / "fabrication", scale)

    n = len(result.design.panels) if result.stages else 0
    # The panel figures in as few jobs as keep two processes even (up to 8 panels a
    # job, ~1 s): each process that draws panels first draws their four legends and
    # makes their axes' ticks (~0.12 s, as much as a panel), once per job's process.
    size = -(-n // -(-n // PANELS_PER_JOB)) if n else 1  # as even as the jobs can be
    return [  # longest first (see _write_exports)
        *[("figures: panels", panels(list(range(k, min(k + size, n))))) for k in range(0, n, size)],
        ("figures: renders", renders),  # before the utilisation figure, which can draw on their figure
        ("figures: utilisation", utilisation),
        ("figures: diagram", diagram),
        ("fabrication", fabrication),
    ]


PANELS_PER_JOB = 8


def rewrite_report(directory: str | Path, scale: float = 1.0) -> Path:
    """``interlace report``: re-renders report and figures of a saved result into a
    copy of its folder and swaps the copy in, so that a failure changes nothing."""
    directory = Path(directory)
    result = Result.load(directory)  # DesignError if it is not a result
    staging = _staging(directory)
    try:
        shutil.copytree(directory, staging, dirs_exist_ok=True, symlinks=True)
        write_report(result, staging, scale)
        swap_in(staging, directory)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return directory
