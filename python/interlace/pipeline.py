"""design → stages → (shell) → result: the one way through interlace."""

from __future__ import annotations

import time
from collections.abc import Iterable
from typing import Any

from .design import Design
from .errors import DesignError, SolveError
from .result import Result
from .stages import Progress, run_stages


def solve(
    design: Design,
    stages: Iterable[str] = ("I", "II", "III"),
    ipopt_options: dict[str, Any] | None = None,
    progress: Progress | None = None,
    shell: str | None = None,
) -> Result:
    """Form-finds a design: Stage I (planar elastica), II (twisted), III (interlaced).

    ``ipopt_options`` go straight to IPOPT (e.g. ``{"tol": 1e-10, "max_iter": 500}``).
    ``progress`` is called with dicts ``{"stage", "iteration", "objective",
    "infeasibility"}`` during solves, ``{"stage": "shell", "step", "intersections"}``
    during the shell stage, and ``{"stage", "event": "start"|"done"}`` around each;
    returning ``False`` stops.

    ``shell`` overrides the design's ``shell.mode``: after Stage III the rods are meshed
    and checked for crossings; ``"auto"`` relaxes the shells only where panels cross,
    ``"always"`` relaxes them anyway, ``"never"`` skips the check.

    Raises :class:`interlace.DesignError` for a design that cannot be posed and
    :class:`interlace.SolveError` when IPOPT fails (with the last iterate).
    """
    t0 = time.perf_counter()
    stages = tuple(stages)
    mode = shell or design.shell.mode
    if mode not in ("auto", "always", "never"):
        raise DesignError("shell", f"{mode!r} is not one of auto, always, never", mode)
    _, results = run_stages(design, stages, ipopt_options, progress)
    timings = {name: r.ipopt["seconds"] for name, r in results.items()}
    shell_result = None
    if "III" in results and mode != "never":
        shell_result = _shell_stage(design, results, mode, progress)
        timings["shell"] = shell_result["seconds"]
    timings["total"] = time.perf_counter() - t0
    return Result(design=design, stages=results, shell=shell_result, timings=timings)


def _shell_stage(design: Design, results, mode: str, progress: Progress | None) -> dict[str, Any]:
    from .shell import ShellNotConvergedError, run_shell_stage

    if progress:
        progress({"stage": "shell", "event": "start"})
    try:
        out = run_shell_stage(design, results["III"], mode, progress)
    except ShellNotConvergedError as e:
        sites = "; ".join(
            f"{design.panels[s['panels'][0]].name}/{design.panels[s['panels'][1]].name} at "
            f"({s['point'][0]:.2f}, {s['point'][1]:.2f}, {s['point'][2]:.2f})"
            for s in e.sites[:3]
        )
        partial = {
            "intersections": e.remaining,
            "steps": e.result.steps,
            "panels": [
                {"name": p.name, "vertices": c.tolist()}
                for p, c in zip(design.panels, e.result.centrelines, strict=True)
            ],
            "mesh": {
                "vertices": e.result.vertices.tolist(),
                "triangles": e.result.triangles.tolist(),
                "triangle_panels": e.result.triangle_panels.tolist(),
            },
        }
        if e.hint:
            message, hint = str(e), e.hint
        elif e.remaining:
            message = f"{e.remaining} crossing triangle pairs remain after {e.result.steps} steps ({sites})"
            hint = (
                "Raise shell.max_steps in the design, or give the overlaps at those places a larger offset."
            )
        else:
            message = str(e)
            hint = (
                "The partial geometry is intersection-free but not in equilibrium. Check that no "
                "panel can move without bending (supports, overlaps), or give the overlaps larger "
                "offsets so that the panels need less contact to stay apart."
            )
        raise SolveError("shell", -1, message, hint, partial, results) from None
    if progress:
        progress(
            {
                "stage": "shell",
                "event": "done",
                "ran": out["ran"],
                "initial_intersections": out["initial_intersections"],
                "intersections": out["intersections"],
                "steps": out.get("steps", 0),
                "residual": out.get("residual"),
                "static_iterations": out.get("static", {}).get("iterations"),
            }
        )
    return out
