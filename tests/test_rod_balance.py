"""Every panel is in equilibrium under what the report says acts on it: support
reactions, connector forces (from all of each coupling's Jacobian terms) and, with
gravity, its weight — in every stage, for every overlap kind."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import design, panel

import interlace
from interlace.design import Design
from interlace.stages import run_stages, vertex_weights

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def three_panels(kind: str, gravity: bool) -> Design:
    """Three twisted panels crossing at three places: A over B, C over B, C over A."""
    return design(
        [
            panel("A", 8.0, (0, 0, 0), (6, 0, 0), 24, (20.0, -10.0)),
            panel("B", 8.0, (3, -3, 0), (3, 3, 0), 24, (-15.0, 25.0)),
            panel("C", 8.0, (0, -1.5, 0), (4.5, 3, 0), 30, (10.0, 10.0)),
        ],
        [
            {"over": "A", "under": "B", "handle": [3.0, 0.0, 2.3], "offset": 0.2, "kind": kind},
            {"over": "C", "under": "B", "handle": [2.98, 1.55, 1.89], "offset": 0.15, "kind": kind},
            {"over": "C", "under": "A", "handle": [1.45, 0.03, 1.89], "offset": 0.25, "kind": kind},
        ],
        gravity=gravity,
    )


def imbalance(d: Design, st: Any, k: int) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Net force and moment (about the origin) on panel k, and the scales to compare them to."""
    p = d.panels[k]
    force, moment = np.zeros(3), np.zeros(3)
    scale_f, scale_m = 0.0, 0.0

    def add(f: list[float], m: list[float], at: np.ndarray) -> None:
        nonlocal force, moment, scale_f, scale_m
        f_, m_ = np.asarray(f), np.asarray(m) + np.cross(at, f)
        force, moment = force + f_, moment + m_
        scale_f = max(scale_f, float(np.linalg.norm(f_)))
        scale_m = max(scale_m, float(np.linalg.norm(m_)), float(np.linalg.norm(f_)) * p.length)

    for end, at in (("start", p.start), ("end", p.end)):
        r = st.reactions[k][end]
        add(r["force"], r["moment"], np.asarray(at, float))
    verts = st.panels[k].vertices
    for o in st.overlaps:
        if o["over"] == p.name:
            add(o["connector_force"], o["connector_moment"], np.asarray(o["over_position"]))
        if o["under"] == p.name:
            under = o["connector_force_under"], o["connector_moment_under"]
            add(*under, np.asarray(o["under_position"]))
    if d.gravity:
        w = vertex_weights(p)
        force += w.sum(axis=0)
        moment += np.cross(verts, w).sum(axis=0)
    return force, moment, scale_f, scale_m


def assert_balanced(d: Design, stages: dict[str, Any], tol: float = 1e-8) -> None:
    for name, st in stages.items():
        for k, p in enumerate(d.panels):
            f, m, sf, sm = imbalance(d, st, k)
            assert np.linalg.norm(f) <= tol * sf, (name, p.name, f, sf)
            assert np.linalg.norm(m) <= tol * sm, (name, p.name, m, sm)
        if d.gravity:  # the vertical reactions carry the whole weight
            weight = sum(-vertex_weights(p)[:, 2].sum() for p in d.panels)
            up = sum(st.reactions[k][e]["force"][2] for k in range(len(d.panels)) for e in ("start", "end"))
            assert up == pytest.approx(weight, rel=1e-8), name


@pytest.mark.parametrize("gravity", [False, True])
@pytest.mark.parametrize("kind", ["stacked", "vertical", "proximity"])
def test_three_crossing_panels_balance_in_every_stage(kind: str, gravity: bool) -> None:
    d = three_panels(kind, gravity)
    _, stages = run_stages(d)
    assert len(stages["III"].overlaps) == 3
    assert_balanced(d, stages)


def test_connector_forces_act_and_react(crossing_pair: Any) -> None:
    """Equal and opposite net forces; the over panel's moment about its point is the
    stacked coupling's only moment (m₂ turns with the panel), zero for the others."""
    for kind in ("stacked", "vertical", "proximity"):
        _, stages = run_stages(crossing_pair(kind=kind))
        (o,) = stages["III"].overlaps
        f, fu = np.asarray(o["connector_force"]), np.asarray(o["connector_force_under"])
        assert np.linalg.norm(f) > 1.0
        assert np.allclose(f, -fu, atol=1e-9 * np.linalg.norm(f))
        assert np.linalg.norm(o["connector_moment_under"]) <= 1e-9 * np.linalg.norm(f)
        if kind == "stacked":
            assert np.linalg.norm(o["connector_moment"]) > 1e-3 * np.linalg.norm(f) * o["offset"]
        else:
            assert np.linalg.norm(o["connector_moment"]) <= 1e-9 * np.linalg.norm(f)


def test_leaving_out_the_edge_terms_breaks_the_balance(crossing_pair: Any) -> None:
    """The check can fail: the old report (Jᵀλ at the over vertex only) does not balance."""
    from interlace.stages import Assembly, ipopt_solve, twist_continuation

    d = crossing_pair(kind="stacked")
    asm = Assembly(d)
    ipopt_solve(asm, "I", *asm.setup_stage_one(), None, None)
    twist_continuation(asm, *asm.setup_clamped(twist=True), None, None)
    lb, ub = asm.setup_stage_three()
    st = ipopt_solve(asm, "III", lb, ub, None, None)
    f, m, sf, sm = imbalance(d, st, 0)
    assert np.linalg.norm(f) <= 1e-8 * sf
    s = asm.system
    rows, cols = s.jacobian_structure()
    c = asm.couplings[0]
    # Rebuild λ from the reported connector force and keep only the over vertex's columns.
    lam = -np.asarray(st.overlaps[0]["connector_force"])  # Jᵀλ summed is λ for v − d·m₂
    mask = (rows >= c.rows[0]) & (rows < c.rows[1])
    jac = s.jacobian(asm.x)
    jt = np.bincount(cols[mask], weights=jac[mask] * lam[rows[mask] - c.rows[0]], minlength=s.n_vars)
    old = -jt[asm.position_vars(c.over, c.over_vertex)]
    st.overlaps[0]["connector_force"] = old.tolist()
    f, m, sf, sm = imbalance(d, st, 0)
    assert np.linalg.norm(f) > 1e-3 * sf


@pytest.mark.parametrize("name", ["trefoil", "pentafoil", "gridshell"])
def test_case_studies_balance(name: str) -> None:
    # A panel's balance closes to IPOPT's stopping residual, and IPOPT's tol is in units
    # of the Euler force scale, ~2.7e4 N for the pentafoil against its ~100 N reactions:
    # at tol 1e-8 and 1e-10 its Stage II stops 2.6e-8 and 2.2e-8 of its reactions from
    # balance, at 1e-11 at 3.3e-9 (the round-off floor).
    d = interlace.load(EXAMPLES / f"{name}.json")
    _, stages = run_stages(d, ipopt_options={"tol": 1e-11})
    assert_balanced(d, stages)
