"""Runs a sweep on Dask: a LocalCluster sized to the machine, or an existing scheduler.

Each variant is one task (``worker.run_variant``) on a worker process with one thread
(IPOPT's MUMPS is not thread-safe) and a memory limit, so a variant that runs away is
ended by its worker's nanny and recorded as failed. The client keeps at most as many
tasks in flight as there are worker threads, so "running" is what runs, and rewrites
the table as variants finish.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections import deque
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from ..errors import DesignError
from . import store
from .spec import Spec, Variant
from .worker import run_variant

if TYPE_CHECKING:
    import pandas as pd
    from distributed import Client

TABLE_EVERY = 2.0  # s between table rewrites while variants finish
LOG_EVERY = 10.0  # s between progress lines in the log


def _fmt_eta(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "–"
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


class Progress:
    """done / failed / running and an ETA: one line rewritten on a terminal, lines in
    ``DIR/sweep.log``."""

    def __init__(self, total: int, reused: int, log: Path, stream: IO[str] | None):
        self.total, self.reused = total, reused
        self.done = self.failed = self.running = 0
        self.stream = stream
        self.tty = bool(stream is not None and hasattr(stream, "isatty") and stream.isatty())
        self.log = log.open("a", encoding="utf-8")
        self.t0 = time.monotonic()
        self._last_log = 0.0
        self._last_tty = 0.0

    def line(self) -> str:
        left = self.total - self.reused - self.done - self.failed
        finished = self.done + self.failed
        rate = finished / max(time.monotonic() - self.t0, 1e-9)
        eta = left / rate if finished else math.inf
        return (
            f"{self.reused + self.done + self.failed}/{self.total} finished "
            f"(done {self.done}, failed {self.failed}, reused {self.reused}), running {self.running}, "
            f"ETA {_fmt_eta(eta)}"
        )

    def write(self, text: str) -> None:
        self.log.write(f"{time.strftime('%Y-%m-%dT%H:%M:%S')} {text}\n")
        self.log.flush()

    def event(self, text: str, notable: bool = True) -> None:
        """A line for the log; on a terminal only the notable ones (a start, a failure,
        the end) scroll up above the status line."""
        self.write(text)
        if self.stream is not None and (not self.tty or notable):
            self.stream.write(("\r\x1b[2K" if self.tty else "") + text + "\n")
            self.stream.flush()
        self.tick(force=True)

    def tick(self, force: bool = False) -> None:
        now = time.monotonic()
        if now - self._last_log > LOG_EVERY:
            self.write("progress " + self.line())
            self._last_log = now
        if self.tty and self.stream is not None and (force or now - self._last_tty > 0.5):
            self.stream.write("\r\x1b[2K" + self.line())
            self.stream.flush()
            self._last_tty = now

    def close(self) -> None:
        self.write("progress " + self.line())
        if self.tty and self.stream is not None:
            self.stream.write("\r\x1b[2K" + self.line() + "\n")
        self.log.close()


def _client(scheduler: str | None, workers: int | None, memory_limit: str | None) -> tuple[Client, Any]:
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout="30s"), None
        except (OSError, TimeoutError) as e:
            raise DesignError("--scheduler", f"cannot reach {scheduler!r}: {e}", scheduler) from None
    # A task whose worker dies (e.g. at its memory limit) is a failed variant, not retried.
    dask.config.set({"distributed.scheduler.allowed-failures": 0})
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(
        n_workers=n,
        threads_per_worker=1,
        processes=True,
        memory_limit=memory_limit or "auto",
        dashboard_address=None,
        host="127.0.0.1",
        # Import the solver when a worker starts, not in its first variant.
        preload=["interlace.sweep.worker"],
    )
    return Client(cluster), cluster


def _task(spec: Spec, v: Variant, out: Path, warm: bool, timeout: float) -> dict[str, Any]:
    return {
        "index": v.index,
        "key": v.key,
        "columns": v.columns,
        "design": v.design,
        "settings": spec.settings,
        "rod_key": v.rod_key,
        "warm_start": warm,
        "timeout": timeout,
        "out": str(out),
    }


def input_columns(spec: Spec) -> list[str]:
    cols: list[str] = []
    for a in spec.axes:
        cols += a.columns
    return cols


def _check_arguments(workers: Any, memory_limit: Any, timeout: Any) -> None:
    """The LocalCluster's and the variants' limits, before anything starts: a negative
    worker count started no cluster and waited for ever, a memory limit that is no size
    was an internal error, a timeout of -1 or nan was taken."""
    if workers is not None and not (isinstance(workers, int) and not isinstance(workers, bool) and workers >= 1):
        raise DesignError("workers", f"{workers!r} is not allowed: a LocalCluster needs at least 1 worker", workers)
    if memory_limit is not None and memory_limit != "auto":
        from dask.utils import parse_bytes

        try:
            size = parse_bytes(memory_limit)
        except (ValueError, TypeError):
            size = 0
        if not size > 0:
            raise DesignError(
                "memory_limit", f"{memory_limit!r} is not a memory size (e.g. 2GB, 500MiB or auto)", memory_limit
            )
    if timeout is not None and not (
        isinstance(timeout, int | float) and not isinstance(timeout, bool) and math.isfinite(timeout) and timeout > 0
    ):
        raise DesignError("timeout", f"{timeout!r} is not allowed: seconds per variant, a finite number > 0", timeout)


def run(
    spec: Spec,
    out: str | Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    memory_limit: str | None = None,
    timeout: float | None = None,
    warm_start: bool | None = None,
    retry_failed: bool = False,
    stream: IO[str] | None = sys.stderr,
) -> pd.DataFrame:
    """Runs (or resumes) a sweep into ``out`` and returns its table."""
    from distributed import wait

    _check_arguments(workers, memory_limit, timeout)
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    (out / "variants").mkdir(exist_ok=True)
    store.clean_staging(out)
    store.write_spec(out, spec.raw)
    warm = spec.warm_start if warm_start is None else warm_start
    limit = spec.timeout if timeout is None else float(timeout)
    cols = input_columns(spec)

    rows: dict[int, dict[str, Any]] = {}
    todo: list[Variant] = []
    for v in spec.variants:
        old = store.read_summary(out, v.key)
        if old is not None and retry_failed and old.get("status") != "ok":
            store.remove_variant(out, v.key)
            old = None
        if old is not None:
            rows[v.index] = dict(old, variant=v.index)
        elif v.design is None:  # an invalid point: a failed variant without a solve
            row = {"variant": v.index, "key": v.key, **v.columns, "status": "failed", "error": v.error}
            store.write_variant(out, v.key, row, None, None)
            rows[v.index] = row
        else:
            todo.append(v)
    prog = Progress(len(spec.variants), len(rows), out / "sweep.log", stream)
    where = scheduler or f"a LocalCluster of {workers or os.cpu_count()} workers"
    prog.event(
        f"sweep {spec.name!r}: {len(spec.variants)} variants, {len(rows)} stored, {len(todo)} to run on {where}"
    )

    def flush_table() -> pd.DataFrame:
        df = store.table(list(rows.values()), cols)
        store.write_table(out, df)
        return df

    df = flush_table()
    if not todo:
        prog.close()
        return df

    # Warm starts: the first variant of each layout solves Stages I and II; the others
    # of that layout wait for it (while there is other work), then start from its
    # Stage II shapes.
    ready: deque[Variant] = deque()
    waiting: dict[str, list[Variant]] = {}
    if warm:
        anchors, followers = [], []
        for v in todo:
            if (out / "warm" / f"{v.rod_key}.json").exists():
                followers.append(v)
            elif v.rod_key in waiting:
                waiting[v.rod_key].append(v)
            else:
                waiting[v.rod_key] = []
                anchors.append(v)
        ready.extend(anchors + followers)
    else:
        ready.extend(todo)

    t_cluster = time.perf_counter()
    try:
        client, cluster = _client(scheduler, workers, memory_limit)
    except BaseException:
        prog.close()
        raise
    try:
        slots = max(1, sum(client.nthreads().values()))
        t_run = time.perf_counter()
        t_cluster = t_run - t_cluster
        flight: dict[Any, Variant] = {}
        last_table = time.monotonic()
        dirty = False
        while ready or flight or any(waiting.values()):
            while len(flight) < slots and (ready or any(waiting.values())):
                if not ready:
                    # Nothing else to run: rather than leave a worker idle, a waiting
                    # variant solves Stages I and II itself (to the same bits).
                    ready.append(next(vs for vs in waiting.values() if vs).pop(0))
                v = ready.popleft()
                fut = client.submit(
                    run_variant,
                    _task(spec, v, out, warm, limit),
                    key=f"variant-{v.key}",
                    pure=False,
                    retries=0,
                )
                flight[fut] = v
            prog.running = len(flight)
            prog.tick()
            try:
                finished, _ = wait(list(flight), timeout=0.5, return_when="FIRST_COMPLETED")
            except TimeoutError:  # nothing finished in the last half second
                finished = set()
            for fut in finished:
                v = flight.pop(fut)
                try:
                    row = fut.result()
                except Exception as e:  # noqa: BLE001 — the worker died (memory limit, kill): a failed variant
                    row = {
                        "variant": v.index,
                        "key": v.key,
                        **v.columns,
                        "status": "failed",
                        "error": f"worker lost: {type(e).__name__}: {e}",
                    }
                    if not store.write_variant(out, v.key, row, None, v.design):
                        row = store.read_summary(out, v.key) or row
                rows[v.index] = row
                if row.get("status") == "ok":
                    prog.done += 1
                else:
                    prog.failed += 1
                prog.running = len(flight)
                detail = str(row.get("status"))
                if row.get("seconds") is not None:
                    detail += f" in {row['seconds']:.2f} s"
                if row.get("status") != "ok":
                    detail += f": {row.get('error')}"
                prog.event(f"variant {v.index} [{v.key}] {detail}", notable=row.get("status") != "ok")
                if warm and v.rod_key in waiting:
                    ready.extend(waiting.pop(v.rod_key))
                dirty = True
            if dirty and time.monotonic() - last_table > TABLE_EVERY:
                df = flush_table()
                last_table, dirty = time.monotonic(), False
        df = flush_table()
        t_run = time.perf_counter() - t_run
        prog.event(
            f"ran {len(todo)} variants in {t_run:.1f} s on {slots} worker threads "
            f"({60 * len(todo) / max(t_run, 1e-9):.1f} variants/min; cluster start {t_cluster:.1f} s)"
        )
        df.attrs["sweep"] = {
            "variants_run": len(todo),
            "run_seconds": t_run,
            "cluster_seconds": t_cluster,
            "worker_threads": slots,
        }
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
        prog.close()
    return df
