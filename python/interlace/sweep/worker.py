"""One variant, as one Dask task: solve, summarise, store.

The task writes the variant's folder itself (the store is a shared directory), so a
finished variant survives whatever happens to the client afterwards. A solve error,
a design error or a timeout is a result too: it is stored with its message.
"""

from __future__ import annotations

import math
import os
import socket
import threading
import time
import traceback
from pathlib import Path
from typing import Any, cast

from ..design import from_dict as design_from_dict
from ..errors import InterlaceError
from ..result import Result
from ..stages import Progress
from . import store

# IPOPT's MUMPS is not thread-safe: never two solves at once in one process, even on a
# worker started with several threads.
_SOLVE_LOCK = threading.Lock()


class _Deadline:
    """The stages' progress callback: returning False stops IPOPT or the shell stage."""

    def __init__(self, seconds: float):
        self.end = time.monotonic() + seconds
        self.hit = False

    def __call__(self, ev: dict[str, Any]) -> bool:
        if time.monotonic() > self.end:
            self.hit = True
            return False
        return True


def summarise(result: Result) -> dict[str, Any]:
    """The table's output columns of a solved variant."""
    from ..report import build_report

    rep = build_report(result)
    row: dict[str, Any] = {}
    for s in ("I", "II", "III"):
        row[f"energy_{s}"] = result.stages[s].energy["total"] if s in result.stages else math.nan
    finals = result.final_vertices()
    ground = min(min(p.start[2], p.end[2]) for p in result.design.panels)
    row["apex"] = max(float(v[:, 2].max()) for v in finals) - ground
    row["max_bending_utilisation"] = max(p["utilisation"]["bending"] for p in rep["panels"])
    row["max_torsion_utilisation"] = max(p["utilisation"]["torsion"] for p in rep["panels"])
    shell = result.shell
    if shell is not None:
        row["min_clearance"] = float(shell["min_clearance"])
        row["shell_ran"] = bool(shell["ran"])
        row["intersections"] = int(shell["intersections"])
        row["order_ok"] = all(o["order_ok"] for o in shell["overlaps"])
    else:
        ovs = result.stages["III"].overlaps if "III" in result.stages else []
        row["min_clearance"] = min((float(o["clearance"]) for o in ovs), default=math.nan)
        row["shell_ran"] = False
        row["intersections"] = -1  # not checked (shell mode never)
        row["order_ok"] = all(bool(o.get("order_ok", True)) for o in ovs)
    return row


def run_variant(task: dict[str, Any]) -> dict[str, Any]:
    """Solves one variant and stores it; returns its summary row (never raises for a
    failed solve)."""
    from . import warm

    out = Path(task["out"])
    t0 = time.perf_counter()
    row: dict[str, Any] = {
        "variant": task["index"],
        "key": task["key"],
        **task["columns"],
        "worker": f"{socket.gethostname()}:{os.getpid()}",
        "warm_start": False,
    }
    result: Result | None = None
    # The stages stop when their progress callback returns False (their Progress type
    # says None; the pipeline's docstring and code honour False).
    deadline = cast("Progress", _Deadline(float(task["timeout"])))
    settings = task["settings"]
    with _SOLVE_LOCK:
        try:
            design = design_from_dict(task["design"])
            ipopt = dict(settings.get("ipopt", {}))
            if task.get("warm_start"):
                path = out / "warm" / f"{task['rod_key']}.json"
                rods = warm.load_rod_stages(path)
                reused = rods is not None
                if rods is None:
                    rods = warm.solve_rod_stages(design, ipopt, deadline)
                    warm.save_rod_stages(path, rods)
                row["warm_start"] = reused
                result = warm.solve_from_rod_stages(
                    design, rods, ipopt, deadline, settings.get("shell"), reused
                )
            else:
                from ..pipeline import solve

                result = solve(design, ipopt_options=ipopt, progress=deadline, shell=settings.get("shell"))
            row.update(summarise(result))
            row.update(status="ok", error=None, stage=None)
        except Exception as e:  # noqa: BLE001 — every failure is a row of the table
            if cast(_Deadline, deadline).hit:
                row.update(
                    status="timeout",
                    error=f"exceeded --timeout {task['timeout']} s",
                    stage=getattr(e, "stage", None),
                )
            elif isinstance(e, InterlaceError):
                row.update(status="failed", error=f"{type(e).__name__}: {e}", stage=getattr(e, "stage", None))
            else:
                tb = traceback.format_exception_only(type(e), e)[-1].strip()
                row.update(status="failed", error=f"internal error: {tb}", stage=None)
    row["seconds"] = time.perf_counter() - t0
    store.write_variant(out, task["key"], row, result, task["design"])
    return row


def dask_setup(worker: Any) -> None:
    """Dask's preload hook (``dask worker … --preload interlace.sweep.worker``): loads
    what the stages load lazily (libipopt, the report and shell modules) when the worker
    starts, so that its first variant's time is the variant's."""
    from .. import nlp, report, shell  # noqa: F401

    nlp.library()
