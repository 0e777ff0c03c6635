"""Woven designs that were not shipped, built in code (tests/woven.py): each ends
intersection-free by the exhaustive check, at rest, with the faces apart and every
overlap's order kept."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from woven import basket_weave, braided_strips, star, triaxial_weave

import interlace
from interlace import shell as S
from interlace.stages import run_stages


def check_woven(d, res):
    st3 = res.stages["III"]
    assert all(o["order_ok"] for o in st3.overlaps)
    sh = res.shell
    assert sh["ran"] and sh["initial_intersections"] > 0  # the weave needs the shell stage
    assert sh["intersections"] == 0
    # the exhaustive exact check over all triangle pairs of the final meshes
    m = sh["mesh"]
    tris = np.asarray(m["triangles"])
    tp = np.asarray(m["triangle_panels"])
    x = np.asarray(m["vertices"])
    panels = []
    for k in range(len(d.panels)):
        t = tris[tp == k]
        ids = np.unique(t)
        panels.append(S.MeshPanel(x[ids], np.searchsorted(ids, t)))
    assert S.simulation(S.build_mesh(panels), fix_supports=False).intersection_count() == 0
    assert sh["at_rest"] and sh["residual"] <= sh["residual_tolerance"]
    assert sh["min_clearance"] > 0  # faces apart, not only mid-surfaces
    assert all(o["order_ok"] for o in sh["overlaps"])


def test_basket_weave_with_alternating_order():
    d = basket_weave()
    assert len(d.overlaps) == 9
    overs = {(o.over[0], o.under[0]) for o in d.overlaps}
    assert overs == {("X", "Y"), ("Y", "X")}  # alternating
    check_woven(d, interlace.solve(d))


@pytest.mark.slow
@pytest.mark.parametrize(("spacing", "rows", "most"), [(0.23, 7, 240), (0.22, 7, 200)])
def test_two_strips_braided_0_22_and_0_23_m_apart_end_at_rest(spacing, rows, most, monkeypatch):
    """0.22 m apart the resolution phase clears all 188 crossing pairs, leaving a coupling
    stretched 1.8 mm (2.5e8 N) and faces overlapping; the Newton static solve with the
    log-barrier contact brings it to rest from there (IPOPT's restoration phase did not:
    docs/shell-calibration.md, "Woven designs"). It descends from a start 6-18x its rest
    energy in 214, 133 and 149 iterations (0.23 and 0.22 m on 7 rows, 0.21 m on 5),
    without the contacts ahead (crates/shell/src/newton.rs) in 266, 264 and 212
    (docs/shell-solver.md, "Contacts ahead"); 211, 145 and 185 since the edge pairs that
    start inside their gap are opened by a second solve (docs/shell-solver.md, "Edge
    pairs across the whole mesh"). Slow but steady: the stall check must not stop it.
    0.21 m apart the clamped edges are 0.05 mm inside their gap on 5 rows as on 7: since
    the support check takes edge pairs it is refused on both (the next test).

    The iteration counts are those of one path, and round-off moves them: from Stage III
    through the pilot model (the same shape to 9e-16 m) 0.23 m apart took 285. So the
    path measured, Stage III solved directly at the braid's 40 edges, is the one kept
    here; every path ends at rest (the braids of the other tests go through the pilot)."""
    from interlace import stages

    monkeypatch.setattr(stages, "needs_pilot", lambda design: False)
    d = braided_strips(spacing=spacing)
    d = replace(d, shell=replace(d.shell, rows=rows))
    res = interlace.solve(d)
    check_woven(d, res)
    assert res.shell["static"]["method"] == "newton"
    assert res.shell["static"]["status"] == 0
    if most is not None:
        assert res.shell["static"]["iterations"] <= most  # the contacts ahead at work


@pytest.mark.slow
@pytest.mark.parametrize(("inversions", "spacing", "edges"), [(4, 0.22, 45), (5, 0.23, 50)])
def test_strips_braided_with_four_and_five_inversions_end_at_rest(inversions, spacing, edges):
    """Longer braids than the paper's three inversions, each pair of couplings 1.5 m apart
    with the order alternating: every one must be resolved by the shell stage and kept."""
    d = braided_strips(edges, spacing, inversions)
    assert [o.over for o in d.overlaps] == ["A", "B"] * (inversions // 2) + ["A"] * (inversions % 2)
    check_woven(d, interlace.solve(d))


@pytest.mark.slow
def test_a_triaxial_weave_ends_at_rest():
    """Nine strips in three families 60° apart, 27 crossings alternating along every strip
    (439 crossing triangle pairs after Stage III)."""
    d = triaxial_weave()
    assert len(d.panels) == 9 and len(d.overlaps) == 27
    check_woven(d, interlace.solve(d))


@pytest.mark.slow
def test_a_coarse_triaxial_weave_ends_at_rest():
    """The same weave at 20 edges (0.38 m rod edges, 3-4 between crossings): interior
    edges of one strip pass within their gap of the other's faces between the vertices
    (the sag of the dihedral angles along such long edges), and pairs come in from
    beyond the start's list; the Newton solve stalled at 1.35e5 N until the barrier took
    every edge pair and followed them (docs/shell-solver.md, "Edge pairs across the
    whole mesh")."""
    d = triaxial_weave(edges=20)
    res = interlace.solve(d)
    check_woven(d, res)
    assert res.shell["static"]["status"] == 0


@pytest.mark.slow
@pytest.mark.parametrize(("n", "orders"), [(4, "alternate"), (4, "first"), (6, "alternate")])
def test_stars_of_chords_that_all_cross_end_at_rest(n, orders):
    """n chords crossing each other near the centre (6 crossings for four; 14 for six,
    whose two chords 150° apart meet only at their supports)."""
    d = star(n, orders=orders)
    assert len(d.overlaps) == {4: 6, 6: 14}[n]
    check_woven(d, interlace.solve(d))


@pytest.mark.parametrize(
    ("spacing", "rows", "mm"), [(0.1, None, 9.98), (0.21, 7, 0.05), (0.21, 5, 0.05)]
)
def test_braid_whose_clamped_supports_overlap_within_the_thickness_fails_early(spacing, rows, mm):
    """0.1 m apart the 0.2 m wide strips overlap in plan at their clamped supports; 0.21 m
    apart their clamped edges are 10 mm apart in plan, their gap (t_a + t_b)/2 exactly, and
    on 7 rows the clamped vertices sit 0.05 mm inside it; on 5 rows the clamped edges do
    (between their vertices: the vertex–triangle pairs alone let it through and it ran to
    rest with the supports' faces 0.05 mm through each other). No solve can move fixed vertices:
    the run fails before the shell stage's relaxation, naming the supports (before: 0.1 m
    ran the resolution phase until its crossing count stalled, 0.21 m ended after ~2900
    steps with the faces still 0.1 mm too close). 0.1 m apart the deepest place is between
    two clamped edges, 9.98 mm (the vertex–triangle pairs alone: 9.68 mm)."""
    d = braided_strips(spacing=spacing)
    assert [(o.over, o.under) for o in d.overlaps] == [("A", "B"), ("B", "A"), ("A", "B")]
    if rows is not None:
        d = replace(d, shell=replace(d.shell, rows=rows))
    with pytest.raises(interlace.DesignError) as err:
        interlace.solve(d)
    msg = str(err.value)
    # both ends, each pair of supports once (the braid is symmetric)
    assert msg.startswith("panels: the clamped supports A.start and B.start are "), msg
    for ends in ("A.start and B.start", "A.end and B.end"):
        assert msg.count(f"the clamped supports {ends} are {mm:.2f} mm closer") == 1, msg
    assert msg.count("the clamped supports") == 2, msg
    assert "closer than their half-thicknesses" in msg and "move the supports" in msg, msg


def test_braid_supports_0_22_m_apart_pass_the_support_check():
    """0.22 m apart the clamped edges are 20 mm apart in plan: the check lets it through."""
    ok = braided_strips(spacing=0.22)
    ok = replace(ok, shell=replace(ok.shell, rows=7))
    _, rs = run_stages(ok)
    mesh = S.build_mesh(S.rod_panels(ok, rs["III"]))
    sim = S.simulation(mesh, fix_supports=True)
    S._check_supports_apart(ok, mesh, sim, [p.thickness for p in ok.panels])


@pytest.mark.parametrize("width, cut", [(0.2, False), (0.26, True)])
def test_clamped_cross_sections_that_cut_through_each_other_are_a_design_error(width, cut):
    """The twisted truss's interior panels stand 0.2 m apart with their ends turned +30°
    and −30°: 0.26 m wide, their clamped cross-sections cross 0.1155 m from each axis,
    between the vertices, so no vertex–triangle pair of the supports is too close. It ran
    the resolution phase for 1900 steps and failed with 20 crossing pairs at the clamps;
    it is now refused at once, naming both ends. At the shipped 0.2 m it is not."""
    d = interlace.load(Path(__file__).resolve().parents[1] / "examples" / "twisted-truss.json")
    for p in d.panels:
        d = d.with_panel(p.name, width=width)
    if not cut:
        assert interlace.solve(d).shell["intersections"] == 0
        return
    with pytest.raises(interlace.DesignError) as err:
        interlace.solve(d)
    msg = str(err.value)
    for ends in ("I1.start and I2.start", "I1.end and I2.end"):
        assert f"the clamped supports {ends} cut through each other at" in msg, msg
    assert msg.count("the clamped supports") == 2 and "narrower" in msg, msg


def test_a_free_vertex_next_to_its_own_clamp_is_not_a_support_too_close():
    """Thick panels on a fine mesh: the free vertices next to a clamp lie closer to their own
    panel's fixed triangles than the thickness; only fixed vertices against another panel's
    fixed triangles count."""
    d = braided_strips(spacing=0.5)
    d = replace(
        d,
        panels=tuple(replace(p, thickness=0.06) for p in d.panels),
        overlaps=tuple(replace(o, offset=0.1) for o in d.overlaps),  # more than the thickness
    )
    d = replace(d, shell=replace(d.shell, rows=11))
    _, rs = run_stages(d)
    mesh = S.build_mesh(S.rod_panels(d, rs["III"]))
    sim = S.simulation(mesh, fix_supports=True)
    h = float(np.linalg.norm(np.diff(np.asarray(mesh.vertices)[:2], axis=0)))
    assert h < 0.06  # the case the check must not flag
    S._check_supports_apart(d, mesh, sim, [p.thickness for p in d.panels])


@pytest.mark.parametrize("build", [basket_weave, braided_strips])
def test_woven_designs_cross_in_stage_three(build):
    """Without the shell stage these designs are not done: their Stage III meshes cross."""
    d = build()
    _, rs = run_stages(d)
    mesh = S.build_mesh(S.rod_panels(d, rs["III"]))
    assert S.simulation(mesh).intersection_count() > 0


@pytest.mark.slow
def test_a_failed_newton_line_search_is_solved_again_with_a_larger_shift(monkeypatch):
    """Without the snap of the coupled points (its couplings then start stretched by the
    mesh's rounding of the rod, 2.3 mm), the braid 0.22 m apart on 7 rows reaches a
    Newton iterate (54) where every trial point along the direction rose or crossed,
    down to 2^-40 of it; the solve ended there ("line_search_failed", 10^4 N) until a
    failed line search was solved again with a larger shift (crates/shell/src/newton.rs,
    RESCUE_SHIFTS). Where that iterate falls depends on the rod stages' round-off: the
    path is the one measured with MUMPS as IPOPT's linear solver (with this project's
    own, the Newton solve meets no failed line search on this design) and with the
    barrier's edge pairs of the start only (S.FOLLOW_EDGES off; following them, the
    path meets no failed line search either), and with Stage III solved directly at the
    braid's 40 edges (through the pilot model it is the same to 1e-15 m, and the path
    meets no failed line search)."""
    from interlace import stages

    monkeypatch.setattr(stages, "needs_pilot", lambda design: False)
    monkeypatch.setitem(stages.DEFAULT_IPOPT, "linear_solver", "mumps")
    monkeypatch.setattr(S, "FOLLOW_EDGES", False)
    monkeypatch.setattr(S, "snap_to_rod_points", lambda design, stage, mesh: np.asarray(mesh.vertices))
    d = braided_strips(spacing=0.22)
    d = replace(d, shell=replace(d.shell, rows=7))
    res = interlace.solve(d)
    check_woven(d, res)
    assert res.shell["static"]["rescued"] >= 1
