"""Near variants of the case studies (benchmarks/variants.py, docs/shell-solver.md "Near
variants"): off their shipped edges and offsets they still end intersection-free by the
exhaustive check, at rest, faces apart and every overlap order kept; and the damped
settle between the resolution phase and the static solve does what it is there for."""

from __future__ import annotations

import sys
from functools import cache
from pathlib import Path

import numpy as np
import pytest

import interlace
from interlace import _core
from interlace import shell as S
from interlace.design import Design
from interlace.pipeline import local_frame
from interlace.result import StageResult
from interlace.stages import run_stages

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
from variants import variant  # noqa: E402

# The variants that pass: all 24 (docs/shell-solver.md, "Near variants"); the gridshell at
# 0.8x offsets since the Newton static solve (IPOPT stopped at its iteration limit from
# 1.07e6 N). twisted-truss offsets x1.6 failed before the settle (static solve at
# its iteration limit from 2.4e6 N); trefoil at 30 edges (42 crossing pairs held at the
# couplings) and the gridshell at 25, 75, 100 edges (edges crossing in an X in the static
# solve) failed before the interpolated couplings and the edge-edge contact rows.
FAST = [
    ("trefoil", "edges", 0.75),
    ("trefoil", "offsets", 0.8),
    ("twisted-truss", "edges", 0.5),
    ("twisted-truss", "offsets", 0.8),
    ("twisted-truss", "offsets", 1.6),
]
SLOW = [
    ("trefoil", "edges", 0.5),
    ("trefoil", "edges", 1.5),
    ("trefoil", "edges", 2.0),
    ("trefoil", "offsets", 1.6),
    ("pentafoil", "edges", 0.5),
    ("pentafoil", "edges", 0.75),
    ("pentafoil", "edges", 1.5),
    ("pentafoil", "edges", 2.0),
    ("pentafoil", "offsets", 0.8),
    ("pentafoil", "offsets", 1.6),
    ("gridshell", "edges", 0.5),
    ("gridshell", "edges", 0.75),
    ("gridshell", "edges", 1.5),
    ("gridshell", "edges", 2.0),
    ("gridshell", "offsets", 0.8),
    ("gridshell", "offsets", 1.6),
    ("twisted-truss", "edges", 0.75),
    ("twisted-truss", "edges", 1.5),
    ("twisted-truss", "edges", 2.0),
]
PARAMS = [pytest.param(*v, id=f"{v[0]}-{v[1]}-x{v[2]:g}") for v in FAST] + [
    pytest.param(*v, id=f"{v[0]}-{v[1]}-x{v[2]:g}", marks=pytest.mark.slow) for v in SLOW
]


@pytest.mark.parametrize(("name", "kind", "factor"), PARAMS)
def test_near_variant_ends_intersection_free_at_rest(name: str, kind: str, factor: float) -> None:
    res = interlace.solve(variant(name, kind, factor))
    sh = res.shell
    assert sh is not None
    assert sh["intersections"] == 0
    assert sh["min_clearance"] > 0  # faces apart, not only mid-surfaces
    assert all(o["order_ok"] for o in res.stages["III"].overlaps)
    assert all(o["order_ok"] for o in sh["overlaps"])
    if sh["ran"]:
        assert sh["at_rest"] and sh["residual"] <= sh["residual_tolerance"], sh["static"]
        # the settle only ever lowers the potential it starts from
        assert sh["settle"]["energy"] <= sh["settle"]["energy_before"]


@cache
def _stage_three(name: str, kind: str, factor: float) -> tuple[Design, StageResult]:
    d, _ = local_frame(variant(name, kind, factor))
    _, results = run_stages(d)
    return d, results["III"]


def _handoff(name: str, kind: str, factor: float) -> tuple[_core.ShellSimulation, list[float], int]:
    """The simulation at the first intersection-free state of the resolution phase, as
    run_shell_stage hands it on, its panels' thicknesses and the steps left of its budget."""
    d, st = _stage_three(name, kind, factor)
    mesh = S.build_mesh(S.rod_panels(d, st))
    thickness = [p.thickness for p in d.panels]
    mats = [S.ShellMaterial(p.material.E, p.material.nu, p.thickness, p.material.rho) for p in d.panels]
    sim = S.simulation(mesh, mats, couplings=S.rod_couplings(d, st, mesh), require_rest=False)
    limit = S.step_budget(mesh)
    sim.run(limit, 50, lambda rep: rep["crossing_pairs"] > 0)
    assert sim.intersection_count() == 0
    return sim, thickness, limit - sim.steps


def test_settle_parts_the_faces_the_pushes_left_overlapping() -> None:
    # Twisted truss at 1.6x offsets: its faces overlap after Stage III (no mid-surface
    # crossing), and 42 kJ of repulsion against 0.55 kJ elastic at the hand-off.
    sim, thickness, most = _handoff("twisted-truss", "offsets", 1.6)
    assert not S._faces_apart(sim, thickness)  # the static solve would start infeasible
    before = float(sim.potential())
    out = S.settle_contact(sim, thickness, most)
    assert S._faces_apart(sim, thickness)
    assert sim.intersection_count() == 0
    assert 0 < out["steps"] <= most
    assert out["energy"] < 0.05 * before
    assert np.isclose(out["energy"], float(sim.potential()))
    # and the static solve reaches rest from there, as the pipeline runs it
    # (settle_and_solve: tried once more from a start relaxed further if the first does
    # not get there; which of the two does moves with round-off: the first Newton solve
    # stalled at 1.5e3 N from a Stage III the same to 1e-15 m, reached by the pilot model)
    sim, thickness, most = _handoff("twisted-truss", "offsets", 1.6)
    _, st = S.settle_and_solve(sim, thickness, sim.steps + most, most)
    assert st["ok"] and st["at_rest"], st["message"]
    assert S._faces_apart(sim, thickness) and sim.intersection_count() == 0


def test_settle_stops_at_the_first_window_with_the_faces_apart() -> None:
    # The Newton solve reaches the same rest from there: more steps only cost time.
    sim, thickness, most = _handoff("twisted-truss", "offsets", 1.6)
    out = S.settle_contact(sim, thickness, most)
    assert S._faces_apart(sim, thickness)
    n = out["steps"]
    assert n % S.SETTLE_WINDOW == 0 and n < most
    # one window earlier (the same steps from the same hand-off) they were not apart yet
    sim, thickness, _ = _handoff("twisted-truss", "offsets", 1.6)
    for _ in range(n - S.SETTLE_WINDOW):
        sim.step()
    assert not (sim.intersection_count() == 0 and S._faces_apart(sim, thickness))


def test_settle_goes_back_to_the_last_intersection_free_state_at_its_bound() -> None:
    sim, thickness, _ = _handoff("twisted-truss", "offsets", 1.6)
    x0 = np.asarray(sim.positions).copy()
    out = S.settle_contact(sim, thickness, 0)
    assert out["steps"] == 0
    assert np.array_equal(np.asarray(sim.positions), x0)
