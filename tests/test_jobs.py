"""The output job runner: every job once, in one process or several, errors raised in
the caller after every worker has stopped, nothing left running."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from interlace import jobs


def _touch(path: Path) -> jobs.Job:
    def job() -> None:
        path.write_text(str(os.getpid()))

    return ("touch", job)


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_every_job_runs_once(tmp_path, workers):
    todo = [_touch(tmp_path / f"{k}.txt") for k in range(12)]
    timings: dict[str, float] = {}
    jobs.run(todo, workers, timings)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"{k}.txt" for k in range(12))
    assert set(timings) == {"touch"} and timings["touch"] >= 0
    pids = {p.read_text() for p in tmp_path.iterdir()}
    if workers == 1:
        assert pids == {str(os.getpid())}


def test_two_workers_share_the_queue(tmp_path):
    if jobs.default_workers() < 2:
        pytest.skip("one usable core or no fork here")

    def slow(path: Path) -> jobs.Job:
        def job() -> None:
            time.sleep(0.05)
            path.write_text(str(os.getpid()))

        return ("slow", job)

    jobs.run([slow(tmp_path / f"{k}.txt") for k in range(8)], 2)
    assert len({p.read_text() for p in tmp_path.iterdir()}) == 2  # both processes took jobs


class Broken(Exception):
    pass


@pytest.mark.parametrize("workers", [1, 2])
@pytest.mark.parametrize("where", [0, 5])
def test_an_error_is_raised_in_the_caller(tmp_path, workers, where):
    def fail() -> None:
        raise Broken(f"job {where} failed")

    todo = [_touch(tmp_path / f"{k}.txt") for k in range(8)]
    todo[where] = ("fail", fail)
    with pytest.raises(Broken, match=f"job {where} failed"):
        jobs.run(todo, workers)
    assert not [p for p in Path("/proc").glob("[0-9]*") if _is_child(p)]


def test_an_error_that_does_not_pickle_still_arrives():
    class Local(Exception):  # a class pickle cannot find by name
        pass

    def fail() -> None:
        raise Local("not picklable")

    todo: list[jobs.Job] = [("sleep", lambda: time.sleep(0.2)), ("fail", fail)]
    with pytest.raises(Exception, match="not picklable"):
        jobs.run(todo, 2)


def test_a_worker_that_dies_is_an_error(tmp_path):
    if jobs.default_workers() < 2:
        pytest.skip("one usable core or no fork here")
    parent = os.getpid()

    def die() -> None:
        if os.getpid() != parent:
            os._exit(7)
        time.sleep(0.5)  # the parent took it: let the worker take the next one

    todo: list[jobs.Job] = [("die", die), ("die", die)]
    with pytest.raises(RuntimeError, match="exit code 7"):
        jobs.run(todo, 2)


def test_bad_worker_counts():
    with pytest.raises(ValueError, match="workers"):
        jobs.run([("x", lambda: None)], 0)


def _is_child(p: Path) -> bool:
    try:
        fields = (p / "stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return False
    return int(fields[1]) == os.getpid()  # ppid


def test_the_environment_sets_the_default(monkeypatch, tmp_path):
    monkeypatch.setenv(jobs.ENV, "1")
    assert jobs.default_workers() == 1
    todo = [_touch(tmp_path / f"{k}.txt") for k in range(4)]
    jobs.run(todo)
    assert {p.read_text() for p in tmp_path.iterdir()} == {str(os.getpid())}
    for bad in ("0", "two", "-1"):
        monkeypatch.setenv(jobs.ENV, bad)
        with pytest.raises(ValueError, match=jobs.ENV):
            jobs.default_workers()
