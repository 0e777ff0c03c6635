"""design → stages → (shell) → result: the one way through interlace."""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import time
from collections.abc import Iterable
from typing import Any

import numpy as np

from .design import Design, validate
from .errors import DesignError, Interrupted, SolveError, short
from .interrupt import Watch
from .result import Result, ShellStage, StageResult
from .stages import Progress, run_stages

STAGE_NAMES = ("I", "II", "III")
SHELL_MODES = ("auto", "always", "never")


def check_stages(stages: Iterable[str]) -> tuple[str, ...]:
    """The stages to run, checked: known names, in order from I."""
    try:
        wanted = tuple(stages)
    except TypeError:
        raise DesignError("stages", f"{short(stages)} is not a sequence of stage names", stages) from None
    if not wanted:
        raise DesignError("stages", "no stage given: run I, I,II or I,II,III", [])
    for s in wanted:
        if s not in STAGE_NAMES:
            m = difflib.get_close_matches(str(s).upper(), STAGE_NAMES, n=1) if isinstance(s, str) else []
            hint = f" (did you mean {m[0]!r}?)" if m else ""
            raise DesignError("stages", f"{short(s)} is not a stage{hint}: the stages are I, II, III", s)
    if list(wanted) != list(STAGE_NAMES[: len(wanted)]):
        raise DesignError(
            "stages", f"{list(wanted)}: stages run in order from I (I; I,II; I,II,III)", list(wanted)
        )
    return wanted


def local_frame(design: Design) -> tuple[Design, np.ndarray]:
    """The design moved so that its supports' centroid is the origin, and that centroid.

    The solvers work in this frame: in site coordinates (1e5..1e7 m) the differences
    of positions lose ~7..9 digits and Stage III failed; here translating a design
    changes nothing but round-off."""
    points = np.array([v for p in design.panels for v in (p.start, p.end)], dtype=float)
    c = points.mean(axis=0)
    if not np.any(c):
        return design, c

    def moved(v: tuple[float, ...]) -> tuple[float, float, float]:
        a = np.asarray(v, dtype=float) - c
        return (float(a[0]), float(a[1]), float(a[2]))

    panels = tuple(dataclasses.replace(p, start=moved(p.start), end=moved(p.end)) for p in design.panels)
    overlaps = tuple(dataclasses.replace(o, handle=moved(o.handle)) for o in design.overlaps)
    return dataclasses.replace(design, panels=panels, overlaps=overlaps), c


def _to_site(stage: StageResult, c: np.ndarray) -> StageResult:
    for p in stage.panels:
        p.vertices = p.vertices + c
    for ov in stage.overlaps or []:  # the coupled points' positions (Stage III)
        for key in ("over_position", "under_position"):
            if key in ov:
                ov[key] = (np.asarray(ov[key], dtype=float) + c).tolist()
    return stage


def _shell_to_site(shell: dict[str, Any], c: np.ndarray) -> dict[str, Any]:
    if "panels" in shell:
        shell["panels"] = [
            dict(p, vertices=(np.asarray(p["vertices"], dtype=float) + c).tolist()) for p in shell["panels"]
        ]
    if "mesh" in shell:
        shell["mesh"] = dict(
            shell["mesh"], vertices=(np.asarray(shell["mesh"]["vertices"], dtype=float) + c).tolist()
        )
    return shell


def _error_to_site(e: SolveError, c: np.ndarray, design: Design, reason: str | None) -> SolveError:
    last = e.last_iterate
    if isinstance(last, StageResult):
        _to_site(last, c)
    elif isinstance(last, dict):
        _shell_to_site(last, c)
    partial = {k: _to_site(v, c) for k, v in (e.partial or {}).items()}
    if reason is not None:
        return Interrupted(e.stage, reason, last, partial)
    return SolveError(e.stage, e.status, to_site_text(e.ipopt_message, c), e.hint, last, partial, solver=e.solver)


_NUM = r"(-?\d+(?:\.(\d*))?(?:e[+-]?\d+)?)"
_POINT = re.compile(rf"([\[(]){_NUM}, {_NUM}, {_NUM}([\])])")


def to_site_text(text: str, c: np.ndarray) -> str:
    """A stage's message with the points it names ("[x, y, z]" or "(x, y, z)", all
    positions) moved from the local frame back to the design's coordinates, each
    number with as many decimals as it had."""
    if not np.any(c):
        return text

    def moved(m: re.Match[str]) -> str:
        out = []
        for i in range(3):
            token, decimals = m.group(2 + 2 * i), m.group(3 + 2 * i)
            v = float(token) + float(c[i])
            if "e" in token.lower():
                out.append(f"{v:.4g}")
            elif decimals is not None and m.group(1) == "(":
                out.append(f"{v:.{len(decimals)}f}")
            else:
                out.append(repr(float(f"{v:.10g}")))
        return f"{m.group(1)}{', '.join(out)}{m.group(8)}"

    return _POINT.sub(moved, text)


def solve(
    design: Design,
    stages: Iterable[str] = STAGE_NAMES,
    ipopt_options: dict[str, Any] | None = None,
    progress: Progress | None = None,
    shell: str | None = None,
    time_limit: float | None = None,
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

    ``time_limit`` (seconds of wall clock) stops the solve like Ctrl-C does: both raise
    :class:`interlace.errors.Interrupted` (a :class:`SolveError`) with the last iterate.

    The stages run in a frame centred on the supports (see :func:`local_frame`); the
    result is in the design's own coordinates.

    Raises :class:`interlace.DesignError` for a design that cannot be posed and
    :class:`interlace.SolveError` when a stage fails (with the last iterate).
    """
    t0 = time.perf_counter()
    if not isinstance(design, Design):
        raise DesignError("design", f"{short(design)} is not an interlace.Design (see interlace.load)")
    validate(design)
    stages = check_stages(stages)
    mode = shell or design.shell.mode
    if mode not in SHELL_MODES:
        raise DesignError("shell", f"{short(mode)} is not one of auto, always, never", mode)
    if ipopt_options is not None and not isinstance(ipopt_options, dict):
        raise DesignError("ipopt_options", f"{short(ipopt_options)} is not a dict of IPOPT options")
    for key, value in (ipopt_options or {}).items():
        # IPOPT takes nan and inf for a tolerance and runs on as if it were not given.
        if isinstance(value, float) and not math.isfinite(value):
            raise DesignError(f"ipopt_options.{key}", f"{value} is not a finite number", value)
    if time_limit is not None and not (isinstance(time_limit, int | float) and time_limit > 0):
        raise DesignError("time_limit", f"{short(time_limit)} is not allowed: must be > 0 seconds", time_limit)
    local, c = local_frame(design)
    with Watch(time_limit) as watch:
        watched = watch.wrap(progress)
        try:
            _, results = run_stages(local, stages, ipopt_options, watched)
            if watch.stop_reason() is not None:
                last = list(results)[-1]
                raise SolveError(last, -11, "stopped", "", results[last], results)
            # Stage III's time includes its pilot model's (stages.stage_three)
            timings = {name: r.ipopt["seconds"] + r.ipopt.get("pilot", {}).get("seconds", 0.0) for name, r in results.items()}
            shell_result = None
            if "III" in results and mode != "never":
                shell_result = _shell_stage(local, results, mode, watched)
                timings["shell"] = shell_result["seconds"]
        except SolveError as e:
            raise _error_to_site(e, c, design, watch.stop_reason()) from None
        except DesignError as e:  # raised by a stage (e.g. a handle far from its panel)
            if not np.any(c):
                raise
            lines = [(path, to_site_text(msg, c)) for path, msg in e.errors]
            raise DesignError(e.path, lines[0][1], e.value, errors=lines) from None
    for r in results.values():
        _to_site(r, c)
    if shell_result is not None:
        _shell_to_site(shell_result, c)
    timings["total"] = time.perf_counter() - t0
    return Result(
        design=design,
        stages=results,
        shell=None if shell_result is None else ShellStage.from_dict(shell_result),
        timings=timings,
    )


def _shell_stage(design: Design, results: Any, mode: str, progress: Progress | None) -> dict[str, Any]:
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
