"""The shell stage joined to the pipeline: colliding Stage III strips come out
intersection-free with their overlap order kept."""

from __future__ import annotations

import json
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import trimesh

import interlace
from interlace import shell as S
from interlace.output import write_outputs

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def exhaustive_crossings(meshes) -> int:
    """Crossing triangle pairs of meshes read back from files, by the kernel's exact check."""
    mesh = S.build_mesh([S.MeshPanel(m.vertices, m.faces) for m in meshes])
    return S.simulation(mesh, fix_supports=False).intersection_count()


@pytest.fixture(scope="module")
def trefoil(tmp_path_factory):
    d = interlace.load(EXAMPLES / "trefoil.json")
    res = interlace.solve(d)
    out = write_outputs(res, tmp_path_factory.mktemp("trefoil") / "out")
    return d, res, out


def test_colliding_trefoil_comes_out_intersection_free(trefoil):
    d, res, out = trefoil
    sh = res.shell
    assert sh["ran"] and sh["initial_intersections"] > 0
    assert sh["intersections"] == 0
    assert all(o["order_ok"] for o in sh["overlaps"])
    # the final meshes, read back from the glb, have no crossing pair
    scene = trimesh.load(out / "meshes" / "final.glb")
    assert sorted(scene.geometry) == sorted(p.name for p in d.panels)
    assert exhaustive_crossings(list(scene.geometry.values())) == 0
    # while the Stage III meshes did cross
    stage3 = trimesh.load(out / "meshes" / "III.glb")
    assert exhaustive_crossings(list(stage3.geometry.values())) > 0


def test_shell_result_fields_and_supports(trefoil):
    d, res, out = trefoil
    doc = json.loads((out / "result.json").read_text())["stages"]["shell"]
    for key in ("panels", "intersections", "steps", "seconds", "min_clearance", "overlaps"):
        assert key in doc
    for p, sp in zip(d.panels, doc["panels"], strict=True):
        v = np.asarray(sp["vertices"])
        assert np.allclose(v[0], p.start, atol=1e-9) and np.allclose(v[-1], p.end, atol=1e-9)
        # the shell stays close to the rod solution it started from
        rod = res.stages["III"].panels[d.panel_index(p.name)].vertices
        assert abs(v[:, 2].max() - rod[:, 2].max()) < 0.3
    assert abs(max(np.asarray(p["vertices"])[:, 2].max() for p in doc["panels"]) - 4.8) < 0.3


def test_shell_modes():
    d = interlace.load(EXAMPLES / "twisted-truss.json").with_edges(20)
    auto = interlace.solve(d)
    assert auto.shell["ran"] is False and auto.shell["initial_intersections"] == 0
    always = interlace.solve(d, shell="always")
    assert always.shell["ran"] is True and always.shell["intersections"] == 0
    from dataclasses import replace

    finer = interlace.solve(replace(d, shell=replace(d.shell, rows=9)), shell="always")
    assert len(finer.shell["mesh"]["triangles"]) > len(always.shell["mesh"]["triangles"])
    never = interlace.solve(d, shell="never")
    assert never.shell is None
    with pytest.raises(interlace.DesignError, match="'sometimes' is not one of auto, always, never"):
        interlace.solve(d, shell="sometimes")


def test_shell_failure_is_a_solve_error_with_the_partial_geometry():
    d = interlace.load(EXAMPLES / "trefoil.json").with_edges(30)
    from dataclasses import replace

    d = replace(d, shell=replace(d.shell, max_steps=1))
    with pytest.raises(interlace.SolveError) as err:
        interlace.solve(d)
    e = err.value
    assert e.stage == "shell"
    assert "crossing triangle pairs remain after 1 steps (the step budget of 1 steps)" in str(e)
    # the places: panel pairs, the nearest overlap, positions; and what to change
    assert re.search(r"\d+ between P\d and P\d around \(-?\d", str(e)), str(e)
    assert re.search(r"m from overlaps\[\d\] \(P\d over P\d\)", str(e)), str(e)
    assert "larger offset" in str(e)
    assert e.last_iterate["intersections"] > 0 and len(e.last_iterate["panels"]) == 3
    assert set(e.partial) == {"I", "II", "III"}


def test_shell_not_at_rest_is_a_solve_error_with_the_intersection_free_geometry(monkeypatch):
    """A static solve cut short (2 IPOPT iterations) leaves the shells unbalanced: the
    stage fails with the residual and IPOPT's status, keeping the separated geometry."""
    settle = S.static_settle
    monkeypatch.setattr(
        S, "static_settle", lambda sim, thickness, **kw: settle(sim, thickness, max_iter=2, **kw)
    )
    d = interlace.load(EXAMPLES / "trefoil.json").with_edges(40)
    with pytest.raises(interlace.SolveError) as err:
        interlace.solve(d)
    e = err.value
    assert e.stage == "shell"
    assert "intersection-free" in str(e) and "not at rest" in str(e) and "status -1" in str(e)
    assert "Check that no panel can move without bending" in str(e)
    assert e.last_iterate["intersections"] == 0 and len(e.last_iterate["panels"]) == 3
    assert len(e.last_iterate["mesh"]["vertices"]) > 0


def test_a_failed_static_solve_is_tried_again_from_a_more_relaxed_start(monkeypatch):
    """The first static solve made to fail (as a stalled Newton solve returns): the
    damped steps go on for RETRY_SETTLE more, the faces kept apart, and the second solve
    from there brings the trefoil to rest; the result says so."""
    real = S.static_settle
    starts: list[int] = []

    def first_fails(sim, thickness, **kw):
        starts.append(int(sim.steps))
        if len(starts) == 1:
            return {"at_rest": False, "status": -4, "iterations": 3, "message": "made to stall"}
        return real(sim, thickness, **kw)

    monkeypatch.setattr(S, "static_settle", first_fails)
    res = interlace.solve(interlace.load(EXAMPLES / "trefoil.json"))
    assert len(starts) == 2 and starts[1] - starts[0] == S.RETRY_SETTLE
    sh = res.shell
    assert sh["at_rest"] and sh["intersections"] == 0 and sh["min_clearance"] > 0
    assert sh["static"]["retried"] == {"status": -4, "iterations": 3}
    assert sh["settle"]["steps"] >= S.RETRY_SETTLE


def test_shell_progress_reports_the_static_solve():
    import io

    from interlace.cli import ConsoleProgress

    events = []
    d = interlace.load(EXAMPLES / "trefoil.json").with_edges(40)
    res = interlace.solve(d, progress=events.append)
    shell = [e for e in events if e.get("stage") == "shell"]
    newton = [e for e in shell if "iteration" in e]
    assert len(newton) > 0 and all(e["objective"] > 0 for e in newton)
    assert newton[-1]["iteration"] <= res.shell["static"]["iterations"]
    done = shell[-1]
    assert done["event"] == "done" and done["static_iterations"] == res.shell["static"]["iterations"]
    assert done["residual"] == res.shell["residual"]
    out = io.StringIO()
    console = ConsoleProgress(out)
    console({"stage": "shell", "event": "start"})
    console(done)
    assert f"at rest after {done['static_iterations']} Newton iterations, residual" in out.getvalue()
    # Every event the run sent, printed as a log prints them when a solve outlasts the
    # throttle (a Newton iterate has a residual, not IPOPT's infeasibility).
    log = io.StringIO()
    console = ConsoleProgress(log)
    console.LOG_EVERY = 0.0
    for e in events:
        console(e)
    lines = log.getvalue().splitlines()
    it = newton[-1]["iteration"]
    assert any(line.startswith(f"stage shell it {it:>5}") and " residual " in line for line in lines), lines[-5:]
    assert any(line.startswith("stage III   it") and "infeasibility" in line for line in lines)


def test_the_rod_to_shell_ratio_compares_elastic_energies_with_gravity_on():
    """With gravity the rod's total holds the load's potential (the trefoil: 2180 of
    2818 J); the ratio compares the elastic energies, about as it does without gravity
    (0.75 there; it read 3.72 with the load counted)."""
    d = replace(interlace.load(EXAMPLES / "trefoil.json"), gravity=True)
    res = interlace.solve(d)
    e, sh = res.stages["III"].energy, res.shell
    assert e["load"] > 1000.0  # the case the ratio must not count
    assert sh["rod_energy"] == pytest.approx(e["bend"] + e["twist"] + e["stretch"])
    elastic = sh["energy"]["bend"] + sh["energy"]["membrane"] + sh["energy"]["gauss"]
    assert sh["rod_to_shell"] == pytest.approx(sh["rod_energy"] / elastic)
    assert 0.6 < sh["rod_to_shell"] < 1.1


def test_shell_energies_are_in_the_result_and_the_report(trefoil):
    d, res, out = trefoil
    doc = json.loads((out / "result.json").read_text())["stages"]["shell"]
    e = doc["energy"]
    assert set(e) == {"bend", "membrane", "gauss", "contact", "coupling", "total"}
    assert e["total"] == pytest.approx(sum(e[k] for k in e if k != "total"))
    assert e["bend"] > 0 and e["membrane"] >= 0 and e["contact"] >= 0
    elastic = e["bend"] + e["membrane"] + e["gauss"]
    assert doc["rod_energy"] == pytest.approx(res.stages["III"].energy["total"])  # no load
    assert doc["rod_to_shell"] == pytest.approx(doc["rod_energy"] / elastic)
    # The relaxed shells store about the plate energy of the rod shape they started from,
    # plus what parting the panels that Stage III left through each other costs (1.2×).
    assert 0.9 < doc["shell_to_plate_reference"] < 1.3
    md = (out / "report.md").read_text()
    for k in ("shell energy: bend (J)", "shell energy: total (J)", "rod to shell", "rod energy (J)"):
        assert k in md, k


def test_shell_energies_of_a_skipped_stage_are_those_of_the_rod_shape():
    d = interlace.load(EXAMPLES / "twisted-truss.json")
    res = interlace.solve(d)
    sh = res.shell
    assert not sh["ran"]
    # No relaxation: the meshed Stage III shape, within 5 % of its plate reference.
    assert sh["shell_to_plate_reference"] == pytest.approx(1.0, abs=0.05)
    assert abs(sh["energy"]["contact"]) <= 1e-9 * sh["energy"]["total"]  # potential minus the other parts


def test_faces_closer_than_the_half_thicknesses_go_to_the_shell_stage():
    """The twisted truss at 1.6× its offsets: no mid-surfaces cross, but Stage III leaves the
    interior panels' faces through each other near their clamped ends (min_clearance was
    −2.4 mm, reported as success, with the shell stage skipped). Now the shell stage runs:
    it either parts the faces and ends at rest, or (the clamps hold the faces together
    there; which one depends on the static solve's path) fails naming the panels and the
    place — never a success with the faces through each other."""
    from dataclasses import replace

    from interlace.design import validate

    d = interlace.load(EXAMPLES / "twisted-truss.json")
    d = validate(replace(d, overlaps=tuple(replace(o, offset=1.6 * o.offset) for o in d.overlaps)))
    try:
        res = interlace.solve(d)
    except interlace.SolveError as e:
        msg = str(e)
        assert e.stage == "shell"
        assert "closer than the panels' half-thicknesses" in msg and "I1/I2" in msg, msg
        assert "mm too close at (" in msg
    else:
        sh = res.shell
        assert sh["ran"] and sh["initial_intersections"] == 0
        assert sh["at_rest"] and sh["min_clearance"] > 0
        assert all(o["order_ok"] for o in sh["overlaps"])
    # The shipped offsets leave the faces apart and skip the stage.
    ok = interlace.solve(interlace.load(EXAMPLES / "twisted-truss.json"))
    assert not ok.shell["ran"] and ok.shell["min_clearance"] > 0


def test_thin_places_are_found_where_faces_overlap_within_the_thickness():
    x = np.column_stack([np.linspace(0, 1, 11), np.zeros(11), np.zeros(11)])
    m1 = np.tile([0.0, 1.0, 0.0], (10, 1))
    for gap, thin in ((0.015, True), (0.025, False)):
        mesh = S.build_mesh([S.StripPanel(x, m1, 0.2), S.StripPanel(x + [0, 0, gap], m1, 0.2)])
        d = type("D", (), {"panels": [type("P", (), {"name": n}) for n in ("A", "B")]})
        places = S._thin_places(d, mesh.vertices, mesh.triangles, mesh.triangle_panels, [0.02, 0.02])
        assert bool(places) == thin
        if thin:
            assert places[0]["panels"] == ["A", "B"]
            assert places[0]["gap"] == pytest.approx(gap - 0.02)


def test_an_order_is_read_in_the_over_panels_own_frame():
    """The order p_over − p_under = d·m₂ is in the over panel's frame: the whole structure
    turned keeps every order (against the Stage III normals it read them wrong), and an
    under point moved through to the other side is flipped."""
    from interlace.stages import run_stages

    d = interlace.load(EXAMPLES / "trefoil.json")
    _, st = run_stages(d)
    mesh = S.build_mesh(S.rod_panels(d, st["III"]))
    x = S.snap_to_rod_points(d, st["III"], mesh)
    sides = S._overlap_sides(d, st["III"], mesh, x)
    assert all(o["order_ok"] and o["side"] == pytest.approx(0.05, abs=1e-3) for o in sides)
    c, s = np.cos(np.radians(100.0)), np.sin(np.radians(100.0))
    turn = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])  # 100° about x
    turned = S._overlap_sides(d, st["III"], mesh, x @ turn.T)
    assert [o["side"] for o in turned] == pytest.approx([o["side"] for o in sides], abs=1e-12)
    # the under panel of overlap 0 moved by twice its offset along the over panel's normal
    ov = st["III"].overlaps[0]
    ku = d.panel_index(ov["under"])
    info = mesh.panel(ku)
    own = np.arange(info["vertex_offset"], info["vertex_offset"] + info["vertex_count"])
    moved = x.copy()
    from interlace.stages import coupling_normal, overlap_point

    m2 = coupling_normal(st["III"].panels[d.panel_index(ov["over"])].m2, overlap_point(ov, "over", d.panels[0].edges))
    moved[own] += 2.0 * 0.05 * m2
    flipped = S._overlap_sides(d, st["III"], mesh, moved)
    assert not flipped[0]["order_ok"] and flipped[0]["side"] == pytest.approx(-0.05, abs=2e-3)
