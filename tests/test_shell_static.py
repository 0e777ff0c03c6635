"""The shell stage ends in static equilibrium: after the dynamic separation, a Newton
solve (IPOPT, exact Hessian from Rust) of the shell's potential,
with the faces of nearby panels as contact constraints, brings the residual down by
orders of magnitude while the panels stay apart."""

from __future__ import annotations

import types
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import interlace
from interlace import _core
from interlace import shell as S

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


@pytest.fixture(scope="module")
def trefoil_shell():
    return interlace.solve(interlace.load(EXAMPLES / "trefoil.json")).shell



# numpy's Ericson region tests: the reference the Rust distances are checked against
def point_triangle_distance(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Distances from p (3,) to each triangle (m, 3, 3), or from each point p (m, 3) to
    its triangle, exactly (Ericson's region tests)."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
    bp, cp = p - b, p - c
    d3, d4 = np.einsum("ij,ij->i", ab, bp), np.einsum("ij,ij->i", ac, bp)
    d5, d6 = np.einsum("ij,ij->i", ab, cp), np.einsum("ij,ij->i", ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v, w = vb / denom, vc / denom
        closest = a + ab * v[:, None] + ac * w[:, None]  # inside the face
        t_ab = np.clip(d1 / (d1 - d3), 0, 1)
        t_ac = np.clip(d2 / (d2 - d6), 0, 1)
        t_bc = np.clip((d4 - d3) / ((d4 - d3) + (d5 - d6)), 0, 1)
    cases = [
        ((d1 <= 0) & (d2 <= 0), a),
        ((d3 >= 0) & (d4 <= d3), b),
        ((d6 >= 0) & (d5 <= d6), c),
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + ab * t_ab[:, None]),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + ac * t_ac[:, None]),
        ((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), b + (c - b) * t_bc[:, None]),
    ]
    out = closest
    for mask, point in reversed(cases):
        out = np.where(mask[:, None], point, out)
    d: np.ndarray = np.linalg.norm(p - out, axis=1)
    return d


def test_trefoil_shell_reaches_static_equilibrium(trefoil_shell):
    sh = trefoil_shell
    assert sh["ran"]
    assert sh["static"]["status"] in (0, 1)
    assert sh["static"]["contact_pairs"] > 0
    assert sh["residual"] < 1e-3 * sh["residual_before"]
    assert sh["residual"] <= sh["residual_tolerance"]
    assert sh["at_rest"] is True
    assert sh["intersections"] == 0
    assert sh["min_clearance"] > 0
    assert all(o["order_ok"] for o in sh["overlaps"])
    apex = max(np.asarray(p["vertices"])[:, 2].max() for p in sh["panels"])
    assert abs(apex - 4.8) < 0.3


def _two_strips(gap=0.012, t=0.02, held=(5,)):
    """Strip A clamped at its ends, B above it (within the repulsion range at the default
    gap), under gravity, held on A by vector couplings at centreline vertices ``held``."""
    n = 10
    xa = np.column_stack([np.linspace(0, 1.0, n + 1), np.zeros(n + 1), np.zeros(n + 1)])
    xb = np.column_stack([np.linspace(0.1, 0.9, n + 1), np.full(n + 1, 0.013), np.full(n + 1, gap)])
    m1 = np.tile([0.0, 1.0, 0.0], (n, 1))
    mesh = S.build_mesh([S.StripPanel(xa, m1, 0.2), S.StripPanel(xb, m1, 0.15)])
    sim = S.simulation(mesh, S.ShellMaterial(thickness=t), fix_supports=False, gravity=(0, 0, -9.81))
    sim.fix_vertices([int(v) for v in mesh.panel(0)["supports"]])
    for k in held:
        a, b = mesh.panel(0)["centreline"][k], mesh.panel(1)["centreline"][k]
        v = sim.positions[b] - sim.positions[a]
        sim.add_coupling(int(b), int(a), vector=tuple(float(c) for c in v))
    return sim, mesh


def test_gradient_is_minus_forces_and_matches_the_potential():
    sim, _ = _two_strips()
    rng = np.random.default_rng(0)
    x = sim.positions + rng.uniform(-1e-3, 1e-3, sim.positions.shape)
    sim.set_positions(x)
    assert sim.refresh_contact() == 0
    assert len(sim.active_repulsion_pairs()) > 0
    g = sim.gradient()
    assert np.array_equal(g, -sim.forces())
    assert np.all(g[sim.fixed] == 0)
    assert np.array_equal(sim.gradient(x), g) and sim.potential(x) == sim.potential()
    # directional derivative along a random free direction
    d = rng.normal(size=x.shape)
    d[sim.fixed] = 0
    h = 1e-6
    fd = (sim.potential(x + h * d) - sim.potential(x - h * d)) / (2 * h)
    assert fd == pytest.approx(float(np.sum(g * d)), rel=1e-6)
    assert sim.coupling_pairs().tolist() == [[int(v) for v in sim.coupling_pairs()[0]]]


METHODS = ["newton", "ipopt"]


@pytest.mark.parametrize("method", METHODS)
def test_static_settle_finds_equilibrium_of_two_strips(method):
    sim, _ = _two_strips(gap=0.05, held=(1, 5, 9))
    sim.refresh_contact()
    out = S.static_settle(sim, [0.02, 0.02], method=method)
    assert out["method"] == method
    assert out["ok"] and out["status"] in (0, 1), out
    assert out["contact_pairs"] > 0
    assert out["residual"] <= out["tolerance"]
    assert out["residual"] < 1e-3 * out["residual_before"]
    assert out["at_rest"]
    assert sim.intersection_count() == 0
    assert float(sim.residual()) == pytest.approx(out["residual"])


def _sagging(g=9810.0):
    """Strip B clamped 20 mm above a fixed strip A (both 10 mm thick), under a gravity
    strong enough to sag B ~0.2 m: it comes to rest on A's face along its middle."""
    n = 10
    xa = np.column_stack([np.linspace(0, 1.0, n + 1), np.zeros(n + 1), np.zeros(n + 1)])
    xb = np.column_stack([np.linspace(0, 1.0, n + 1), np.full(n + 1, 0.013), np.full(n + 1, 0.02)])
    m1 = np.tile([0.0, 1.0, 0.0], (n, 1))
    mesh = S.build_mesh([S.StripPanel(xa, m1, 0.2), S.StripPanel(xb, m1, 0.15)])
    sim = S.simulation(mesh, S.ShellMaterial(thickness=0.01), gravity=(0, 0, -g))
    sim.fix_vertices(np.flatnonzero(mesh.vertex_panels == 0))
    sim.refresh_contact()
    return sim, mesh


@pytest.mark.parametrize("method", METHODS)
def test_contact_constraints_bring_a_strip_to_rest_on_another(method):
    sim, mesh = _sagging()
    out = S.static_settle(sim, [0.01, 0.01], method=method)
    assert out["ok"] and out["at_rest"], out
    assert out["iterations"] < 60
    x = sim.positions
    b = mesh.vertex_panels == 1
    # B lies on A: in contact (repulsion active), faces apart by at most the margin
    assert len(sim.active_repulsion_pairs()) > 0
    assert 0.01 <= x[b, 2].min() <= 0.011
    assert 0 < S.min_clearance(x, sim.triangles, sim.triangle_panels, np.array([0.01, 0.01])) <= 1e-3
    # Without the constraints Newton's steps run B into A's repulsion and the line
    # search crawls: the same solve is not at rest in 40 iterations.
    sim, _ = _sagging()
    out = S.static_settle(sim, None, max_iter=40, method="ipopt")
    assert not out["at_rest"]


def test_faces_through_each_other_are_seen_where_panels_are_thicker_than_the_mesh_edges():
    # Square-ish sections (0.2 m thick, mesh edges ~0.1 m) 0.15 m apart: the faces are
    # 0.05 m through each other, beyond the longest edge the search once stopped at.
    sim, mesh = _two_strips(gap=0.15, t=0.2)
    x, tris, tp = sim.positions, sim.triangles, sim.triangle_panels
    edge = np.linalg.norm(x[tris[:, 0]] - x[tris[:, 1]], axis=1).max()
    assert edge < 0.15
    th = np.array([0.2, 0.2])
    assert S.min_clearance(x, tris, tp, th) == pytest.approx(0.15 - 0.2, abs=1e-9)
    d = interlace.load(EXAMPLES / "trefoil.json")
    two = replace(d, panels=d.panels[:2], overlaps=())
    places = S._thin_places(two, x, tris, tp, th)
    assert len(places) == 1 and places[0]["gap"] == pytest.approx(-0.05, abs=1e-9)


def test_contact_pairs_are_every_nearby_vertex_triangle_pair_of_two_panels():
    sim, mesh = _two_strips(gap=0.03)
    reach = 0.05
    th = np.array([0.02, 0.01])
    pairs, gaps = S.contact_pairs(sim, th, reach)
    x, tris, tp = sim.positions, sim.triangles, sim.triangle_panels
    vp = mesh.vertex_panels
    # brute force over every (vertex, triangle of the other panel) pair
    v, t = (a.ravel() for a in np.meshgrid(np.arange(len(x)), np.arange(len(tris)), indexing="ij"))
    v, t = v[tp[t] != vp[v]], t[tp[t] != vp[v]]
    dist = point_triangle_distance(x[v], x[tris[t]])
    want = set(zip(v[dist < reach].tolist(), t[dist < reach].tolist(), strict=True))
    assert len(want) > 0 and set(map(tuple, pairs.tolist())) == want
    assert np.allclose(gaps, 0.015)
    d, ids, g = sim.pair_distances(pairs)
    assert np.allclose(
        d, point_triangle_distance(x[pairs[:, 0]], x[tris[pairs[:, 1]]]), rtol=0, atol=1e-12
    )
    assert np.array_equal(ids[:, 0], pairs[:, 0]) and np.array_equal(ids[:, 1:], tris[pairs[:, 1]])
    # ∇d: unit along the vertex, balanced over the four points
    assert np.allclose(np.linalg.norm(g[:, 0], axis=1), 1.0)
    assert np.allclose(g.sum(axis=1), 0.0, atol=1e-12)
    # the smallest face gap is that of the closest pair
    brute = (dist - 0.5 * (th[vp[v]] + th[tp[t]])).min()
    assert S.min_clearance(x, tris, tp, th) == pytest.approx(brute, abs=1e-12)
    # pairs of fixed vertices only are constants, left out
    sim.fix_vertices(np.flatnonzero(vp == 1))
    fixed_b = S.contact_pairs(sim, th, reach)[0]
    assert 0 < len(fixed_b) < len(pairs)
    assert not np.any(np.asarray(sim.fixed)[sim.pair_distances(fixed_b)[1]].all(axis=1))
    with pytest.raises(ValueError, match="thickness"):
        S.contact_pairs(sim, [0.02], reach)
    # the query's own input errors name what is wrong
    with pytest.raises(ValueError, match="vertex mask"):
        _core.near_pairs(x, tris, tp, reach, vertex_mask=np.ones(3))
    with pytest.raises(ValueError, match="reach"):
        _core.near_pairs(x, tris, tp, -1.0)
    with pytest.raises(ValueError, match="triangles"):
        _core.near_pairs(x, tris[:, :2], tp, reach)
    with pytest.raises(ValueError, match="near_edge_pairs: reach must be finite and >= 0, got -1"):
        _core.near_edge_pairs(x, tris, tp, -1.0)
    with pytest.raises(ValueError, match="near_edge_pairs: .* triangle panels for .* triangles"):
        _core.near_edge_pairs(x, tris, tp[:-1], reach)
    bad = x.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="near_edge_pairs: a vertex position is not finite"):
        _core.near_edge_pairs(bad, tris, tp, reach)
    with pytest.raises(ValueError, match="triangle"):
        sim.pair_distances(np.array([[0, len(tris)]]))


def _dense_lower(prob, values, n):
    import scipy.sparse as sp

    return sp.coo_matrix((values, (prob.rows, prob.cols)), shape=(n, n)).toarray()


def _lagrangian_gradient(prob, y, lam, sigma):
    """σ∇Π + Σ λᵢ∇dᵢ at y over every constraint (vertex–face and edge–edge), from the
    exact gradients and Jacobian."""
    g = sigma * prob.sim.gradient(y.reshape(-1, 3)).ravel()
    rows, cols = prob.jacobianstructure()
    np.add.at(g, cols, lam[rows] * prob.jacobian(y))
    return g


def test_static_hessian_is_the_exact_hessian_of_the_lagrangian():
    """The Newton solve's Hessian on the strips in contact, with contact constraints:
    σ∇²Π + Σ λᵢ∇²dᵢ from Rust against a central difference of σ∇Π + Σ λᵢ∇dᵢ (exact
    gradients), on the free lower triangle; without the repulsion's curvature (or with
    the multipliers dropped) the same check fails."""
    sim, _ = _two_strips()
    rng = np.random.default_rng(1)
    # off the region borders of the closest points (the strips' grids line up)
    sim.set_positions(sim.positions + rng.uniform(-1e-3, 1e-3, sim.positions.shape))
    assert sim.refresh_contact() == 0
    assert len(sim.active_repulsion_pairs()) > 0
    prob = S._StaticProblem(sim, [0.02, 0.02], repulsion_curvature=True, constraint_curvature=True)
    assert prob.m > 0
    lam = rng.uniform(1e5, 1e6, prob.m)
    sigma = 0.7
    x = sim.positions.ravel().copy()
    n = len(x)

    def lagrangian_gradient(y):
        return _lagrangian_gradient(prob, y, lam, sigma)

    # 200 random free columns (of ~1700), both triangles of the symmetric matrix
    free = np.flatnonzero(~np.repeat(sim.fixed, 3))
    cols = rng.choice(free, 200, replace=False)
    h = 1e-7
    want = np.zeros((n, len(cols)))
    for k, j in enumerate(cols):
        e = np.zeros(n)
        e[j] = h
        want[:, k] = (lagrangian_gradient(x + e) - lagrangian_gradient(x - e)) / (2 * h)
    want = want[free]
    scale = np.abs(want).max()

    def error(values):
        full = _dense_lower(prob, values, n)
        full = full + np.tril(full, -1).T
        return np.abs(full[np.ix_(free, cols)] - want).max() / scale

    assert error(prob.hessian(x, lam, sigma)) <= 1e-5
    assert prob.dropped == 0
    assert error(prob.hessian(x, np.zeros(prob.m), sigma)) > 1e-3
    for rep, con in ((False, True), (True, False)):
        part = S._StaticProblem(sim, [0.02, 0.02], repulsion_curvature=rep, constraint_curvature=con)
        assert np.array_equal(part.rows, prob.rows)
        assert error(part.hessian(x, lam, sigma)) > 1e-3
    with pytest.raises(ValueError, match="lagrange"):
        sim.hessian_values(None, np.zeros(prob.m + 1))


def test_a_bounded_broad_phase_fails_with_a_clear_message():
    """The broad phase's candidate list is bounded (256 pairs per triangle by default):
    past the bound a step or a contact refresh raises, saying what to change, instead of
    allocating without limit."""
    sim, _ = _two_strips()
    sim.set_candidate_limit(10)
    with pytest.raises(ValueError, match="candidate triangle pairs.*dt"):
        sim.refresh_contact()
    with pytest.raises(ValueError, match="candidate triangle pairs"):
        sim.run(5)
    sim.set_candidate_limit(10**6)
    assert sim.refresh_contact() == 0


@pytest.mark.parametrize("method", METHODS)
def test_static_settle_names_the_bound_it_hit(method):
    sim, _ = _two_strips(gap=0.05, held=(1, 5, 9))
    sim.refresh_contact()
    x0 = sim.positions.copy()
    out = S.static_settle(sim, [0.02, 0.02], max_iter=1, method=method)
    assert not out["ok"] and out["status"] == -1
    assert "max_iter=1" in out["message"]
    assert np.array_equal(sim.positions, x0)  # left at the start


def test_a_trial_point_that_tunnels_through_a_panel_is_rejected():
    """Strip B 50 mm above A moved 90 mm down ends intersection-free below A, but its
    path passes through A (at t = 5/9): the time of impact of that step is < 1 and the
    static problem rejects the trial point; 20 mm down (still above A) is accepted."""
    from interlace.nlp import EvaluationError

    sim, mesh = _two_strips(gap=0.05)
    assert sim.refresh_contact() == 0
    prob = S._StaticProblem(sim)
    x0 = sim.positions.copy()
    b = mesh.vertex_panels == 1
    down = x0.copy()
    down[b, 2] -= 0.09
    sim.set_positions(down)
    assert sim.refresh_contact() == 0 and sim.intersection_count() == 0
    toi = sim.time_of_impact(x0, down)
    assert 0.4 < toi < 0.56  # contact at 0.05/0.09
    with pytest.raises(EvaluationError):
        prob.objective(down.ravel())
    assert prob.impacts == 1
    half = x0.copy()
    half[b, 2] -= 0.02
    assert sim.time_of_impact(x0, half) == 1.0
    assert np.isfinite(prob.objective(half.ravel()))
    assert prob.impacts == 1


def _x_crossing(drop=0.03, gap0=0.015, w=0.1, t=0.01):
    """Two flat strips standing on edge in crossing vertical planes (A in y = 0, B in
    x = 0), B's lower boundary 15 mm above A's upper one, then B's clamped ends moved
    30 mm down: B bends onto A boundary edge on boundary edge, with no vertex of either
    at the crossing point (the nearest are 8.8 mm off it), so the vertex–face rows alone
    would let the edges come within ~5 mm: only edge–edge contact holds them t apart."""
    n = 10
    s = np.linspace(-0.55, 0.45, n + 1)
    up = np.tile([0.0, 0.0, 1.0], (n, 1))
    a = np.column_stack([s, np.zeros(n + 1), np.full(n + 1, -w / 2)])
    b = np.column_stack([np.zeros(n + 1), s, np.full(n + 1, gap0 + w / 2)])
    mesh = S.build_mesh([S.StripPanel(a, up, w, min_rows=3), S.StripPanel(b, up, w, min_rows=3)])
    sim = S.simulation(mesh, S.ShellMaterial(thickness=t), fix_supports=True)
    x = sim.positions.copy()
    x[[int(v) for v in mesh.panel(1)["supports"]], 2] -= drop
    sim.set_positions(x)
    assert sim.refresh_contact() == 0
    return sim


def _edge_distance(sim, x=None):
    """Smallest distance between boundary edges of the two strips (m)."""
    pairs, _ = sim.edge_contact_pairs([0.01, 0.01], 0.5)
    d, _, _ = sim.edge_pair_distances(pairs, x)
    return float(d.min())


def test_edge_contact_holds_crossing_boundary_edges_a_thickness_apart():
    """The boundary-to-boundary X-crossing: with the edge–edge constraints (and the
    edge–edge repulsion on the same pairs) the static solve ends at rest with the edges
    at least (t_a + t_b)/2 apart; without them the vertex–face rows do not see the
    contact, the CCD stops every step at it, and the solve stalls with the edges closer
    than the thickness."""
    gap = 0.01
    sim = _x_crossing()
    out = S.static_settle(sim, [0.01, 0.01], method="ipopt")
    assert out["ok"] and out["at_rest"], out
    assert out["edge_pairs"] > 0
    assert _edge_distance(sim) >= gap * (1 - 1e-3)
    assert sim.intersection_count() == 0
    # B really rests on A: it sits above where its ends would put it without A
    assert _edge_distance(sim) < 1.2 * gap

    # without: B's lower edge slips past A's upper one (B ends lower than A's top, so
    # the two edges passed within the thickness), and the solve never comes to rest
    sim = _x_crossing()
    panel = np.asarray(sim.current_mesh().vertex_panels)
    out = S._solve_static(sim, [0.01, 0.01], 150, {}, edge_contact=False)
    assert out["edge_pairs"] == 0 and out["status"] not in (0, 1), out
    x = out["x"].reshape(-1, 3)
    assert x[panel == 1, 2].min() < x[panel == 0, 2].max() - gap
    sim = _x_crossing()
    assert not S.static_settle(sim, [0.01, 0.01], edge_contact=False, method="ipopt")["at_rest"]


def test_newton_barrier_holds_crossing_boundary_edges_a_thickness_apart():
    """The same X-crossing with the Newton solve: the boundary edge pairs carry the
    log-barrier (infinite at the gap), so it ends at rest with the edges at least the
    gap apart, resting on each other; without edge pairs the CCD stops every step at
    the contact and the solve cannot come to rest."""
    gap = 0.01
    sim = _x_crossing()
    out = S.static_settle(sim, [0.01, 0.01], method="newton")
    assert out["ok"] and out["at_rest"], out
    assert out["edge_pairs"] > 0 and out["projected"] > 0
    assert float(sim.residual()) == pytest.approx(out["residual"])
    assert gap <= _edge_distance(sim) < 1.2 * gap
    assert sim.intersection_count() == 0
    sim = _x_crossing()
    x0 = sim.positions.copy()
    out = S.static_settle(sim, [0.01, 0.01], edge_contact=False, method="newton")
    # (the CCD keeps the faces of a pair it has no barrier for apart, so the steps
    # shrink to nothing there: a failed line search or a stall)
    assert not out["at_rest"] and out["status_name"] in ("line_search_failed", "stalled"), out
    assert np.array_equal(sim.positions, x0)


def test_min_clearance_sees_edges_that_cross_between_vertices():
    """Two strips on edge crossing boundary over boundary 5 mm apart, 10 mm thick: their
    faces are 5 mm through each other, yet no vertex is within 8.8 mm of the other strip
    (the nearest are that far off the crossing point). The clearance and the thin places
    take the edge–edge distances too; the vertex–triangle pairs alone report the faces
    apart."""
    sim = _x_crossing(drop=0.0, gap0=0.005)
    mesh = sim.current_mesh()
    x, tris, tp = sim.positions, mesh.triangles, mesh.triangle_panels
    assert S._face_gaps(x, tris, tp, [0.01, 0.01])[1].min() > 0  # what it used to report
    assert S.min_clearance(x, tris, tp, [0.01, 0.01]) == pytest.approx(-0.005, abs=1e-9)
    design = types.SimpleNamespace(panels=[types.SimpleNamespace(name="A"), types.SimpleNamespace(name="B")])
    (thin,) = S._thin_places(design, x, tris, tp, [0.01, 0.01])
    assert thin["panels"] == ["A", "B"] and thin["gap"] == pytest.approx(-0.005, abs=1e-9)
    assert np.linalg.norm(np.asarray(thin["point"])[:2]) < 0.1  # at the crossing


def test_newton_barrier_follows_edge_pairs_that_come_into_range():
    """B starts 0.2 m above A, beyond the reach of the edge pairs listed at the start,
    and its ends are then lowered 0.25 m: it comes down onto A's boundary edge during
    the solve. With the edge pairs taken anew every iteration (set_barrier
    follow_edges) it ends at rest on A, its edge the gap off A's; with the list of the
    start only, the CCD holds the faces apart at the contact but nothing pushes back,
    and the solve cannot come to rest."""
    gap = 0.01

    def run(follow: bool) -> tuple[dict, float]:
        sim = _x_crossing(drop=0.25, gap0=0.2)
        assert _edge_distance(sim) > S.CONTACT_REACH * sim.mean_edge_length  # not listed at the start
        old, S.FOLLOW_EDGES = S.FOLLOW_EDGES, follow
        try:
            out = S.static_settle(sim, [0.01, 0.01], method="newton")
        finally:
            S.FOLLOW_EDGES = old
        return out, _edge_distance(sim)

    out, d = run(True)
    assert out["at_rest"], out
    assert gap * (1 - 1e-9) <= d < 1.2 * gap
    out, _ = run(False)
    assert not out["at_rest"], out


def test_newton_rejects_bad_input():
    sim = _x_crossing()
    with pytest.raises(ValueError, match="method"):
        S.static_settle(sim, [0.01, 0.01], method="bfgs")
    with pytest.raises(ValueError, match="IPOPT options"):
        S.static_settle(sim, [0.01, 0.01], method="newton", tol=1e-3)
    with pytest.raises(ValueError, match="barrier thickness"):
        sim.set_barrier([0.01], 0.05)
    with pytest.raises(ValueError, match="barrier width"):
        sim.set_barrier([0.01, 0.01], 50.0)
    with pytest.raises(ValueError, match="tolerance"):
        sim.static_newton(10, float("nan"))


def test_edge_contact_pairs_are_boundary_edges_of_different_panels():
    """The edge–edge rows: boundary edges only, of different panels, within the reach,
    at any angle (nearly parallel pairs are faded out by the mollifier, not left out:
    crates/shell/src/contact/mollifier.rs); bad input is an error."""
    sim = _x_crossing()
    pairs, gaps = sim.edge_contact_pairs([0.01, 0.01], 0.2)
    assert len(pairs) > 0 and np.allclose(gaps, 0.01)
    d, ids, _ = sim.edge_pair_distances(pairs)
    assert np.all(d < 0.2)
    vp = np.asarray(sim.current_mesh().vertex_panels)
    assert np.all(vp[ids[:, 0]] == vp[ids[:, 1]]) and np.all(vp[ids[:, 0]] != vp[ids[:, 2]])
    # each edge lies on exactly one triangle
    tris = np.sort(np.asarray(sim.triangles), axis=1)
    edges = {tuple(sorted(e)) for t in tris for e in ((t[0], t[1]), (t[1], t[2]), (t[0], t[2]))}
    count = {e: 0 for e in edges}
    for t in tris:
        for e in ((t[0], t[1]), (t[1], t[2]), (t[0], t[2])):
            count[tuple(sorted(e))] += 1
    for k in (0, 2):
        assert all(count[tuple(sorted(e))] == 1 for e in ids[:, k : k + 2].tolist())
    # two parallel strips, B above A: their long boundary edges are parallel and are
    # kept (the mollifier makes their barrier vanish at parallel), as are the ends' cross
    # edges with the others' long ones
    sim2, _ = _two_strips()
    x2 = sim2.positions
    _, ids2, _ = sim2.edge_pair_distances(sim2.edge_contact_pairs([0.02, 0.02], 0.5)[0])
    u, v = x2[ids2[:, 1]] - x2[ids2[:, 0]], x2[ids2[:, 3]] - x2[ids2[:, 2]]
    length = np.maximum(np.linalg.norm(u, axis=1), np.linalg.norm(v, axis=1))
    sine = np.linalg.norm(np.cross(u, v), axis=1) / np.linalg.norm(u, axis=1) / np.linalg.norm(v, axis=1)
    assert len(ids2) > 0 and np.any(sine < 0.15 * 0.02 / length) and np.any(sine > 0.9)
    assert np.any(
        (np.abs(u[:, 0]) > 0.9 * np.linalg.norm(u, axis=1))
        & (np.abs(v[:, 0]) > 0.9 * np.linalg.norm(v, axis=1))
    )
    with pytest.raises(ValueError, match="thickness"):
        sim.edge_contact_pairs([0.01], 0.2)
    with pytest.raises(ValueError, match="reach"):
        sim.edge_contact_pairs([0.01, 0.01], -1.0)


def test_newton_solve_that_cannot_reach_its_tolerance_ends_as_stalled(monkeypatch):
    """A tolerance of 0 is below the forces' round-off: the solve stops as stalled after
    a few iterations without progress (without the check it runs to its limit of
    NEWTON_MAX_ITER = 1000 iterations), and says so with the residual and the places."""
    sim, _ = _sagging()
    first = S.static_settle(sim, [0.01, 0.01])
    assert first["status_name"] == "converged" and first["at_rest"]
    monkeypatch.setattr(S, "STATIC_TOL", 0.0)
    monkeypatch.setattr(S, "_force_floor", lambda sim: 0.0)
    x0 = sim.positions.copy()
    out = S.static_settle(sim, [0.01, 0.01])
    assert out["status_name"] == "stalled" and out["status"] == -4 and not out["ok"]
    assert out["iterations"] <= 30 < S.NEWTON_MAX_ITER
    msg = out["message"]
    assert "stalled" in msg and "> tolerance 0 N" in msg and "round-off" in msg
    assert "panel 1 vertex" in msg  # the free strip carries the residual
    assert np.array_equal(sim.positions, x0)  # back at the start, as on every failure
