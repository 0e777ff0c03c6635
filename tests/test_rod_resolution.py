"""Stage III no longer depends on where the vertices fall: the case studies at 0.5×,
0.75×, 1.5× and 2× their shipped edges solve (couplings anywhere on an edge, the
handle tolerance relative to the panel) and land on the finest one's equilibrium.
Rod stages only, no shell.

Measured (`python tests/test_rod_resolution.py`; energy relative to 2× the shipped
edges, at 0.5 / 0.75 / 1 / 1.5×; apex = highest point), with the bending in one
material frame per vertex, the second-order clamps, second-order couplings (each
point found as the handle's foot on the centreline, placed on the cubic through the
four vertices around it, the stacked normal blended between the two edges bracketing
it) and Stage III's equilibrium chosen by the pilot model (``stages.stage_three``):
trefoil 0.35 / 0.14 / 0.07 / 0.02 %, apex within 0.14 %; pentafoil 0.51 / 0.20 / 0.10 /
0.03 %, apex within 0.26 %; gridshell 0.19 / 0.09 / 0.10 / 0.10 %, apex −0.06 / −0.07 /
−0.14 / +0.01 %. Without the pilot the gridshell at 0.5× (25 edges) landed on another
equilibrium, 1.66 % higher in energy with its apex 1.17 % lower and panel X1 half a
metre away; the 25-edge model has the fine one's equilibrium too (solved from the
100-edge shape carried to 25 edges: 14456.0 J, apex −0.06 %), so it was the path,
not the discretisation. Before the second-order couplings (closest point of the
polyline, chord, the over edge's own m₂: all first order in the edge length) the
gridshell's apex moved by +0.87 / +2.7 / +0.54 / −0.23 %, not monotonically; with
per-edge material curvatures the energies were 3.1 / 1.4 / 0.7 / 0.2, 7.0 / 3.1 / 1.6
/ 0.3 and 9.9 / 7.3 / 5.3 / 1.7 % off (docs/rod-accuracy.md). With the nearest-vertex
pairing the trefoil at 30 edges landed on another equilibrium (1408 J against
≈ 615 J).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import interlace
from interlace import stages
from interlace.design import validate
from interlace.errors import SolveError
from interlace.stages import (
    carry_shape,
    coupling_normal,
    nearest_point,
    needs_pilot,
    pilot_edges,
    point_position,
    point_weights,
    resample,
    run_stages,
)

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
FACTORS = (0.5, 0.75, 1.0, 1.5, 2.0)
CASES = ("trefoil", "pentafoil", "gridshell")
# The targets at every resolution against the finest: energy within 2 %, apex
# within 0.5 % (measured at most 0.51 % and 0.26 %); the gridshell's direct 25-edge
# branch (+1.66 %, apex −1.17 %) and the trefoil's nearest-vertex one (+129 %) fail.
ENERGY_TOL, APEX_TOL = 0.02, 0.005


def at(design: interlace.Design, f: float) -> interlace.Design:
    return validate(replace(design, panels=tuple(replace(p, edges=round(p.edges * f)) for p in design.panels)))


def sweep(name: str) -> tuple[np.ndarray, np.ndarray]:
    """Stage III energy (J) and apex (m) at each of FACTORS × the shipped edges."""
    base = interlace.load(EXAMPLES / f"{name}.json")
    energy, apex = [], []
    for f in FACTORS:
        _, st = run_stages(at(base, f))
        s = st["III"]
        assert s.max_constraint_violation < 1e-8
        energy.append(s.energy["total"])
        apex.append(max(p.vertices[:, 2].max() for p in s.panels))
    return np.asarray(energy), np.asarray(apex)


@pytest.mark.parametrize("name", CASES)
def test_stage_three_approaches_one_equilibrium_as_edges_grow(name: str) -> None:
    energy, apex = sweep(name)
    err = np.abs(energy[:-1] - energy[-1]) / energy[-1]
    # one equilibrium: every resolution within the tolerance of the finest ...
    assert np.all(err < ENERGY_TOL), err
    # ... and the shape agrees ...
    assert np.max(np.abs(apex - apex[-1])) / apex[-1] < APEX_TOL, apex
    if name == "gridshell":
        # ... (the gridshell within its floor: its Stage III energy scatters by
        # ±0.05 % from 38 to 125 edges, docs/rod-accuracy.md) ...
        assert np.all(err < 0.003), err
    else:
        # ... and the gap closes as the edges grow (no jump to another branch).
        assert np.all(np.diff(err) < 0), err


def test_the_pilot_model_is_used_outside_its_window_only() -> None:
    d = interlace.load(EXAMPLES / "gridshell.json")
    # 16 crossings, four on each panel: PILOT_EDGES rules
    assert pilot_edges(d) == [stages.PILOT_EDGES] * 8
    assert not needs_pilot(d)  # the shipped 50 edges solve directly
    assert needs_pilot(d.with_edges(49)) and needs_pilot(d.with_edges(101))
    assert not needs_pilot(d.with_edges(100))
    assert not needs_pilot(replace(d, overlaps=()).with_edges(20))  # nothing to choose
    _, st = run_stages(d.with_edges(25))
    pilot = st["III"].ipopt["pilot"]
    assert pilot["edges"] == [50] * 8 and "failed" not in pilot
    assert st["III"].max_constraint_violation < 1e-8
    # A panel crossed many times gets PILOT_EDGES_PER_BAY edges between crossings.
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from woven import basket

    assert pilot_edges(basket(n=9, spacing=0.5)) == [stages.PILOT_EDGES_PER_BAY * 10] * 18


def test_a_failed_pilot_leaves_the_direct_solve(monkeypatch: pytest.MonkeyPatch) -> None:
    solve = stages.run_stages

    def failing(*args: object, **kwargs: object) -> None:
        raise SolveError("III", -1, "Maximum_Iterations_Exceeded", "pilot")

    monkeypatch.setattr(stages, "run_stages", failing)  # the pilot's run, not this one
    _, st = solve(interlace.load(EXAMPLES / "gridshell.json").with_edges(25))
    assert "Maximum_Iterations_Exceeded" in st["III"].ipopt["pilot"]["failed"]
    # the direct path's equilibrium (docstring)
    assert st["III"].energy["total"] == pytest.approx(14669.2, rel=1e-3)
    assert st["III"].max_constraint_violation < 1e-8


@pytest.mark.parametrize("midpoints", [False, True])
def test_resampled_rows_lie_on_the_couplings_cubics(midpoints: bool) -> None:
    # Every resampled row is the one point_weights (the couplings' cubic) gives there.
    rng = np.random.default_rng(3)
    for m, n in ((5, 6), (5, 17), (24, 7), (49, 100)):
        rows = rng.normal(size=(m + 1, 3))
        got = resample(rows, n, midpoints)
        if midpoints:
            u = ((np.arange(n) + 0.5) * (m + 1) / n - 0.5).clip(0.0, m)
        else:
            u = np.arange(n + 1) * m / n
        for g, uj in zip(got, u, strict=True):
            e = min(int(uj), m - 1)
            assert np.allclose(g, sum(w * rows[v] for v, w in point_weights(m, e, uj - e)), atol=1e-12)


def test_a_failed_solve_from_the_pilots_shape_leaves_the_direct_solve(monkeypatch: pytest.MonkeyPatch) -> None:
    solve = stages.ipopt_solve
    calls: list[int] = []

    def first_fails(asm: stages.Assembly, stage: str, *args: object) -> object:
        if stage == "III" and asm.design.panels[0].edges == 25 and not calls:  # the one from the pilot's shape
            calls.append(1)
            raise SolveError("III", -1, "Maximum_Iterations_Exceeded", "")
        return solve(asm, stage, *args)

    monkeypatch.setattr(stages, "ipopt_solve", first_fails)
    _, st = run_stages(interlace.load(EXAMPLES / "gridshell.json").with_edges(25))
    assert calls == [1]
    assert st["III"].ipopt["pilot"]["failed"].startswith("the solve from its shape: ")
    assert st["III"].energy["total"] == pytest.approx(14669.2, rel=1e-3)  # the direct path's


def test_a_stop_during_the_pilot_is_a_stage_three_interruption(monkeypatch: pytest.MonkeyPatch) -> None:
    # The pilot's own iterate belongs to another model (other edges): none is kept, and
    # the stages done at the design's edges stay as the partial result.
    solve = stages.run_stages

    def stopped(*args: object, **kwargs: object) -> None:
        raise SolveError("II", -11, "stopped", "")

    monkeypatch.setattr(stages, "run_stages", stopped)
    monkeypatch.setattr(stages, "stop_reason", lambda: "the wall-clock limit of 1 s was reached")
    with pytest.raises(interlace.Interrupted) as info:
        solve(interlace.load(EXAMPLES / "gridshell.json").with_edges(25))
    assert info.value.stage == "III" and info.value.last_iterate is None
    assert set(info.value.partial) == {"I", "II"}
    assert info.value.partial["II"].panels[0].vertices.shape == (26, 3)


def twist_total(asm: stages.Assembly, x: np.ndarray) -> float:
    """The panels' material twist summed along each (whole turns included), rad."""
    return float(sum(np.sum(asm.system.frames(x, k)["twist"]) for k in range(len(asm.design.panels))))


def test_a_carried_shape_is_the_same_shape_at_other_edges() -> None:
    # Panels turned by a whole turn and −½ turn at their ends.
    d = interlace.load(EXAMPLES / "trefoil.json")
    d = d.with_panel(d.panels[0].name, twist_deg=(0, 360)).with_panel(d.panels[1].name, twist_deg=(-180, 0))
    src, st = run_stages(d.with_edges(80))
    same = carry_shape(src, src.x, src, src.x)
    assert np.allclose(same, src.x, atol=1e-12, rtol=0)  # to its own edges: unchanged
    for n in (40, 160):
        dst, _ = run_stages(d.with_edges(n), ("I", "II"))
        dst.setup_stage_three()
        x = carry_shape(src, src.x, dst, dst.x)
        # the same twist, whole turns kept (a lost turn is 2π; the end edges' midpoints
        # move by half an edge, so the sum moves by the twist rate over that)
        assert twist_total(dst, x) == pytest.approx(twist_total(src, src.x), abs=0.5)
        # the same shape: its bending and twist energy to the discretisation's order
        assert dst.system.energy(x) == pytest.approx(st["III"].energy["total"], rel=0.03)
        # the same centrelines: carried back they are where they were (cubic: O(h⁴))
        back = carry_shape(dst, x, src, src.x)
        for k in range(len(d.panels)):
            assert np.abs(src.vertices(back, k) - src.vertices(src.x, k)).max() < 2e-3


def test_the_coupled_points_sit_on_the_centrelines_near_the_handles() -> None:
    d = interlace.load(EXAMPLES / "trefoil.json").with_edges(30)
    _, st = run_stages(d)
    for o, ov in zip(d.overlaps, st["III"].overlaps, strict=True):
        for role in ("over", "under"):
            edge, s = ov[f"{role}_point"]
            assert 0.0 <= s <= 1.0
            k = d.panel_index(getattr(o, role))
            v = st["III"].panels[k].vertices
            assert np.allclose(ov[f"{role}_position"], point_position(v, (edge, s)))
            assert ov[f"{role}_vertex"] == edge + (1 if s >= 0.5 else 0)
        # The shipped trefoil's handles fall between vertices at 30 edges.
        assert ov["distance"] == pytest.approx(o.offset, abs=1e-8)
    assert st["III"].energy["total"] < 700.0  # not the 1408 J branch of the vertex pairing


def test_the_reported_points_and_normals_are_the_ones_the_couplings_hold() -> None:
    # The rod's stacked rows are p_over − p_under − d·m̂ = 0 at the solution: the
    # report's points and normal (Python) must be the constraint's (Rust), or the
    # positions, orders and drill tilts would describe other points.
    d = interlace.load(EXAMPLES / "gridshell.json").with_edges(38)
    _, st = run_stages(d)
    for o, ov in zip(d.overlaps, st["III"].overlaps, strict=True):
        over = st["III"].panels[d.panel_index(o.over)]
        m = coupling_normal(over.m2, tuple(ov["over_point"]))
        v = np.subtract(ov["over_position"], ov["under_position"])
        assert np.linalg.norm(v - o.offset * m) < 1e-9
        assert ov["order_ok"]


def test_a_coupled_point_is_found_where_the_handle_projects_not_at_a_vertex() -> None:
    # On a polyline the closest point to a handle d away sticks to a vertex over a
    # wedge of the vertex's turning angle: the foot (normal to the tangent blended
    # between vertices) moves with the handle instead.
    t = np.linspace(0.0, np.pi / 2, 7)
    verts = np.c_[np.cos(t), np.sin(t), np.zeros_like(t)]  # a quarter circle, R = 1
    params = []
    for a in np.linspace(0.3, 1.2, 40):
        q = 0.2 * np.array([np.cos(a), np.sin(a), 0.0])  # 0.8 m inside, at angle a
        edge, s, dist = nearest_point(verts, q, 0, 6)
        params.append(edge + s)
        assert dist == pytest.approx(0.8, abs=0.01)
    # every handle angle gets its own point, in order, at the right place to O(h²)
    assert np.all(np.diff(params) > 0)
    assert np.allclose(np.asarray(params) * (np.pi / 2) / 6, np.linspace(0.3, 1.2, 40), atol=5e-3)


def test_handle_tolerance_is_relative_to_the_panel() -> None:
    d = interlace.load(EXAMPLES / "trefoil.json")
    tight = replace(d, handle_tolerance=1e-4)
    with pytest.raises(interlace.DesignError, match=r"handle_tolerance × length = 0.0001 ×"):
        run_stages(tight)


def test_a_handle_whose_foot_is_on_a_clamped_end_is_a_design_error() -> None:
    """Two chords of a star of six that cross only beyond their supports: a handle between
    those supports has its foot on each panel's clamped end, so the nearest free point is
    the free part's first vertex, two edges from the support at any edge count; Stage III
    then grew 8.4 / 11.5 / 19.7 / 28.1 kJ at 30 / 50 / 80 / 100 edges and ran out of
    iterations at 160."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from woven import star

    d = star(6)
    s0, s5 = d.panels[0], d.panels[5]
    handle = tuple((np.asarray(s0.end) + np.asarray(s5.start)) / 2)
    bad = replace(d, overlaps=(*d.overlaps, interlace.Overlap("S0", "S5", handle, 0.06)))
    with pytest.raises(interlace.DesignError, match=r"overlaps\[14\]\.handle: .* nearest panel 'S0' at its clamped end"):
        run_stages(bad)
    # without it, one equilibrium at every edge count (measured 5008-5032 J, 30-160 edges)
    energy = [run_stages(d.with_edges(e))[1]["III"].energy["total"] for e in (30, 60, 120)]
    assert max(energy) / min(energy) < 1.01, energy


if __name__ == "__main__":  # the table of the docstring and docs/rod-accuracy.md
    print("| case | " + " | ".join(f"{f}×" for f in FACTORS[:-1]) + " | apex spread |")
    for name in CASES:
        energy, apex = sweep(name)
        err = np.abs(energy[:-1] - energy[-1]) / energy[-1]
        spread = np.max(np.abs(apex - apex[-1])) / apex[-1]
        cells = " | ".join(f"{100 * e:.1f} %" for e in err)
        print(f"| {name} ({energy[-1]:.0f} J at 2×) | {cells} | {100 * spread:.2f} % |", flush=True)
