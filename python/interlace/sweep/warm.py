"""Warm starts: Stage III from saved Stage II shapes.

Stages I and II depend only on the panels (and material, gravity, IPOPT options), not
on the overlaps, so every crossing order of one layout shares them. A sweep solves
them once per layout, saves them, and starts each order's Stage III from the saved
Stage II shapes.

``interlace.solve`` has no entry for an initial state, so this module rebuilds the rod
system at the saved shapes: positions as saved, θ = 0 and the reference directors set
to the saved material frames m1, so the material frames are the saved ones exactly.
Every variant of a warm-started sweep — the one that solved Stages I and II as well as
those that reused them — goes through this rebuild, so its result does not depend on
which variant happened to run first. (The pipeline would need
``run_stages(..., initial=StageResult)`` to make this module unnecessary.)
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from .. import _core
from ..design import Design
from ..errors import SolveError
from ..pipeline import _shell_stage
from ..result import Result, ShellStage, StageResult, write_atomic
from ..stages import Assembly, ClampFrame, Progress, run_stages, stage_three, vertex_weights


def rebuilt_assembly(design: Design, stage: StageResult) -> Assembly:
    """An :class:`Assembly` whose rods start at ``stage``'s shapes and material frames."""
    asm = Assembly(design)
    system = _core.RodSystem()
    for p, st in zip(design.panels, stage.panels, strict=True):
        b11, b22, beta, _ = _core.section_stiffness(
            p.material.E, p.material.nu, p.width, p.thickness, p.material.torsion
        )
        system.add_rod(
            np.ascontiguousarray(st.vertices),
            np.zeros(p.edges),
            np.ascontiguousarray(st.m1),
            np.full(p.edges, p.edge_length),
            b11,
            b22,
            beta,
            vertex_loads=vertex_weights(p) if design.gravity else None,
        )
    asm.system = system
    asm.x = system.initial_x()
    return asm


def rebuilt_clamps(design: Design, stage_one: StageResult) -> dict[tuple[int, str], ClampFrame]:
    """Stage II's clamp frames rebuilt from the saved Stage I shapes and the design's
    twists, as frames whose director is the clamp's material direction m1 itself
    (angle 0): a rebuilt system starts every edge at θ = 0 on its saved m1, so the
    clamp's twist is then the small one across its half cell, whatever whole turns the
    pipeline's angles carried."""
    probe = rebuilt_assembly(design, stage_one)
    out = {}
    for k, p in enumerate(design.panels):
        for end, c in probe.end_clamps(probe.x, k).items():
            a = c.angle + p.twist_rad[0 if end == "start" else 1]
            m1 = np.cos(a) * c.director + np.sin(a) * np.cross(c.tangent, c.director)
            out[k, end] = ClampFrame(c.tangent, m1, 0.0)
    return out


def solve_rod_stages(
    design: Design, ipopt: dict[str, Any], progress: Progress | None
) -> dict[str, StageResult]:
    """Stages I and II as ``interlace.solve`` runs them."""
    _, results = run_stages(design, ("I", "II"), ipopt, progress)
    return results


def save_rod_stages(path: Path, results: dict[str, StageResult]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, json.dumps({k: v.to_dict() for k, v in results.items()}))


def load_rod_stages(path: Path) -> dict[str, StageResult] | None:
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
    except (FileNotFoundError, json.JSONDecodeError):
        return None
    return {k: StageResult.from_dict(k, v) for k, v in d.items()}


def solve_from_rod_stages(
    design: Design,
    rods: dict[str, StageResult],
    ipopt: dict[str, Any],
    progress: Progress | None,
    shell: str | None,
    reused: bool,
) -> Result:
    """Stage III (and the shell stage) from saved Stages I and II."""
    t0 = time.perf_counter()
    results = dict(rods)
    asm = rebuilt_assembly(design, rods["II"])
    asm.clamps = rebuilt_clamps(design, rods["I"])
    lb, ub = asm.setup_stage_three()
    if progress:
        progress({"stage": "III", "event": "start"})
    try:
        results["III"] = stage_three(asm, lb, ub, ipopt, progress)
    except SolveError as e:
        e.partial = results
        raise
    if progress:
        progress({"stage": "III", "event": "done", "ipopt": results["III"].ipopt})
    timings = {name: (0.0 if reused and name != "III" else r.ipopt["seconds"]) for name, r in results.items()}
    mode = shell or design.shell.mode
    shell_result = None
    if mode != "never":
        shell_result = _shell_stage(design, results, mode, progress)
        timings["shell"] = shell_result["seconds"]
    timings["total"] = time.perf_counter() - t0
    typed = ShellStage.from_dict(shell_result) if shell_result is not None else None
    return Result(design=design, stages=results, shell=typed, timings=timings)
