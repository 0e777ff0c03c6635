"""design → stages → (shell) → result: the one way through interlace."""

from __future__ import annotations

import time
from collections.abc import Iterable
from typing import Any

from .design import Design
from .result import Result
from .stages import Progress, run_stages


def solve(
    design: Design,
    stages: Iterable[str] = ("I", "II", "III"),
    ipopt_options: dict[str, Any] | None = None,
    progress: Progress | None = None,
) -> Result:
    """Form-finds a design: Stage I (planar elastica), II (twisted), III (interlaced).

    ``ipopt_options`` go straight to IPOPT (e.g. ``{"tol": 1e-10, "max_iter": 500}``).
    ``progress`` is called with dicts ``{"stage", "iteration", "objective",
    "infeasibility"}`` during solves and ``{"stage", "event": "start"|"done"}``
    around them; returning ``False`` stops the solve.

    Raises :class:`interlace.DesignError` for a design that cannot be posed and
    :class:`interlace.SolveError` when IPOPT fails (with the last iterate).
    """
    t0 = time.perf_counter()
    stages = tuple(stages)
    _, results = run_stages(design, stages, ipopt_options, progress)
    timings = {name: r.ipopt["seconds"] for name, r in results.items()}
    timings["total"] = time.perf_counter() - t0
    return Result(design=design, stages=results, timings=timings)
