"""The three rod stages against known answers and their own constraints."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import woven
from conftest import design, panel, pinned_elastica

import interlace
from interlace import nlp
from interlace.design import Material
from interlace.stages import coupling_normal, point_position, run_stages

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

B22 = Material().E * 0.24 * 0.015**3 / 12  # weak-axis EI of the paper's panel


def stage_one(length, span, edges):
    d = design([panel("P", length, (0, 0, 0), (span, 0, 0), edges)])
    return interlace.solve(d, stages=("I",)).stages["I"]


def measured(st, span):
    v = st.panels[0].vertices
    e0 = v[1] - v[0]
    return {
        "height": v[:, 2].max(),
        "end_angle": math.atan2(e0[2], e0[0]),
        "thrust": st.reactions[0]["start"]["force"][0],
        "vertical": st.reactions[0]["start"]["force"][2],
    }


@pytest.mark.parametrize("length", [6.5, 8.0, 10.0, 14.0])
def test_stage_one_is_the_pinned_elastica(length):
    ref = pinned_elastica(length, 6.0, B22)
    st = stage_one(length, 6.0, 80)
    m = measured(st, 6.0)
    assert st.ipopt["status"] in (0, 1)
    assert m["height"] == pytest.approx(ref["height"], rel=2e-3)
    # A clamped end would leave the end edge flat (angle 0): this pins the pinned ends.
    assert m["end_angle"] == pytest.approx(ref["end_angle"], rel=5e-3)
    assert m["thrust"] == pytest.approx(ref["thrust"], rel=5e-3)
    assert abs(m["vertical"]) < 1e-6 * ref["thrust"]
    v = st.panels[0].vertices
    assert np.allclose(v[:, 1], 0, atol=1e-9)  # stays in its vertical plane
    assert np.allclose(np.linalg.norm(np.diff(v, axis=0), axis=1), length / 80, atol=1e-8)


def test_stage_one_error_falls_like_one_over_n_squared():
    ref = pinned_elastica(8.0, 6.0, B22)
    errs = []
    for n in (10, 20, 40):
        m = measured(stage_one(8.0, 6.0, n), 6.0)
        errs.append(abs(m["height"] - ref["height"]) + abs(m["thrust"] - ref["thrust"]) / ref["thrust"])
    assert errs[0] / errs[1] > 3.0
    assert errs[1] / errs[2] > 3.0


def test_stage_one_reactions_balance_and_gravity_adds_weight():
    d = design([panel("P", 8.0, (0, 0, 0), (6, 0, 0), 30)])
    st = interlace.solve(d, stages=("I",)).stages["I"]
    total = np.add(st.reactions[0]["start"]["force"], st.reactions[0]["end"]["force"])
    assert np.allclose(total, 0, atol=1e-6 * abs(st.reactions[0]["start"]["force"][0]))
    dg = design([panel("P", 8.0, (0, 0, 0), (6, 0, 0), 30)], gravity=True)
    stg = interlace.solve(dg, stages=("I",)).stages["I"]
    total = np.add(stg.reactions[0]["start"]["force"], stg.reactions[0]["end"]["force"])
    weight = 500.0 * 9.81 * 0.24 * 0.015 * 8.0
    assert total[2] == pytest.approx(weight, rel=1e-6)
    assert np.allclose(total[:2], 0, atol=1e-6)
    assert stg.energy["load"] != 0.0


def end_twists(st, p):
    """Angles (rad) of m1 of the end edges from n0, about the edge tangent."""
    v, m1 = st.panels[0].vertices, st.panels[0].m1
    out = []
    for e in (0, -1):
        t = v[e + 1] - v[e] if e == 0 else v[-1] - v[-2]
        t = t / np.linalg.norm(t)
        out.append(math.atan2(np.cross(p.n0, m1[e]) @ t, p.n0 @ m1[e]))
    return out


@pytest.mark.parametrize("twist", [(0.0, 45.0), (30.0, 30.0), (-15.0, -30.0), (90.0, 0.0)])
def test_stage_two_end_frames_match_the_requested_twists(twist):
    """The clamp frames (at the end vertices, in the Stage I plane at Stage I's end
    tangent) are turned by the twists exactly; the free end edges follow them to
    within the half cell's twist."""
    from interlace.stages import run_stages

    d = design([panel("P", 8.0, (0, 0, 0), (6, 0, 0), 40, twist)])
    asm, res = run_stages(d, stages=("I", "II"))
    st, p = res["II"], d.panels[0]
    v1 = res["I"].panels[0].vertices
    for end, tw in (("start", twist[0]), ("end", twist[1])):
        c = asm.clamps[0, end]
        assert abs(c.tangent @ p.n0) < 1e-12  # in the Stage I plane
        # Stage I's tangent at the end vertex, to second order (not the end edge's).
        e0 = v1[1] - v1[0] if end == "start" else v1[-1] - v1[-2]
        e1 = v1[2] - v1[1] if end == "start" else v1[-2] - v1[-3]
        a0, a1 = math.atan2(e0[2], e0[0]), math.atan2(e1[2], e1[0])
        assert math.atan2(c.tangent[2], c.tangent[0]) == pytest.approx(1.5 * a0 - 0.5 * a1, abs=1e-4)
        m1 = math.cos(c.angle) * c.director + math.sin(c.angle) * np.cross(c.tangent, c.director)
        got = math.atan2(np.cross(p.n0, m1) @ c.tangent, p.n0 @ m1)
        assert got == pytest.approx(math.radians(tw), abs=1e-9)
    # (measured about the end edge's own tangent, which leaves the clamp's plane)
    got = end_twists(st, p)
    assert got[0] == pytest.approx(math.radians(twist[0]), abs=math.radians(4.0))
    assert got[1] == pytest.approx(math.radians(twist[1]), abs=math.radians(4.0))
    v = st.panels[0].vertices
    assert np.allclose(np.linalg.norm(np.diff(v, axis=0), axis=1), 8.0 / 40, atol=1e-8)
    assert np.allclose(v[[0, -1]], [[0, 0, 0], [6, 0, 0]], atol=1e-12)


def test_stage_two_multi_turn_twist_is_kept():
    from interlace.stages import run_stages

    d = design([panel("P", 8.0, (0, 0, 0), (6, 0, 0), 40, (0.0, 360.0))])
    asm, res = run_stages(d, stages=("I", "II"))
    assert asm.clamps[0, "end"].angle - asm.clamps[0, "start"].angle == pytest.approx(2 * math.pi, abs=1e-9)
    th = res["II"].panels[0].theta
    assert th[-1] - th[0] == pytest.approx(2 * math.pi, abs=0.3)  # the end edges follow, turns kept
    # a whole turn stores energy, unlike a zero twist
    assert res["II"].energy["twist"] > 1.0


def test_stage_two_symmetric_twist_gives_a_mirror_symmetric_shape():
    d = design([panel("P", 8.0, (0, 0, 0), (6, 0, 0), 40, (40.0, 40.0))])
    v = interlace.solve(d, stages=("I", "II")).stages["II"].panels[0].vertices
    mirrored = v[::-1] * [-1, 1, 1] + [6, 0, 0]
    assert np.allclose(v, mirrored, atol=1e-6)
    assert np.ptp(v[:, 1]) > 1e-3  # the twist did move it out of plane


def test_stage_two_without_twist_reproduces_stage_one():
    """Clamped at Stage I's end tangents (to second order), the shape stays Stage I's
    to second order: the difference falls ~4× per halving."""
    diffs = []
    for n in (20, 40, 80):
        d = design([panel("P", 8.0, (0, 0, 0), (6, 0, 0), n)])
        res = interlace.solve(d, stages=("I", "II"))
        v1, v2 = res.stages["I"].panels[0].vertices, res.stages["II"].panels[0].vertices
        diffs.append(float(np.abs(v1 - v2).max()))
        assert res.stages["II"].energy["total"] == pytest.approx(res.stages["I"].energy["total"], rel=1e-3)
        assert res.stages["II"].energy["twist"] < 1e-9
    assert diffs[1] < 2e-3
    assert diffs[0] / diffs[1] > 3.0 and diffs[1] / diffs[2] > 3.0, diffs


@pytest.mark.parametrize("kind", ["stacked", "vertical", "proximity"])
def test_stage_three_couplings_hold(crossing_pair, kind):
    d = crossing_pair(kind=kind)
    res = interlace.solve(d)
    st = res.stages["III"]
    assert st.max_constraint_violation < 1e-8
    (ov,) = st.overlaps
    a, b = st.panels
    (ea, sa), (eb, sb) = ov["over_point"], ov["under_point"]
    xa, xb = point_position(a.vertices, (ea, sa)), point_position(b.vertices, (eb, sb))
    assert np.allclose([xa, xb], [ov["over_position"], ov["under_position"]], atol=1e-12)
    assert ov["over_vertex"] in (ea, ea + 1) and ov["under_vertex"] in (eb, eb + 1)
    v = xa - xb
    if kind == "stacked":
        n = coupling_normal(a.m2, (ea, sa))
        assert np.allclose(v, 0.2 * n, atol=1e-8)
        assert v @ n > 0
    elif kind == "vertical":
        assert np.allclose(v, [0, 0, 0.2], atol=1e-8)
    else:
        assert np.linalg.norm(v) == pytest.approx(0.2, abs=1e-8)
    assert ov["order_ok"]
    assert ov["distance"] == pytest.approx(0.2, abs=1e-8)
    assert ov["clearance"] == pytest.approx(0.2 - 0.015, abs=1e-8)
    for p in (a, b):
        assert np.allclose(np.linalg.norm(np.diff(p.vertices, axis=0), axis=1), 8.0 / 30, atol=1e-8)
    # supports did not move; the end edges still follow Stage II's clamps
    assert np.allclose(a.vertices[[0, -1]], [[0, 0, 0], [6, 0, 0]], atol=1e-12)
    assert np.allclose(a.theta[[0, -1]], res.stages["II"].panels[0].theta[[0, -1]], atol=0.05)


def test_a_proximity_coupling_whose_points_meet_at_the_start_is_solved():
    """Two equal untwisted arches crossing at their apex: Stage II puts both coupled points
    at one place, where the row |v|² = d² has no gradient (IPOPT: locally infeasible at
    once). The start parts them along the over panel's normal."""
    d = design(
        [panel("A", 8.0, (0, 0, 0), (6, 0, 0), 24), panel("B", 8.0, (3, -3, 0), (3, 3, 0), 24)],
        [{"over": "A", "under": "B", "handle": [3, 0, 2.3], "offset": 0.2, "kind": "proximity"}],
    )
    res = interlace.solve(d, stages=("I", "II", "III"))
    two, three = res.stages["II"], res.stages["III"]
    (ov,) = three.overlaps
    a, b = two.panels
    start = point_position(a.vertices, tuple(ov["over_point"])) - point_position(b.vertices, tuple(ov["under_point"]))
    assert np.linalg.norm(start) < 1e-9  # the case: the points meet in the Stage II shape
    assert three.ipopt["status"] in (0, 1)
    assert three.max_constraint_violation < 1e-8
    assert ov["distance"] == pytest.approx(0.2, abs=1e-8)
    assert ov["over_position"][2] > ov["under_position"][2]  # the under panel went under


def test_stage_three_over_means_over(crossing_pair):
    """Swapping the order swaps which panel is on top."""
    d = crossing_pair()
    za = interlace.solve(d).stages["III"]
    ov = za.overlaps[0]
    assert ov["over_position"][2] > ov["under_position"][2]


def test_ipopt_derivative_checker_finds_no_error(crossing_pair, capfd):
    from interlace.stages import Assembly, ipopt_solve

    d = crossing_pair(edges=12)
    asm = Assembly(d)
    for setup in (asm.setup_stage_one, lambda: asm.setup_clamped(twist=True)):
        lb, ub = setup()
        ipopt_solve(asm, "x", lb, ub, None, None)
    lb, ub = asm.setup_stage_three()
    opts = {
        "derivative_test": "first-order",
        "print_level": 5,
        "max_iter": 3,
        # forward differences: truncation grows with the step, round-off as it shrinks,
        # and entries span 16 to 10⁴ here (the strong axis, 256×, turning with the twist
        # in the bending's vertex frame): one small entry is 2.8e-4 / 1.4e-4 off at 1e-7 /
        # 5e-8 (truncation), another 2.9e-4 at 1e-8 (round-off, tests/test_cli.py's pair);
        # 2e-8 sits between them
        "derivative_test_perturbation": 2e-8,
        "point_perturbation_radius": 0.1,
    }
    try:
        ipopt_solve(asm, "III", lb, ub, opts, None)
    except interlace.SolveError as e:
        assert e.status == -1  # the iteration limit, nothing else
    out = capfd.readouterr().out
    assert "Starting derivative checker for first derivatives" in out
    assert "No errors detected by derivative checker." in out


def test_stage_failure_is_a_solve_error_with_the_last_iterate(crossing_pair):
    with pytest.raises(interlace.SolveError) as err:
        interlace.solve(crossing_pair(), ipopt_options={"max_iter": 2})
    e = err.value
    assert e.stage == "I" and e.status == -1
    assert "max_iter" in e.hint
    assert e.last_iterate is not None and len(e.last_iterate.panels) == 2


def test_stages_must_run_in_order(crossing_pair):
    with pytest.raises(interlace.DesignError, match="stages run in order"):
        interlace.solve(crossing_pair(), stages=("II",))


def test_handle_far_from_the_stage_two_shape_is_a_design_error():
    d = design(
        [panel("A", 8.0, (0, 0, 0), (6, 0, 0), 20), panel("B", 8.0, (3, -3, 0), (3, 3, 0), 20)],
        [{"over": "A", "under": "B", "handle": [3, 0, 0.0], "offset": 0.2}],
    )
    with pytest.raises(
        interlace.DesignError, match=r"overlaps\[0\]\.handle: \[3.0, 0.0, 0.0\] is .* m from panel 'A'"
    ):
        interlace.solve(d)


def test_limited_memory_solves_the_pair_like_the_exact_hessian(crossing_pair):
    """The paper's L-BFGS through all three stages of a small twisted, stacked pair. At
    the exact path's tolerances its Stage II ended in IPOPT's restoration failure
    (status −2, see LIMITED_MEMORY_IPOPT); with its own it ends where Newton does:
    energies within 1e-5 relative, vertices within 1 mm."""
    from interlace.stages import DEFAULT_IPOPT, run_stages

    d = crossing_pair(edges=8)
    _, exact = run_stages(d)
    _, lbfgs = run_stages(d, ipopt_options={"hessian_approximation": "limited-memory"})
    for s in ("I", "II", "III"):
        assert lbfgs[s].ipopt["status"] in (0, 1), (s, lbfgs[s].ipopt["message"])
        assert lbfgs[s].ipopt["hessian_seconds"] == 0
        assert lbfgs[s].energy["total"] == pytest.approx(exact[s].energy["total"], rel=1e-5), s
        for a, b in zip(lbfgs[s].panels, exact[s].panels, strict=True):
            assert np.abs(a.vertices - b.vertices).max() < 1e-3, s
    # The exact path's tolerances are what failed: with them Stage III fails.
    strict = {k: DEFAULT_IPOPT[k] for k in ("tol", "acceptable_tol")}
    with pytest.raises(interlace.SolveError, match="stage III"):
        run_stages(crossing_pair(edges=12), ipopt_options={"hessian_approximation": "limited-memory", **strict})


@pytest.mark.parametrize("kind", ["vertical", "proximity"])
def test_limited_memory_solves_vertical_and_proximity_couplings(crossing_pair, kind):
    """L-BFGS's Stage III with a vertical coupling ended in restoration failure (status
    −2) at 12 edges with IPOPT's second-order corrections; without them (max_soc 0 in
    LIMITED_MEMORY_IPOPT) both kinds end where Newton does."""
    d = crossing_pair(kind=kind, edges=12)
    _, exact = run_stages(d)
    _, lbfgs = run_stages(d, ipopt_options={"hessian_approximation": "limited-memory"})
    assert lbfgs["III"].ipopt["status"] in (0, 1), lbfgs["III"].ipopt["message"]
    assert lbfgs["III"].energy["total"] == pytest.approx(exact["III"].energy["total"], rel=1e-5)
    for a, b in zip(lbfgs["III"].panels, exact["III"].panels, strict=True):
        assert np.abs(a.vertices - b.vertices).max() < 1e-3


def test_stage_two_without_second_order_corrections_reaches_the_same_equilibrium_sooner():
    """STAGE_TWO_IPOPT (max_soc 0): on the trefoil IPOPT's default second-order
    corrections accepted a step that raised the energy fiftyfold and cost 12 iterations;
    without them Stage II ends at the same energy."""
    d = interlace.load(EXAMPLES / "trefoil.json")
    _, ours = run_stages(d, ("I", "II"))
    _, soc = run_stages(d, ("I", "II"), {"max_soc": 4})  # IPOPT's default
    assert ours["II"].energy["total"] == pytest.approx(soc["II"].energy["total"], rel=1e-9)
    for a, b in zip(ours["II"].panels, soc["II"].panels, strict=True):
        assert np.abs(a.vertices - b.vertices).max() < 1e-6
    assert ours["II"].ipopt["iterations"] < soc["II"].ipopt["iterations"]


def test_a_solve_on_the_round_off_floor_stops_once_the_energy_stops_changing():
    """The pentafoil's Stage III reaches its minimum at iteration ~6 with the scaled dual
    infeasibility at its round-off floor, just above tol; with IPOPT's default 15
    acceptable iterations it took 12 more steps that change nothing."""
    d = interlace.load(EXAMPLES / "pentafoil.json")
    _, ours = run_stages(d)
    _, slow = run_stages(d, ipopt_options={"acceptable_iter": 15, "acceptable_obj_change_tol": 1e20})
    assert ours["III"].energy["total"] == pytest.approx(slow["III"].energy["total"], rel=1e-11)
    for a, b in zip(ours["III"].panels, slow["III"].panels, strict=True):
        assert np.abs(a.vertices - b.vertices).max() < 1e-7
    assert ours["III"].ipopt["iterations"] < slow["III"].ipopt["iterations"]


@pytest.mark.parametrize("thickness", [0.001, 0.0006])
def test_a_thin_panel_off_the_axes_converges_on_its_round_off_floor(thickness):
    """w/t = 240 and 400 over a span not along an axis: the strong axis (B11 = (w/t)² B22)
    multiplies the round-off of the strong-axis curvature, and the scaled dual
    infeasibility stalled above tol and the acceptable tol: Stage I ran out of
    iterations (both, with the fixed tolerances). The tolerances grow with B11/B22
    (stages.tol_floor)."""
    from interlace.stages import TOL_REFERENCE_RATIO, tol_floor

    a = math.radians(30.0)
    start, end = (0.0, 0.0, 0.0), (6.0 * math.cos(a), 6.0 * math.sin(a), 0.0)
    d = design([panel("A", 8.0, start, end, edges=60, thickness=thickness)])
    assert tol_floor(d) == pytest.approx((0.24 / thickness) ** 2 / TOL_REFERENCE_RATIO, rel=1e-9)
    _, st = run_stages(d, ("I", "II"), {"max_iter": 200})
    assert st["II"].ipopt["status"] in (0, 1)
    assert st["I"].ipopt["status"] in (0, 1) and st["I"].ipopt["iterations"] < 20  # converged, or on the floor
    # the pinned elastica's height, as at any thickness (the shape has no scale of force)
    _, thick = run_stages(design([panel("A", 8.0, start, end, edges=60)]), ("I",))
    assert tol_floor(design([panel("A", 8.0, start, end, edges=60)])) == 1.0
    top = st["I"].panels[0].vertices[:, 2].max()
    assert top == pytest.approx(thick["I"].panels[0].vertices[:, 2].max(), rel=1e-9)


def test_later_stages_start_from_the_last_solves_multipliers(monkeypatch):
    """Stages II and III hand IPOPT the previous solve's multipliers of the rows they
    keep (edge lengths; a new coupling starts at 0) instead of its least-squares
    estimate: the same equilibrium, and the trefoil's Stage II in fewer iterations."""
    d = interlace.load(EXAMPLES / "trefoil.json")
    seen = []
    solve = nlp.solve

    def spy(*args, **kw):
        out = solve(*args, **kw)
        seen.append((kw.get("stage"), kw.get("mult_g0"), out.mult_g))
        return out

    monkeypatch.setattr(nlp, "solve", spy)
    asm, ours = run_stages(d)
    monkeypatch.setattr(nlp, "solve", solve)
    (s1, m1_in, m1), (s2, m2_in, m2), (s3, m3_in, _) = seen
    assert (s1, s2, s3) == ("I", "II", "III") and m1_in is None
    # Stage I's rows per panel: its edge lengths, then the two end planes.
    n = [p.edges for p in d.panels]
    firsts = np.cumsum([0] + [e + 2 for e in n])[:-1]
    stage_one_edges = np.concatenate([m1[f : f + e] for f, e in zip(firsts, n, strict=True)])
    assert np.array_equal(m2_in, stage_one_edges) and np.abs(m2_in).max() > 0
    # Stage III: Stage II's edge multipliers, then zeros for the couplings.
    edges = sum(n)
    assert np.array_equal(m3_in[:edges], m2[:edges]) and not np.any(m3_in[edges:])
    _, cold = run_stages(d, ipopt_options={"warm_start_init_point": "no"})
    for s in ("I", "II", "III"):
        assert ours[s].energy["total"] == pytest.approx(cold[s].energy["total"], rel=1e-9)
    for a, b in zip(ours["III"].panels, cold["III"].panels, strict=True):
        assert np.abs(a.vertices - b.vertices).max() < 1e-6
    assert ours["II"].ipopt["iterations"] < cold["II"].ipopt["iterations"]


def test_mumps_workspace_is_not_faulted_in_at_every_factorisation():
    """DEFAULT_IPOPT's mumps_mem_percent 100 (Ipopt's default 1000), for runs with
    `linear_solver mumps`: MUMPS's workspace, 11x its estimate, was given back to the
    system after every factorisation and its pages faulted in again; at 2x it is reused.
    Counted as minor page faults over one warm gridshell run in a fresh process (glibc's
    malloc thresholds grow with a process's history: in a long-lived one both can be 0),
    with the same equilibrium."""
    import subprocess
    import sys

    script = f"""
import resource, interlace
from interlace.stages import run_stages
d = interlace.load({str(EXAMPLES / "gridshell.json")!r})
mumps = {{"linear_solver": "mumps"}}
ipopt_default = {{"linear_solver": "mumps", "mumps_mem_percent": 1000}}
run_stages(d, ipopt_options=mumps)
run_stages(d, ipopt_options=ipopt_default)
for options in (mumps, ipopt_default):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    _, res = run_stages(d, ipopt_options=options)
    after = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    print(after - before, repr(res["III"].energy["total"]), res["III"].ipopt["iterations"])
"""
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True).stdout
    (ours, e_ours, it_ours), (theirs, e_theirs, it_theirs) = (line.split() for line in out.splitlines())
    assert (e_ours, it_ours) == (e_theirs, it_theirs)
    assert int(ours) < 0.3 * int(theirs), (ours, theirs)


def _trial_factorisations(path: Path) -> int:
    """IPOPT's own count (file_print_level 6): factorisations tried per search direction."""
    lines = path.read_text().splitlines()
    return sum(int(s.split()[-1]) for s in lines if s.startswith("Number of trial factorizations performed"))


@pytest.mark.parametrize("stages", [("I",), ("I", "II")])
def test_first_hessian_perturbation_skips_the_small_trials_on_the_same_path(stages, tmp_path):
    """DEFAULT_IPOPT's first_hessian_perturbation 1 (Ipopt's 1e-4): the trefoil's first
    perturbation in Stages I and II is 1, which IPOPT reached from 1e-4 through 1e-2
    (two factorisations more per solve); from 1 the same perturbations, bitwise the
    same iterates. The file holds the last solve's output (Stage I, then Stage II)."""
    d = interlace.load(EXAMPLES / "trefoil.json")
    runs = []
    for first in (None, 1e-4):
        out = tmp_path / f"ipopt-{first}.txt"
        opts: dict[str, object] = {"output_file": str(out), "file_print_level": 6}
        if first is not None:
            opts["first_hessian_perturbation"] = first
        _, res = run_stages(d, stages, opts)
        runs.append((res[stages[-1]], _trial_factorisations(out)))
    (ours, n_ours), (ipopts, n_ipopts) = runs
    assert ours.energy["total"] == ipopts.energy["total"]
    assert ours.ipopt["iterations"] == ipopts.ipopt["iterations"]
    for a, b in zip(ours.panels, ipopts.panels, strict=True):
        assert np.array_equal(a.vertices, b.vertices)
    assert n_ours == n_ipopts - 2, (n_ours, n_ipopts)


def _three_strips_through_one_point(offsets, order="stack", edges=30):
    """Three 6.4 m chords 60° apart through the centre (the triaxial weave with one strip
    per family and no shift), coupled pairwise with their handles at the plan crossing of
    the Stage II shapes, so that the three couplings of each strip lie at one point."""
    panels = woven.triaxial_weave(n=1, shift=0.0, edges=edges).to_dict()["panels"]
    last = ("A0", "C0") if order == "stack" else ("C0", "A0")
    pairs = [("A0", "B0"), ("B0", "C0"), last]
    return woven._crossings(panels, [(o, u, d) for (o, u), d in zip(pairs, offsets, strict=True)], "three", "plan")


@pytest.mark.parametrize(
    ("order", "offsets", "why"),
    [("stack", (0.03, 0.03, 0.03), "the sum of the other two"), ("cycle", (0.03, 0.03, 0.03), "cyclic (A0 > B0 > C0 > A0)")],
)
def test_three_panels_stacked_at_one_point_need_offsets_that_add_up(order, offsets, why):
    """A0 > B0 > C0 at one point holds A0 over C0 at d_AB + d_BC, not at 30 mm; a cyclic
    order cannot be stacked at all. Refused before IPOPT, naming the three overlaps (IPOPT
    ended both locally infeasible, and the four-strip triaxial weave with its parity order
    ran out of iterations in five solves, 21 313 in all: docs/rod-accuracy.md)."""
    d = _three_strips_through_one_point(offsets, order)
    with pytest.raises(interlace.DesignError) as e:
        run_stages(d)
    msg = str(e.value)
    assert "overlaps[0] (A0 over B0), overlaps[1] (B0 over C0), overlaps[2]" in msg and why in msg


def test_three_panels_stacked_at_one_point_with_offsets_that_add_up_solve():
    d = _three_strips_through_one_point((0.03, 0.03, 0.06))
    _, res = run_stages(d)
    gaps = [o["distance"] for o in res["III"].overlaps]
    assert np.allclose(gaps, [0.03, 0.03, 0.06], atol=1e-8)
    assert all(o["order_ok"] for o in res["III"].overlaps)


def test_the_four_strip_triaxial_weave_with_its_parity_order_is_refused():
    """Four strips per family cross by threes at 12 points (the third family's half-spacing
    shift cancels the even family's centring); the parity order is cyclic at three of them
    and has equal offsets at the others."""
    d = woven.triaxial_weave(n=4, edges=40, orders="parity")
    assert len(d.panels) == 12 and len(d.overlaps) == 46
    with pytest.raises(interlace.DesignError) as e:
        run_stages(d)
    assert len(e.value.errors) >= 4 and "cyclic" in str(e.value)
