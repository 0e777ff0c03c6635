"""The process that writes the outputs, started before the solve (``output.open_out``):
the same files as one process writes, its errors raised here, and never left behind —
not when the solve fails or is interrupted, nor when nothing is written, nor when its
parent is killed."""

from __future__ import annotations

import gc
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest
from conftest import big_design
from export_case import rods, shelled

from interlace import output, plots
from interlace.output import OutFolder, open_out, prepare_out, write_outputs

ROOT = Path(__file__).resolve().parent.parent


class Broken(Exception):
    pass


def _forking_early(monkeypatch, inner: bool) -> None:
    """``_forking`` says yes once (open_out's early process), then ``inner`` (whether
    that process forks its own second one: it inherits this counter)."""
    calls = [0]

    def forking() -> bool:
        calls[0] += 1
        return calls[0] == 1 or inner

    monkeypatch.setattr(output, "_forking", forking)


def _dead(pid: int) -> bool:
    """Gone, or a zombie of a parent that is gone (then init's to reap)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return True
    return state in ("Z", "X")


def _reaped(pid: int) -> bool:
    """Gone for good: waited for by its parent, so not even a zombie (a zombie still
    answers signal 0)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def _until(test, seconds: float = 20.0) -> bool:
    end = time.monotonic() + seconds
    while not test():
        if time.monotonic() > end:
            return False
        time.sleep(0.02)
    return True


def _children(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    found.append(int(entry.name))
            except (OSError, ValueError, IndexError):
                pass
    return found


def _files(folder: Path) -> list[Path]:
    return sorted(p.relative_to(folder) for p in folder.rglob("*") if p.is_file())


@pytest.mark.parametrize("inner", [False, True], ids=["alone", "with its own second process"])
def test_the_early_process_writes_the_files_one_process_writes(tmp_path, monkeypatch, inner):
    # Every file but the .3dm and .dxf (which hold their time of writing) byte for byte.
    result = shelled()
    monkeypatch.setattr(output, "_forking", lambda: False)
    one = write_outputs(result, tmp_path / "one")
    _forking_early(monkeypatch, inner)
    timings: dict[str, float] = {}
    with open_out(tmp_path / "early") as out:
        assert out.early and isinstance(out, os.PathLike)
        pid = out._worker.pid
        early = write_outputs(result, out, timings=timings)
    assert early == tmp_path / "early" and _reaped(pid)
    assert {"early: hand-off", "early: wait", "figures: panels", "swap"} <= set(timings)
    assert ("figures: wait" in timings) == inner  # the early process's own second process
    files = _files(one)
    assert files == _files(early)
    assert len([f for f in files if f.suffix == ".png"]) == 4 + 2 + len(result.design.panels)
    for f in files:
        if f.suffix not in (".3dm", ".dxf"):
            assert (one / f).read_bytes() == (early / f).read_bytes(), f
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging folder left


def test_without_the_fork_everything_is_written_here(tmp_path, monkeypatch):
    monkeypatch.setenv("INTERLACE_OUTPUT_FORK", "0")
    out = open_out(tmp_path / "o")
    assert not out.early and out.take_worker() is None
    timings: dict[str, float] = {}
    write_outputs(rods(), out, timings=timings)
    assert (tmp_path / "o" / "result.json").is_file() and "early: wait" not in timings
    assert isinstance(prepare_out(tmp_path / "p"), Path)  # the old call, as before


def test_no_early_process_beside_another_thread(tmp_path, monkeypatch):
    monkeypatch.setenv("INTERLACE_OUTPUT_FORK", "1")
    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        assert not open_out(tmp_path / "o").early
    finally:
        stop.set()
        other.join()


@pytest.mark.parametrize("how", ["close", "with block left by an error", "dropped", "write_failure"])
def test_an_unused_early_process_ends_at_once_and_is_waited_for(tmp_path, monkeypatch, how):
    from interlace.errors import SolveError

    monkeypatch.setattr(output, "_forking", lambda: True)
    out = open_out(tmp_path / "o")
    pid = out._worker.pid
    assert not _reaped(pid)
    t = time.monotonic()
    if how == "close":
        out.close()
        out.close()  # twice: nothing more
    elif how == "with block left by an error":
        with pytest.raises(Broken), out:
            raise Broken("the solve failed")
    elif how == "dropped":
        del out
        gc.collect()
    else:
        error = SolveError("I", 2, "failed", "no hint", last_iterate={"x": 1})
        assert output.write_failure(error, out) == tmp_path / "o" / "last_iterate_stage_I.json"
    assert _reaped(pid)  # killed and waited for: no zombie
    assert time.monotonic() - t < 5.0
    assert not (tmp_path / "o" / "result.json").exists()


def test_an_error_in_the_early_process_is_raised_here(tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise Broken("the diagram failed")

    monkeypatch.setattr(plots, "write_diagram", broken)  # before the fork: the child has it too
    monkeypatch.setattr(output, "_forking", lambda: False)
    with pytest.raises(Broken):
        write_outputs(rods(), tmp_path / "one")
    _forking_early(monkeypatch, inner=False)
    out = open_out(tmp_path / "early")
    pid = out._worker.pid
    with pytest.raises(Broken, match="the diagram failed") as caught:
        write_outputs(rods(), out)
    assert any("the process writing the outputs" in n and "Broken" in n for n in caught.value.__notes__)
    assert _reaped(pid)
    assert not (tmp_path / "early").exists() and not list(tmp_path.glob(".early*"))


def test_an_early_process_gone_before_the_result_leaves_the_files_to_this_one(tmp_path, monkeypatch):
    monkeypatch.setattr(output, "_forking", lambda: True)
    out = open_out(tmp_path / "o")
    pid = out._worker.pid
    os.kill(pid, signal.SIGKILL)
    assert _until(lambda: _dead(pid))
    timings: dict[str, float] = {}
    write_outputs(rods(), out, timings=timings)
    assert (tmp_path / "o" / "figures" / "panel_A.png").is_file() and "early: wait" not in timings
    assert _reaped(pid)


def _script(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "script.py"
    path.write_text(textwrap.dedent(body))
    return path


def test_the_early_process_dies_with_its_parent(tmp_path):
    # Killed outright (SIGKILL: none of its own cleanup), the parent takes the child along.
    script = _script(tmp_path, f"""
        import os, sys, time
        os.environ["INTERLACE_OUTPUT_FORK"] = "1"
        from interlace.output import open_out
        out = open_out({str(tmp_path / "o")!r})
        print(out._worker.pid, flush=True)
        time.sleep(60)
    """)
    p = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    try:
        pid = int(p.stdout.readline())
        assert not _dead(pid)
    finally:
        p.kill()
        p.wait()
    assert _until(lambda: _dead(pid))


def test_ctrl_c_while_the_files_are_written_ends_both_writing_processes(tmp_path):
    # Each figure job waits; once the early process and its own second process both
    # wait in one, the parent gets SIGINT: KeyboardInterrupt, and both are gone.
    pids = tmp_path / "pids"
    pids.mkdir()
    script = _script(tmp_path, f"""
        import os, sys, time
        from pathlib import Path
        os.environ["INTERLACE_OUTPUT_FORK"] = "1"
        sys.path.insert(0, {str(ROOT / "tests")!r})
        from export_case import rods
        from interlace import plots
        from interlace.output import open_out, write_outputs

        def waits(*args, **kwargs):
            (Path({str(pids)!r}) / str(os.getpid())).touch()
            time.sleep(60)

        plots.write_renders = plots.write_utilisation = plots.write_diagram = waits
        result = rods()
        out = open_out({str(tmp_path / "o")!r})
        try:
            write_outputs(result, out)
        except KeyboardInterrupt:
            print("interrupted", flush=True)
    """)
    p = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    try:
        assert _until(lambda: len(list(pids.iterdir())) == 2, 60), "two processes never wrote"
        writers = [int(f.name) for f in pids.iterdir()]
        assert p.pid not in writers
        p.send_signal(signal.SIGINT)
        assert p.stdout.read().strip() == "interrupted"
        assert p.wait(20) == 0
    finally:
        p.kill()
        p.wait()
    assert _until(lambda: all(_dead(w) for w in writers))
    assert not (tmp_path / "o").exists() and not list(tmp_path.glob(".o*"))


@pytest.mark.parametrize("group", [False, True], ids=["to the run", "to its process group (a terminal's Ctrl-C)"])
def test_ctrl_c_during_the_solve_leaves_no_early_process(tmp_path, group):
    out = tmp_path / "o"
    env = {**os.environ, "INTERLACE_OUTPUT_FORK": "1"}
    cmd = [sys.executable, "-m", "interlace", "run", str(big_design(tmp_path)), "--stages", "I,II", "--out", str(out)]
    p = subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE, text=True, start_new_session=group)
    try:
        assert _until(lambda: len(_children(p.pid)) == 1, 60), "no early process"
        (worker,) = _children(p.pid)
        time.sleep(1.0)  # well into Stage I
        if group:
            os.killpg(p.pid, signal.SIGINT)
        else:
            p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        p.kill()
        p.wait()
    assert p.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert (out / "last_iterate_stage_I.json").is_file()
    assert _dead(worker)


def test_a_failed_solve_leaves_no_early_process(tmp_path):
    # A design that fails in the solve (exit 3): Stage I cannot meet its iteration limit.
    out = tmp_path / "o"
    env = {**os.environ, "INTERLACE_OUTPUT_FORK": "1"}
    cmd = [sys.executable, "-m", "interlace", "run", str(big_design(tmp_path)), "--stages", "I", "--out", str(out),
           "--ipopt", "max_iter=1"]
    p = subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE, text=True)
    try:
        assert _until(lambda: len(_children(p.pid)) == 1 or p.poll() is not None, 60)
        workers = _children(p.pid)
        _, err = p.communicate(timeout=120)
    finally:
        p.kill()
        p.wait()
    assert p.returncode == 3, err
    assert workers and all(_dead(w) for w in workers)


def test_out_folder_is_a_path_where_one_is_taken(tmp_path):
    out = OutFolder(tmp_path / "x")
    assert Path(out) == tmp_path / "x" and os.fspath(out) == str(tmp_path / "x") and not out.early
    out.close()


def test_the_run_parent_is_told_apart_running_or_waiting():
    # The early process leaves its parent out of the machine's running threads only
    # while that parent runs (its two files), not while it sleeps waiting.
    sleeper = subprocess.Popen(["sleep", "30"])
    try:
        assert _until(lambda: Path(f"/proc/{sleeper.pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "S")
        assert not output._running(sleeper.pid)
    finally:
        sleeper.kill()
        sleeper.wait()
    assert output._running(os.getpid())  # reading its own state, it runs
    assert not output._running(sleeper.pid)  # gone


def test_a_result_that_does_not_pickle_is_written_here(tmp_path, monkeypatch):
    import copy

    result = copy.copy(rods())
    result.lock = threading.Lock()  # a caller's own object on it, which does not pickle
    monkeypatch.setattr(output, "_forking", lambda: True)
    out = open_out(tmp_path / "o")
    pid = out._worker.pid
    timings: dict[str, float] = {}
    write_outputs(result, out, timings=timings)
    assert (tmp_path / "o" / "figures" / "panel_A.png").is_file() and "early: wait" not in timings
    assert _reaped(pid)
